"""The ROS 2 stack: lockstep determinism, in-process = multi-process, bags, bad input,
fail-safe, and no process left behind.

Every test runs on its own DDS domain (localhost only) and its own rclpy Context,
with timeouts; tests that start processes kill what they started.
"""
import json
import os
import signal
import subprocess
import sys
import time
import uuid

import numpy as np
import pytest
import yaml

from hm440_sim import topics
from hm440_sim.friction import ELEMENTS

from conftest import processes_with

ROS_TIMEOUT_S = 240


pytestmark = pytest.mark.usefixtures("ros_domain")


@pytest.fixture(scope="module")
def short_seed(tmp_path_factory):
    """seed-5.3 cut to 3 s (engagement of 1st and the start of the 1-2 shift)."""
    from hm440_sim.scenario import resolve
    raw = yaml.safe_load(open(resolve("seed-5.3")))
    raw["duration"] = 3.0
    path = tmp_path_factory.mktemp("scn") / "short.yaml"
    path.write_text(yaml.safe_dump(raw))
    return str(path)


@pytest.fixture(scope="module")
def short_fast(tmp_path_factory):
    """A 3 s start in 1st with the fast (pressure-commanded) actuator."""
    raw = {"name": "short-fast", "duration": 3.0, "model": {"friction": "woods", "shaft": "compliant",
                                                           "actuator": "fast"},
           "initial": {"gear": "1", "vehicle_speed": 5.0, "omega_engine": 200.0,
                       "actuators": {"c1": 1.0e6, "b12": 1.0e6}},
           "driver": {"throttle": [[0, 30]]}, "actuators": {"c1": [[0, 1.0e6]], "b12": [[0, 1.0e6]]}}
    path = tmp_path_factory.mktemp("scn") / "short_fast.yaml"
    path.write_text(yaml.safe_dump(raw))
    return str(path)


def run_stack(scenario, tmp_path, tag, **kw):
    from hm440.stack import StackOptions, run_in_process
    out, bag = str(tmp_path / f"{tag}_out"), str(tmp_path / f"{tag}_bag")
    timing = run_in_process(StackOptions(scenario=scenario, out_dir=out, bag_dir=bag, **kw), timeout_s=ROS_TIMEOUT_S)
    return out, bag, timing


@pytest.fixture(scope="module")
def short_seed_run(short_seed, tmp_path_factory, module_ros_domain):
    """One in-process lockstep run of short_seed, shared by the tests that only read it."""
    return run_stack(short_seed, tmp_path_factory.mktemp("short_seed_run"), "a")


@pytest.fixture(scope="module")
def shift12_run(tmp_path_factory, module_ros_domain):
    """One in-process lockstep run of shift-12 under PID, shared likewise."""
    return run_stack("shift-12", tmp_path_factory.mktemp("shift12_run"), "s12")


def bag_messages(bag, topic):
    from hm440_metrics.bag import read_bag
    return [m for m in read_bag(bag) if m.topic == topic]


def test_lockstep_is_deterministic_and_every_topic_is_recorded(short_seed, short_seed_run, tmp_path):
    _, bag1, timing = short_seed_run
    _, bag2, _ = run_stack(short_seed, tmp_path, "b")
    speeds1, speeds2 = bag_messages(bag1, topics.SPEEDS), bag_messages(bag2, topics.SPEEDS)
    assert len(speeds1) == timing["steps"] + 1 == 3001          # t = 0 .. 3 s at 1 kHz
    assert [m.data for m in speeds1] == [m.data for m in speeds2]
    assert [m.t_ns for m in speeds1] == [m.t_ns for m in speeds2]
    for topic in (topics.PRESSURE_COMMAND, topics.TORQUE_ESTIMATE):
        assert [m.data for m in bag_messages(bag1, topic)] == [m.data for m in bag_messages(bag2, topic)], topic
    from hm440_metrics.bag import read_metadata
    meta = read_metadata(bag1)
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]}
    for topic in (topics.CLOCK, topics.SPEEDS, topics.DRIVER, topics.TRUTH):
        assert counts[topic] == 3001, topic                     # one per published state
    for topic in (topics.PRESSURE_COMMAND, topics.GEAR, topics.TORQUE_ESTIMATE):
        assert counts[topic] == 3001, topic                     # one answer per state
    assert counts[topics.DIAGNOSTICS] > 0
    from hm440_metrics.bag import PARAMS_FILE_KEY, PARAMS_OVERRIDES_KEY, SENT_KEY, TIME_BASE_KEY
    custom = meta["custom_data"]
    assert (custom[PARAMS_FILE_KEY], custom[PARAMS_OVERRIDES_KEY]) == ("", "{}")   # the packaged file as is
    assert custom[TIME_BASE_KEY] == "simulated"
    sent = json.loads(custom[SENT_KEY])                     # what the nodes said they sent: all of it is here
    assert {t: sent[t] for t in topics.LOCKSTEP_STREAMS} == {t: counts[t] for t in topics.LOCKSTEP_STREAMS}


