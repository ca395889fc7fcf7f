"""Shared helpers: build scenarios in code and run them through the plant; the hm440
command line; a DDS domain of its own for every test that uses ROS."""
from __future__ import annotations

import os
import subprocess
import sys
import time

import numpy as np
import pytest

from hm440_sim.friction import ELEMENTS
from hm440_sim.powertrain import InitialConditions, Powertrain, Variants
from hm440_sim.scenario import DRIVER_CHANNELS, DRIVER_DEFAULTS, Scenario, load_scenario
from hm440_sim.simulate import run


def constant(value: float):
    return np.array([0.0]), np.array([float(value)])


def make_scenario(duration: float, variants: Variants, initial: InitialConditions,
                  actuators: dict | None = None, driver: dict | None = None, name: str = "test") -> Scenario:
    actuators = actuators or {}
    driver = driver or {}
    return Scenario(
        name=name, path="<test>", duration=duration, variants=variants, initial=initial,
        driver={c: driver.get(c, constant(DRIVER_DEFAULTS[c])) for c in DRIVER_CHANNELS},
        actuators={e: actuators.get(e, constant(0.0)) for e in ELEMENTS},
    )


_RESULTS = {}


@pytest.fixture(scope="session")
def seed_run():
    """Run a named scenario once per test session."""
    def get(name: str):
        if name not in _RESULTS:
            _RESULTS[name] = run(load_scenario(name))
        return _RESULTS[name]
    return get


_CLOSED = {}


def closed_loop(name: str, controller: str | None = None):
    """A named scenario with the TCU's logic in the loop (no ROS), run once per session;
    controller None = the scenario's own."""
    from hm440.closed_loop import run_closed_loop
    scenario = load_scenario(name)
    key = (name, controller or scenario.tcu.controller)
    if key not in _CLOSED:
        _CLOSED[key] = run_closed_loop(scenario, controller=key[1])
    return _CLOSED[key]


@pytest.fixture(scope="session")
def plant():
    return Powertrain()


def hm440(*args, timeout: float = 300):
    """Run the hm440 command line in a fresh interpreter; the CompletedProcess."""
    return subprocess.run([sys.executable, "-m", "hm440.cli", *args], capture_output=True, text=True,
                          timeout=timeout)


def cli(*args):
    """The hm440 command line in this process (hm440.cli.main): a CompletedProcess of its
    exit code and what it printed -- for commands that start no node, where a fresh
    interpreter (hm440()) would only add its start-up; each test keeps one of its cases
    in hm440(), so a line printed at import or a traceback there is still seen."""
    import contextlib
    import io

    from hm440.cli import main
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exc:          # argparse's refusals
            code = exc.code if isinstance(exc.code, int) else 1
    return subprocess.CompletedProcess(["hm440", *args], code, out.getvalue(), err.getvalue())


@pytest.fixture(scope="session")
def seed53_cli_run(tmp_path_factory):
    """``hm440 sim seed-5.3 --plant-only --no-plots`` once per session: (process, output folder)."""
    out = tmp_path_factory.mktemp("seed53")
    return hm440("sim", "seed-5.3", "--plant-only", "--no-plots", "--out", str(out)), out


ROS_DOMAIN_BASE, ROS_DOMAIN_SPAN = 100, 130     # ids 100..229 (Fast DDS allows up to 232)


ROS_FIXTURES = {"ros_domain", "module_ros_domain"}
NO_DOMAIN_ID = "233"      # Fast DDS computes no port for it: a participant made there fails at once


def pytest_collection_modifyitems(config, items):
    """Every test with a ROS domain of its own is marked ``ros`` (``pytest -m "not ros"``
    runs the rest) and put in one xdist group, so that under ``-n 2 --dist loadgroup`` the
    ROS tests run one at a time in one worker while the other runs the rest."""
    for item in items:
        if ROS_FIXTURES & set(getattr(item, "fixturenames", ())):
            item.add_marker(pytest.mark.ros)
        if item.get_closest_marker("ros"):
            item.add_marker(pytest.mark.xdist_group("ros"))


@pytest.fixture(autouse=True)
def _no_dds_outside_ros_tests(request, monkeypatch):
    """A test not marked ``ros`` gets a domain id no participant can join: one that starts
    DDS anyway (in this process or a child) fails instead of joining another test's domain."""
    if request.node.get_closest_marker("ros") is None:
        monkeypatch.setenv("ROS_DOMAIN_ID", NO_DOMAIN_ID)


_DOMAINS_USED = [0]


def _ros_domain_env(patch):
    """A domain id no other test of this session has: under pytest-xdist each worker
    (PYTEST_XDIST_WORKER=gwN, PYTEST_XDIST_WORKER_COUNT) takes ids of its own slice, one
    after the other; alone, the slice is the whole span, from a start drawn from the pid
    and the clock (another pytest on this machine is unlikely to share it)."""
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
    worker = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").lstrip("gw") or 0)
    width = ROS_DOMAIN_SPAN // workers
    start = 0 if workers > 1 else os.getpid() + int(time.time() * 1000)
    _DOMAINS_USED[0] += 1
    patch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    patch.setenv("ROS_DOMAIN_ID", str(ROS_DOMAIN_BASE + worker * width + (start + _DOMAINS_USED[0]) % width))


@pytest.fixture
def ros_domain(monkeypatch):
    """Localhost-only discovery on a domain id of this test's own."""
    _ros_domain_env(monkeypatch)


