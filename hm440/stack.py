"""The four nodes of the stack, in one process (``hm440 sim``) or as separate processes
(``hm440 launch``), on the same node code."""
from __future__ import annotations

import json
import math
import os
import random
import signal
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from dataclasses import dataclass

from hm440.torques import torque_source
from hm440.warmup import STACK, ensure_warm
from hm440_observer.estimator import DEFAULT_ESTIMATOR
from hm440_ros import OVERRIDES_PARAMETER
from hm440_ros import exit_codes
from hm440_ros.lifetime import (FASTDDS_PROFILES_ENV, GONE_ENV, HEARTBEAT_ENV, PARENT_ENV, SENT_LINE, STARTED_LINE,
                                fastdds_profile, new_heartbeat_file, note_gone, process_state, read_heartbeat)
from hm440_sim.config import ConfigError
from hm440_sim.scenario import load_scenario
from hm440_tcu.controllers import controller_measures
from hm440_tcu.interface import TORQUE_ESTIMATE, TORQUE_TRUTH

NODES = ("metrics", "observer", "tcu", "plant")
MODULES = {"plant": "hm440_sim.ros.plant_node", "tcu": "hm440_tcu.ros.node", "observer": "hm440_observer.ros.node",
           "metrics": "hm440_metrics.ros.node"}
# how long a node told to stop may take before it is SIGKILLed: the plant writes its outputs
# and waits for its recorders to hold its last state, which took over 10 s on two loaded
# cores (two test workers' stacks at once)
STOP_GRACE_S = 30.0
NO_PROGRESS_S = 10.0            # a node whose loop has not turned for this long is named (and again as often)
SPEED_READERS = ("tcu", "observer", "metrics")  # the plant starts once all of them hear it
COMMAND_READERS = ("plant", "observer")          # the TCU answers once they (and the recorder) hear it
# a launch's own domain: IDs up to 101 are the ones whose DDS ports stay clear of Linux's
# ephemeral range (ROS 2 docs, "The ROS_DOMAIN_ID"); 0 is the default everyone shares
DOMAIN_IDS = (1, 101)
POLL_S = 0.05


@dataclass
class StackOptions:
    scenario: str
    mode: str = "lockstep"
    out_dir: str = ""
    bag_dir: str = ""
    params_file: str = ""          # ROS --params-file for every node
    physics_params: str = ""       # the plant's truth: hm440.yaml-format file ('' = packaged)
    truth_overrides: tuple = ()    # NAME=VALUE over it, for the plant (and the scoring)
    belief_params: str = ""        # the TCU's and the observer's belief ('' = physics_params)
    belief_overrides: tuple = ()   # NAME=VALUE over the belief
    controller: str = ""
    estimator: str = ""            # '' = DEFAULT_ESTIMATOR (or the one --torques names)
    torques: str = ""              # where a controller with torque feedback reads them ('' = truth; torque_source)
    faults: tuple = ()             # KIND:key=value,... specs added to the scenario's (hm440_sim.faults)
    rate_hz: float = 1000.0
    realtime_factor: float = 1.0
    compression: str = "none"      # bag chunk compression: none | zstd | lz4
    watchdog_s: float = NO_PROGRESS_S   # launch: a node whose loop has not turned for this long is named


