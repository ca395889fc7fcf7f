"""The first run must be right (issue 21): lockstep never depends on wall time -- a node
compiling its kernels in the run, a TCU or a recorder paused in the middle of a shift,
give the same messages as an undisturbed run --, a launch that went wrong says so in its
exit code and last line, and nothing outlives its launcher."""
from __future__ import annotations

import io
import os
import signal
import subprocess
import sys
import threading
import time
import uuid

import pytest
import yaml

from conftest import ClockWatch, bag_contents, node_pid, node_statuses, pause, processes_with

TIMEOUT_S = 600
PAUSE_S = 3.0                   # the issue's: a node stopped for 3 s of wall time
PAUSE_AT_S = 1.05               # shift-12's 1-2 is commanded at 1.0 s: its torque phase
WATCHDOG_S = 1.0                # the launcher names a node that has not turned for this long
WAIT_WARN_S = 1.0               # the plant says whom it waits for this often
NODE_MODULES = ("hm440_sim.ros.plant_node", "hm440_tcu.ros.node", "hm440_observer.ros.node",
                "hm440_metrics.ros.node")


@pytest.fixture(scope="module")
def ros_params(tmp_path_factory):
    """A ROS parameter file for every node: the waits said every WAIT_WARN_S."""
    path = tmp_path_factory.mktemp("params") / "ros.yaml"
    path.write_text(yaml.safe_dump({"/**": {"ros__parameters": {"wait_warn_s": WAIT_WARN_S}}}))
    return str(path)


# the runs' control rate: what these tests check (no message changed by a stop, a kill
# named, nothing compiled in the run) holds at any rate; 250 Hz is a quarter of 1 kHz's
# DDS traffic, the most of a lockstep run's CPU
RATE_HZ = 250.0


def launched(tmp_path, tag, ros_params, during=None, **options):
    """hm440.stack.launch of shift-12 (PID) at RATE_HZ in this process; ``during(clock_watch)``
    sets up what happens in the run. Returns (exit code, bag folder, what the launcher printed)."""
    from hm440.stack import StackOptions, launch
    bag, out = str(tmp_path / f"{tag}_bag"), str(tmp_path / f"{tag}_out")
    stream = io.StringIO()
    watch = ClockWatch() if during else None
    try:
        if during:
            during(watch)
        code = launch(StackOptions(scenario="shift-12", out_dir=out, bag_dir=bag, params_file=ros_params,
                                   watchdog_s=WATCHDOG_S, rate_hz=RATE_HZ, **options), timeout_s=TIMEOUT_S,
                      stream=stream)
    finally:
        if watch:
            watch.close()
    return code, bag, stream.getvalue()


@pytest.fixture(scope="module")
def undisturbed(tmp_path_factory, module_ros_domain, ros_params):
    return launched(tmp_path_factory.mktemp("undisturbed"), "warm", ros_params)


def same_messages(bag_a: str, bag_b: str):
    a, b = bag_contents(bag_a), bag_contents(bag_b)
    assert sorted(a) == sorted(b)
    for topic in a:
        assert len(a[topic]) == len(b[topic]), topic
        first = next((i for i, (x, y) in enumerate(zip(a[topic], b[topic])) if x != y), None)
        assert first is None, f"{topic} parts at message {first} (log time {a[topic][first][0]} ns)"


def test_the_undisturbed_run_compiles_nothing_in_the_run_and_completes(undisturbed):
    code, bag, said = undisturbed
    assert code == 0, said[-3000:]
    statuses = node_statuses(bag)
    for node in ("hm440_plant", "hm440_tcu", "hm440_observer"):
        assert statuses[node][2].get("compiled_in_run") == "0", (node, statuses[node])
    from hm440.stack import run_problems
    assert run_problems("shift-12", bag, bag.replace("_bag", "_out")) == ([], [])


END_S = 2.5                     # shift-12's last state
# the recorder "at the last state" is stopped this far (a few steps) before it: inside the
# plant's window (recorder_window_steps: 200), so the plant runs to the end and waits there to hold the
# final state, which a stop at the final state itself could miss on a loaded machine (the
# recorder acknowledging it before the signal lands)
END_LEAD_S = 0.01
PID_KNOWN_AT_S = 0.5            # the node's pid is looked up here, long before its stop


@pytest.mark.parametrize("module, who, at_s, waited_for", [
    ("hm440_tcu.ros.node", "tcu", PAUSE_AT_S, "the TCU's answer"),
    ("hm440_metrics.ros.node", "metrics", PAUSE_AT_S, "/hm440_metrics (pid"),
    ("hm440_metrics.ros.node", "metrics", END_S - END_LEAD_S, "to hold the final state")])
