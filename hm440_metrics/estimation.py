"""How well a torque estimator tracks the plant's element torques over a shift.

Per element, over a window [start, end] of the time axis: the RMS and the peak of the
error (estimate - truth), each as a percentage of the element's peak |true torque| in
the window. An element that carries nothing in the window (peak below ``min_peak``)
is not scored (nan). Estimates and truth must share the time axis: the caller aligns
them (hm440 closed loop: the estimate at control_t[k] is of the state at the start of
step k, the trace row k - 1; ``aligned_closed_loop`` does that).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hm440_sim.friction import ELEMENTS

MIN_PEAK = 1.0e-6       # N*m: below it an element carries nothing and its error is not a percentage


@dataclass(frozen=True)
class ElementScore:
    element: str
    peak_true: float        # N*m, peak |true torque| in the window
    rms_error: float        # N*m
    peak_error: float       # N*m, largest |error|
    rms_percent: float      # rms_error / peak_true * 100 (nan if the element carries nothing)
    peak_percent: float     # peak_error / peak_true * 100

    def as_dict(self) -> dict:
        return dict(vars(self))


def score_window(t: np.ndarray, true: np.ndarray, estimate: np.ndarray, start: float, end: float,
                 elements=ELEMENTS, min_peak: float = MIN_PEAK) -> dict:
    """{element: ElementScore} over start <= t <= end; true and estimate are rows x elements."""
    t = np.asarray(t, dtype=float)
    true = np.asarray(true, dtype=float)
    estimate = np.asarray(estimate, dtype=float)
    if true.shape != estimate.shape or true.ndim != 2 or true.shape[0] != t.shape[0]:
        raise ValueError(f"times {t.shape}, truth {true.shape} and estimates {estimate.shape} do not match")
    if true.shape[1] != len(elements):
        raise ValueError(f"{true.shape[1]} columns for {len(elements)} elements")
    window = (t >= start) & (t <= end)
    if not np.any(window):
        raise ValueError(f"no samples in the window [{start}, {end}]")
    out = {}
    for k, name in enumerate(elements):
        tr = true[window, k]
        err = estimate[window, k] - tr
        peak = float(np.max(np.abs(tr)))
        rms = float(math.sqrt(np.mean(err * err)))
        worst = float(np.max(np.abs(err)))
        scale = 100.0 / peak if peak > min_peak else math.nan
        out[name] = ElementScore(name, peak, rms, worst, rms * scale, worst * scale)
    return out


def aligned_closed_loop(result) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, true torques, estimates) of a ROS-free closed-loop result on one time axis: the
    estimate made at control_t[k] belongs to the trace row whose time is control_t[k]
    (the state at the start of step k). Rows without an estimate are left out."""
    if result.estimates is None:
        raise ValueError("the run had no estimator")
    t_row = result.column("t")
    true = np.column_stack([result.column(f"torque_{e}") for e in ELEMENTS])
    index = {round(v * 1e9): i for i, v in enumerate(t_row)}
    rows, steps = [], []
    for k, tk in enumerate(result.control_t):
        i = index.get(round(tk * 1e9))
        if i is not None:
            rows.append(i)
            steps.append(k)
    rows, steps = np.array(rows, dtype=int), np.array(steps, dtype=int)
    return t_row[rows], true[rows], np.asarray(result.estimates)[steps]


OPEN_WINDOW = 0.8       # s: an unfinished shift's window (the longest nominal PID shift, 1-2, takes 0.75 s)


def _finite(v) -> bool:
    return v is not None and math.isfinite(v)


def shift_window(shift, margin: float | None = None, open_window: float = OPEN_WINDOW) -> tuple[float, float]:
    """A shift's scoring window: from its command to its completion, or to lock-up plus
    ``margin`` seconds if a margin is given; a shift that never locked up (a flare, a
    tie-up) is scored over ``open_window`` seconds from its command."""
    start = float(shift.t_command)
    if margin is not None and _finite(shift.t_lockup):
        return start, float(shift.t_lockup + margin)
    if margin is None and _finite(shift.t_complete):
        return start, float(shift.t_complete)
    return start, start + open_window


def score_shift(result, shift=None, margin: float | None = None, open_window: float = OPEN_WINDOW) -> dict:
    """Scores of a closed-loop result's estimates over a shift (default its first)."""
    shift = shift if shift is not None else result.shifts[0]
    t, true, est = aligned_closed_loop(result)
    return score_window(t, true, est, *shift_window(shift, margin, open_window))
