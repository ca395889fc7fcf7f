"""Shared helpers: build scenarios in code and run them through the plant."""
from __future__ import annotations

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
    from hm440_tcu.closed_loop import run_closed_loop
    scenario = load_scenario(name)
    key = (name, controller or scenario.tcu.controller)
    if key not in _CLOSED:
        _CLOSED[key] = run_closed_loop(scenario, controller=key[1])
    return _CLOSED[key]


@pytest.fixture(scope="session")
def plant():
    return Powertrain()
