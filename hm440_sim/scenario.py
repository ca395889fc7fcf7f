"""Scenario files: driver inputs over time, initial state, model variants, actuator profiles.

A scenario is YAML::

    name: seed-5.3
    description: free text
    duration: 20.0                 # s
    model: {friction: woods, shaft: compliant, actuator: valve}
    initial: {omega_engine: 60.0, throttle: 90.0, air_fuel: 13.5,
              vehicle_speed: 0.0, gear: N,
              prefilled: [c1, b12],  # valve pistons at the touch point at t = 0
              actuators: {c2: 1.0e6}}  # initial actuator states (stroke m / pressure Pa / N*m)
    driver:                        # [t, value] breakpoints, linear in between,
      throttle: [[0, 90]]          # a repeated time makes a step; held after the last
      air_fuel: [[0, 13.5]]
      spark: [[0, 0]]              # SA - MBT, deg
    actuators:                     # one profile per element (missing: always 0);
      c1: [[0, 1.0]]               # unit by model.actuator: valve opening in [-1, 1],
      b12: [[0, 1.0]]              # pressure in Pa (fast), torque capacity in N*m (capacity)
    shifts:                        # optional: shifts the profiles make / the TCU is told to make
      - {t: 2.5, from: "1", to: "2"}
    tcu: {controller: profile, schedule: false}   # a registered controller (hm440_tcu.controllers)

Every error names the file and the field.
"""
from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from .config import PACKAGE_DIR, ConfigError, load_yaml, named_files, resolve_named
from .friction import ELEMENTS
from .faults import parse_fault
from .gearset import GEAR_ELEMENTS
from .hybrid import eval_inputs, make_profiles
from .powertrain import InitialConditions, Variants

SCENARIO_DIR = os.path.join(PACKAGE_DIR, "scenarios")
DRIVER_CHANNELS = ("throttle", "air_fuel", "spark")
N_DRIVER = len(DRIVER_CHANNELS)
INITIAL_DEFAULTS = InitialConditions()
DRIVER_DEFAULTS = {"throttle": 90.0, "air_fuel": 13.5, "spark": 0.0}
DRIVER_LIMITS = {"throttle": (0.0, 90.0), "air_fuel": (1.0, 30.0), "spark": (-60.0, 60.0)}
ACTUATOR_LIMITS = {"valve": (-1.0, 1.0), "fast": (0.0, 5.0e6), "capacity": (0.0, 1.0e5)}
# the command that releases an element: the valve open to the sump (hydraulics.py: u < 0
# drains the cavity), no pressure, no capacity -- what a fail-safe commands
ACTUATOR_RELEASED = {"valve": -1.0, "fast": 0.0, "capacity": 0.0}
TOP_KEYS = {"name", "description", "duration", "model", "initial", "driver", "actuators", "shifts", "tcu", "faults"}
CONTROLLER_NAME = re.compile(r"^[a-z][a-z0-9_]*$")


@dataclass(frozen=True)
class Shift:
    t: float
    from_gear: str
    to_gear: str


@dataclass(frozen=True)
class ScenarioControl:
    """What the scenario asks of the TCU (its ``tcu:`` field). ``controller`` names a
    controller of hm440_tcu's registry (profile, open, pid, ...), which gives it meaning
    and checks the name; ``schedule``: shift by the throttle/speed schedule too (the
    scenario's ``shifts`` are commanded either way)."""
    controller: str = "profile"
    schedule: bool = False


