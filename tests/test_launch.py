"""What ``hm440 launch`` does with its children (issue 13, items 4 and 5): Ctrl-C keeps the
whole run up to the stop, a child's failure is never hidden, a bad value is one line and
exit 2 before any process starts."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest
import yaml

from hm440_sim import topics
from hm440_sim.scenario import resolve

pytestmark = pytest.mark.usefixtures("ros_domain")
PER_STATE = (topics.CLOCK, topics.SPEEDS, topics.DRIVER, topics.TRUTH, topics.PRESSURE_COMMAND, topics.GEAR,
             topics.TORQUE_ESTIMATE)


def cut(tmp_path, name: str, seconds: float) -> str:
    raw = yaml.safe_load(open(resolve(name)))
    raw["duration"] = seconds
    path = tmp_path / f"{name}-{seconds:g}s.yaml"
    path.write_text(yaml.safe_dump(raw))
    return str(path)


def launch_cli(*args, **kw) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "hm440.cli", "launch", *args, "--no-plots"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


def test_ctrl_c_keeps_the_whole_run_up_to_the_stop(tmp_path):
    from hm440_metrics.bagtools import bag_info
    bag, out = tmp_path / "bag", tmp_path / "out"
    proc = launch_cli(cut(tmp_path, "seed-5.3", 20.0), "--bag", str(bag), "--out", str(out))
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            meta = bag / "metadata.yaml"
            if meta.exists() and bag_info(str(bag))["message_count"] > 5000:
                break
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        _, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 130, err[-2000:]
    info = bag_info(str(bag))
    assert info["complete"]
    counts = {name: topic["count"] for name, topic in info["topics"].items()}
    states = counts[topics.SPEEDS]
    assert 500 < states < 20001
    assert {t: counts[t] for t in PER_STATE} == {t: states for t in PER_STATE}     # nothing lost at the end
    trace = (out / "trace.csv").read_text().splitlines()
    assert len(trace) - 1 == states - 1                     # one row per step taken
    summary = json.loads((out / "summary.json").read_text())
    assert summary["final"]["t"] < 20.0


@pytest.mark.parametrize("how", ["--set", "--physics"])
def test_a_bad_value_under_launch_is_one_line_and_exit_2_before_any_process_starts(tmp_path, how):
    from hm440_sim.config import DEFAULT_PARAMS
    if how == "--set":
        bad = ["--set", "friction.mu_a=-1"]
    else:
        raw = yaml.safe_load(open(DEFAULT_PARAMS))
        raw["friction"]["mu_a"]["value"] = -1.0
        (tmp_path / "bad.yaml").write_text(yaml.safe_dump(raw))
        bad = ["--physics", str(tmp_path / "bad.yaml")]
    proc = launch_cli("shift-12", "--bag", str(tmp_path / "bag"), "--out", str(tmp_path / "out"), *bad)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 2 and err.count("\n") == 1 and "friction.mu_a" in err, err
    assert not (tmp_path / "bag").exists() and not (tmp_path / "out").exists()   # no node ever started


def test_a_failing_child_makes_launch_fail_with_its_last_line(tmp_path):
    params = tmp_path / "ros.yaml"
    params.write_text(yaml.safe_dump({"hm440_metrics": {"ros__parameters": {"compression": "bogus"}}}))
    proc = launch_cli(cut(tmp_path, "shift-12", 1.0), "--bag", str(tmp_path / "bag"), "--out",
                      str(tmp_path / "out"), "--params", str(params))
    _, err = proc.communicate(timeout=120)
    last = err.strip().splitlines()[-1]
    assert proc.returncode == 2, err[-2000:]
    assert last.startswith("hm440 launch: FAILED: metrics exited with code 2:") and "compression" in last, last


def test_a_low_rate_run_scores_what_it_can_and_exits_0(tmp_path):
    """At 50 Hz W_d (a 100 Hz corner) cannot be discretised: the weighted VDV is not
    measured (null), the rest is scored and the bag closed (the metrics node failed at
    close before, leaving the bag open, and launch exited 0)."""
    from hm440_metrics.bagtools import bag_info
    bag = tmp_path / "bag"
    proc = launch_cli(cut(tmp_path, "shift-12", 2.5), "--bag", str(bag), "--out", str(tmp_path / "out"),
                      "--rate", "50")
    _, err = proc.communicate(timeout=180)
    assert proc.returncode == 0, err[-2000:]
    assert bag_info(str(bag))["complete"]
    (shift,) = json.loads((bag / "shift_quality.json").read_text())
    assert shift["vdv_weighted"] is None and shift["vdv"] is not None and shift["complete"]


def test_a_process_cpu_time_is_read_while_it_lives_and_none_after():
    from hm440.stack import process_cpu_s
    busy = subprocess.Popen([sys.executable, "-c", "import time\nt = time.process_time()\n"
                             "while time.process_time() - t < 0.3: pass\ninput()"], stdin=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 60
        while (process_cpu_s(busy.pid) or 0.0) < 0.3 and time.monotonic() < deadline:
            time.sleep(0.05)
        assert process_cpu_s(busy.pid) >= 0.3          # its own 0.3 s spin, at least
    finally:
        busy.communicate("\n", timeout=60)
    assert process_cpu_s(busy.pid) is None              # reaped: gone
