"""Lockstep flow control between the plant and the recorders (/hm440/recorded).

The plant and the TCU spin on one context in a background thread, a recorder on
another context in this thread, as if they were separate processes: a recorder
slower than the lockstep loop must hold the plant back (no message lost from a
full DDS queue); one that stops acknowledging holds it too, however long (lockstep
never trades a recorder's messages for wall time), saying whom it waits for, until
it leaves the graph.
"""
import threading
import time

import pytest
import yaml

from hm440_sim import topics

pytestmark = pytest.mark.usefixtures("ros_domain")

DURATION_S = 1.0                 # of shift-12, at 1 kHz: 1001 states
STATES = 1001
WINDOW = 50
RECORD_S = 5e-3                  # the slow recorder's time per state (the loop alone: ~1 ms, ~2 loaded)
TIMEOUT_S = 120.0


@pytest.fixture
def scenario(tmp_path):
    from hm440_sim.scenario import resolve
    raw = yaml.safe_load(open(resolve("shift-12")))
    raw["duration"] = DURATION_S
    path = tmp_path / "short.yaml"
    path.write_text(yaml.safe_dump(raw))
    return str(path)


class Loop:
    """The plant and the TCU on a context and executor of their own, spun in a thread."""

    def __init__(self, scenario, **plant_params):
        import rclpy
        from rclpy.parameter import Parameter

        from hm440_ros.executor import make_executor

        from hm440_sim.ros.plant_node import PlantNode
        from hm440_tcu.ros.node import TcuNode
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        params = {"scenario": scenario, "wait_for_subscribers": 1, "wait_for_recorders": 1,
                  "recorder_window_steps": WINDOW, **plant_params}
        self.plant = PlantNode(context=self.context, parameter_overrides=[Parameter(k, value=v)
                                                                          for k, v in params.items()])
        self.tcu = TcuNode(context=self.context, parameter_overrides=[Parameter("scenario", value=scenario)])
        self.executor = make_executor(self.context)
        for node in (self.plant, self.tcu):
            self.executor.add_node(node)
        self.stop = False
        self.thread = threading.Thread(target=self.spin, daemon=True)

    def spin(self):
        deadline = time.monotonic() + TIMEOUT_S
        while not self.stop and time.monotonic() < deadline:     # on after the end: the TCU's last answer
            self.executor.spin_once(timeout_sec=0.01)

    def close(self):
        self.stop = True
        self.thread.join(timeout=10)
        self.executor.shutdown()
        for node in (self.plant, self.tcu):
            node.destroy_node()
        self.rclpy.shutdown(context=self.context)


class Recorders:
    """TopicRecorders (the metrics node's topics), one node each, on a context and
    executor of their own; a recorder's ``listener`` sees each message after it is
    written, as the metrics node's scorer does."""

    def __init__(self):
        import rclpy

        from hm440_ros.executor import make_executor
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.executor = make_executor(self.context)
        self.nodes, self.recorders = [], []

    def add(self, name, bag_dir, listener=None):
        from hm440_metrics.bag import BagWriter
        from hm440_metrics.ros.node import KNOWN_TOPICS
        from hm440_metrics.ros.recorder import TopicRecorder
        node = self.rclpy.create_node(name, context=self.context)
        recorder = TopicRecorder(node, BagWriter(str(bag_dir)), list(KNOWN_TOPICS), known=KNOWN_TOPICS,
                                 listener=listener)
        self.executor.add_node(node)
        self.nodes.append(node)
        self.recorders.append(recorder)
        return recorder

    def remove(self, recorder):
        """Close one recorder and destroy its node: it leaves the graph."""
        i = self.recorders.index(recorder)
        recorder.close()
        node = self.nodes.pop(i)
        self.recorders.pop(i)
        self.executor.remove_node(node)
        node.destroy_node()

    def spin_until(self, done, seconds):
        deadline = time.monotonic() + seconds
        while not done() and time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.01)

    def close(self):
        for recorder in self.recorders:
            recorder.close()
        self.executor.shutdown()
        for node in self.nodes:
            node.destroy_node()
        self.rclpy.shutdown(context=self.context)