def node_parameters(options: StackOptions) -> dict:
    """ROS parameters per node for a run: the plant and the scorer on the truth, the TCU
    and the observer on the belief (hm440_ros.common.declare_params_tree)."""
    truth = {"params_file": options.physics_params, OVERRIDES_PARAMETER: list(options.truth_overrides) or [""]}
    belief = {"params_file": options.belief_params or options.physics_params,
              OVERRIDES_PARAMETER: list(options.belief_overrides) or [""]}
    recorders = 1 if options.bag_dir else 0
    controller = options.controller or load_scenario(options.scenario).tcu.controller
    feedback, estimator = torque_source(options.torques, options.estimator, controller)
    measures = controller_measures(controller, feedback)
    return {
        "plant": {"scenario": options.scenario, **truth, "mode": options.mode, "rate_hz": options.rate_hz,
                  "realtime_factor": options.realtime_factor,
                  "wait_for_subscribers": len(SPEED_READERS), "wait_for_recorders": recorders, "trace_out": options.out_dir,
                  "faults": list(options.faults) or [""],
                  "truth_consumers": 1 if TORQUE_TRUTH in measures else 0},
        "tcu": {"scenario": options.scenario, **belief, "controller": options.controller, "torques": feedback,
                "rate_hz": options.rate_hz,
                "mode": options.mode, "wait_for_recorders": recorders,
                "wait_for_command_subscribers": len(COMMAND_READERS) + recorders},
        "observer": {"scenario": options.scenario, **belief, "estimator": estimator or DEFAULT_ESTIMATOR,
                     "mode": options.mode,
                     "wait_for_subscribers": recorders + (1 if TORQUE_ESTIMATE in measures else 0)},
        "metrics": {"bag_dir": options.bag_dir, "compression": options.compression, **truth},
    }


NODE_NAMES = {"plant": "hm440_plant", "tcu": "hm440_tcu", "observer": "hm440_observer", "metrics": "hm440_metrics"}


def params_file_values(path: str, node: str) -> dict:
    """ros__parameters for ``node`` from a ROS parameter file ("/**" applies to all)."""
    if not path:
        return {}
    from hm440_sim.config import load_yaml
    raw = load_yaml(path) or {}
    if not isinstance(raw, dict):
        raise ConfigError(path, "", "expected node sections with ros__parameters")
    values = {}
    for key in ("/**", NODE_NAMES[node], "/" + NODE_NAMES[node]):
        section = raw.get(key)
        if section is None:
            continue
        params = section.get("ros__parameters") if isinstance(section, dict) else None
        if not isinstance(params, dict):
            raise ConfigError(path, f"{key}.ros__parameters", "expected a mapping")
        values.update(params)
    return values


def deadline_of(timeout_s: float | None) -> float:
    """A caller's wall-clock limit on a whole run (tests), as a monotonic deadline; none by
    default: lockstep waits for its nodes, and a run cut short by a deadline has failed."""
    return math.inf if timeout_s is None else time.monotonic() + timeout_s


def run_in_process(options: StackOptions, timeout_s: float | None = None) -> dict:
    """All four nodes on one executor in this process; returns the plant's timing, with
    ``interrupted`` True if Ctrl-C ended the run. A run past ``timeout_s`` (a test's
    limit; none by default) raises LaunchError.

    On hm440_ros.executor's wait-set executor, as each node's own process is.
    """
    import rclpy
    from rclpy.parameter import Parameter

    from hm440_ros.executor import make_executor

    check_before_start(options)
    ensure_warm(STACK)
    for key, value in ros_environment().items():     # localhost, a domain of our own, as launch
        os.environ.setdefault(key, value)

    from hm440_metrics.ros.node import MetricsNode
    from hm440_observer.ros.node import ObserverNode
    from hm440_tcu.ros.node import TcuNode

    from hm440_sim.ros.plant_node import PlantNode
    classes = {"plant": PlantNode, "tcu": TcuNode, "observer": ObserverNode, "metrics": MetricsNode}
    params = node_parameters(options)
    context = rclpy.Context()
    rclpy.init(context=context)
    nodes = {}
    executor = None
    failure = None                  # raised once everything is closed
    try:
        for name in NODES:
            values = {**params_file_values(options.params_file, name), **params[name]}
            overrides = [Parameter(k, value=v) for k, v in values.items()]
            # in one process nobody calls the parameter or type-description services:
            # leaving them out keeps the executor's wait set small (it is rebuilt often)
            overrides.append(Parameter("start_type_description_service", value=False))
            nodes[name] = classes[name](context=context, parameter_overrides=overrides,
                                        start_parameter_services=False, enable_rosout=False)
        executor = make_executor(context)
        for node in nodes.values():
            executor.add_node(node)
        plant = nodes["plant"]
        deadline = deadline_of(timeout_s)
        interrupted = False
        try:
            while not plant.exit_ready() and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=POLL_S)
        except KeyboardInterrupt:       # Ctrl-C: end the run here, as hm440 launch does
            interrupted = True
            plant.stop()
            while not plant.exit_ready():
                executor.spin_once(timeout_sec=POLL_S)
        # let the last messages reach the recorder and the scorer
        for _ in range(20):
            executor.spin_once(timeout_sec=0.0)
        if not plant.exit_ready():
            raise LaunchError(f"scenario {options.scenario} did not end within the caller's {timeout_s:g} s",
                              exit_codes.FAILED)
        timing = dict(plant.timing(), interrupted=interrupted)
        if plant.exit_code:
            failure = LaunchError(f"plant: {plant.health.message}", plant.exit_code)
    finally:
        # the recorder last: the others' final statuses carry what they sent
        for name in [n for n in reversed(NODES) if n in nodes and n != "metrics"] + \
                [n for n in ("metrics",) if n in nodes]:
            close = getattr(nodes[name], "close", None)
            try:
                if close:
                    close()
            except Exception as exc:        # noqa: BLE001 -- every node is still destroyed
                failure = failure or LaunchError(f"{name}: closing failed: {type(exc).__name__}: {exc}", 1)
            for _ in range(5 if executor is not None and name != "metrics" else 0):
                executor.spin_once(timeout_sec=0.01)
        sent = {}                       # what each node says it sent, for the bag's note
        for node in nodes.values():
            sent.update(node.health.sent if hasattr(node, "health") else {})
        for node in nodes.values():
            node.destroy_node()
        rclpy.shutdown(context=context)
    note_counts(options, sent)
    if failure is not None:
        raise failure
    return timing


