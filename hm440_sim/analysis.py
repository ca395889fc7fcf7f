"""Shift phases read off a simulated trace, using the plant's ground truth (modes, torques).

For a shift from gear a to gear b (Table 4.1), the *oncoming* elements are b's
that a does not use and the *off-going* ones a's that b does not use:

* command: the scenario's shift time;
* torque phase: starts when an oncoming element first carries torque;
* inertia phase: starts when the off-going element lets go (its sprag over-runs
  or its band/clutch leaves capture), so the speed ratio starts to change;
* end: the oncoming element is captured (static) and stays so for ``hold_s``.

This is the truth-based reading used by the plant's tests and notes; the
metrics package detects shifts from measured signals only.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .friction import MODE_CAPTURED_STATIC
from .gearset import GEAR_ELEMENTS

TORQUE_THRESHOLD_NM = 1.0      # an element "carries torque" above this
HOLD_S = 0.05                  # the new ratio must hold this long to end the shift


class PhaseTimes:
    """Phase durations (s) of anything with ``t_command``, ``t_torque_start``,
    ``t_inertia_start`` and ``t_end``: this truth-based reading and the
    signal-based one of hm440_metrics.shifts."""

    @property
    def delay_s(self) -> float:
        """Command to the torque phase (the oncoming piston's fill)."""
        return self.t_torque_start - self.t_command

    @property
    def torque_phase_s(self) -> float:
        return self.t_inertia_start - self.t_torque_start

    @property
    def inertia_phase_s(self) -> float:
        return self.t_end - self.t_inertia_start


@dataclass(frozen=True)
class ShiftPhases(PhaseTimes):
    from_gear: str
    to_gear: str
    oncoming: str
    offgoing: str
    t_command: float
    t_torque_start: float
    t_inertia_start: float
    t_end: float

    @property
    def duration(self) -> float:
        return self.t_end - self.t_command


def shift_elements(from_gear: str, to_gear: str) -> tuple[str, str]:
    oncoming = [e for e in GEAR_ELEMENTS[to_gear] if e not in GEAR_ELEMENTS[from_gear]]
    offgoing = [e for e in GEAR_ELEMENTS[from_gear] if e not in GEAR_ELEMENTS[to_gear]]
    if len(oncoming) != 1 or len(offgoing) != 1:
        raise ValueError(f"{from_gear}-{to_gear} is not a single-element shift")
    return oncoming[0], offgoing[0]


def held_element(from_gear: str, to_gear: str) -> str:
    """The element both gears lock (B12 in 1-2 and 2-1, C2 in the others): it carries a reaction."""
    return next(e for e in GEAR_ELEMENTS[from_gear] if e in GEAR_ELEMENTS[to_gear])


def _first(t: np.ndarray, mask: np.ndarray, after: float) -> float:
    idx = np.where(mask & (t >= after))[0]
    return float(t[idx[0]]) if len(idx) else float("nan")


def shift_phases(result, shift, hold_s: float = HOLD_S) -> ShiftPhases:
    t = result.column("t")
    oncoming, offgoing = shift_elements(shift.from_gear, shift.to_gear)
    t_torque = _first(t, np.abs(result.column(f"torque_{oncoming}")) > TORQUE_THRESHOLD_NM, shift.t)
    t_inertia = _first(t, result.column(f"mode_{offgoing}") != MODE_CAPTURED_STATIC, t_torque)
    captured = result.column(f"mode_{oncoming}") == MODE_CAPTURED_STATIC
    step = float(np.median(np.diff(t)))
    window = max(1, int(round(hold_s / step)))
    # held[i]: captured over samples i .. i+window-1 (the shift ends where such a run starts)
    held = np.convolve(captured.astype(float), np.ones(window), mode="full")[window - 1:][:len(t)] == window
    t_end = _first(t, held, t_inertia if np.isfinite(t_inertia) else shift.t)
    return ShiftPhases(shift.from_gear, shift.to_gear, oncoming, offgoing, float(shift.t),
                       t_torque, t_inertia, t_end)