class SlowListener:
    """A recorder's listener that spends RECORD_S on every speeds message and notes how
    many control steps the plant (``loop``, set once built) has taken beyond it."""

    def __init__(self):
        self.loop, self.leads, self.speeds = None, [], 0
        self.exit_ready_while_taking = []   # the plant's exit_ready() once done, seen from here

    def __call__(self, name, type_name, data, t_ns):
        if name == topics.SPEEDS:
            self.speeds += 1
            plant = self.loop.plant
            self.leads.append(plant.k - round(t_ns * 1e-9 / plant.control_period))
            if plant.done:
                self.exit_ready_while_taking.append(plant.exit_ready())
            time.sleep(RECORD_S)


def watch_problems(plant) -> list:
    """(level, message) of every problem the plant reports, as it reports it."""
    problems, report = [], plant.health.problem

    def spy(level, message, **values):
        problems.append((level, message))
        report(level, message, **values)
    plant.health.problem = spy
    return problems


def count(bag_dir):
    from hm440_metrics.bag import read_bag
    counts = {}
    for m in read_bag(str(bag_dir)):
        counts[m.topic] = counts.get(m.topic, 0) + 1
    return counts


def test_a_slow_recorder_holds_the_lockstep_plant_back_and_loses_nothing(scenario, tmp_path):
    """The recorder spends 5 ms on every speeds message (the loop alone does ~1,000
    steps/s, ~500 on a loaded machine): the plant never gets more than the window
    ahead of the state the recorder is taking (what the test can fail on: without the
    gate the lead grows to hundreds of steps), and the bag holds every state of every
    stream once."""
    slow = SlowListener()
    recorder = Recorders()
    recorder.add("slow_recorder", tmp_path / "bag", slow)
    loop = slow.loop = Loop(scenario)
    leads = slow.leads
    try:
        loop.thread.start()
        recorder.spin_until(lambda: loop.plant.done and slow.speeds >= STATES, TIMEOUT_S)
        recorder.spin_until(lambda: False, 0.3)          # the last commands and estimates
    finally:
        loop.close()
        recorder.close()
    timing = loop.plant.timing()
    assert loop.plant.done and loop.plant.k == STATES - 1
    # the recorder was the bottleneck (the plant waited for it and reached the window) ...
    assert timing["recorder_waits"] > 0 and timing["recorder_lead_max_steps"] == WINDOW
    assert max(leads) >= WINDOW // 2
    # ... and it held the plant within the window: the state it is taking is at most
    # the one after those it acknowledged, and the plant at most W beyond those
    assert max(leads) <= WINDOW - 1
    # the plant finished while the recorder was still taking states, and would not exit
    # (its writers would take the unacknowledged states with them) until it held them all
    assert slow.exit_ready_while_taking and not any(slow.exit_ready_while_taking)
    assert loop.plant.exit_ready() and loop.plant.gate.recorded_step() == loop.plant.k
    counts = count(tmp_path / "bag")
    for stream in (topics.CLOCK, topics.SPEEDS, topics.DRIVER, topics.TRUTH, topics.PRESSURE_COMMAND,
                   topics.GEAR):
        assert counts.get(stream) == STATES, (stream, counts)
    assert topics.RECORDED not in counts                  # flow control is not recorded


STALL_S = 1.0                    # the plant has not stepped for this long: it is held


def held_at_the_window(loop, recorders, seconds: float) -> int:
    """Spin the recorders until the plant is held at the window (no step for STALL_S); it
    must stay there for ``seconds`` more of wall time (lockstep waits, it never times
    out). Returns the step."""
    seen = {"k": -1, "since": time.monotonic()}

    def stalled():
        if loop.plant.k != seen["k"]:
            seen.update(k=loop.plant.k, since=time.monotonic())
        return loop.plant.gate.wait_since is not None and time.monotonic() - seen["since"] >= STALL_S
    recorders.spin_until(stalled, TIMEOUT_S)
    stalled_at = loop.plant.k
    recorders.spin_until(lambda: False, seconds)
    assert loop.plant.k == stalled_at and not loop.plant.done and not loop.plant.failsafe
    return stalled_at


