"""A TCU that acts on element torques never acts on bad or missing ones (issue 10): the
sliding-mode law hands the shift in progress to the PID, says so on /diagnostics, and
the shift completes -- in the ROS-free loop, with a rogue estimate publisher beside the
observer, and with the observer killed."""
from __future__ import annotations

import math
import os
import threading

import numpy as np
import pytest

from hm440.closed_loop import run_closed_loop
from hm440_ros.pairing import StampPairing
from hm440_sim import topics
from hm440_sim.friction import ELEMENTS
from hm440_sim.scenario import load_scenario
from hm440_tcu.controllers import Measurements, make_controller
from hm440_sim.config import load_params

ROS_TIMEOUT_S = 240
MS = 1_000_000


def test_a_waited_out_torque_input_is_lost_until_one_arrives_again():
    """Lockstep's real order: a state's speeds and driver first, its estimate later (the
    observer needs the command before it); a waited-out estimate arriving late clears
    the loss, so the next state waits again."""
    p = StampPairing({"speeds", "driver", "torque_estimate"}, optional={"torque_estimate"}, wait_s=0.5)
    p.put("torque_estimate", 1 * MS, "e1", now=9.0)           # early: the wait starts with speeds and driver
    p.put("speeds", 1 * MS, "s1", now=10.0)
    p.put("driver", 1 * MS, "d1", now=10.0)
    assert [s for s, _ in p.take(now=10.0)] == [1 * MS]
    p.put("speeds", 2 * MS, "s2", now=10.1)
    p.put("driver", 2 * MS, "d2", now=10.2)
    assert p.take(now=10.69) == []                             # 0.5 s from the driver, not the speeds
    assert p.take(now=10.7) == [(2 * MS, {"speeds": "s2", "driver": "d2"})] and p.waited_out == 1
    p.put("speeds", 3 * MS, "s3", now=10.8)
    p.put("driver", 3 * MS, "d3", now=10.8)
    assert [s for s, _ in p.take(now=10.8)] == [3 * MS]        # lost: not waited for
    p.put("torque_estimate", 3 * MS, None, now=10.85)          # late and invalid (a rogue's): still lost
    assert p.lost == {"torque_estimate"}
    p.put("torque_estimate", 3 * MS, "e3", now=10.9)           # late, but it is back
    assert p.late == 2 and not p.lost
    p.put("speeds", 4 * MS, "s4", now=11.0)
    p.put("driver", 4 * MS, "d4", now=11.0)
    assert p.take(now=11.1) == []                              # 4 waits for its estimate again
    p.put("torque_estimate", 4 * MS, "e4", now=11.1)
    assert p.take(now=11.1) == [(4 * MS, {"speeds": "s4", "driver": "d4", "torque_estimate": "e4"})]


def test_a_bad_torque_message_is_not_undone_by_a_good_one_for_the_same_state():
    p = StampPairing({"speeds", "torque_estimate"}, optional={"torque_estimate"}, wait_s=0.5)
    p.put("torque_estimate", 1 * MS, None)                      # a rogue publisher's NaN (rejected)
    p.put("torque_estimate", 1 * MS, "good")                    # the observer's
    p.put("speeds", 1 * MS, "s1")
    assert p.take(now=0.0) == [(1 * MS, {"torque_estimate": None, "speeds": "s1"})]


FALLBACK_AFTER = (0.05, 0.1, 0.2, 0.3)      # s after the command: torque phase to late inertia phase


@pytest.mark.parametrize("scenario", ["shift-12", "shift-23", "shift-34", "shift-43", "shift-32", "shift-21"])
def test_torques_going_bad_mid_shift_hand_it_to_the_pid(scenario):
    """The plant's torques turn NaN at four moments of the shift: from there the PID law,
    started from the sliding-mode law's last pressures; the shift completes, the first PID
    command is within 10 % of line pressure of the last SMC one, and the peak jerk stays
    within 1.5 times the worse of the two laws' own."""
    from hm440.report import run_from_result, score
    sc = load_scenario(scenario)
    own = {c: score(run_from_result(run_closed_loop(sc, controller=c), c))[0]["peak_jerk"] for c in ("smc", "pid")}
    for after in FALLBACK_AFTER:
        tcu = make_controller("smc", load_params(), sc, 1e-3, "truth")
        t_bad = sc.shifts[0].t + after
        smc_step = tcu.step

        def step(m):
            bad = np.full(len(ELEMENTS), np.nan) if m.t >= t_bad else m.torque_truth
            return smc_step(Measurements(m.t, m.speeds, m.driver, None, bad))
        tcu.step = step
        r = run_closed_loop(sc, tcu=tcu)
        s = r.shifts[0]
        assert math.isfinite(s.t_complete) and "fallback to pid: torque_truth not finite" in s.note, after
        assert len(tcu.warnings) == 1 and f"t = {t_bad:.3f} s" in tcu.warnings[0]
        assert np.all(np.isfinite(r.commands))
        k = int(np.searchsorted(r.control_t, t_bad))
        assert np.max(np.abs(r.commands[k] - r.commands[k - 1])) < 0.1 * 1e6, after
        q = score(run_from_result(r, "fallback"))[0]
        assert q["complete"] and q["peak_jerk"] < 1.5 * max(own.values()), (after, q["peak_jerk"], own)


