"""``open``: calibrated open-loop pressure profiles per shift (``tcu.open_loop``), times
relative to the command, calibrated on the shift-xy scenarios."""
from __future__ import annotations

import math
from collections import namedtuple

import numpy as np

from hm440_sim.config import ConfigError, ParamTree
from hm440_sim.friction import ELEMENTS
from hm440_sim.jit import njit

from ..params import SHIFT_KEYS, line_pressure, profile, shift_pair, tcu_section
from ..interface import CompiledLaw, Measurements, ShiftLaw, ShiftLawFamily
from ..model import EIDX


class OpenLoopProfile(ShiftLaw):
    """Piecewise-linear pressures of one shift from the command until its last breakpoint;
    it commands its elements through lock-up (the profile ramps them itself). The compiled
    open_loop_pressures reads its family's packed profiles."""

    lockup_ramp = math.inf

    def __init__(self, family: "OpenLoopFamily", from_gear: str, to_gear: str):
        self.family = family
        self.from_gear, self.to_gear = from_gear, to_gear
        self.shift = family.shift_index[(from_gear, to_gear)]
        self.profiles = family.profiles[(from_gear, to_gear)][2]     # element -> (times s, pressures Pa)
        self.controlled = tuple(self.profiles)
        self.end = float(family.ends[self.shift])
        self._out = np.zeros(len(ELEMENTS))

    def pressures(self, tau: float, m: Measurements | None = None, w_out: float = 0.0,
                  progress: float = 0.0) -> dict:
        f = self.family
        open_loop_pressures(f.profile_t, f.profile_v, f.profile_n, self.shift, float(tau), self._out)
        return {e: float(self._out[EIDX[e]]) for e in self.controlled}


@njit
def open_loop_pressures(profile_t, profile_v, profile_n, shift, tau, out):
    """Each profiled element's pressure at ``tau`` s after the command into ``out`` (element
    order; the others NaN): linear between breakpoints, held outside them."""
    out[:] = math.nan
    for e in range(profile_n.shape[1]):
        n = profile_n[shift, e]
        if n > 0:
            out[e] = np.interp(tau, profile_t[shift, e, :n], profile_v[shift, e, :n])


# the compiled law's records (interface.CompiledLaw): the packed profiles, the shift in progress
OpenLoopTables = namedtuple("OpenLoopTables", "profile_t profile_v profile_n")
OpenLoopState = namedtuple("OpenLoopState", "shift")


@njit
def open_kernel_start(tables, state, shift, power_on):
    """CompiledLaw.start: the shift whose profiles run."""
    state.shift[0] = shift


@njit
def open_kernel_pressures(tables, state, tau, speeds, torques, w_out, progress, out):
    """CompiledLaw.pressures: open_loop_pressures of the shift in progress (no note)."""
    open_loop_pressures(tables.profile_t, tables.profile_v, tables.profile_n, state.shift[0], tau, out)
    return 0


def new_open_loop_state() -> OpenLoopState:
    return OpenLoopState(np.zeros(1, dtype=np.int64))


def load_open_loop(params: ParamTree) -> dict:
    """``tcu.open_loop``: {(from, to): (from, to, {element: (times, pressures)})} for the six shifts."""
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
    """The calibrated profiles of the six shifts, packed for the compiled law (``profile_t``,
    ``profile_v``: shifts x elements x breakpoints; ``profile_n``: breakpoints, 0 for an
    element the shift does not profile; ``ends``: each shift's last breakpoint, s)."""

    name = "open"

    def __init__(self, params: ParamTree, kinematics=None, dt: float = 0.0):
        self.profiles = load_open_loop(params)
        self.shift_index = {shift_pair(key): s for s, key in enumerate(SHIFT_KEYS)}
        width = max(len(t) for _, _, profs in self.profiles.values() for t, _ in profs.values())
        shape = (len(SHIFT_KEYS), len(ELEMENTS))
        self.profile_t, self.profile_v = np.zeros(shape + (width,)), np.zeros(shape + (width,))
        self.profile_n = np.zeros(shape, dtype=np.int64)
        self.ends = np.zeros(len(SHIFT_KEYS))
        for pair, (_, _, profs) in self.profiles.items():
            s = self.shift_index[pair]
            for e, (t, v) in profs.items():
                k = EIDX[e]
                self.profile_t[s, k, :len(t)], self.profile_v[s, k, :len(t)], self.profile_n[s, k] = t, v, len(t)
            self.ends[s] = max(float(t[-1]) for t, _ in profs.values())

    def covers(self, from_gear: str, to_gear: str) -> bool:
        return (from_gear, to_gear) in self.profiles

    def start(self, from_gear: str, to_gear: str, power_on: bool) -> OpenLoopProfile:
        return OpenLoopProfile(self, from_gear, to_gear)

    def compiled_law(self) -> CompiledLaw:
        return CompiledLaw(OpenLoopTables(self.profile_t, self.profile_v, self.profile_n), new_open_loop_state,
                           open_kernel_start, open_kernel_pressures)