def test_a_silent_recorder_holds_the_plant_saying_so_until_it_leaves_the_graph(scenario, tmp_path):
    """A recorder that never acknowledges: the plant stops at the window and stays there
    (3 s here, 6 wait_warn_s: it says whom it waits for each time, and never mistakes that
    for a silent TCU); once the recorder's node is gone from the graph the plant says so and
    runs to the end."""
    recorders = Recorders()
    silent = recorders.add("silent_recorder", tmp_path / "bag")
    silent.acknowledge = lambda again=False: None
    loop = Loop(scenario, wait_warn_s=0.5)
    problems = watch_problems(loop.plant)
    try:
        loop.thread.start()
        assert held_at_the_window(loop, recorders, 3.0) == WINDOW - 1     # states 0 .. W-1 out, none held
        waits = [m for level, m in problems if "waiting" in m and "1 of the 1 recorders" in m]
        assert len(waits) >= 4
        recorders.remove(silent)
        recorders.spin_until(lambda: loop.plant.done, TIMEOUT_S)
    finally:
        loop.close()
        recorders.close()
    timing = loop.plant.timing()
    assert loop.plant.done and loop.plant.k == STATES - 1
    assert not loop.plant.failsafe and loop.plant.recorder_lost
    assert timing["recorder_waits"] == 1 and timing["recorder_wait_s"] >= 3.0
    assert [m for level, m in problems if "left the graph" in m]
    assert not [m for level, m in problems if "fail-safe" in m or "TCU" in m]


def test_the_slowest_recorder_sets_the_pace_until_it_leaves_the_graph(scenario, tmp_path):
    """Two recorders, the plant told to wait for both (as the launcher does: told to wait for
    one, the plant paces to whichever acknowledges first until the other's first word lands,
    seen once in CI as a lead of 53 at the start). One (5 ms per state) records to the end; the other goes
    silent at state ``stop_at``, so its stale acknowledgement holds the plant at the
    window -- for as long as it is in the graph (2 s here). Once its node is gone the plant
    drops it (one WARN, naming it) and goes on, still held within the window of the live
    one, which gets every state."""
    stop_at = 300
    loop = None
    slow = SlowListener()
    recorders = Recorders()
    recorders.add("slow_recorder", tmp_path / "slow", slow)
    quitter = recorders.add("quitting_recorder", tmp_path / "quitter")
    answer = quitter.acknowledge

    def acknowledge_until_stop(again=False):
        if max(quitter.stream_stamps.values()) < stop_at * loop.plant.control_period * 1e9:
            answer(again)
    quitter.acknowledge = acknowledge_until_stop
    loop = slow.loop = Loop(scenario, wait_for_recorders=2)
    problems = watch_problems(loop.plant)
    try:
        loop.thread.start()
        assert held_at_the_window(loop, recorders, 2.0) < stop_at + WINDOW
        identity = quitter.identity
        recorders.remove(quitter)
        recorders.spin_until(lambda: loop.plant.done and slow.speeds >= STATES, TIMEOUT_S)
        recorders.spin_until(lambda: False, 0.3)
    finally:
        loop.close()
        recorders.close()
    timing = loop.plant.timing()
    assert loop.plant.done and loop.plant.k == STATES - 1 and not loop.plant.failsafe
    assert max(slow.leads) <= WINDOW - 1                     # held to the slow one throughout
    assert loop.plant.gate.dropped == {identity}
    assert identity.startswith("/quitting_recorder (pid ")
    assert loop.plant.gate.enabled and loop.plant.gate.needed == 1   # the slow one is still waited for
    warned = [m for level, m in problems if "left the graph" in m]
    assert len(warned) == 1 and identity in warned[0]
    assert timing["recorder_wait_s"] >= 2.0
    assert count(tmp_path / "slow")[topics.SPEEDS] == STATES


