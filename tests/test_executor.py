"""hm440_ros.executor's wait-set executor: every message taken once and in order, timers
and parameter services served, entities created or destroyed inside a callback, and
nothing lost to a wait (rcl's wait set is level-triggered: what is there is seen)."""
from __future__ import annotations

import time

import pytest

pytestmark = pytest.mark.usefixtures("ros_domain")
ROUND_TRIPS = 2000
TIMEOUT_S = 60.0


@pytest.fixture
def context():
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    rclpy.shutdown(context=ctx)


def spin_until(executor, done, seconds=TIMEOUT_S):
    deadline = time.monotonic() + seconds
    while not done() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    return done()


def test_a_ping_pong_between_two_nodes_loses_and_repeats_nothing(context):
    """ROUND_TRIPS exchanges, each message stamped with its number: every one arrives once,
    in order, with a timer ticking beside them; the executor counts its loops and callbacks."""
    from std_msgs.msg import Header

    from hm440_ros.common import STREAM_QOS, publisher, stamp_from_ns, subscription
    from hm440_ros.executor import WaitSetExecutor
    import rclpy
    a, b = rclpy.create_node("ping", context=context), rclpy.create_node("pong", context=context)
    pub_a, pub_b = publisher(a, Header, "/ping"), publisher(b, Header, "/pong")
    got_a, got_b, ticks = [], [], []
    subscription(b, Header, "/ping", lambda m: (got_b.append(m.stamp.nanosec), pub_b.publish(m)))

    def on_pong(m):
        got_a.append(m.stamp.nanosec)
        if len(got_a) < ROUND_TRIPS:
            pub_a.publish(Header(stamp=stamp_from_ns(len(got_a))))
    subscription(a, Header, "/pong", on_pong)
    a.create_timer(0.01, lambda: ticks.append(1))
    executor = WaitSetExecutor(context=context)
    executor.add_node(a)
    executor.add_node(b)
    assert spin_until(executor, lambda: pub_a.get_subscription_count() and pub_b.get_subscription_count())
    pub_a.publish(Header(stamp=stamp_from_ns(0)))
    assert spin_until(executor, lambda: len(got_a) == ROUND_TRIPS)
    assert got_a == got_b == list(range(ROUND_TRIPS))
    assert ticks and executor.callbacks >= 2 * ROUND_TRIPS + len(ticks) and executor.spins > 0
    for node in (a, b):
        node.destroy_node()
    del STREAM_QOS


def test_a_burst_is_taken_whole_and_a_subscription_made_in_a_callback_is_served(context):
    """500 messages queued before the first spin all arrive (TAKE_LIMIT per wait, the rest
    at the next); a callback that creates a subscription and destroys its own is honoured
    at the next wait (the entity lists are rebuilt), never with a destroyed handle."""
    from std_msgs.msg import Header

    from hm440_ros.common import publisher, stamp_from_ns, subscription
    from hm440_ros.executor import TAKE_LIMIT, WaitSetExecutor
    import rclpy
    node = rclpy.create_node("burst", context=context)
    pub, late = publisher(node, Header, "/burst"), publisher(node, Header, "/late")
    got, got_late = [], []
    state = {}

    def on_burst(m):
        got.append(m.stamp.nanosec)
        if len(got) == 1:              # made and destroyed inside a callback
            state["late"] = subscription(node, Header, "/late", lambda m: got_late.append(m.stamp.nanosec))
    state["burst"] = subscription(node, Header, "/burst", on_burst)
    executor = WaitSetExecutor(context=context)
    executor.add_node(node)
    assert spin_until(executor, lambda: pub.get_subscription_count() == 1)
    burst = 5 * TAKE_LIMIT + 3
    for k in range(burst):
        pub.publish(Header(stamp=stamp_from_ns(k)))
    assert spin_until(executor, lambda: len(got) == burst)
    assert got == list(range(burst))
    assert spin_until(executor, lambda: late.get_subscription_count() == 1)
    late.publish(Header(stamp=stamp_from_ns(7)))
    assert spin_until(executor, lambda: got_late == [7])
    node.destroy_subscription(state["burst"])
    pub.publish(Header(stamp=stamp_from_ns(1)))
    executor.spin_once(timeout_sec=0.2)
    assert len(got) == burst
    node.destroy_node()


def test_parameter_services_answer(context):
    """A node's parameter services run on it (a ros2 param get elsewhere would work)."""
    from rcl_interfaces.srv import GetParameters

    import rclpy
    from hm440_ros.executor import WaitSetExecutor
    server = rclpy.create_node("server", context=context)
    server.declare_parameter("rate_hz", 1000.0)
    caller = rclpy.create_node("caller", context=context)
    client = caller.create_client(GetParameters, "/server/get_parameters")
    server_executor = WaitSetExecutor(context=context)
    server_executor.add_node(server)
    from rclpy.executors import SingleThreadedExecutor
    caller_executor = SingleThreadedExecutor(context=context)      # our executor runs no clients
    caller_executor.add_node(caller)
    deadline = time.monotonic() + TIMEOUT_S
    while not client.service_is_ready() and time.monotonic() < deadline:
        server_executor.spin_once(timeout_sec=0.01)
        caller_executor.spin_once(timeout_sec=0.01)
    future = client.call_async(GetParameters.Request(names=["rate_hz"]))
    while not future.done() and time.monotonic() < deadline:
        server_executor.spin_once(timeout_sec=0.01)
        caller_executor.spin_once(timeout_sec=0.01)
    assert future.result().values[0].double_value == 1000.0
    with pytest.raises(ValueError, match="no service clients"):
        WaitSetExecutor(context=context).add_node(caller)
    caller_executor.shutdown()
    server.destroy_node()
    caller.destroy_node()
