"""Shift detection from measured signals (pure numpy, SI units, no ROS).

A shift from gear a to gear b (Table 4.1) hands the torque from the *off-going*
element (used in a, not in b) to the *oncoming* one (used in b, not in a).
:func:`detect_shifts` finds its phases from what a TCU or a recorder has -- the
commanded gear, the member speeds and the vehicle acceleration -- with no plant
ground truth (``hm440_sim.analysis.shift_phases`` is the truth-based reading the
plant's own tests use; ``tests/test_shift_detection.py`` checks the two agree):

* ``t_command`` -- the commanded (target) gear changed;
* ``t_torque_start`` -- the torque phase starts: the acceleration leaves its
  pre-shift mean (seed 5.1: "the sharp drops in the output shaft torque and the
  vehicle acceleration indicate the beginning of torque phase"). Until then the
  oncoming element's piston fills (``delay_s``). If the acceleration does not
  move before the ratio does, the torque phase has zero length (a power-on
  downshift hands over at synchronism, when its inertia phase ends);
* ``t_inertia_start`` -- the off-going element lets go: its slip leaves zero
  ("the sprag is overrun"), or the speed ratio w_t / w_C2R1 leaves the old
  gear's (``t_ratio_change``), whichever comes first;
* ``t_end`` -- lock-up: the oncoming element's slip is within a band and the
  ratio at the new gear's, held for a hold time (the end of the shift
  duration, seed 2.4).

Every threshold is a parameter (``metrics.detection`` in the parameter file,
:class:`DetectionSettings`); the gear ratios and the members each element
connects come from the run's parameters (hm440_sim.kinematics).
"""
from __future__ import annotations

import functools
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from hm440_sim.analysis import PhaseTimes, shift_elements
from hm440_sim.config import ParamTree, recorded_params, settings_from_section
from hm440_sim.kinematics import Kinematics

__all__ = ["DetectionSettings", "Shift", "detect_shifts", "detect_from_speeds",
           "default_kinematics", "default_detection", "speed_ratio", "phases_in_order", "FORWARD_GEARS"]

FORWARD_GEARS = ("1", "2", "3", "4")
NAN = float("nan")
TIME_SLACK = 1e-9          # relative slack when comparing a run's length with a hold time


# --------------------------------------------------------------------------- parameters

@dataclass(frozen=True)
class DetectionSettings:
    """Thresholds of :func:`detect_shifts`; see ``metrics.detection`` in the parameter
    file for each one's unit and reason."""

    pre_window: float
    departure_hold: float
    accel_departure: float
    accel_noise_factor: float
    offgoing_slip: float
    ratio_leave_fraction: float
    oncoming_lock_slip: float
    ratio_arrive_fraction: float
    lock_hold: float
    min_output_speed: float

    @classmethod
    def from_params(cls, tree: ParamTree) -> "DetectionSettings":
        return settings_from_section(cls, tree.section("metrics").sub("detection"))


def forward_ratios(kinematics: Kinematics) -> dict:
    """w_t / w_C2R1 of each forward gear."""
    return {g: kinematics.ratio(g) for g in FORWARD_GEARS}


def handover_elements(from_gear: str, to_gear: str) -> tuple[str, str] | None:
    """(oncoming, off-going) of a single-element shift; None for any other
    (a skip shift such as 1-3 swaps two elements at once)."""
    try:
        return shift_elements(from_gear, to_gear)
    except ValueError:
        return None


@functools.lru_cache(maxsize=None)
def _defaults(path: str | None, overrides_json: str):
    tree = recorded_params(path, overrides_json)
    return DetectionSettings.from_params(tree), Kinematics.from_params(tree)


def default_detection(path: str | None = None, overrides_json: str = "") -> DetectionSettings:
    """Detection thresholds from the parameter file ('' or None: the package's) with the
    run's overrides (JSON, config.recorded_params)."""
    return _defaults(path or None, overrides_json or "")[0]