def test_launch_equals_sim_and_leaves_no_process(short_seed, short_seed_run, tmp_path):
    """Separate processes (hm440 launch) and one process (hm440 sim) publish the same speeds;
    once the launch has ended by itself, none of its processes is left."""
    _, bag_sim, _ = short_seed_run
    bag_launch = str(tmp_path / "launch_bag")
    marker = uuid.uuid4().hex
    try:
        out = subprocess.run([sys.executable, "-m", "hm440.cli", "launch", short_seed, "--bag", bag_launch,
                              "--out", str(tmp_path / "launch_out"), "--no-plots"],
                             capture_output=True, text=True, timeout=ROS_TIMEOUT_S,
                             env=dict(os.environ, HM440_TEST_MARKER=marker))
        # the cut ends 0.5 s after the 1-2 command: the launch says so in its exit code and last line
        assert out.returncode == 1, out.stderr[-2000:]
        assert out.stderr.strip().splitlines()[-1] == \
            "hm440 launch: FAILED: the 1-2 shift commanded at 2.500 s did not complete", out.stderr[-2000:]
        time.sleep(0.5)
        assert processes_with(f"HM440_TEST_MARKER={marker}") == []
    finally:
        for pid in processes_with(f"HM440_TEST_MARKER={marker}"):
            os.kill(pid, signal.SIGKILL)
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState
    a = [deserialize_message(m.data, JointState) for m in bag_messages(bag_sim, topics.SPEEDS)]
    b = [deserialize_message(m.data, JointState) for m in bag_messages(bag_launch, topics.SPEEDS)]
    assert len(a) == len(b) == 3001
    speeds_sim, speeds_launch = np.array([m.velocity for m in a]), np.array([m.velocity for m in b])
    first = np.flatnonzero(np.any(np.abs(speeds_sim - speeds_launch) > 1e-9, axis=1))
    # a difference says where it starts and what the launch's nodes said (a fail-safe, a late TCU)
    assert first.size == 0, (f"launch and sim part at state {first[0]} (t = {first[0] * 1e-3:.3f} s); "
                             f"launch stderr: {out.stderr[-3000:]}")


class Probe:
    """A bare node on its own context: publish commands, collect diagnostics."""

    def __init__(self):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from sensor_msgs.msg import JointState
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("probe", context=self.context)
        self.diagnostics = []
        from hm440_ros.common import STREAM_QOS
        self.pub = self.node.create_publisher(JointState, topics.PRESSURE_COMMAND, STREAM_QOS)
        self.node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, self.diagnostics.append, 50)

    def close(self):
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


def plant_in_process(scenario, **params):
    import rclpy
    from rclpy.parameter import Parameter

    from hm440_sim.ros.plant_node import PlantNode
    context = rclpy.Context()
    rclpy.init(context=context)
    overrides = [Parameter(k, value=v) for k, v in {"scenario": scenario, **params}.items()]
    node = PlantNode(context=context, parameter_overrides=overrides)
    return context, node


def spin(executor, seconds, until=lambda: False):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline and not until():
        executor.spin_once(timeout_sec=0.01)


def statuses(probe, name):
    """(level 0/1/2, message) of every status of ``name`` received (level is a byte in the msg)."""
    return [(ord(s.level) if isinstance(s.level, bytes) else s.level, s.message)
            for d in probe.diagnostics for s in d.status if s.name == name]