def _diagnostics(bag: str, name: str) -> list:
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    from hm440_metrics.bag import read_bag
    return [st.message for m in read_bag(bag, topics=[topics.DIAGNOSTICS])
            for st in deserialize_message(m.data, DiagnosticArray).status if st.name == name]


def _shifts(out_dir: str) -> list:
    from hm440.report import load_run, score
    return score(load_run(out_dir))


@pytest.mark.usefixtures("ros_domain")
def test_a_rogue_estimate_publisher_never_reaches_a_command(tmp_path):
    """Beside the observer, a node publishes NaN estimates stamped like every state, each
    racing the observer's: a state whose NaN comes first goes on without element torques
    (the sliding-mode law then hands the shift to the PID), one whose good estimate comes
    first was answered with it. Whichever wins, no NaN reaches a command, the shift
    completes and /diagnostics names the bad estimates. (Which states the rogue wins
    depends on the machine's load; the hand-over itself is checked without the race by
    test_torques_going_bad_mid_shift_hand_it_to_the_pid and the killed observer.)"""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from hm440.stack import StackOptions, launch
    from hm440_ros.common import STREAM_QOS, joint_state
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("rogue", context=context)
    pub = node.create_publisher(JointState, topics.TORQUE_ESTIMATE, STREAM_QOS)
    sent = []

    def echo(msg):
        pub.publish(joint_state(msg.header.stamp, ELEMENTS, effort=[float("nan")] * len(ELEMENTS)))
        sent.append(1)
    node.create_subscription(JointState, topics.SPEEDS, echo, STREAM_QOS)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    stop = threading.Event()
    spinner = threading.Thread(target=lambda: [executor.spin_once(timeout_sec=0.01) for _ in iter(stop.is_set, True)])
    spinner.start()
    bag, out = str(tmp_path / "bag"), str(tmp_path / "out")
    try:
        code = launch(StackOptions(scenario="shift-12", out_dir=out, bag_dir=bag, controller="smc", torques="kalman"),
                      timeout_s=ROS_TIMEOUT_S)
    finally:
        stop.set()
        spinner.join()
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)
    assert code == 0 and len(sent) > 1000
    (q,) = [q for q in _shifts(out) if q["from_gear"] == "1"]
    assert q["complete"] and q["peak_jerk"] < 20.0
    said = _diagnostics(bag, "hm440_tcu")
    assert any("bad /hm440/torque_estimate" in m for m in said), said
    commands = _commands(bag)
    assert len(commands) > 1000 and np.all(np.isfinite(commands))


def _commands(bag: str) -> np.ndarray:
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from hm440_metrics.bag import read_bag
    return np.array([deserialize_message(m.data, JointState).position
                     for m in read_bag(bag, topics=[topics.PRESSURE_COMMAND])])


@pytest.mark.usefixtures("ros_domain")
def test_a_killed_observer_does_not_stall_the_tcu_and_the_shift_completes(tmp_path):
    """SIGKILL the observer early in the run: the launcher sees it die and says so to the
    nodes (hm440_ros.lifetime's gone file), the TCU answers without estimates from there,
    and the 1-2 runs on the PID."""
    from conftest import NodeKiller
    from hm440.stack import LaunchError, StackOptions, launch
    from hm440_metrics.bag import read_metadata
    bag, out = str(tmp_path / "bag"), str(tmp_path / "out")
    def running():
        return os.path.exists(os.path.join(bag, "metadata.yaml")) and read_metadata(bag)["message_count"] > 500
    killer = NodeKiller("hm440_observer.ros.node", running, timeout_s=ROS_TIMEOUT_S)
    try:
        with pytest.raises(LaunchError, match="observer exited with code -9"):
            launch(StackOptions(scenario="shift-12", out_dir=out, bag_dir=bag, controller="smc", torques="kalman"),
                   timeout_s=ROS_TIMEOUT_S)
    finally:
        killer.join()
    assert killer.pid
    (q,) = [q for q in _shifts(out) if q["from_gear"] == "1"]
    assert q["complete"] and q["peak_jerk"] < 20.0
    said = _diagnostics(bag, "hm440_tcu")
    assert any("answering without element torques" in m for m in said), said
    assert any("fallback to pid: torque_estimate missing" in m for m in said), said