def default_kinematics(path: str | None = None, overrides_json: str = "") -> Kinematics:
    """The transmission's kinematics (gear ratios, element members), as default_detection."""
    return _defaults(path or None, overrides_json or "")[1]


def held_per_sample(t, t_changes, values) -> np.ndarray:
    """The value last set at or before each sample time ``t`` (zero-order hold) of a
    signal set to ``values[i]`` at sorted ``t_changes[i]``; "" before the first: the
    commanded gear of every sample from the TCU's gear messages."""
    t = np.asarray(t)
    held = np.array([""] * len(t), dtype=object)
    if len(t_changes):
        idx = np.searchsorted(np.asarray(t_changes), t, side="right") - 1
        known = idx >= 0
        held[known] = np.array(values, dtype=object)[idx[known]]
    return held


def speed_ratio(omega_turbine, omega_output, min_output_speed: float) -> np.ndarray:
    """w_t / w_C2R1, nan where |w_C2R1| < min_output_speed (standing still)."""
    wt = np.asarray(omega_turbine, dtype=float)
    wo = np.asarray(omega_output, dtype=float)
    moving = np.abs(wo) >= min_output_speed
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(moving, wt / np.where(moving, wo, 1.0), np.nan)


# --------------------------------------------------------------------------- result

@dataclass(frozen=True)
class Shift(PhaseTimes):
    """One commanded shift found by :func:`detect_shifts` (times in s).

    * ``status`` -- ``"complete"``, ``"no_inertia_phase"`` (nothing let go, the
      ratio never left the old one) or ``"not_locked"`` (never held the new one);
    * ``superseded`` -- another gear command came before this shift finished;
    * ``t_torque_start`` -- nan when no acceleration was given;
    * ``t_ratio_change`` -- the ratio left the old gear's (the start of the
      ratio change; equal to ``t_inertia_start`` or later, when the off-going
      element slipped before the ratio moved);
    * ``oncoming``/``offgoing`` -- the elements ('' for a skip shift).
    """

    from_gear: str
    to_gear: str
    t_command: float
    t_inertia_start: float
    t_end: float
    duration: float
    status: str = "complete"
    superseded: bool = False
    t_torque_start: float = NAN
    t_ratio_change: float = NAN
    oncoming: str = ""
    offgoing: str = ""

    @property
    def complete(self) -> bool:
        return bool(np.isfinite(self.t_end))

    @property
    def upshift(self) -> bool:
        try:
            return int(self.to_gear) > int(self.from_gear)
        except ValueError:
            return False



# --------------------------------------------------------------------------- helpers

def gear_key(g) -> str | None:
    """'2', 2, 2.0, np.int64(2) -> '2'; nan/None/'' -> None; other strings kept."""
    if g is None:
        return None
    if isinstance(g, (bytes, np.bytes_)):
        g = g.decode()
    if isinstance(g, str):
        s = g.strip()
        if not s:
            return None
        try:
            g = float(s)
        except ValueError:
            return s
    try:
        f = float(g)
    except (TypeError, ValueError):
        return str(g)
    if not np.isfinite(f):
        return None
    if f == round(f):
        return str(int(round(f)))
    return str(f)


def _gear_events(gear_cmd) -> tuple[list[int], list[str | None]]:
    """Indices where the commanded gear changes and the gear at each (index 0 included)."""
    values = np.asarray(gear_cmd, dtype=object).ravel()
    # equal neighbours have equal keys: only where a value changes can its key (NaN != NaN
    # only adds candidates the loop merges)
    moved = values[1:] != values[:-1]
    if isinstance(moved, np.ndarray) and moved.dtype == bool:
        candidates = np.r_[0, np.flatnonzero(moved) + 1].astype(int).tolist() if values.size else []
    else:
        candidates = range(values.size)
    keys_at = [(i, gear_key(values[i])) for i in candidates]
    idx, keys = [], []
    for i, k in keys_at:
        if not keys or k != keys[-1]:
            idx.append(i)
            keys.append(k)
    return idx, keys


