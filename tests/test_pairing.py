"""Inputs are paired by stamp: the TCU answers a state with that state's inputs, the
observer estimates a state with the command applied over the step into it, whatever
order the messages arrive in; a lost or mismatched message never stalls either."""
from __future__ import annotations

import math
import time

import numpy as np
import pytest

from hm440_ros.pairing import PreviousCommandPairing, StampPairing
from hm440_sim import topics
from hm440_sim.friction import ELEMENTS
from hm440_sim.scenario import load_scenario

MS = 1_000_000


def test_a_state_is_answered_once_all_its_inputs_are_there_in_any_order():
    p = StampPairing({"speeds", "driver"})
    p.put("speeds", 2 * MS, "s2")
    p.put("driver", 1 * MS, "d1")
    assert p.take() == []
    p.put("speeds", 1 * MS, "s1")
    assert p.take() == [(1 * MS, {"driver": "d1", "speeds": "s1"})]
    p.put("driver", 2 * MS, "d2")
    assert p.take() == [(2 * MS, {"speeds": "s2", "driver": "d2"})] and p.dropped == 0


def test_an_unmatched_stamp_is_given_up_when_a_newer_state_completes():
    p = StampPairing({"speeds", "driver"})
    p.put("speeds", 12345, "rogue")                  # no driver input will ever match it
    p.put("speeds", 1 * MS, "s1")
    p.put("driver", 1 * MS, "d1")
    assert p.take() == [(1 * MS, {"speeds": "s1", "driver": "d1"})]
    assert p.dropped == 1 and 12345 not in p.pending
    p.put("driver", 12345, "late")                   # older than what was answered: ignored at once
    assert p.pending == {} and p.dropped == 1 and p.late == 1


def test_waiting_states_are_bounded():
    p = StampPairing({"speeds", "driver"}, capacity=3)
    for k in range(5):
        p.put("speeds", k * MS, k)
    assert sorted(p.pending) == [2 * MS, 3 * MS, 4 * MS] and p.dropped == 2


def test_a_state_is_estimated_with_the_command_of_the_state_before():
    p = PreviousCommandPairing("initial")
    assert p.state(0, "y0") == [(0, "y0", "initial")]
    assert p.state(1 * MS, "y1") == []               # u0 has not arrived yet: wait for it
    p.command(1 * MS, "u1")                          # arrives before u0: kept for state 2
    assert p.ready() == []
    p.command(0, "u0")
    assert p.ready() == [(1 * MS, "y1", "u0")]
    assert p.state(2 * MS, "y2") == [(2 * MS, "y2", "u1")] and p.held == 0


def test_without_commands_the_estimates_go_on_with_the_last_one_after_a_while():
    p = PreviousCommandPairing("initial", patience=2)
    p.state(0, "y0")
    out = [p.state(k * MS, f"y{k}") for k in range(1, 5)]
    assert out[0] == out[1] == [] and out[2] == [(1 * MS, "y1", "initial")] and p.held >= 1


def test_realtime_holds_the_newest_command():
    p = PreviousCommandPairing("initial", hold_latest=True)
    p.command(5 * MS, "u5")
    assert p.state(7 * MS, "y7") == [(7 * MS, "y7", "u5")]


# --------------------------------------------------------------------------- the nodes

class Echo:
    """A test estimator: its 'torques' are the command it was given."""

    def __init__(self, params, variants):
        pass

    def update(self, t, speeds, command):
        return np.asarray(command, dtype=float)


@pytest.fixture
def graph(ros_domain):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    context = rclpy.Context()
    rclpy.init(context=context)
    executor = SingleThreadedExecutor(context=context)
    made = []

    def add(node):
        made.append(node)
        executor.add_node(node)
        return node
    yield context, executor, add
    for node in made:
        node.destroy_node()
    rclpy.shutdown(context=context)


def spin(executor, until, seconds=10.0):
    deadline = time.monotonic() + seconds
    while not until() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)
    return until()