class PlantBench:
    """A plant node (own context) and a probe node (own context), pumped together."""

    def __init__(self, scenario, mode="realtime", listen=(), **params):
        """``listen``: (topic, message type) the probe subscribes to (what it hears is in
        ``heard[topic]``), so a plant with wait_for_subscribers > 0 finds its consumers."""
        from rclpy.executors import SingleThreadedExecutor

        from hm440_ros.common import STREAM_QOS
        params = {"wait_for_subscribers": 0, "realtime_factor": 0.2, **params}
        self.context, self.plant = plant_in_process(scenario, mode=mode, **params)
        self.probe = Probe()
        self.heard = {topic: [] for topic, _ in listen}
        for topic, msg_type in listen:
            self.probe.node.create_subscription(msg_type, topic, self.heard[topic].append, STREAM_QOS)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.plant)
        self.other = SingleThreadedExecutor(context=self.probe.context)
        self.other.add_node(self.probe.node)
        spin(self.executor, 10.0, until=lambda: self.plant.started)

    def pump(self, rounds: int, until=lambda: False):
        for _ in range(rounds):
            if until():
                return
            spin(self.other, 0.01)
            spin(self.executor, 0.01)

    def close(self):
        import rclpy
        self.executor.shutdown()
        self.plant.destroy_node()
        rclpy.shutdown(context=self.context)
        self.probe.close()


@pytest.mark.parametrize("bad", [
    {"position": [float("nan")] * 6},
    {"position": [float("inf")] + [0.0] * 5},
    {"position": [-1.0e5] + [0.0] * 5},
    {"position": [0.0] * 5},
    {"names": list(reversed(ELEMENTS)), "position": [0.0] * 6},
])
def test_bad_commands_are_rejected_and_the_last_good_one_held(bad, short_fast):
    from hm440_ros.common import joint_state
    bench = PlantBench(short_fast, command_timeout_s=30.0)
    plant, probe = bench.plant, bench.probe
    try:
        bench.pump(2000, until=lambda: probe.pub.get_subscription_count() >= 1)
        good = np.array([1.0e6, 2.0e5, 0.0, 0.0, 1.0e6, 0.0])
        probe.pub.publish(joint_state(0.0, ELEMENTS, position=good))
        bench.pump(100, until=lambda: np.array_equal(plant.command, good))
        np.testing.assert_array_equal(plant.command, good)
        probe.pub.publish(joint_state(0.0, bad.get("names", ELEMENTS), position=bad["position"]))

        def warned():
            return [m for level, m in statuses(probe, "hm440_plant") if level == 1 and "rejected" in m]
        bench.pump(150, until=lambda: plant.rejected >= 1 and warned())
        bench.pump(10)                                          # a second rejection would show by now
        assert plant.rejected == 1
        np.testing.assert_array_equal(plant.command, good)     # the last good command is held
        assert not plant.done and np.all(np.isfinite(plant.state.x))
        assert warned(), statuses(probe, "hm440_plant")
    finally:
        bench.close()


def test_silent_tcu_triggers_the_fail_safe(short_fast):
    bench = PlantBench(short_fast, command_timeout_s=0.2)       # realtime: no grace for the first
    plant, probe = bench.plant, bench.probe
    try:
        start = time.monotonic()
        bench.pump(300, until=lambda: plant.failsafe)
        assert plant.failsafe
        noticed = time.monotonic() - start
        assert noticed < 1.0                                    # timeout 0.2 s, watchdog at 20 Hz
        np.testing.assert_array_equal(plant.command, 0.0)       # every element released
        assert plant.timing()["failsafe_entries"] == 1          # counted (summary.json, hm440 bench)

        def said():     # the ERROR goes out at once and with every ~1 Hz status after it (the
            # probe may match the plant's /diagnostics only after the first)
            return any(level == 2 and "fail-safe" in m for level, m in statuses(probe, "hm440_plant"))
        bench.pump(300, until=said)
        assert said(), statuses(probe, "hm440_plant")
    finally:
        bench.close()


def test_realtime_starts_its_clock_at_the_tcus_first_answer(short_fast):
    """Realtime with a TCU to wait for: the first state goes out and the plant does not
    step while the TCU is still silent (first_command_timeout_s is the limit then, not
    command_timeout_s), and steps from its first answer on, with no fail-safe."""
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from hm440_ros.common import joint_state
    bench = PlantBench(short_fast, listen=((topics.SPEEDS, JointState), (topics.DRIVER, JointState),
                                           (topics.CLOCK, Clock)),
                       wait_for_subscribers=1, command_timeout_s=0.2, first_command_timeout_s=60.0)
    plant, states = bench.plant, bench.heard[topics.SPEEDS]
    try:
        bench.pump(1000, until=lambda: states)
        assert plant.started and len(states) == 1
        bench.pump(50)                              # five command timeouts of silence
        assert plant.k == 0 and not plant.failsafe and len(states) == 1
        bench.probe.pub.publish(joint_state(states[0].header.stamp, ELEMENTS, position=[0.0] * len(ELEMENTS)))
        bench.pump(1000, until=lambda: plant.k >= 5)
        assert plant.k >= 5 and not plant.failsafe
        assert plant.timing()["failsafe_entries"] == 0
    finally:
        bench.close()