def _first_held_run(t: np.ndarray, mask: np.ndarray, i0: int, i_limit: int, hold: float) -> int | None:
    """First index i, i0 <= i < i_limit, that starts a run of True in ``mask``
    lasting at least ``hold`` seconds (t[last] - t[i] >= hold; the run may
    extend past i_limit).  None if there is none."""
    idx = np.flatnonzero(mask[i0:])
    if idx.size == 0:
        return None
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts = idx[np.r_[0, breaks + 1]] + i0
    ends = idx[np.r_[breaks, idx.size - 1]] + i0
    ok = (starts < i_limit) & (t[ends] - t[starts] >= hold - TIME_SLACK * max(1.0, abs(hold)))
    hit = np.flatnonzero(ok)
    return int(starts[hit[0]]) if hit.size else None


def _first_departure(t, mask, i0, i_limit, hold) -> int | None:
    """Like :func:`_first_held_run`, but the run must begin after a sample where
    ``mask`` was False (a signal already departed at the command does not count
    until it has come back)."""
    calm = np.flatnonzero(~mask[i0:i_limit])
    if calm.size == 0:
        return None
    return _first_held_run(t, mask, i0 + int(calm[0]), i_limit, hold)


def _torque_phase_start(t, accel, i_cmd, i_stop, s: DetectionSettings) -> int | None:
    pre = (t >= t[i_cmd] - s.pre_window) & (t <= t[i_cmd]) & np.isfinite(accel)
    if not pre.any():
        return None
    level = float(np.mean(accel[pre]))
    threshold = max(s.accel_departure, s.accel_noise_factor * float(np.std(accel[pre])))
    with np.errstate(invalid="ignore"):
        departed = np.abs(accel - level) > threshold
    return _first_held_run(t, departed, i_cmd, i_stop, s.departure_hold)


# --------------------------------------------------------------------------- detection