@pytest.fixture(scope="module")
def module_ros_domain():
    """The same for module-scoped fixtures that run a stack once for several tests."""
    with pytest.MonkeyPatch.context() as patch:
        _ros_domain_env(patch)
        yield


class NodeKiller:
    """SIGKILL a stack's node once ``ready()`` says so: a thread that looks for the process
    whose command line holds ``module`` and (if given) ``marker``, in this test's ROS
    domain only. ``pid`` is the one killed (None: it never was)."""

    def __init__(self, module: str, ready, marker: str = "", timeout_s: float = 240.0):
        import threading
        self.module, self.marker, self.ready, self.timeout_s = module.encode(), marker.encode(), ready, timeout_s
        self.domain = f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '')}".encode()
        self.pid = None
        self.thread = threading.Thread(target=self._watch, daemon=True)
        self.thread.start()

    def _ours(self, pid: str) -> bool:
        try:
            cmd = open(f"/proc/{pid}/cmdline", "rb").read().split(b"\0")
            env = open(f"/proc/{pid}/environ", "rb").read().split(b"\0")
        except OSError:
            return False
        return self.module in cmd and (not self.marker or self.marker in cmd) and self.domain in env

    def _watch(self):
        import signal
        deadline = time.monotonic() + self.timeout_s
        while time.monotonic() < deadline:
            if self.ready():
                for pid in filter(str.isdigit, os.listdir("/proc")):
                    if self._ours(pid):
                        os.kill(int(pid), signal.SIGKILL)
                        self.pid = int(pid)
                        return
            time.sleep(0.02)

    def join(self):
        self.thread.join()


def processes_with(marker: str) -> list[int]:
    """Every process (but this one) whose environment holds ``marker`` (NAME=VALUE)."""
    found = []
    for pid in os.listdir("/proc"):
        if not pid.isdigit() or int(pid) == os.getpid():
            continue
        try:
            with open(f"/proc/{pid}/environ", "rb") as handle:
                if marker.encode() in handle.read():
                    found.append(int(pid))
        except OSError:
            continue
    return found


def node_pid(module: str, timeout_s: float = 120.0) -> int:
    """The pid of this test's ROS domain's process running ``python -m module`` (a stack's node)."""
    wanted, domain = module.encode(), f"ROS_DOMAIN_ID={os.environ.get('ROS_DOMAIN_ID', '')}".encode()
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        for pid in filter(str.isdigit, os.listdir("/proc")):
            try:
                cmd = open(f"/proc/{pid}/cmdline", "rb").read().split(b"\0")
                env = open(f"/proc/{pid}/environ", "rb").read().split(b"\0")
            except OSError:
                continue
            if wanted in cmd and domain in env:
                return int(pid)
        time.sleep(0.02)
    raise TimeoutError(f"no process runs {module} in this test's domain")


class ClockWatch:
    """A node of its own (context, executor, thread) that hears /clock: ``t`` is the latest
    simulated time, ``at(t, action)`` runs ``action()`` in its thread once /clock reaches t."""

    def __init__(self):
        import threading

        import rclpy
        from rosgraph_msgs.msg import Clock

        from hm440_ros.common import STREAM_QOS
        from hm440_ros.executor import make_executor
        self.rclpy = rclpy
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("clock_watch", context=self.context)
        self.t, self.actions, self.done = -1.0, [], []
        self.node.create_subscription(Clock, "/clock", self.on_clock, STREAM_QOS)
        self.executor = make_executor(self.context)
        self.executor.add_node(self.node)
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.spin, daemon=True)
        self.thread.start()

    def on_clock(self, msg):
        self.t = msg.clock.sec + 1e-9 * msg.clock.nanosec

    def at(self, t: float, action):
        self.actions.append((t, action))

    def spin(self):
        while not self.stop.is_set():
            self.executor.spin_once(timeout_sec=0.01)
            for item in [a for a in self.actions if self.t >= a[0]]:
                self.actions.remove(item)
                item[1]()
                self.done.append(item[0])

    def close(self):
        self.stop.set()
        self.thread.join(timeout=30)
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.shutdown(context=self.context)


def pause(pid: int, seconds: float):
    """SIGSTOP a process for ``seconds`` of wall time, then SIGCONT it."""
    import signal
    os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(seconds)
    finally:
        os.kill(pid, signal.SIGCONT)


def bag_contents(bag: str) -> dict:
    """{topic: sorted [(log time ns, message bytes)]} of a bag, leaving out what the wall
    clock stamps or paces (/diagnostics, flow control)."""
    from hm440_metrics.bag import read_bag
    out: dict = {}
    for m in read_bag(bag):
        if m.topic not in ("/diagnostics", "/rosout", "/parameter_events", "/hm440/recorded"):
            out.setdefault(m.topic, []).append((m.t_ns, bytes(m.data)))
    return {topic: sorted(items) for topic, items in out.items()}


def node_statuses(bag: str) -> dict:
    """{node: (level, message, values)} of each node's last /diagnostics status in a bag."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    from hm440_metrics.bag import read_bag
    last = {}
    for m in read_bag(bag, topics=["/diagnostics"]):
        for status in deserialize_message(m.data, DiagnosticArray).status:
            level = ord(status.level) if isinstance(status.level, bytes) else status.level
            last[status.name] = (level, status.message, {kv.key: kv.value for kv in status.values})
    return last
