"""hm440/bench_dds.py: the middleware floor under the lockstep stack (no-op nodes with the
stack's traffic). Rates are the benchmark's business; these check that the mimic stays the
stack's traffic and that every role runs, answers and is accounted for."""
from __future__ import annotations

import pytest

from hm440.bench_dds import LAYOUTS, _topic, measure
from hm440_sim import topics

pytestmark = pytest.mark.usefixtures("ros_domain")


def test_the_stack_layout_is_the_contracts_per_step_traffic():
    """The recorder takes every per-step stream (topics.LOCKSTEP_STREAMS) and the plant
    publishes the plant's; a stream added to the contract must be added here too."""
    stack = LAYOUTS["stack"]
    assert {_topic(k)[0] for k in stack["recorder"][0]} == set(topics.LOCKSTEP_STREAMS)
    published = {_topic(k)[0] for role in stack.values() for k in role[1]}
    assert published == set(topics.LOCKSTEP_STREAMS)
    assert {_topic(k)[0] for k in stack["plant"][1]} == {topics.CLOCK, topics.DRIVER, topics.SPEEDS, topics.TRUTH}


@pytest.mark.parametrize("layout", ["stack", "pair"])
def test_every_role_of_a_layout_runs_to_the_end_and_reports_its_cpu(layout):
    r = measure(layout, steps=300)
    assert r["steps_per_s"] > 0.0
    assert set(r["cpu_ms_per_step"]) == set(LAYOUTS[layout])
    assert all(v is not None and v > 0.0 for v in r["cpu_ms_per_step"].values())
    assert r["messages_taken_per_step"] == {role: len(LAYOUTS[layout][role][0]) for role in LAYOUTS[layout]}


def test_the_extra_recorder_takes_every_stream_beside_the_stack():
    layout = LAYOUTS["stack_bag_record"]
    assert {_topic(k)[0] for k in layout["bag_record"][0]} == set(topics.LOCKSTEP_STREAMS)
    assert {role: layout[role] for role in LAYOUTS["stack"]} == LAYOUTS["stack"]


def test_the_realtime_floor_publishes_on_schedule_and_counts_the_answers():
    """Every state goes out once and never before its time (the achieved rate cannot pass
    the schedule's), and the no-op TCU's answers are counted."""
    rate = 200.0
    r = measure("pair", steps=200, rate_hz=rate)
    assert r["rate_hz"] == rate and r["achieved_rate_hz"] > 0.0 and r["early_states"] == 0
    assert 0.0 <= r["jitter_p50_ms"] <= r["jitter_p99_ms"]
    assert 0.0 < r["latency_p50_ms"] <= r["latency_p99_ms"]
    assert 0.0 < r["answered_fraction"] <= 1.0
