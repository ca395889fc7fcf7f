"""Fault injection for studies and tests: sensors, valves, elements and the command link.

A fault list comes from a scenario (``faults:``) or the command line (``--fault
KIND:key=value,...``), the same text either way. What each kind does:

| kind | keys | effect |
|---|---|---|
| sensor_noise | signal, sigma (rad/s), [seed] | Gaussian noise on one measured speed |
| sensor_stuck | signal, t, duration | the measured speed holds the value it had at t |
| sensor_dropout | signal, t, duration | the measured speed reads NaN (an invalid sample) |
| valve_stuck | element, t, duration | the element's actuator holds the command it had at t |
| valve_leak | element, fraction | the element gets (1 - fraction) of its command |
| pressure_offset | element, offset (the actuator's unit) | added to the element's command |
| wear | element, mu_scale | the element's friction coefficient scaled (the plant's truth) |
| command_delay | delay (s) | the plant applies each command this much later |
| command_loss | probability, [seed] | a new command is lost with this probability (the last one holds) |
| command_outage | t, duration | every command in [t, t + duration) is lost: the TCU falls silent |

t and duration are in s (duration inf: to the end). Without a command through the link for
``link.command_timeout`` (the truth's parameter file) of simulated time, the link's
fail-safe releases every element until a command comes through again: a TCU failure
studied as a fault, the same in the stack (either mode) and the ROS-free loop. Sensors are what the TCU and the observer
measure (the plant's truth stays exact); valves and the link are on the plant's side. Noise
and loss draw from a generator seeded by the fault's seed, one draw per control step, so
a run is the same in one process or four.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from .config import ConfigError
from .friction import ELEMENTS
from .topics import SPEED_NAMES

SIGNAL_KINDS = ("sensor_noise", "sensor_stuck", "sensor_dropout")
ELEMENT_KINDS = ("valve_stuck", "valve_leak", "pressure_offset", "wear")
LINK_KINDS = ("command_delay", "command_loss", "command_outage")
KINDS = SIGNAL_KINDS + ELEMENT_KINDS + LINK_KINDS
KEYS = {
    "sensor_noise": {"signal", "sigma", "seed"},
    "sensor_stuck": {"signal", "t", "duration"},
    "sensor_dropout": {"signal", "t", "duration"},
    "valve_stuck": {"element", "t", "duration"},
    "valve_leak": {"element", "fraction"},
    "pressure_offset": {"element", "offset"},
    "wear": {"element", "mu_scale"},
    "command_delay": {"delay"},
    "command_loss": {"probability", "seed"},
    "command_outage": {"t", "duration"},
}
BOUNDS = {"sigma": (0.0, 1e3), "t": (0.0, 1e6), "duration": (0.0, math.inf), "fraction": (0.0, 1.0),
          "offset": (-1e7, 1e7), "mu_scale": (0.0, 10.0), "delay": (0.0, 10.0), "probability": (0.0, 1.0),
          "seed": (0, 2 ** 32 - 1)}
DEFAULTS = {"t": 0.0, "duration": math.inf, "seed": 0}


@dataclass(frozen=True)
class Fault:
    kind: str
    signal: str = ""
    element: str = ""
    values: dict = field(default_factory=dict)

    def active(self, t: float) -> bool:
        start = self.values.get("t", 0.0)
        return start - 1e-12 <= t < start + self.values.get("duration", math.inf) - 1e-12

    def __getitem__(self, key):
        return self.values[key]


def parse_fault(raw, where: str, field_name: str) -> Fault:
    """One fault from a mapping (a scenario's) or ``KIND:key=value,...`` (the command line)."""
    if isinstance(raw, str):
        kind, _, rest = raw.partition(":")
        pairs = [p for p in rest.split(",") if p]
        raw = {"kind": kind}
        for pair in pairs:
            key, sep, value = pair.partition("=")
            if not sep:
                raise ConfigError(where, field_name, f"expected KIND:key=value,..., got {pair!r}")
            raw[key.strip()] = value.strip()
    if not isinstance(raw, dict):
        raise ConfigError(where, field_name, "expected a mapping with a kind")
    kind = raw.get("kind")
    if kind not in KINDS:
        raise ConfigError(where, f"{field_name}.kind", f"expected one of {', '.join(KINDS)}, got {kind!r}")
    allowed = KEYS[kind] | {"kind"}
    for key in raw:
        if key not in allowed:
            raise ConfigError(where, f"{field_name}.{key}", f"not a key of {kind} ({', '.join(sorted(allowed))})")
    signal = element = ""
    if "signal" in KEYS[kind]:
        signal = str(raw.get("signal", ""))
        if signal not in SPEED_NAMES:
            raise ConfigError(where, f"{field_name}.signal", f"expected one of {', '.join(SPEED_NAMES)}")
    if "element" in KEYS[kind]:
        element = str(raw.get("element", ""))
        if element not in ELEMENTS:
            raise ConfigError(where, f"{field_name}.element", f"expected one of {', '.join(ELEMENTS)}")
    values = {}
    for key in sorted(KEYS[kind] - {"signal", "element"}):
        value = raw.get(key, DEFAULTS.get(key))
        if value is None:
            raise ConfigError(where, f"{field_name}.{key}", f"{kind} needs {key}")
        try:
            number = float(value)
        except (TypeError, ValueError):
            raise ConfigError(where, f"{field_name}.{key}", f"expected a number, got {value!r}") from None
        lo, hi = BOUNDS[key]
        if isinstance(value, bool) or math.isnan(number) or not lo <= number <= hi:
            raise ConfigError(where, f"{field_name}.{key}", f"{value!r} is outside [{lo}, {hi}]")
        values[key] = int(number) if key == "seed" else number
    return Fault(kind, signal, element, values)


def wear_scale(faults) -> np.ndarray:
    """The friction coefficient's scale per element from the wear faults (ELEMENTS order; 1:
    as built): the plant's truth (powertrain.Powertrain's ``wear``)."""
    scale = np.ones(len(ELEMENTS))
    for f in faults:
        if f.kind == "wear":
            scale[ELEMENTS.index(f.element)] *= f["mu_scale"]
    return scale


class Faults:
    """The faults of one run; ``control_period`` is the plant's control step (s);
    ``command_timeout`` (s) and ``released`` (the command that releases an element,
    scenario.ACTUATOR_RELEASED) make the link's fail-safe."""

    def __init__(self, faults=(), control_period: float = 1e-3, initial_command=None,
                 command_timeout: float = math.inf, released: float = 0.0):
        self.faults = tuple(faults)
        self.period = float(control_period)
        # each fault its own stream (seed and position in the list): two noise faults left
        # at the default seed are not the same noise
        self.rngs = {i: np.random.default_rng([f["seed"], i]) for i, f in enumerate(self.faults)
                     if "seed" in f.values}
        self.stuck_speeds: dict[int, float] = {}
        self.stuck_commands: dict[int, float] = {}
        delay = max([f["delay"] for f in self.faults if f.kind == "command_delay"] or [0.0])
        self.delay_steps = int(round(delay / self.period))
        initial = np.zeros(len(ELEMENTS)) if initial_command is None else np.asarray(initial_command, dtype=float)
        self.line = deque([initial.copy()] * self.delay_steps)
        self.delivered = initial.copy()
        self.lost = 0
        self.timeout_steps = math.inf if math.isinf(command_timeout) else int(round(command_timeout / self.period))
        self.released = np.full(len(ELEMENTS), float(released))
        self.silent_steps = 0                 # control steps since a command last came through
        self.failsafe = False                 # the link's fail-safe holds every element released
        self.failsafe_entries = 0

    def __bool__(self) -> bool:
        return bool(self.faults)

    def measured(self, t: float, speeds) -> np.ndarray:
        """What the faulty speed sensors read of ``speeds`` (SPEED_NAMES order) at ``t``
        (``speeds`` itself when there are no faults)."""
        if not self.faults:
            return speeds
        out = np.array(speeds, dtype=float)
        for i, f in enumerate(self.faults):
            if f.kind not in SIGNAL_KINDS:
                continue
            j = SPEED_NAMES.index(f.signal)
            if f.kind == "sensor_noise":
                out[j] += self.rngs[i].normal(0.0, f["sigma"])
            elif f.active(t):
                if f.kind == "sensor_stuck":
                    out[j] = self.stuck_speeds.setdefault(i, out[j])
                else:
                    out[j] = math.nan
        return out

    def actuated(self, t: float, command) -> np.ndarray:
        """The command each actuator gets at ``t`` from the one delivered: valve faults."""
        out = np.array(command, dtype=float)
        for i, f in enumerate(self.faults):
            if f.kind not in ("valve_stuck", "valve_leak", "pressure_offset"):
                continue
            k = ELEMENTS.index(f.element)
            if f.kind == "valve_leak":
                out[k] *= 1.0 - f["fraction"]
            elif f.kind == "pressure_offset":
                out[k] += f["offset"]
            elif f.active(t):
                out[k] = self.stuck_commands.setdefault(i, out[k])
        return out

    def deliver(self, t: float, command) -> np.ndarray:
        """The command the plant holds over the step from ``t``, given the one just answered:
        the link's delay and losses, and its fail-safe (call once per control step)."""
        new = np.array(command, dtype=float)
        for i, f in enumerate(self.faults):
            lost = (f.kind == "command_loss" and self.rngs[i].random() < f["probability"]) or \
                (f.kind == "command_outage" and f.active(t))
            if lost:
                new = None
                self.lost += 1
                break
        if self.delay_steps:
            self.line.append(new)
            new = self.line.popleft()
        if new is not None:
            self.delivered = new
            self.silent_steps = 0
            self.failsafe = False
        else:
            self.silent_steps += 1
            if self.silent_steps >= self.timeout_steps and not self.failsafe:
                self.failsafe = True
                self.failsafe_entries += 1
        return (self.released if self.failsafe else self.delivered).copy()

    def applied(self, t: float, command) -> np.ndarray:
        """deliver, then actuated: what the plant applies over the step from ``t``
        (``command`` itself when there are no faults)."""
        if not self.faults:
            return command
        return self.actuated(t, self.deliver(t, command))
