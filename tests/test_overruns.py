"""Overruns are visible, never silent (issue 12): a TCU too slow for the realtime plant
is counted by the plant (its final status, summary.json) and ``hm440 report`` flags every
shift during which it missed more than tcu_missed_warn_pct of its steps."""
from __future__ import annotations

import json
import os
import time

import pytest

pytestmark = pytest.mark.usefixtures("ros_domain")
SLOW_ANSWER_S = 0.003           # three control periods at 1 kHz: the TCU answers about one state in four


def test_a_tcu_slowed_on_purpose_is_reported(tmp_path, monkeypatch):
    from hm440.report import load_run, report, score
    from hm440.stack import StackOptions, run_in_process
    from hm440_tcu.ros.node import TcuNode
    answer = TcuNode.answer

    def slow(self, stamp, inputs):
        time.sleep(SLOW_ANSWER_S)
        return answer(self, stamp, inputs)
    monkeypatch.setattr(TcuNode, "answer", slow)
    out, bag = str(tmp_path / "out"), str(tmp_path / "bag")
    run_in_process(StackOptions(scenario="shift-12", mode="realtime", out_dir=out, bag_dir=bag), timeout_s=240)
    summary = json.load(open(os.path.join(out, "summary.json")))
    unanswered = summary["timing"]["unanswered_states"]         # the plant counted them
    assert unanswered > 0.1 * 2500
    (q,) = [q for q in score(load_run(bag)) if q["from_gear"] == "1"]
    assert q["tcu_missed"] and q["tcu_missed_pct"] > 10.0
    assert "the TCU missed" in report([bag])
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    from hm440_metrics.bag import read_bag
    from hm440_sim import topics
    said = [(ord(st.level) if isinstance(st.level, bytes) else st.level, st.message)
            for m in read_bag(bag, topics=[topics.DIAGNOSTICS])
            for st in deserialize_message(m.data, DiagnosticArray).status if st.name == "hm440_plant"]
    assert any(level == 1 and "the TCU did not answer" in message for level, message in said), said[-3:]


def test_an_answered_run_is_not_flagged():
    from hm440.report import load_run, report, score
    bag = os.path.join(os.path.dirname(__file__), "..", "bags", "shift-12-pid")
    (q,) = score(load_run(bag))
    assert q["tcu_missed_pct"] == 0.0 and not q["tcu_missed"]
    assert "the TCU missed" not in report([bag])