def ros_environment() -> dict:
    """Localhost-only discovery and, unless the caller chose one, a domain of our own."""
    env = dict(os.environ)
    env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    env.setdefault("ROS_DOMAIN_ID", str(random.randint(*DOMAIN_IDS)))
    return env


def node_command(name: str, params: dict, params_file: str) -> list[str]:
    cmd = [sys.executable, "-m", MODULES[name], "--ros-args"]
    for key, value in params.items():
        text = str(value).lower() if isinstance(value, bool) else str(value)
        cmd += ["-p", f"{key}:={text if text != '' else chr(39) * 2}"]
    if params_file:
        cmd += ["--params-file", params_file]
    return cmd


class Child:
    """A node's process: its stderr goes on to ours line by line (a reader thread) and its
    last lines are kept, so a failure can be reported with what the node said. It dies with
    the launcher ($HM440_PARENT_PID: hm440_ros.lifetime) and writes a heartbeat that
    ``stalled`` reads."""

    KEEP_LINES = 20

    def __init__(self, name: str, cmd: list[str], env: dict, stream, heartbeat_path: str,
                 watchdog_s: float = NO_PROGRESS_S):
        self.name, self.stream, self.watchdog_s = name, stream, watchdog_s
        self.heartbeat_path = new_heartbeat_file(heartbeat_path)
        env = {**env, PARENT_ENV: str(os.getpid()), HEARTBEAT_ENV: self.heartbeat_path}
        self.proc = subprocess.Popen(cmd, env=env, start_new_session=True, stderr=subprocess.PIPE, text=True,
                                     errors="replace")
        self.lines: deque = deque(maxlen=self.KEEP_LINES)
        self.sent: dict[str, int] = {}
        self.started = False                  # the plant said it has started stepping
        self.killed = False                   # it had to be SIGKILLed (it did not stop in STOP_GRACE_S)
        self.last_beat, self.progress_at, self.said_stalled = None, time.monotonic(), 0
        self.spawned = time.monotonic()
        self.ready_s = None                   # from its spawn to its first loop: imports, models, kernels
        self.reader = threading.Thread(target=self._pump, daemon=True)
        self.reader.start()

    def _pump(self):
        for line in self.proc.stderr:
            if line.rstrip("\n") == STARTED_LINE:
                self.started = True
                continue
            if line.startswith(SENT_LINE):      # the node's own count of what it sent, for the bag
                try:
                    self.sent.update(json.loads(line[len(SENT_LINE):]))
                except ValueError:
                    pass
                continue
            self.lines.append(line.rstrip("\n"))
            try:
                self.stream.write(line)
            except (OSError, ValueError):       # our stderr went away: keep the lines only
                pass

    def poll(self):
        return self.proc.poll()

    def stalled(self, now: float) -> str:
        """The watchdog: '' while the node's loop turns; once it has not for ``watchdog_s``
        (and again as often), what the kernel says of the process."""
        beat = read_heartbeat(self.heartbeat_path)[1:]
        if beat != self.last_beat:
            self.last_beat, self.progress_at, self.said_stalled = beat, now, 0
            if beat[0] and self.ready_s is None:
                self.ready_s = now - self.spawned
            return ""
        idle = now - self.progress_at
        if idle < self.watchdog_s * (self.said_stalled + 1) or self.poll() is not None:
            return ""
        self.said_stalled += 1
        state = process_state(self.proc.pid)
        why = {"T": "stopped (SIGSTOP)", "t": "stopped by a debugger", "D": "waiting on the disk",
               "Z": "exited"}.get(state, "busy in one callback (a DDS write to a stopped reader blocks) or its "
                                         "executor wedged" if beat[0] else
                                  "still starting (importing, building its models)")
        return f"{self.name} has made no progress for {idle:.0f} s: {why} (pid {self.proc.pid})"

    def last_line(self) -> str:
        """The node's last words: the last line that is not log noise."""
        self.reader.join(timeout=1.0)
        for line in reversed(self.lines):
            text = line.strip()
            if text and not text.startswith("[INFO]"):
                return text
        return ""

    def signal(self, signum):
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signum)
            except ProcessLookupError:
                pass