def test_lockstep_waits_for_a_silent_tcu_saying_so_and_stops_once_it_has_left_the_graph(short_fast):
    """Lockstep: a TCU that does not answer is waited for however long (1.5 s here: three
    times wait_warn_s, a WARN each time naming it), never a fail-safe; its answer steps the
    plant; once the TCU's publisher leaves the graph the plant stops with an error and exit
    code 1 (a fail-safe in realtime only: the silent-TCU test)."""
    from hm440_ros.common import ERROR, joint_state, stamp_from_ns
    bench = PlantBench(short_fast, mode="lockstep", wait_warn_s=0.5, command_timeout_s=0.1)
    plant, probe = bench.plant, bench.probe
    try:
        bench.pump(2000, until=lambda: probe.pub.get_subscription_count() >= 1)
        waited = time.monotonic()
        bench.pump(1000, until=lambda: time.monotonic() - waited > 1.6)
        assert not plant.failsafe and plant.k == 0 and not plant.done       # waiting, not stepping
        said = [m for level, m in statuses(probe, "hm440_plant") if "waiting" in m and "TCU's answer" in m]
        assert len(said) >= 2, said
        probe.pub.publish(joint_state(stamp_from_ns(plant.state_stamp_ns), ELEMENTS, position=[0.0] * 6))
        bench.pump(300, until=lambda: plant.commands_valid >= 1)
        assert plant.commands_valid == 1 and not plant.failsafe and plant.k == 1
        probe.node.destroy_publisher(probe.pub)                  # the TCU leaves the graph
        bench.pump(1000, until=lambda: plant.done)
        assert plant.done and plant.k == 1 and plant.exit_code == 1 and plant.health.level == ERROR
        assert "the TCU left the graph" in plant.health.message
        assert plant.timing()["failsafe_entries"] == 0
    finally:
        bench.close()


def test_the_fail_safe_after_rejected_commands_keeps_the_plant_running(short_fast):
    """WARN (a rejected command) then ERROR (the fail-safe) from the same reporter: rclpy
    forbids one log call site two severities, which used to end the plant."""
    from hm440_ros.common import joint_state
    bench = PlantBench(short_fast, command_timeout_s=0.3)
    plant, probe = bench.plant, bench.probe
    try:
        bench.pump(2000, until=lambda: probe.pub.get_subscription_count() >= 1)
        for _ in range(3):
            probe.pub.publish(joint_state(0.0, ELEMENTS, position=[float("nan")] * 6))
        bench.pump(300, until=lambda: plant.failsafe)
        assert plant.rejected == 3 and plant.failsafe
        bench.pump(100)
        from hm440_ros.common import ERROR
        assert plant.health.level == ERROR and not plant.done
        levels = [level for level, _ in statuses(probe, "hm440_plant")]
        assert 1 in levels and 2 in levels
    finally:
        bench.close()


def test_health_changes_severity_without_raising():
    import rclpy

    from hm440_ros.common import ERROR, OK, WARN, Health
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("health_probe", context=context)
    try:
        health = Health(node, "health_probe")
        for level in (WARN, ERROR, WARN, OK, ERROR):
            health.problem(level, f"level {level}")
        assert health.level == ERROR and health.report_failures == 0
        node.destroy_node()
        rclpy.shutdown(context=context)
        health.problem(WARN, "after shutdown")          # never raises, only counted
        assert health.report_failures >= 1
    finally:
        if context.ok():
            node.destroy_node()
            rclpy.shutdown(context=context)


