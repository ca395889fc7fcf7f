"""hm440 bag info / reindex: on complete, killed and bad bags."""
import functools
import json
import subprocess
import sys

import pytest

from conftest import cli
from conftest import hm440 as run_cli

from hm440_metrics.bag import BagWriter, read_bag, read_metadata


hm440 = functools.partial(run_cli, timeout=120)


def write_bag(path, n=500, close=True, chunk_size=4096):
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState
    writer = BagWriter(str(path), chunk_size=chunk_size, serialize=serialize_message)
    for i in range(n):
        msg = JointState()
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(i * 1_000_000, 1_000_000_000)
        msg.name, msg.velocity = ["a", "b"], [float(i), 2.0 * i]
        writer.write("/speeds", msg, i * 1_000_000)
    if close:
        writer.close()
    return writer


def test_info_reports_counts_duration_and_rates(tmp_path):
    write_bag(tmp_path / "b")
    out = hm440("bag", "info", str(tmp_path / "b"), "--json")
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    assert info["message_count"] == 500 and info["complete"]
    assert info["duration_s"] == pytest.approx(0.499)
    assert info["topics"]["/speeds"]["count"] == 500
    assert info["topics"]["/speeds"]["rate_hz"] == pytest.approx(1000.0)
    assert info["topics"]["/speeds"]["type"] == "sensor_msgs/msg/JointState"
    text = hm440("bag", "info", str(tmp_path / "b"))
    assert text.returncode == 0 and "/speeds" in text.stdout and "500" in text.stdout


def test_reindex_recovers_a_killed_recorder(tmp_path):
    bag = tmp_path / "k"
    write_bag(bag, close=False)                   # never closed: what a SIGKILL leaves
    info = json.loads(hm440("bag", "info", str(bag), "--json").stdout)
    assert not info["complete"] and 0 < info["message_count"] <= 500
    out = hm440("bag", "reindex", str(bag))
    assert out.returncode == 0, out.stderr
    recovered = read_bag(str(bag))                # a complete MCAP again
    assert len(recovered) == info["message_count"]
    assert [m.t_ns for m in recovered] == sorted(m.t_ns for m in recovered)
    meta = read_metadata(str(bag))
    assert meta["message_count"] == len(recovered)
    print(f"recovered {len(recovered)} of 500 messages")


@pytest.mark.parametrize("make", ["missing", "file", "empty_dir", "not_mcap", "truncated_header"])
def test_bad_bags_give_one_line_and_exit_2(tmp_path, make):
    target = tmp_path / "x"
    if make == "file":
        target.write_text("hello")
    elif make == "empty_dir":
        target.mkdir()
    elif make == "not_mcap":
        target.mkdir()
        (target / "x_0.mcap").write_bytes(b"this is not an mcap file at all" * 10)
    elif make == "truncated_header":
        write_bag(target)
        data = (target / "x_0.mcap").read_bytes()
        (target / "x_0.mcap").write_bytes(data[:5])
    run = hm440 if make == "missing" else cli          # one case in a fresh interpreter
    for command in ("info", "reindex"):
        out = run("bag", command, str(target))
        assert out.returncode == 2, (command, out.stdout, out.stderr)
        assert len(out.stderr.strip().splitlines()) == 1 and "Traceback" not in out.stderr


@pytest.mark.parametrize("stop", ["SIGINT", "SIGTERM"])
def test_record_then_play_round_trip(tmp_path, ros_domain, stop):
    """bag play republishes a bag; bag record records it again and, stopped by SIGINT
    or SIGTERM, loses nothing: the player waits for subscribers, and leaves only when they
    acknowledged every message."""
    import signal
    import time
    write_bag(tmp_path / "src", n=200)
    recorder = subprocess.Popen([sys.executable, "-m", "hm440.cli", "bag", "record", "/speeds",
                                 "-o", str(tmp_path / "copy")], stderr=subprocess.PIPE, text=True)
    try:
        out = hm440("bag", "play", str(tmp_path / "src"), "--rate", "2", "--clock", "100",
                    "--wait-subscribers", "20")
        assert out.returncode == 0, out.stderr
        assert "played 200 messages" in out.stdout
        recorder.send_signal(getattr(signal, stop))  # finishes the bag cleanly
        recorder.wait(timeout=20)
    finally:
        if recorder.poll() is None:
            recorder.kill()
    copied = read_bag(str(tmp_path / "copy"))
    original = read_bag(str(tmp_path / "src"))
    assert [m.data for m in copied] == [m.data for m in original]
    assert [m.t_ns for m in copied] == [m.t_ns for m in original]    # stamps, not arrival times