def test_a_node_paused_3_s_changes_no_message(module, who, at_s, waited_for, undisturbed, tmp_path, ros_params,
                                              ros_domain):
    """SIGSTOP for 3 s of wall time, then SIGCONT: the TCU in the 1-2's torque phase (the
    plant waits for its answer), the recorder there (the plant waits at its window), or the
    recorder at the run's last states (the plant waits to exit until it holds it: a recorder
    that has been quiet for long must still say so). Every message of the bag -- each
    state's speeds, truth, commands, gear, estimates, the shift events and the shift's
    quality -- is the undisturbed run's, with its log time; the plant said whom it waited
    for and the launcher's watchdog named the stopped node."""
    paused, pid = [], []

    def during(watch):
        watch.at(PID_KNOWN_AT_S, lambda: pid.append(node_pid(module)))      # no /proc scan at the stop
        watch.at(at_s - 1e-6, lambda: threading.Thread(
            target=lambda: paused.append(pause(pid[0], PAUSE_S) or time.monotonic())).start())
    code, bag, said = launched(tmp_path, who, ros_params, during)
    assert code == 0, said[-3000:]
    assert paused, "the node was never paused"
    same_messages(undisturbed[1], bag)
    assert f"{who} has made no progress" in said and "stopped (SIGSTOP)" in said, said[-3000:]
    # the plant says whom it waits for -- unless, with the recorder stopped, a DDS write to it
    # blocks the plant inside a publish, where the launcher's watchdog names it instead
    assert ("waiting" in said and waited_for in said) or \
        (who == "metrics" and "plant has made no progress" in said), said[-3000:]
    assert "fail-safe" not in said


def test_a_tcu_killed_mid_run_ends_the_launch_with_its_name_and_no_node_is_killed_for_waiting(tmp_path, ros_params,
                                                                                              ros_domain):
    """SIGKILL of the TCU at 1.2 s: the launcher sees it at once and tells the nodes (the gone
    file; with the launcher's one-hour DDS lease its endpoints stay in the graph): the plant
    and the recorder stop waiting for it, every other node stops on SIGINT, none has to be
    killed; the launch fails naming the TCU."""
    from hm440.stack import LaunchError

    def during(watch):
        watch.at(1.2, lambda: os.kill(node_pid("hm440_tcu.ros.node"), signal.SIGKILL))
    with pytest.raises(LaunchError, match=r"^tcu exited with code -9") as failure:
        launched(tmp_path, "killed", ros_params, during)
    assert "had to be killed" not in str(failure.value), str(failure.value)
    assert failure.value.code == 1        # (a launch that hung would fail on the launcher's timeout)


def test_nodes_compiling_in_the_run_change_no_message(undisturbed, tmp_path, ros_params, ros_domain, monkeypatch):
    """The cold path: a numba cache without the TCU's and the observer's kernels and no
    warm-up, so the TCU compiles its shift laws in the run (at the first shift, for tens of
    seconds while the lockstep plant waits for its answer) and the observer its estimator:
    the bag is the warm run's, message for message. (The plant loads its stepper; compiling
    it too would only make the test slower: the plant compiles before it starts, which no
    message can see.)"""
    import shutil
    warm = os.environ["NUMBA_CACHE_DIR"]                 # set by hm440_sim.jit from the sources' hash
    cold = tmp_path / "numba_cache_without_the_tcu_and_observer"
    shutil.copytree(warm, cold, ignore=shutil.ignore_patterns("hm440_tcu_*", "controllers_*", "hm440_observer_*",
                                                              "*.lock"))
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cold))
    monkeypatch.setenv("HM440_WARMUP", "0")
    code, bag, said = launched(tmp_path, "cold", ros_params)
    assert code == 0, said[-3000:]
    same_messages(undisturbed[1], bag)
    compiled = int(node_statuses(bag)["hm440_tcu"][2]["compiled_in_run"])
    assert compiled > 0                     # the TCU did compile during the run: the test means something
    assert "fail-safe" not in said