def test_the_observer_pairs_each_state_with_the_previous_states_command(graph, monkeypatch):
    """Commands arrive late and out of order; each estimate still uses the command that
    answered the state before (the old observer used whichever arrived last)."""
    import rclpy
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    from hm440_observer import estimator as estimator_module
    from hm440_observer.ros.node import ObserverNode
    from hm440_ros.common import STREAM_QOS, joint_state
    monkeypatch.setitem(estimator_module.REGISTRY, "echo", Echo)
    context, executor, add = graph
    observer = add(ObserverNode(context=context, parameter_overrides=[
        Parameter("estimator", value="echo"), Parameter("scenario", value="shift-12")]))
    probe = add(rclpy.create_node("pairing_probe", context=context))
    speeds = probe.create_publisher(JointState, topics.SPEEDS, STREAM_QOS)
    commands = probe.create_publisher(JointState, topics.PRESSURE_COMMAND, STREAM_QOS)
    got = {}
    probe.create_subscription(JointState, topics.TORQUE_ESTIMATE,
                              lambda m: got.__setitem__(m.header.stamp.nanosec, list(m.effort)), STREAM_QOS)
    assert spin(executor, lambda: speeds.get_subscription_count() and commands.get_subscription_count()
                and observer.pub.get_subscription_count())
    state = [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]
    command = {k: [1000.0 * k + e for e in range(6)] for k in range(4)}
    for k in range(4):                               # every state first, then the commands backwards
        speeds.publish(joint_state(k * 1e-3, topics.SPEED_NAMES, velocity=state))
    spin(executor, lambda: False, 0.3)
    for k in reversed(range(4)):
        commands.publish(joint_state(k * 1e-3, ELEMENTS, position=command[k]))
    assert spin(executor, lambda: len(got) == 4), got
    assert got[0] == list(map(float, load_scenario("shift-12").initial.actuator_states))
    for k in range(1, 4):
        assert got[k * MS] == command[k - 1], k


def test_an_observer_with_listeners_to_wait_for_hears_no_state_before_they_hear_it(graph, monkeypatch):
    """CI lost every estimate of a run (stop 17): the recorder matched the observer
    only after the plant had started. The observer subscribes to the speeds once its
    listeners are matched, so the plant (waiting for its speed readers) waits for that,
    and the first state after it is estimated and heard."""
    import rclpy
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    from hm440_observer import estimator as estimator_module
    from hm440_observer.ros.node import ObserverNode
    from hm440_ros.common import STREAM_QOS, joint_state
    monkeypatch.setitem(estimator_module.REGISTRY, "echo", Echo)
    context, executor, add = graph
    observer = add(ObserverNode(context=context, parameter_overrides=[
        Parameter("estimator", value="echo"), Parameter("scenario", value="shift-12"),
        Parameter("wait_for_subscribers", value=1)]))
    probe = add(rclpy.create_node("listener_probe", context=context))
    speeds = probe.create_publisher(JointState, topics.SPEEDS, STREAM_QOS)
    commands = probe.create_publisher(JointState, topics.PRESSURE_COMMAND, STREAM_QOS)
    spin(executor, lambda: False, 1.0)
    assert speeds.get_subscription_count() == 0 and commands.get_subscription_count() == 0
    got = []
    probe.create_subscription(JointState, topics.TORQUE_ESTIMATE, got.append, STREAM_QOS)
    assert spin(executor, lambda: speeds.get_subscription_count() and commands.get_subscription_count())
    assert observer.pub.get_subscription_count() == 1
    speeds.publish(joint_state(0.0, topics.SPEED_NAMES, velocity=[0.0] * len(topics.SPEED_NAMES)))
    assert spin(executor, lambda: len(got) == 1)
    assert got[0].header.stamp.sec == 0 and got[0].header.stamp.nanosec == 0