@dataclass
class Scenario:
    name: str
    path: str
    duration: float
    variants: Variants
    initial: InitialConditions
    driver: dict            # channel -> (times, values)
    actuators: dict         # element -> (times, values)
    description: str = ""
    shifts: list = field(default_factory=list)
    tcu: ScenarioControl = field(default_factory=ScenarioControl)
    faults: tuple = ()             # faults.Fault, injected into the run (sensors, valves, the link)
    _profiles: tuple | None = field(default=None, init=False, repr=False, compare=False)   # inputs_at's

    def channels(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """Input channels in the plant's order: throttle, A/F, spark, then C1..BR."""
        return [self.driver[c] for c in DRIVER_CHANNELS] + [self.actuators[e] for e in ELEMENTS]

    def inputs_at(self, t: float) -> np.ndarray:
        """Every channel at time ``t`` (driver, then the elements), by the plant's own
        interpolation (hybrid.eval_inputs): the one reading of the profiles."""
        out = np.zeros(N_DRIVER + len(ELEMENTS))
        eval_inputs(*self.input_profiles(), t, out)
        return out

    def input_profiles(self) -> tuple:
        """Every channel (driver, then the elements) packed for hybrid.eval_inputs (make_profiles)."""
        if self._profiles is None:
            self._profiles = make_profiles(self.channels())
        return self._profiles

    def driver_at(self, t: float) -> np.ndarray:
        """throttle (deg), A/F (-), spark (deg) at ``t``."""
        return self.inputs_at(t)[:N_DRIVER]

    def commands_at(self, t: float) -> np.ndarray:
        """The actuator profiles at ``t``, ELEMENTS order."""
        return self.inputs_at(t)[N_DRIVER:]


def scenario_names() -> list[str]:
    return named_files(SCENARIO_DIR)


def resolve(name_or_path: str) -> str:
    return resolve_named(name_or_path, SCENARIO_DIR, "scenario")


def _number(path: str, field_name: str, value: Any, lo: float | None = None, hi: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(path, field_name, f"expected a finite number, got {value!r}")
    if lo is not None and value < lo or hi is not None and value > hi:
        raise ConfigError(path, field_name, f"{value} is outside [{lo}, {hi}]")
    return float(value)


def _mapping(path: str, field_name: str, value: Any, allowed: set | tuple) -> Mapping:
    if value is None:
        return {}
    if not isinstance(value, Mapping):
        raise ConfigError(path, field_name, "expected a mapping")
    for key in value:
        if key not in allowed:
            raise ConfigError(path, f"{field_name}.{key}" if field_name else str(key),
                              f"unknown field (allowed: {', '.join(sorted(allowed))})")
    return value


def _profile(path: str, field_name: str, value: Any, limits: tuple[float, float]):
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        value = [[0.0, value]]
    if not isinstance(value, list) or not value:
        raise ConfigError(path, field_name, "expected a list of [t, value] pairs")
    times, values = [], []
    for i, pair in enumerate(value):
        where = f"{field_name}[{i}]"
        if not isinstance(pair, (list, tuple)) or len(pair) != 2:
            raise ConfigError(path, where, f"expected [t, value], got {pair!r}")
        t = _number(path, where, pair[0], 0.0)
        v = _number(path, where, pair[1], *limits)
        if times and t < times[-1]:
            raise ConfigError(path, where, f"time {t} goes backwards (previous {times[-1]})")
        times.append(t)
        values.append(v)
    return np.array(times), np.array(values)


FORWARD = ("1", "2", "3", "4")


def _check_shift_sequence(path: str, initial_gear: str, shifts: list):
    """Each shift changes the gear, by one forward gear at a time, from the gear the car is
    in then: the initial gear, or the previous shift's target (from N the first shift may
    start in any gear: the profiles engage it, as the seed's "immediate engagement of 1st")."""
    current, since = initial_gear, "the initial gear"
    for i, s in sorted(enumerate(shifts), key=lambda item: item[1].t):
        where = f"shifts[{i}]"
        if s.from_gear == s.to_gear:
            raise ConfigError(path, f"{where}.to", f"a shift from {s.from_gear} to {s.to_gear} changes nothing")
        if s.from_gear in FORWARD and s.to_gear in FORWARD and abs(int(s.to_gear) - int(s.from_gear)) != 1:
            raise ConfigError(path, f"{where}.to", f"{s.from_gear}-{s.to_gear} skips gears: the TCU shifts one gear "
                                                    "at a time (list each step)")
        if s.from_gear != current and current != "N":
            raise ConfigError(path, f"{where}.from", f"the car is in {current} then ({since}), not {s.from_gear}")
        current, since = s.to_gear, f"after {where}"


def load_scenario(name_or_path: str) -> Scenario:
    path = resolve(name_or_path)
    raw = load_yaml(path)
    if not isinstance(raw, Mapping):
        raise ConfigError(path, "", "expected a mapping at the top level")
    _mapping(path, "", raw, TOP_KEYS)
    name = raw.get("name", os.path.splitext(os.path.basename(path))[0])
    if not isinstance(name, str):
        raise ConfigError(path, "name", "expected a string")
    duration = _number(path, "duration", raw.get("duration"), 1e-3, 3600.0)

    model = _mapping(path, "model", raw.get("model"), {"friction", "shaft", "actuator"})
    variants = Variants(**model)        # keys checked above; the rest take Variants' defaults
    variants.check(path)

    init = _mapping(path, "initial", raw.get("initial"),
                    {"omega_engine", "throttle", "air_fuel", "vehicle_speed", "gear", "omega_turbine",
                     "prefilled", "actuators"})
    init_act = _mapping(path, "initial.actuators", init.get("actuators"), set(ELEMENTS))
    prefilled = init.get("prefilled", []) or []
    if not isinstance(prefilled, list) or any(e not in ELEMENTS for e in prefilled):
        raise ConfigError(path, "initial.prefilled", f"expected a list of elements from {', '.join(ELEMENTS)}")
    d = INITIAL_DEFAULTS
    gear = str(init.get("gear", d.gear))
    if gear not in GEAR_ELEMENTS:
        raise ConfigError(path, "initial.gear", f"expected one of {', '.join(GEAR_ELEMENTS)}, got {gear!r}")
    turbine = init.get("omega_turbine")
    initial = InitialConditions(
        omega_engine=_number(path, "initial.omega_engine", init.get("omega_engine", d.omega_engine), 0.0, 1000.0),
        throttle=_number(path, "initial.throttle", init.get("throttle", d.throttle), 0.0, 90.0),
        air_fuel=_number(path, "initial.air_fuel", init.get("air_fuel", d.air_fuel), 1.0, 30.0),
        vehicle_speed=_number(path, "initial.vehicle_speed", init.get("vehicle_speed", d.vehicle_speed), -20.0, 80.0),
        gear=gear,
        omega_turbine=None if turbine is None else _number(path, "initial.omega_turbine", turbine, -1000.0, 1000.0),
        prefilled=tuple(prefilled),
        actuator_states=tuple(_number(path, f"initial.actuators.{e}", init_act.get(e, 0.0), 0.0, 1e7)
                              for e in ELEMENTS),
    )

    drv = _mapping(path, "driver", raw.get("driver"), set(DRIVER_CHANNELS))
    driver = {c: _profile(path, f"driver.{c}", drv.get(c, DRIVER_DEFAULTS[c]), DRIVER_LIMITS[c])
              for c in DRIVER_CHANNELS}
    act = _mapping(path, "actuators", raw.get("actuators"), set(ELEMENTS))
    limits = ACTUATOR_LIMITS[variants.actuator]
    actuators = {e: _profile(path, f"actuators.{e}", act.get(e, 0.0), limits) for e in ELEMENTS}

    shifts = []
    raw_shifts = raw.get("shifts") or []
    if not isinstance(raw_shifts, list):
        raise ConfigError(path, "shifts", "expected a list")
    for i, s in enumerate(raw_shifts):
        where = f"shifts[{i}]"
        s = _mapping(path, where, s, {"t", "from", "to"})
        gears = []
        for key in ("from", "to"):
            g = str(s.get(key))
            if g not in GEAR_ELEMENTS:
                raise ConfigError(path, f"{where}.{key}", f"expected a gear ({', '.join(GEAR_ELEMENTS)})")
            gears.append(g)
        shifts.append(Shift(_number(path, f"{where}.t", s.get("t"), 0.0), gears[0], gears[1]))
    _check_shift_sequence(path, initial.gear, shifts)
    tcu_raw = _mapping(path, "tcu", raw.get("tcu"), {"controller", "schedule"})
    controller = tcu_raw.get("controller", "profile")
    if not isinstance(controller, str) or not CONTROLLER_NAME.match(controller):
        raise ConfigError(path, "tcu.controller", f"expected a controller name, got {controller!r}")
    schedule = tcu_raw.get("schedule", False)
    if not isinstance(schedule, bool):
        raise ConfigError(path, "tcu.schedule", f"expected true or false, got {schedule!r}")
    raw_faults = raw.get("faults") or []
    if not isinstance(raw_faults, list):
        raise ConfigError(path, "faults", "expected a list of faults")
    faults = tuple(parse_fault(f, path, f"faults[{i}]") for i, f in enumerate(raw_faults))
    description = raw.get("description", "")
    return Scenario(name=name, path=path, duration=duration, variants=variants, initial=initial,
                    driver=driver, actuators=actuators, description=str(description), shifts=shifts,
                    tcu=ScenarioControl(controller, schedule), faults=faults)