def test_killing_the_launcher_leaves_no_node_and_a_bag_reindex_recovers(tmp_path, ros_domain):
    """SIGKILL of ``hm440 launch`` (it cannot stop its children): the kernel kills them
    (PR_SET_PDEATHSIG); the bag they leave is unclosed, and ``hm440 bag reindex`` makes it a
    complete bag with every chunk written."""
    from hm440_metrics.bagtools import bag_info
    marker = f"HM440_TEST_MARKER={uuid.uuid4().hex}"
    bag = tmp_path / "bag"
    proc = subprocess.Popen([sys.executable, "-m", "hm440.cli", "launch", "shift-12", "--bag", str(bag),
                             "--out", str(tmp_path / "out"), "--no-plots"],
                            env=dict(os.environ, HM440_TEST_MARKER=marker.split("=", 1)[1]),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + TIMEOUT_S
        while time.monotonic() < deadline and not (bag / "metadata.yaml").exists():
            time.sleep(0.05)
        while time.monotonic() < deadline and bag_info(str(bag))["message_count"] < 3000:
            time.sleep(0.05)
        assert len(processes_with(marker)) == 5          # the launcher and its four nodes
        proc.kill()
        proc.wait(timeout=10)
        deadline = time.monotonic() + 10
        while processes_with(marker) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert processes_with(marker) == []
    finally:
        for pid in processes_with(marker):
            os.kill(pid, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
    done = subprocess.run([sys.executable, "-m", "hm440.cli", "bag", "reindex", str(bag)], capture_output=True,
                          text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    info = bag_info(str(bag))
    assert info["complete"] and info["message_count"] >= 1000


def test_a_second_command_publisher_makes_the_launch_exit_3(tmp_path, ros_domain):
    """Another TCU on the domain (a publisher of /hm440/pressure_command the plant cannot
    tell from its own): the run cannot be trusted, and ``hm440 launch`` exits with the
    plant's code, 3, naming it last."""
    import rclpy
    from sensor_msgs.msg import JointState

    from hm440_ros.common import STREAM_QOS
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node("rogue_tcu", context=context)
    node.create_publisher(JointState, "/hm440/pressure_command", STREAM_QOS)
    try:
        done = subprocess.run([sys.executable, "-m", "hm440.cli", "launch", "shift-12", "--bag", str(tmp_path / "bag"),
                               "--out", str(tmp_path / "out"), "--no-plots"], capture_output=True, text=True,
                              timeout=TIMEOUT_S)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
    last = done.stderr.strip().splitlines()[-1]
    assert done.returncode == 3, done.stderr[-2000:]
    assert last.startswith("hm440 launch: FAILED: plant exited with code 3") and "publishers of" in last, last


@pytest.mark.parametrize("option", [["--rtf", "-1"], ["--rate", "0"], ["--rate", "nan"]])
def test_a_bad_rate_under_launch_is_one_line_and_exit_2_before_any_process_starts(option, tmp_path):
    done = subprocess.run([sys.executable, "-m", "hm440.cli", "launch", "shift-12", "--bag", str(tmp_path / "bag"),
                           "--out", str(tmp_path / "out"), "--no-plots", *option], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 2 and done.stderr.count("\n") == 1 and option[0] in done.stderr, done.stderr
    assert "Traceback" not in done.stderr and not (tmp_path / "bag").exists() and not (tmp_path / "out").exists()


def test_an_injected_tcu_outage_engages_the_link_fail_safe_in_simulated_time(tmp_path, ros_domain):
    """A TCU failure to study is a fault: commands lost from 1.2 s for 1.3 s, with the link's
    1 s timeout, release every element from 2.2 s (the fast actuator's pressures fall
    monotonically, its ~20 ms lag, to nearly 0 by the end of the run at 2.5 s); the stack
    (one process, lockstep) and the ROS-free loop agree, and the run is not a failure: it
    was asked for."""
    import numpy as np

    from hm440.closed_loop import run_closed_loop
    from hm440.stack import StackOptions, run_in_process
    from hm440_sim.faults import parse_fault
    from hm440_sim.scenario import load_scenario
    spec = "command_outage:t=1.2,duration=1.3"
    timing = run_in_process(StackOptions(scenario="shift-12", out_dir=str(tmp_path / "out"),
                                         bag_dir=str(tmp_path / "bag"), faults=(spec,)), timeout_s=TIMEOUT_S)
    assert timing["link_failsafe_entries"] == 1 and timing["failsafe_entries"] == 0
    scenario = load_scenario("shift-12")
    scenario.faults += (parse_fault(spec, "test", "fault"),)
    loop = run_closed_loop(scenario)
    t = loop.column("t")
    released = t >= 2.2 + 1e-9
    for element in ("c1", "c2", "b12"):
        pressure = loop.column(f"pressure_{element}")[released]
        assert np.all(np.diff(pressure) <= 0.0) and pressure[-1] < 1.0e3, element
    holding = (t > 1.25) & (t < 2.19)
    assert loop.column("pressure_c2")[holding].max() > 1.0e5      # the last command held until then
    trace = np.genfromtxt(tmp_path / "out" / "trace.csv", delimiter=",", names=True)
    for column in ("pressure_c2", "omega_turbine", "vehicle_speed"):          # trace.csv holds 9 digits
        np.testing.assert_allclose(trace[column], loop.column(column)[:len(trace)], rtol=1e-8, atol=1e-6)


def test_a_message_the_recorder_serializes_itself_has_the_same_bytes_whatever_the_heap_held():
    """rclpy's serialize_message leaves CDR padding and a tail as the heap had them (a shift's
    quality differed in 8 such bytes between two lockstep runs): serialize_deterministic zeroes
    exactly those, and the bytes still decode to the message."""
    import os as _os

    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState

    from hm440_ros.common import serialize_deterministic
    quality = DiagnosticArray(status=[DiagnosticStatus(level=b"\x00", name="shift 1-2 at 1.000 s", message="complete",
                                                       hardware_id="hm440",
                                                       values=[KeyValue(key=f"k{i}", value="v" * i) for i in range(9)])])
    state = JointState(name=["engine", "wheel"], position=[1.0], velocity=[2.0, 3.0])
    for msg in (quality, state):
        seen, raw = set(), set()
        for _ in range(200):
            garbage = [_os.urandom(len(serialize_message(msg))) for _ in range(20)]    # dirty the heap
            seen.add(serialize_deterministic(msg))
            raw.add(serialize_message(msg))
            del garbage
        assert len(seen) == 1 and deserialize_message(seen.pop(), type(msg)) == msg
        assert all(len(r) == len(next(iter(raw))) for r in raw)       # same length: only padding differs


def test_a_finished_run_is_judged_on_its_bag_its_shifts_and_its_outputs(undisturbed, tmp_path):
    """run_problems: the undisturbed run is clean; the same bag with one more message sent than
    it holds fails in lockstep and only warns in realtime; an incomplete shift fails; a promised
    trace that is not there fails."""
    import json
    import shutil

    from hm440.stack import run_problems
    from hm440_metrics.bag import SENT_KEY, read_metadata
    from hm440_metrics.bagtools import note_sent
    bag = tmp_path / "bag"
    shutil.copytree(undisturbed[1], bag)
    out = undisturbed[1].replace("_bag", "_out")
    assert run_problems("shift-12", str(bag), out) == ([], [])
    sent = json.loads(read_metadata(str(bag))["custom_data"][SENT_KEY])
    note_sent(str(bag), {"/hm440/speeds": sent["/hm440/speeds"] + 1})
    failures, warnings = run_problems("shift-12", str(bag), out)
    assert failures == ["the bag misses 1 /hm440/speeds messages that were sent"] and warnings == []
    failures, warnings = run_problems("shift-12", str(bag), out, mode="realtime")
    assert failures == [] and warnings and warnings[0].startswith("the bag misses 1 /hm440/speeds")
    shutil.rmtree(bag)
    shutil.copytree(undisturbed[1], bag)
    rows = json.loads((bag / "shift_quality.json").read_text())
    rows[0]["complete"] = False
    (bag / "shift_quality.json").write_text(json.dumps(rows))
    assert run_problems("shift-12", str(bag), out)[0] == ["the 1-2 shift commanded at 1.000 s did not complete"]
    (bag / "shift_quality.json").write_text("[]")
    assert run_problems("shift-12", str(bag), str(tmp_path / "nothing")) == (
        ["the 1-2 shift the scenario commands at 1.000 s was not made", f"no trace was written in {tmp_path / 'nothing'}"],
        [])


def test_wrote_names_only_files_that_exist(tmp_path):
    from hm440.cli import _wrote
    (tmp_path / "trace.csv").write_text("t\n")
    assert _wrote(str(tmp_path), ("trace.csv", "summary.json")) == f"wrote {tmp_path / 'trace.csv'}"
    assert _wrote(str(tmp_path / "none"), ("trace.csv",)) == f"wrote nothing in {tmp_path / 'none'}"


def test_a_run_that_goes_non_finite_keeps_its_rows_and_exits_1(tmp_path, monkeypatch, capsys):
    """The plant's state goes NaN at the 1001st row of a run: trace.csv holds the 1000 rows
    before, the last line says what happened and when, the exit code is 1 (the plant node
    does the same with its rows: hm440_sim.simulate.finite_rows)."""
    import numpy as np

    import hm440.closed_loop
    from hm440 import cli
    from hm440_sim import simulate
    real = simulate.make_result

    def poisoned(scenario, plant, state, raw, wall):
        raw = raw.copy()
        raw[1000, simulate.COLUMNS.index("omega_turbine")] = np.nan
        return real(scenario, plant, state, raw, wall)
    monkeypatch.setattr(hm440.closed_loop, "make_result", poisoned)
    code = cli.main(["sim", "shift-12", "--plant-only", "--no-plots", "--out", str(tmp_path)])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 1 and err[-1].startswith("hm440 sim: FAILED: scenario shift-12: the plant's state went non-finite "
                                            "at t = 1.0")
    rows = (tmp_path / "trace.csv").read_text().strip().splitlines()
    assert len(rows) == 1 + 1000 and "omega_turbine" in err[-1]