@pytest.mark.parametrize("how", [signal.SIGINT, signal.SIGTERM])   # ending by itself: test_launch_equals_sim_...
def test_no_process_survives_launch(how, short_seed, tmp_path):
    marker = f"HM440_TEST_MARKER={uuid.uuid4().hex}"
    env = dict(os.environ, HM440_TEST_MARKER=marker.split("=", 1)[1])
    cmd = [sys.executable, "-m", "hm440.cli", "launch", short_seed, "--bag", str(tmp_path / "bag"),
           "--out", str(tmp_path / "out"), "--no-plots"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 60
        while len(processes_with(marker)) < 5 and time.monotonic() < deadline:
            time.sleep(0.1)
        assert len(processes_with(marker)) >= 5          # the launcher and its four nodes
        time.sleep(1.0)
        proc.send_signal(how)
        proc.wait(timeout=30)
        time.sleep(0.5)
        assert processes_with(marker) == []
    finally:
        if proc.poll() is None:
            proc.kill()
        for pid in processes_with(marker):
            os.kill(pid, signal.SIGKILL)


def test_shift_12_under_pid_completes(shift12_run):
    """Chapter 6: the PID 1-2 upshift ends in 2nd. Band: 0.3-1.0 s from command to lock-up
    (Fig. 6.5 locks about 0.5 s after the torque phase starts; the seed's Monte Carlo
    gives 0.68 s mean, 0.71 s max)."""
    import json
    out, bag, _ = shift12_run
    with open(os.path.join(bag, "shift_quality.json")) as handle:
        shifts = json.load(handle)
    assert [(s["from_gear"], s["to_gear"]) for s in shifts] == [("1", "2")]
    assert shifts[0]["complete"] and 0.3 < shifts[0]["duration_s"] < 1.0
    trace = np.genfromtxt(os.path.join(out, "trace.csv"), delimiter=",", names=True)
    late = trace["t"] > trace["t"][-1] - 0.3
    from hm440_sim.powertrain import Powertrain
    ratio = trace["omega_turbine"][late] / trace["omega_carrier2_ring1"][late]
    np.testing.assert_allclose(ratio, Powertrain().ratios()["2"], rtol=1e-6)   # 2nd held
    assert np.all(trace["mode_c2"][late] == 3)
    from hm440_metrics.bag import read_metadata
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in read_metadata(bag)["topics_with_message_count"]}
    assert counts[topics.SHIFT_QUALITY] == 1 and counts[topics.SHIFT_EVENT] >= 3


def test_tcu_and_observer_survive_bad_speeds(short_fast):
    """NaN, wrong-length and wrong-order speeds: a WARN each, the nodes keep running."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState

    from hm440_observer.ros.node import ObserverNode
    from hm440_ros.common import STREAM_QOS, joint_state
    from hm440_tcu.ros.node import TcuNode
    context = rclpy.Context()
    rclpy.init(context=context)
    overrides = [Parameter("scenario", value=short_fast), Parameter("mode", value="realtime")]
    tcu = TcuNode(context=context, parameter_overrides=overrides)
    observer = ObserverNode(context=context, parameter_overrides=[Parameter("scenario", value=short_fast)])
    probe = rclpy.create_node("probe_speeds", context=context)
    pub = probe.create_publisher(JointState, topics.SPEEDS, STREAM_QOS)
    executor = SingleThreadedExecutor(context=context)
    for n in (tcu, observer, probe):
        executor.add_node(n)
    try:
        deadline = time.monotonic() + 20
        while pub.get_subscription_count() < 2 and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.01)
        bad = [joint_state(0.001, topics.SPEED_NAMES, velocity=[float("nan")] * 7),
               joint_state(0.002, topics.SPEED_NAMES[:5], velocity=[1.0] * 5),
               joint_state(0.003, list(reversed(topics.SPEED_NAMES)), velocity=[1.0] * 7)]
        for i, msg in enumerate(bad, start=1):    # one at a time: realtime keeps only the newest
            pub.publish(msg)
            spin(executor, 2.0, until=lambda: tcu.rejected >= i and observer.rejected >= i)
        assert tcu.rejected == 3 and observer.rejected == 3
        pub.publish(joint_state(0.004, topics.SPEED_NAMES, velocity=[200, 60, 60, 32, 0, 20, 7]))
        spin(executor, 2.0, until=lambda: tcu.answered >= 4)
        assert tcu.answered == 4           # it answered every message, the bad ones with the last command
        assert np.all(np.isfinite(tcu.last_command))
    finally:
        executor.shutdown()
        for n in (tcu, observer, probe):
            n.destroy_node()
        rclpy.shutdown(context=context)


def test_every_message_of_a_stack_bag_decodes_with_an_independent_reader(short_seed_run):
    """mcap + mcap-ros2-support decode every message; metadata.yaml agrees with the file."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    from hm440_metrics.bag import bag_file_name, read_metadata
    _, bag, _ = short_seed_run
    counts = {}
    with open(os.path.join(bag, bag_file_name(bag)), "rb") as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        assert reader.get_header().profile == "ros2"
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            assert schema.encoding == "ros2msg" and channel.message_encoding == "cdr"
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            if channel.topic == topics.SPEEDS:
                assert list(decoded.name) == list(topics.SPEED_NAMES) and len(decoded.velocity) == 7
    meta = read_metadata(bag)
    assert meta["message_count"] == sum(counts.values())
    assert {t["topic_metadata"]["name"]: t["message_count"] for t in meta["topics_with_message_count"]
            if t["message_count"]} == counts