def detect_shifts(t, gear_cmd, ratio, ratios: Mapping | None = None, *,
                  slips: Mapping[str, np.ndarray] | None = None, accel=None,
                  settings: DetectionSettings | None = None,
                  kinematics: Kinematics | None = None) -> list[Shift]:
    """Find every commanded shift and its phases.

    Parameters
    ----------
    t : sample times (s), increasing.
    gear_cmd : commanded/target gear at each sample (the TCU's gear topic held
        between messages); ints, floats or strings; nan/None/'' = no command yet.
        Gears without a ratio (N, P, R) delimit shifts but are not shifts.
    ratio : measured w_t / w_C2R1 (nan where undefined, e.g. standing still).
    ratios : gear -> ratio; default the kinematics' (derived from the gear set).
    slips : element -> measured slip (rad/s), e.g. ``kinematics.slips(speeds)``.
        Without them the inertia phase and lock-up are read off the ratio alone.
    accel : vehicle acceleration (m/s^2); without it ``t_torque_start`` is nan.
    settings, kinematics : default from the parameter file.

    A shift's search ends at the next command; a shift not finished by then
    (or by the end of the record) is reported incomplete (``t_end`` nan).
    Returns the shifts in command order.
    """
    s = settings or default_detection()
    kinematics = kinematics or default_kinematics()
    t = np.asarray(t, dtype=float).ravel()
    r = np.asarray(ratio, dtype=float).ravel()
    if r.shape != t.shape:
        raise ValueError(f"t and ratio differ in length ({t.size} vs {r.size})")
    if np.asarray(gear_cmd, dtype=object).size != t.size:
        raise ValueError("t and gear_cmd differ in length")
    a = None if accel is None else np.asarray(accel, dtype=float).ravel()
    if a is not None and a.shape != t.shape:
        raise ValueError("t and accel differ in length")
    slips = {k: np.asarray(v, dtype=float).ravel() for k, v in (slips or {}).items()}
    for k, v in slips.items():
        if v.shape != t.shape:
            raise ValueError(f"t and the slip of {k} differ in length")
    table = {gear_key(k): float(v) for k, v in (forward_ratios(kinematics) if ratios is None else ratios).items()}
    r = np.where(np.isfinite(r), r, np.nan)
    idx, keys = _gear_events(gear_cmd)
    n = t.size
    shifts: list[Shift] = []
    with np.errstate(invalid="ignore"):
        for k in range(1, len(idx)):
            g_old, g_new = keys[k - 1], keys[k]
            if g_old not in table or g_new not in table:
                continue
            i_cmd = idx[k]
            i_next = idx[k + 1] if k + 1 < len(idx) else n
            r_old, r_new = table[g_old], table[g_new]
            towards = 1.0 if r_old > r_new else -1.0
            elements = handover_elements(g_old, g_new)
            oncoming, offgoing = elements or ("", "")
            # inertia phase: the off-going element slips, or the ratio moves, whichever first
            i_ratio = _first_held_run(t, towards * (r_old - r) > s.ratio_leave_fraction * abs(r_old),
                                      i_cmd, i_next, s.departure_hold)
            candidates = [i_ratio]
            if offgoing in slips:
                candidates.append(_first_departure(t, np.abs(slips[offgoing]) > s.offgoing_slip,
                                                   i_cmd, i_next, s.departure_hold))
            found = [i for i in candidates if i is not None]
            i_in = min(found) if found else None
            # torque phase: the acceleration leaves its pre-shift level before that
            t_torque = NAN
            if a is not None:
                i_stop = i_in + 1 if i_in is not None else i_next
                i_tq = _torque_phase_start(t, a, i_cmd, i_stop, s)
                if i_tq is not None:
                    t_torque = float(t[i_tq])
                elif i_in is not None:
                    t_torque = float(t[i_in])     # nothing moved before the ratio did
            common = dict(superseded=i_next < n, t_torque_start=t_torque, oncoming=oncoming, offgoing=offgoing,
                          t_ratio_change=NAN if i_ratio is None else float(t[i_ratio]))
            t_cmd = float(t[i_cmd])
            if i_in is None:
                shifts.append(Shift(g_old, g_new, t_cmd, NAN, NAN, NAN, status="no_inertia_phase", **common))
                continue
            locked = np.abs(r - r_new) <= s.ratio_arrive_fraction * abs(r_new)
            if oncoming in slips:
                locked &= np.abs(slips[oncoming]) <= s.oncoming_lock_slip
            i_end = _first_held_run(t, locked, i_in, i_next, s.lock_hold)
            if i_end is None:
                shifts.append(Shift(g_old, g_new, t_cmd, float(t[i_in]), NAN, NAN, status="not_locked",
                                    **common))
                continue
            t_end = float(t[i_end])
            common["superseded"] = False
            shifts.append(Shift(g_old, g_new, t_cmd, float(t[i_in]), t_end, t_end - t_cmd, **common))
    return shifts


def detect_from_speeds(t, gear_cmd, speeds: Mapping[str, np.ndarray], accel=None, *,
                       settings: DetectionSettings | None = None,
                       kinematics: Kinematics | None = None) -> list[Shift]:
    """:func:`detect_shifts` on member speeds (rad/s, keyed ``turbine``, ``sun1``,
    ``carrier1_ring2``, ``sun2``, ``carrier2_ring1``): the ratio and every
    element's slip are computed from them."""
    s = settings or default_detection()
    kinematics = kinematics or default_kinematics()
    ratio = speed_ratio(speeds["turbine"], speeds["carrier2_ring1"], s.min_output_speed)
    return detect_shifts(t, gear_cmd, ratio, slips=kinematics.slips(speeds), accel=accel,
                         settings=s, kinematics=kinematics)


def phases_in_order(shift: Shift) -> bool:
    """command <= torque-phase start <= inertia-phase start < end."""
    return bool(shift.t_command <= shift.t_torque_start <= shift.t_inertia_start < shift.t_end)
