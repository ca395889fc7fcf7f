"""One lockstep semantics: the ROS-free closed loop (hm440.closed_loop) and the stack as
four separate processes (hm440 launch) exchange the same speeds, commands and
estimates, state by state (docs/architecture.md, "One control step")."""
from __future__ import annotations

import numpy as np
import pytest

from hm440_sim import topics
from hm440_sim.scenario import load_scenario

pytestmark = pytest.mark.usefixtures("ros_domain")
TOLERANCE = 1e-9


def recorded(bag: str) -> dict:
    """{topic: {stamp_ns: JointState}} of the per-state streams of a bag."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from hm440_metrics.bag import read_bag
    out = {t: {} for t in (topics.SPEEDS, topics.PRESSURE_COMMAND, topics.TORQUE_ESTIMATE)}
    for m in read_bag(bag, topics=list(out)):
        msg = deserialize_message(m.data, JointState)
        out[m.topic][topics.ns_of_stamp(msg.header.stamp)] = msg
    return out


@pytest.mark.parametrize("scenario, controller, torques, rate_hz", [
    ("shift-12", "", "", 1000.0), ("drive-wot", "", "", 250.0), ("shift-32", "smc", "truth", 1000.0),
    ("shift-23", "smc", "kalman", 1000.0)])
def test_the_closed_loop_equals_the_four_process_stack(scenario, controller, torques, rate_hz, tmp_path, capsys):
    """... also for the sliding-mode TCU on the plant's true torques (/hm440/truth in the
    stack) and on the kalman estimator's (/hm440/torque_estimate, the observer's); the
    whole drive, its schedule's three upshifts, at 250 Hz (5000 states: a quarter of the CI time
    of 1 kHz, which the single shifts cover)."""
    from hm440.closed_loop import run_closed_loop
    from hm440.stack import NODES, StackOptions, launch
    from hm440.torques import torque_source
    bag = str(tmp_path / "bag")
    feedback, estimator = torque_source(torques, None, controller or None)
    cpu: dict = {}
    assert launch(StackOptions(scenario=scenario, out_dir=str(tmp_path / "out"), bag_dir=bag,
                               estimator=estimator or "thau", controller=controller, torques=torques,
                               rate_hz=rate_hz), cpu_out=cpu) == 0
    assert set(cpu) == set(NODES) and all(used > 0.0 for used in cpu.values()), cpu   # hm440 bench's CPU per node
    loop = run_closed_loop(load_scenario(scenario), controller=controller or None, estimator=estimator or "thau",
                           torques=feedback, rate_hz=rate_hz)
    streams = recorded(bag)
    stamps = sorted(streams[topics.SPEEDS])
    assert len(stamps) == len(loop.control_t) + 1                       # the final state is not answered
    stamps = stamps[:-1]
    np.testing.assert_array_equal(stamps, [topics.stamp_ns_of(t) for t in loop.control_t])
    speeds = np.array([streams[topics.SPEEDS][s].velocity for s in stamps])
    commands = np.array([streams[topics.PRESSURE_COMMAND][s].position for s in stamps])
    estimates = np.array([streams[topics.TORQUE_ESTIMATE][s].effort for s in stamps])
    worst = {"speeds": np.max(np.abs(speeds - loop.control_speeds)),
             "commands": np.max(np.abs(commands - loop.commands)),
             "estimates": np.max(np.abs(estimates - loop.estimates))}
    with capsys.disabled():
        print(f"\n{scenario}: largest difference loop vs stack over {len(stamps)} states: "
              + ", ".join(f"{k} {v:.3g}" for k, v in worst.items()))
    assert all(v <= TOLERANCE for v in worst.values()), worst
    assert loop.shifts and all(np.isfinite(s.t_complete) for s in loop.shifts)   # the run shifted
