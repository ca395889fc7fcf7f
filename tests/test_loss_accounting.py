"""No silent loss (issue 13, item 6): every node's status says what it sent per topic; the
recorder notes it in the bag, and bag info, report and the launcher name what is missing.
Unstamped messages share the bag's one time base."""
from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from hm440_sim import topics

pytestmark = pytest.mark.usefixtures("ros_domain")


def test_what_was_sent_but_not_recorded_is_named(tmp_path):
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.serialization import serialize_message

    from hm440_metrics.bag import SENT_KEY, TIME_BASE_KEY, BagWriter, read_metadata
    from hm440_metrics.bagtools import bag_info, format_info
    from hm440_metrics.ros.recorder import TopicRecorder
    from hm440_ros.common import joint_state
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("loss_probe", context=context)
    bag = str(tmp_path / "bag")
    try:
        recorder = TopicRecorder(node, BagWriter(bag), [topics.SPEEDS, topics.DIAGNOSTICS],
                                 known={topics.SPEEDS: "sensor_msgs/msg/JointState",
                                        topics.DIAGNOSTICS: "diagnostic_msgs/msg/DiagnosticArray"})
        for k in range(7):                                   # 7 of the 10 states arrive
            recorder.on_message(topics.SPEEDS, "sensor_msgs/msg/JointState", serialize_message(
                joint_state(k * 1e-3, topics.SPEED_NAMES, velocity=[0.0] * 7)))
        status = DiagnosticStatus(name="hm440_plant", values=[KeyValue(key="sent:/hm440/speeds", value="10")])
        recorder.on_message(topics.DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray",
                            serialize_message(DiagnosticArray(status=[status])))
        recorder.close()
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
    custom = read_metadata(bag)["custom_data"]
    assert json.loads(custom[SENT_KEY]) == {topics.SPEEDS: 10}
    assert custom[TIME_BASE_KEY] == "simulated"               # the default: /clock's time (0 without one)
    info = bag_info(bag)
    assert info["missing"] == {topics.SPEEDS: 3}
    assert "MISSING:           /hm440/speeds: 3 of the 10 messages sent are not in the bag" in format_info(info)


def test_a_realtime_run_accounts_for_every_message_it_sent(tmp_path):
    """Flat out (--rtf 0) the recorder cannot keep up (no flow control in realtime): whatever
    it loses, the bag says how much per topic, with the nodes' final counts."""
    from hm440_metrics.bagtools import bag_info
    bag = tmp_path / "bag"
    done = subprocess.run([sys.executable, "-m", "hm440.cli", "launch", "shift-12", "--mode", "realtime",
                           "--rtf", "0", "--bag", str(bag), "--out", str(tmp_path / "out"), "--no-plots"],
                          capture_output=True, text=True, timeout=300, env=dict(os.environ))
    assert done.returncode == 0, done.stderr[-2000:]
    info = bag_info(str(bag))
    for topic in (topics.CLOCK, topics.SPEEDS, topics.DRIVER, topics.TRUTH):
        assert info["sent"][topic] == 2501                   # the plant's final count reached the bag
    for topic in topics.LOCKSTEP_STREAMS:
        recorded = info["topics"].get(topic, {"count": 0})["count"]
        assert recorded + info["missing"].get(topic, 0) == info["sent"][topic], topic
    said = [line for line in done.stderr.splitlines() if line.startswith("hm440 launch: the bag misses")]
    for topic, n in info["missing"].items():                # realtime: said, and the run still exits 0
        assert said and f"{n} {topic}" in said[-1]


def test_an_external_recorder_keeps_one_time_base(tmp_path):
    """hm440 bag record beside a stack: unstamped messages are logged on the simulated time
    too (its duration read 1.8e9 s when they were on the wall clock)."""
    import time

    from hm440_metrics.bag import TIME_BASE_KEY, read_metadata
    from hm440_metrics.bagtools import bag_info
    extra = tmp_path / "extra"
    recorder = subprocess.Popen([sys.executable, "-m", "hm440.cli", "bag", "record", "-o", str(extra)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(2.0)
        done = subprocess.run([sys.executable, "-m", "hm440.cli", "launch", "shift-12", "--mode", "realtime",
                               "--bag", str(tmp_path / "bag"), "--out", str(tmp_path / "out"), "--no-plots"],
                              capture_output=True, text=True, timeout=300)
        assert done.returncode == 0, done.stderr[-2000:]
    finally:
        recorder.send_signal(2)
        recorder.communicate(timeout=60)
    assert read_metadata(str(extra))["custom_data"][TIME_BASE_KEY] == "simulated"
    assert bag_info(str(extra))["duration_s"] < 10.0