def test_resimulating_a_lockstep_bag_reproduces_it_exactly(shift12_run):
    """Open-loop replay of the recorded pressure commands: the same speeds, bit for bit."""
    from hm440.replay import resimulate
    _, bag, _ = shift12_run
    replay = resimulate(bag, "shift-12")
    assert len(replay.t) == 2501
    assert replay.max_abs_error == 0.0


def test_a_killed_recorder_keeps_every_written_chunk(short_seed, tmp_path):
    """SIGKILL the metrics node (the recorder) mid-run: reindex, then info reads every
    message up to the last written chunk. (Stopped by SIGINT, as launch stops it, the
    bag holds every message: test_launch_equals_sim counts them.)"""
    from hm440_metrics.bag import read_metadata
    from hm440_metrics.bagtools import bag_info, reindex

    from conftest import NodeKiller
    from hm440.stack import StackOptions, launch
    bag = str(tmp_path / "killed")
    def chunks_written():
        meta = os.path.join(bag, "metadata.yaml")
        return os.path.exists(meta) and read_metadata(bag)["message_count"] > 2000
    killer = NodeKiller("hm440_metrics.ros.node", chunks_written, marker=f"bag_dir:={bag}", timeout_s=120)
    from hm440.stack import LaunchError
    with pytest.raises(LaunchError, match="metrics exited with code -9"):     # the launch says so
        launch(StackOptions(scenario=short_seed, out_dir=str(tmp_path / "out"), bag_dir=bag),
               timeout_s=ROS_TIMEOUT_S)
    killer.join()
    assert killer.pid
    before = bag_info(bag)
    assert not before["complete"] and before["message_count"] > 2000
    done = reindex(bag)
    after = bag_info(bag)
    assert after["complete"] and after["message_count"] == before["message_count"] == done["messages"]
    print(f"killed recorder: {after['message_count']} messages kept, {before['truncated_bytes']} bytes of "
          f"the chunk in progress lost")


def test_a_node_given_an_out_of_range_ros_parameter_says_so_in_one_line():
    out = subprocess.run([sys.executable, "-m", "hm440_sim.ros.plant_node", "--ros-args", "-p", "scenario:=shift-12",
                          "-p", "recorder_window_steps:=5"], capture_output=True, text=True, timeout=ROS_TIMEOUT_S)
    assert out.returncode == 2
    assert "recorder_window_steps" in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1


def test_a_second_command_publisher_stops_the_run_with_an_error(short_fast):
    """Command authority (issue 13, item 3): a message does not say who sent it, so a
    second publisher of commands (a second TCU, a replayed bag) ends the run under the
    fail-safe with ERROR and exit code 3, instead of being obeyed."""
    from hm440_ros.common import ERROR, STREAM_QOS
    from sensor_msgs.msg import JointState
    bench = PlantBench(short_fast, command_timeout_s=30.0)
    plant, probe = bench.plant, bench.probe
    try:
        bench.pump(2000, until=lambda: plant.count_publishers(topics.PRESSURE_COMMAND) >= 1)
        assert not plant.done
        rogue = probe.node.create_publisher(JointState, topics.PRESSURE_COMMAND, STREAM_QOS)
        bench.pump(2000, until=lambda: plant.done)
        assert plant.done and plant.exit_code == 3 and plant.failsafe and plant.health.level == ERROR
        assert "2 publishers of /hm440/pressure_command" in plant.health.message
        probe.node.destroy_publisher(rogue)
    finally:
        bench.close()