def test_what_a_recorder_acknowledges():
    """Without spinning: the acknowledged stamp is the slowest live stream's; a stream
    whose topic has no publisher left does not hold it back; a new run (time going
    back) starts it over; while the streams are quiet it says its last word again."""
    import rclpy
    from rclpy.serialization import serialize_message
    from sensor_msgs.msg import JointState

    from hm440_metrics.ros import recorder as recorder_module
    from hm440_metrics.ros.recorder import TopicRecorder
    from hm440_ros.common import joint_state
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("ack_probe", context=context)
    try:
        rec = TopicRecorder(node, None, [])
        sent = []
        rec.pub_recorded.publish = lambda msg: sent.append(msg.stamp.sec * 10**9 + msg.stamp.nanosec)

        def feed(topic, t):
            rec.on_message(topic, "sensor_msgs/msg/JointState", serialize_message(joint_state(t, ["x"], [0.0])))
        # an observer output publisher exists: its stream lags and holds the stamp back
        estimates = node.create_publisher(JointState, topics.TORQUE_ESTIMATE, 10)
        for k in range(30):
            feed(topics.SPEEDS, 1e-3 * k)
            if k < 10:
                feed(topics.TORQUE_ESTIMATE, 1e-3 * k)
        assert sent == [9_000_000]                       # 20 stream messages: one acknowledgement
        node.destroy_publisher(estimates)                # the observer is gone
        rec.acknowledge()
        assert sent[-1] == 29_000_000                    # only the speeds count now
        feed(topics.SPEEDS, 0.0)                         # a new run from t = 0
        assert rec.stream_stamps == {topics.SPEEDS: 0} and rec.acknowledged_ns == -1
        rec.acknowledge()
        assert sent[-1] == 0
        # the streams go quiet while other topics (our own /diagnostics) go on: the timer
        # says the last word again for ACK_IDLE_FOR_S, then stops
        from rclpy.executors import SingleThreadedExecutor
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        count, start = len(sent), time.monotonic()
        said = []
        while time.monotonic() - start < recorder_module.ACK_IDLE_FOR_S + 0.5:
            executor.spin_once(timeout_sec=0.005)
            rec.on_message(topics.DIAGNOSTICS, "diagnostic_msgs/msg/DiagnosticArray", b"\0\1\0\0")
            said.append((time.monotonic() - start, len(sent)))
        executor.shutdown()
        early = [n for t, n in said if t < 0.8 * recorder_module.ACK_IDLE_FOR_S]
        late = [n for t, n in said if t > recorder_module.ACK_IDLE_FOR_S + 0.1]
        assert early[-1] - count >= 10 and set(sent[count:]) == {0}     # the same stamp, again
        assert late[0] == late[-1]                                       # then silent
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)


def test_the_plant_takes_acknowledgements_only_of_states_it_published():
    """An acknowledgement stamped beyond the plant's latest state is another run's (a
    recorder still running from before): it must not open the window."""
    import rclpy
    from rclpy.parameter import Parameter
    from std_msgs.msg import Header

    from hm440_sim.ros.plant_node import PlantNode
    context = rclpy.Context()
    rclpy.init(context=context)
    try:
        plant = PlantNode(context=context, parameter_overrides=[
            Parameter("scenario", value="shift-12"), Parameter("wait_for_recorders", value=1)])

        def ack(frame_id, seconds):
            msg = Header(frame_id=frame_id)
            msg.stamp.sec, msg.stamp.nanosec = int(seconds), int(round((seconds % 1) * 1e9))
            plant.on_recorded(msg)
        ack("/old_run", 20.0)                 # nothing published yet
        assert plant.gate.acks == {}
        plant.publish_state()                 # state 0, t = 0
        ack("/old_run", 20.0)
        ack("/recorder", 0.0)
        assert plant.gate.acks == {"/recorder": 0}
        assert plant.gate.recorded_step() == 0
        plant.destroy_node()
    finally:
        rclpy.shutdown(context=context)


def test_recorders_that_never_acknowledge_are_waited_for_until_they_leave_and_the_others_still_are(scenario,
                                                                                                     tmp_path):
    """wait_for_recorders 2, one of them mute: the plant waits at the window as long as the
    mute one is in the graph; once it is gone it waits only for the one that acknowledges,
    and holds to its window to the end."""
    slow = SlowListener()
    recorders = Recorders()
    recorders.add("slow_recorder", tmp_path / "slow", slow)
    mute = recorders.add("mute_recorder", tmp_path / "mute")
    mute.acknowledge = lambda again=False: None
    loop = slow.loop = Loop(scenario, wait_for_recorders=2, wait_warn_s=0.5)
    problems = watch_problems(loop.plant)
    try:
        loop.thread.start()
        held_at_the_window(loop, recorders, 2.0)
        assert [m for level, m in problems if "1 of the 2 recorders" in m]
        recorders.remove(mute)
        recorders.spin_until(lambda: loop.plant.done and slow.speeds >= STATES, TIMEOUT_S)
    finally:
        loop.close()
        recorders.close()
    assert loop.plant.done and loop.plant.k == STATES - 1 and not loop.plant.failsafe
    assert loop.plant.gate.enabled and loop.plant.gate.needed == 1
    assert [m for level, m in problems if "never acknowledged left the graph" in m]
    assert max(slow.leads) <= WINDOW - 1
    assert count(tmp_path / "slow")[topics.SPEEDS] == STATES
