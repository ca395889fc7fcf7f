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


@pytest.fixture(scope="session")
def seed53_cli_run(tmp_path_factory):
    """``hm440 sim seed-5.3 --plant-only --no-plots`` once per session: (process, output folder)."""
    out = tmp_path_factory.mktemp("seed53")
    return hm440("sim", "seed-5.3", "--plant-only", "--no-plots", "--out", str(out)), out


ROS_DOMAIN_BASE, ROS_DOMAIN_SPAN = 100, 130     # ids 100..229 (Fast DDS allows up to 232)


def _ros_domain_env(patch):
    patch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    patch.setenv("ROS_DOMAIN_ID", str(ROS_DOMAIN_BASE + (os.getpid() + int(time.time() * 1000)) % ROS_DOMAIN_SPAN))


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