class LaunchError(RuntimeError):
    """A child failed: ``code`` is what ``hm440 launch`` exits with (2: a bad parameter)."""

    def __init__(self, message: str, code: int):
        super().__init__(message)
        self.code = code


def note_counts(options: StackOptions, sent: dict):
    """After a run: what the nodes say they sent (their own count, not their last status,
    which a recorder short of CPU can miss) joins the bag's note (bagtools.note_sent)."""
    if sent and options.bag_dir and os.path.isfile(os.path.join(options.bag_dir, "metadata.yaml")):
        from hm440_metrics.bagtools import note_sent
        note_sent(options.bag_dir, sent)


def check_before_start(options: StackOptions):
    """Build, without ROS, every model the nodes will build, from the same files and
    overrides, and check the options against the nodes' parameter ranges: a bad value is
    one ConfigError (file or option, and field) before any node is made or any process
    starts (hm440 launch and hm440 sim alike)."""
    if options.params_file and not os.path.isfile(options.params_file):
        raise ConfigError(options.params_file, "", "no such ROS parameter file")
    from hm440_metrics.quality import ScoringSettings
    from hm440_metrics.shifts import DetectionSettings
    from hm440_observer.estimator import make_estimator
    from hm440_sim.config import load_params, parse_assignments
    from hm440_sim.kinematics import Kinematics
    from hm440_sim.powertrain import Powertrain
    from hm440_tcu.controllers import make_controller
    from hm440_sim.topics import RATE_HZ_RANGE, REALTIME_FACTOR_RANGE
    for option, value, (low, high) in (("--rate", options.rate_hz, RATE_HZ_RANGE),
                                       ("--rtf", options.realtime_factor, REALTIME_FACTOR_RANGE)):
        if not low <= value <= high:        # NaN too
            raise ConfigError(option, "", f"must be within [{low:g}, {high:g}], got {value:g}")
    scenario = load_scenario(options.scenario)
    truth = load_params(options.physics_params or None, parse_assignments(options.truth_overrides, "--set"),
                        source="--set")
    belief = load_params(options.belief_params or options.physics_params or None,
                         parse_assignments(options.belief_overrides, "--set-belief"), source="--set-belief")
    plant = Powertrain(truth, scenario.variants)
    try:
        plant.substeps_for(options.rate_hz)
    except ValueError as exc:
        raise ConfigError("--rate", "", str(exc)) from None
    controller = options.controller or scenario.tcu.controller
    feedback, estimator = torque_source(options.torques, options.estimator, controller)
    make_controller(controller, belief, scenario, 1.0 / options.rate_hz, feedback)
    make_estimator(estimator or DEFAULT_ESTIMATOR, belief, scenario.variants)
    Kinematics.from_params(truth), DetectionSettings.from_params(truth), ScoringSettings.from_params(truth)