def test_a_plant_refuses_to_start_beside_another_plant(short_fast):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from hm440_ros.common import STREAM_QOS
    context, plant = plant_in_process(short_fast, wait_for_subscribers=0)
    other = rclpy.create_node("other_plant", context=context)
    other.create_publisher(JointState, topics.SPEEDS, STREAM_QOS)
    executor = SingleThreadedExecutor(context=context)
    for n in (plant, other):
        executor.add_node(n)
    try:
        spin(executor, 10.0, until=lambda: plant.done)
        assert plant.done and not plant.started and plant.exit_code == 3
        assert "other publisher(s) of /hm440/speeds" in plant.health.message
    finally:
        for n in (plant, other):
            n.destroy_node()
        rclpy.shutdown(context=context)


def test_a_plant_that_cannot_start_says_who_it_waits_for(short_fast, monkeypatch):
    """No TCU, observer or recorder: the plant does not start, and says on /diagnostics
    (WARN, repeated) which topics lack readers or publishers."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from hm440_ros.common import WARN
    from hm440_sim.ros import plant_node
    monkeypatch.setattr(plant_node, "START_WAIT_WARN_S", 0.3)
    context, plant = plant_in_process(short_fast, wait_for_subscribers=2, wait_for_recorders=1)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(plant)
    try:
        spin(executor, 10.0, until=lambda: plant.start_warnings >= 2)
        assert not plant.started and plant.start_warnings >= 2 and plant.health.level == WARN
        message = plant.health.message
        assert message.startswith("waiting") and "/hm440/speeds: 0 of 2 readers" in message
        assert f"{topics.PRESSURE_COMMAND}: 0 of 1 publishers" in message and "/hm440/gear: 0 of 1 readers" in message
    finally:
        plant.destroy_node()
        rclpy.shutdown(context=context)


def test_lockstep_obeys_only_the_answer_to_the_current_state(short_fast):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from sensor_msgs.msg import JointState

    from hm440_ros.common import STREAM_QOS, joint_state
    context, plant = plant_in_process(short_fast, wait_for_subscribers=0, command_timeout_s=30.0)
    probe = rclpy.create_node("tcu_probe", context=context)
    pub = probe.create_publisher(JointState, topics.PRESSURE_COMMAND, STREAM_QOS)
    executor = SingleThreadedExecutor(context=context)
    for n in (plant, probe):
        executor.add_node(n)
    try:
        spin(executor, 10.0, until=lambda: plant.started and plant.count_subscribers(topics.PRESSURE_COMMAND))
        held = plant.command.copy()
        tie_up = [1.0e6] * 6
        pub.publish(joint_state(0.5, ELEMENTS, position=tie_up))           # answers no state published
        spin(executor, 2.0, until=lambda: plant.stale_commands == 1)
        assert plant.stale_commands == 1 and plant.k == 0
        np.testing.assert_array_equal(plant.command, held)
        pub.publish(joint_state(0.0, ELEMENTS, position=list(held)))       # the answer to state 0
        spin(executor, 2.0, until=lambda: plant.k == 1)
        pub.publish(joint_state(0.0, ELEMENTS, position=tie_up))           # a second answer to it: late
        spin(executor, 2.0, until=lambda: plant.stale_commands == 2)
        assert plant.k == 1 and plant.stale_commands == 2
        np.testing.assert_array_equal(plant.command, held)
    finally:
        for n in (plant, probe):
            n.destroy_node()
        rclpy.shutdown(context=context)


def test_a_burst_of_bad_commands_leaves_the_plant_running(short_fast):
    """20 000 NaN commands as fast as they go (the 100 000-message burst ended the plant):
    every one is rejected, the plant keeps running, and /diagnostics is not flooded."""
    from hm440_ros.common import joint_state
    bench = PlantBench(short_fast, command_timeout_s=30.0)
    plant, probe = bench.plant, bench.probe
    try:
        bench.pump(2000, until=lambda: probe.pub.get_subscription_count() >= 1)
        bad = joint_state(0.0, ELEMENTS, position=[float("nan")] * 6)
        for _ in range(20000):
            probe.pub.publish(bad)
        bench.pump(3000, until=lambda: plant.rejected >= 2000 and len(probe.diagnostics) > 0)
        bench.pump(50)
        assert plant.rejected >= 2000 and not plant.done and np.all(np.isfinite(plant.state.x))
        assert len(probe.diagnostics) < plant.rejected / 20        # throttled: at most ~10 per second
    finally:
        bench.close()
