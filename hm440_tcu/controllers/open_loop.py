"""``open``: calibrated open-loop pressure profiles per shift (``tcu.open_loop``), times
relative to the command, calibrated on the shift-xy scenarios."""
from __future__ import annotations

import math

import numpy as np

from hm440_sim.config import ConfigError, ParamTree
from hm440_sim.friction import ELEMENTS

from ..params import SHIFT_KEYS, line_pressure, profile, shift_pair, tcu_section
from ..interface import Measurements, ShiftLaw, ShiftLawFamily


class OpenLoopProfile(ShiftLaw):
    """Piecewise-linear pressures of one shift from the command until its last breakpoint;
    it commands its elements through lock-up (the profile ramps them itself)."""

    lockup_ramp = math.inf

    def __init__(self, from_gear: str, to_gear: str, profiles: dict):
        self.from_gear, self.to_gear = from_gear, to_gear
        self.profiles = profiles                  # element -> (times s, pressures Pa)
        self.controlled = tuple(profiles)
        self.end = max(float(t[-1]) for t, _ in profiles.values())

    def pressures(self, tau: float, m: Measurements | None = None, w_out: float = 0.0,
                  progress: float = 0.0) -> dict:
        return {e: float(np.interp(tau, t, v)) for e, (t, v) in self.profiles.items()}


def load_open_loop(params: ParamTree) -> dict:
    """``tcu.open_loop``: {(from, to): OpenLoopProfile} for the six shifts."""
    sec = tcu_section(params).sub("open_loop")
    p_line = line_pressure(params)
    out = {}
    for key in SHIFT_KEYS:
        s = sec.sub(key)
        profs = {e: profile(s, e, p_line) for e in ELEMENTS if e in s.node}
        if not profs:
            raise ConfigError(s.path, s.prefix, "no profile")
        a, b = shift_pair(key)
        out[(a, b)] = (a, b, profs)
    return out


class OpenLoopFamily(ShiftLawFamily):
    name = "open"

    def __init__(self, params: ParamTree, kinematics=None, dt: float = 0.0):
        self.profiles = load_open_loop(params)

    def covers(self, from_gear: str, to_gear: str) -> bool:
        return (from_gear, to_gear) in self.profiles

    def start(self, from_gear: str, to_gear: str, power_on: bool) -> OpenLoopProfile:
        return OpenLoopProfile(*self.profiles[(from_gear, to_gear)])