# /proc's CPU time unit; where there is no sysconf there is no /proc either (process_cpu_s: None)
CLOCK_TICKS_PER_S = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 1


def process_cpu_s(pid: int) -> float | None:
    """User + system CPU seconds of a live process (Linux /proc), None if it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as handle:
            fields = handle.read().rsplit(")", 1)[1].split()
    except (OSError, IndexError):
        return None
    return (int(fields[11]) + int(fields[12])) / CLOCK_TICKS_PER_S



def launch(options: StackOptions, timeout_s: float | None = None, stream=sys.stderr, cpu_out: dict | None = None,
           times_out: dict | None = None) -> int:
    """Start the four nodes as separate processes, wait for the scenario's end, stop them.

    The plant is stopped first (Ctrl-C, SIGTERM or its own end: it writes its outputs and
    waits until the recorders hold its last state), then the TCU, the observer and the
    metrics node together (the recorder already holds every state; it drains and closes the
    bag), each with SIGINT and a grace period before SIGKILL; each child runs in its own
    process group, and the kernel kills it if the launcher dies (hm440_ros.lifetime), so
    nothing is left behind. A watchdog names a node whose loop has stopped turning
    (NO_PROGRESS_S) without deciding anything: lockstep waits. Returns 0, or 130 when
    interrupted; raises LaunchError naming the first child that failed and its last line
    (its code: 2 a bad parameter, 3 an untrusted run, else 1). The observer (AUXILIARY)
    dying mid-run is said at once, to the nodes too (the gone file: the TCU does without its
    estimates from there), and the run goes on without it; the launch still fails at the end. ``cpu_out``,
    if given, gets each node's CPU seconds while the plant stepped (from its start to the
    last look before its end, every POLL_S; ``hm440 bench`` divides them by the steps);
    ``times_out`` the wall seconds of the launch's parts: ``startup_s`` per node (spawn to
    its first loop: imports, models, kernels), ``check_s`` (the models built and the kernels
    warm, before any process), ``to_start_s`` (spawn until the plant steps), ``run_s`` (until
    it ends), ``stop_s`` (the rest).
    """
    began = time.monotonic()
    check_before_start(options)
    ensure_warm(STACK, stream)
    spawned = time.monotonic()
    started_at = ended_at = None
    env = ros_environment()
    params = node_parameters(options)
    children: dict[str, Child] = {}
    interrupted = {"signal": None}

    def on_signal(signum, frame):
        interrupted["signal"] = signum
    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    early = None
    gone_early: list = []           # auxiliary nodes that ended while the plant ran
    cpu_start, cpu_last = {}, {}    # each node's CPU seconds at the plant's start, and lately
    with tempfile.TemporaryDirectory(prefix="hm440-launch-") as heartbeats:
        gone_file = os.path.join(heartbeats, "gone")
        open(gone_file, "w").close()
        env[GONE_ENV] = gone_file
        if FASTDDS_PROFILES_ENV not in env:     # a paused node is not gone: the launcher sees deaths
            env[FASTDDS_PROFILES_ENV] = fastdds_profile(os.path.join(heartbeats, "fastdds.xml"))
        try:
            for name in NODES:
                children[name] = Child(name, node_command(name, params[name], options.params_file), env, stream,
                                       os.path.join(heartbeats, name), options.watchdog_s)
            deadline = deadline_of(timeout_s)
            plant = children["plant"]
            while plant.poll() is None and interrupted["signal"] is None and time.monotonic() < deadline:
                now = time.monotonic()
                if started_at is None and plant.started:
                    started_at = now
                if cpu_out is not None and plant.started:
                    for name, child in children.items():
                        used = process_cpu_s(child.proc.pid)
                        if used is not None:
                            cpu_start.setdefault(name, used)
                            cpu_last[name] = used
                for child in children.values():
                    stalled = child.stalled(now)
                    if stalled:
                        print(f"hm440 launch: {stalled}", file=stream, flush=True)
                dead = [n for n, c in children.items() if n != "plant" and c.poll() is not None]
                for name in [n for n in dead if n in AUXILIARY and n not in gone_early and plant.started]:
                    gone_early.append(name)     # the drive goes on; the launch still fails at the end
                    note_gone(gone_file, "/" + NODE_NAMES[name])
                    print(f"hm440 launch: {name} exited with code {children[name].poll()}; the run goes on without "
                          f"it (a TCU that reads its estimates falls back to the PID)", file=stream, flush=True)
                dead = [n for n in dead if n not in gone_early]     # before the plant starts, every node counts
                if dead:
                    early = dead[0]
                    for name in dead:            # the others stop waiting for it (its endpoints linger)
                        note_gone(gone_file, "/" + NODE_NAMES[name])
                    break
                time.sleep(POLL_S)
            timed_out = plant.poll() is None and interrupted["signal"] is None and early is None
        finally:
            ended_at = time.monotonic()
            stop_in_order(children)
            for s, handler in old.items():
                signal.signal(s, handler)
    if cpu_out is not None:
        cpu_out.update({name: cpu_last[name] - cpu_start[name] for name in cpu_last})
    if times_out is not None:
        started_at = started_at or ended_at
        times_out.update(startup_s={n: c.ready_s for n, c in children.items()}, check_s=spawned - began,
                         to_start_s=started_at - spawned, run_s=ended_at - started_at,
                         stop_s=time.monotonic() - ended_at)
    note_counts(options, {t: n for c in children.values() for t, n in c.sent.items()})
    if interrupted["signal"] is not None:       # Ctrl-C: what the stop did to the children is ours
        return exit_codes.INTERRUPTED
    killed = [n for n, c in children.items() if c.killed]
    said_killed = f" ({', '.join(killed)} did not stop within {STOP_GRACE_S:g} s and had to be killed)" \
        if killed else ""
    failed = [(n, c) for n, c in children.items() if c.poll() not in (0, None) and not c.killed]
    if failed:
        order = sorted(failed, key=lambda item: (item[0] != early, item[1].poll() not in
                                                 (exit_codes.BAD_INPUT, exit_codes.UNTRUSTED)))
        name, child = order[0]
        code = child.poll()
        raise LaunchError(f"{name} exited with code {code}: {child.last_line() or '(nothing on stderr)'}"
                          + said_killed,
                          code if code in (exit_codes.BAD_INPUT, exit_codes.UNTRUSTED) else exit_codes.FAILED)
    if killed:
        raise LaunchError(said_killed.strip(" ()"), exit_codes.FAILED)
    if early is not None or gone_early:
        raise LaunchError(f"{early or gone_early[0]} exited before the scenario's end", exit_codes.FAILED)
    if timed_out:
        raise LaunchError(f"the run did not end within the caller's {timeout_s:g} s: stopped", exit_codes.FAILED)
    return exit_codes.OK


STOP_ORDER = (("plant",), ("tcu", "observer", "metrics"))
AUXILIARY = ("observer",)       # a node the drive does without: its death is reported, not the run's end


def stop_in_order(children: dict):
    """SIGINT to each group of STOP_ORDER in turn, waiting for it (the plant writes its
    outputs and waits until the recorders hold its last state; then the others together:
    the metrics node drains and closes the bag), SIGKILL after the grace (``killed``). A
    child still importing (no loop yet) gets SIGTERM, which ends it without a traceback."""
    for group in STOP_ORDER:
        procs = [children[n] for n in group if n in children]
        for child in procs:
            child.signal(signal.SIGINT if child.ready_s is not None else signal.SIGTERM)
        deadline = time.monotonic() + STOP_GRACE_S
        for child in procs:
            try:
                child.proc.wait(timeout=max(deadline - time.monotonic(), 0.1))
            except subprocess.TimeoutExpired:
                child.killed = True
    for child in children.values():
        child.signal(signal.SIGKILL)      # the group: anything the node started too
        child.proc.wait()
        child.reader.join(timeout=1.0)


def run_problems(scenario_name: str, bag_dir: str, out_dir: str, mode: str = "lockstep",
                 faults: tuple = ()) -> tuple[list, list]:
    """(failures, warnings) of a finished run that every node survived: hm440 launch and sim
    exit 1 naming the failures. Lockstep promises every message, so a bag missing some that
    were sent fails, as do a shift the run commanded that did not complete and a trace that
    was promised and not written. A realtime recorder that could not keep up loses messages
    by design: that is a warning, and the shifts are scored on what it holds. A run with
    injected faults (``faults``, or the scenario's) may fail to shift: that is its result,
    said as a warning."""
    problems, warnings = [], []
    scenario = load_scenario(scenario_name)
    faulted = bool(faults or scenario.faults)
    shifts_say = warnings if faulted else problems
    if bag_dir and os.path.isfile(os.path.join(bag_dir, "metadata.yaml")):
        from hm440.report import missing_in
        from hm440_metrics.shifts import FORWARD_GEARS
        missing = missing_in(bag_dir)
        if missing:
            lost = ("the bag misses " + ", ".join(f"{n} {topic}" for topic, n in sorted(missing.items()))
                    + " messages that were sent")
            if mode == "lockstep":
                problems.append(lost)
            else:
                warnings.append(lost + " (realtime: the recorder did not keep up; the shifts are scored on what "
                                "it holds)")
        path = os.path.join(bag_dir, "shift_quality.json")
        rows = []
        if os.path.isfile(path):
            with open(path) as handle:
                rows = json.load(handle)
        for row in rows:
            if not row.get("complete"):
                shifts_say.append(f"the {row['from_gear']}-{row['to_gear']} shift commanded at "
                                  f"{row['t_command']:.3f} s did not complete")
        scored = {(r["from_gear"], r["to_gear"]) for r in rows}
        for shift in scenario.shifts:           # the ones the metrics score: between forward gears
            forward = shift.from_gear in FORWARD_GEARS and shift.to_gear in FORWARD_GEARS
            if forward and shift.t < scenario.duration and (shift.from_gear, shift.to_gear) not in scored:
                shifts_say.append(f"the {shift.from_gear}-{shift.to_gear} shift the scenario commands at "
                                  f"{shift.t:.3f} s was not made")
    elif bag_dir:
        problems.append(f"no bag was written in {bag_dir}")
    if out_dir and not os.path.isfile(os.path.join(out_dir, "trace.csv")):
        problems.append(f"no trace was written in {out_dir}")
    return problems, warnings


def shift_table(bag_dir: str) -> str:
    path = os.path.join(bag_dir, "shift_quality.json")
    if not os.path.exists(path):
        return "no shift-quality results (no bag recorded)"
    with open(path) as handle:
        rows = json.load(handle)
    if not rows:
        return "no shifts detected"
    head = (f"{'shift':>6} {'t_cmd s':>8} {'dur s':>6} {'torque s':>8} {'inertia s':>9} {'dip m/s2':>8} "
            f"{'peak jerk':>10} {'T_out ovs %':>11} {'MAP':>8} {'VDV':>7} {'VDV W_d':>8}")
    lines = [head, "-" * len(head)]
    for r in rows:
        r = {k: float("nan") if v is None else v for k, v in r.items()}     # null: not measured
        lines.append(f"{r['from_gear'] + '-' + r['to_gear']:>6} {r['t_command']:8.3f} {r['duration_s']:6.3f} "
                     f"{r['torque_phase_s']:8.3f} {r['inertia_phase_s']:9.3f} {r['accel_dip']:8.3f} "
                     f"{r['peak_jerk']:10.2f} {r['output_torque_overshoot_pct']:11.1f} {r['map']:8.4f} "
                     f"{r['vdv']:7.4f} {r['vdv_weighted']:8.4f}")
    return "\n".join(lines)