def test_one_unmatched_speeds_message_does_not_stall_the_lockstep_tcu(graph):
    import rclpy
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    from hm440_ros.common import STREAM_QOS, joint_state
    from hm440_tcu.ros.node import TcuNode
    context, executor, add = graph
    tcu = add(TcuNode(context=context, parameter_overrides=[Parameter("scenario", value="shift-12"),
                                                           Parameter("wait_for_command_subscribers", value=1)]))
    probe = add(rclpy.create_node("tcu_probe", context=context))
    speeds = probe.create_publisher(JointState, topics.SPEEDS, STREAM_QOS)
    driver = probe.create_publisher(JointState, topics.DRIVER, STREAM_QOS)
    answered = []
    probe.create_subscription(JointState, topics.PRESSURE_COMMAND,
                              lambda m: answered.append(m.header.stamp.nanosec), STREAM_QOS)
    assert spin(executor, lambda: speeds.get_subscription_count() and driver.get_subscription_count()
                and tcu.pub_command.get_subscription_count())
    in_first = [200.0, 150.0, 150.0, 150.0, 0.0, 51.0, 18.0]
    speeds.publish(joint_state(12345e-9, topics.SPEED_NAMES, velocity=in_first))     # no driver input matches
    for k in range(1, 6):
        speeds.publish(joint_state(k * 1e-3, topics.SPEED_NAMES, velocity=in_first))
        driver.publish(joint_state(k * 1e-3, topics.DRIVER_NAMES, position=[90.0, 13.5, 0.0]))
    assert spin(executor, lambda: len(answered) == 5), answered
    assert answered == [k * MS for k in range(1, 6)] and tcu.pairing.dropped == 1
    assert "gave up 1 state" in tcu.health.message


def test_the_metrics_node_scores_the_truth_in_time_order_whatever_the_sensors_say(graph):
    """Shifts are scored on the plant's truth alone (speeds, acceleration and torque of one
    state in one message), so a noisy or dropped-out /hm440/speeds cannot move a score; a
    truth or a gear from the past (a second plant or TCU on the domain) is left out."""
    from rclpy.serialization import serialize_message

    from hm440_metrics.ros.node import MetricsNode
    from hm440_ros.common import joint_state
    context, executor, add = graph
    metrics = add(MetricsNode(context=context))
    truth = {k: [0.0] * len(topics.TRUTH_NAMES) for k in range(5)}
    for k in truth:
        truth[k][topics.TRUTH_INDEX["vehicle_accel"]] = float(k)
        truth[k][topics.TRUTH_INDEX["omega_turbine"]] = 10.0 * k
    send = lambda topic, k, msg: metrics.on_message(topic, "sensor_msgs/msg/JointState",  # noqa: E731
                                                    serialize_message(msg), k * MS)
    for k in (0, 1, 2, 4):                                          # 3's truth never comes
        send(topics.SPEEDS, k, joint_state(k * 1e-3, topics.SPEED_NAMES, velocity=[float("nan")] * 7))
        send(topics.TRUTH, k, joint_state(k * 1e-3, topics.TRUTH_NAMES, position=truth[k]))
        send(topics.GEAR, k, joint_state(k * 1e-3, topics.GEAR_NAMES, position=[1.0, 1.0 + (k >= 2), 0.0]))
    send(topics.TRUTH, 1, joint_state(1e-3, topics.TRUTH_NAMES, position=[99.0] * len(topics.TRUTH_NAMES)))
    send(topics.GEAR, 1, joint_state(1e-3, topics.GEAR_NAMES, position=[1.0, 3.0, 0.0]))
    t, gear, speeds, accel, _ = metrics.series()
    np.testing.assert_allclose(t, [0.0, 1e-3, 2e-3, 4e-3])
    np.testing.assert_array_equal(accel, [0.0, 1.0, 2.0, 4.0])
    np.testing.assert_array_equal(speeds["turbine"], [0.0, 10.0, 20.0, 40.0])
    assert list(gear) == [topics.GEAR_BY_CODE[1]] * 2 + [topics.GEAR_BY_CODE[2]] * 2
    assert metrics.out_of_order == 2


def test_the_vdv_of_a_record_that_goes_back_in_time_is_not_measured():
    from hm440_metrics.quality import vdv
    t = np.array([0.0, 0.1, 0.2, 0.05, 0.3])                      # two records interleaved
    assert math.isnan(vdv(t, np.ones(5)))                          # was complex: a TypeError
