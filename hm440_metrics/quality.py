"""Shift-quality metrics from recorded signals (pure numpy, SI units, no ROS).

Definitions follow the seed dissertation, section 2.4 ("Description of Shift
Quality") and the way section 6.1 reports results (Tables 6.2-6.4):

* shift duration -- command to end of shift (seed 2.4, "Shift Duration");
* overshoot and oscillation ("frequency (cycle/shift duration)") of the
  output torque, the acceleration and the jerk (Tables 6.2-6.4);
* Maximum Average Power, eq. (2.1)::

      MAP = max( 10 * integral_{t_o - 0.1}^{t_o} [a - a_mean]^2 dt ),  0 < t_o <= T

* Vibration Dose Value, eq. (2.2)::

      VDV = ( integral_{T_s}^{T_f} a(t)^4 dt )^(1/4)

* the acceleration dip of the torque phase (seed 5.1: "the drop in the output
  torque should be around the neighborhood of the output torque when the
  shift is completed at the next gear").

Shifts and their phases are found from measured signals by
:mod:`hm440_metrics.shifts` (re-exported here); the windows below come from
``metrics.scoring`` in the parameter file.

Units: time s, acceleration m/s^2, jerk m/s^3, torque N*m; VDV m/s^1.75;
MAP (as the seed defines it, without a mass) m^2/s^4.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Mapping

import numpy as np

from hm440_sim.config import ParamTree, recorded_params, settings_from_section

from .shifts import Shift, default_detection, detect_shifts

__all__ = [
    "ScoringSettings",
    "default_scoring",
    "Shift",
    "detect_shifts",
    "vdv",
    "map_metric",
    "jerk",
    "peak_jerk",
    "settled_value",
    "overshoot_pct",
    "oscillation_count",
    "torque_phase_dip",
    "unanswered_pct",
    "shift_quality",
    "SHIFT_QUALITY_KEYS",
    "json_ready",
]


@dataclass(frozen=True)
class ScoringSettings:
    """Windows of :func:`shift_quality`; ``metrics.scoring`` in the parameter file
    gives each one's unit and reason."""

    map_window: float
    settle: float
    settle_window: float
    oscillation_hysteresis: float
    tcu_missed_warn_pct: float

    @classmethod
    def from_params(cls, tree: ParamTree) -> "ScoringSettings":
        return settings_from_section(cls, tree.section("metrics").sub("scoring"))

    def keywords(self) -> dict:
        """These windows as :func:`shift_quality`'s keyword arguments."""
        return {"settle": self.settle, "settle_window": self.settle_window, "map_window": self.map_window,
                "hysteresis": self.oscillation_hysteresis}


@functools.lru_cache(maxsize=None)
def _scoring(path: str | None, overrides_json: str) -> ScoringSettings:
    return ScoringSettings.from_params(recorded_params(path, overrides_json))


def default_scoring(path: str | None = None, overrides_json: str = "") -> ScoringSettings:
    """Scoring windows from the parameter file ('' or None: the package's) with the
    run's overrides (JSON, config.recorded_params)."""
    return _scoring(path or None, overrides_json or "")


_DEFAULT = default_scoring()
MAP_WINDOW_S = _DEFAULT.map_window              # eq. 2.1 integration window (t_o - 0.1 .. t_o)
SETTLE_S = _DEFAULT.settle                      # analysis window runs to t_end + SETTLE_S
SETTLE_WINDOW_S = _DEFAULT.settle_window        # settled value = mean over the last SETTLE_WINDOW_S
HYSTERESIS = _DEFAULT.oscillation_hysteresis    # oscillation dead band, fraction of the largest deviation


def unanswered_pct(state_t, answered, t_start: float, t_end: float) -> float:
    """Percentage of the states in [t_start, t_end] (their times ``state_t``) that the TCU
    did not answer (``answered`` False); nan if none lies there."""
    state_t = np.asarray(state_t, dtype=float)
    window = (state_t >= t_start) & (state_t <= t_end)
    n = int(np.count_nonzero(window))
    return float("nan") if n == 0 else 100.0 * float(np.count_nonzero(~np.asarray(answered, bool)[window])) / n


# --------------------------------------------------------------------------- helpers

def _as_arrays(t, x) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float).ravel()
    x = np.asarray(x, dtype=float).ravel()
    if t.shape != x.shape:
        raise ValueError(f"t and signal differ in length ({t.size} vs {x.size})")
    return t, x


def _trapz(y: np.ndarray, t: np.ndarray) -> float:
    if t.size < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t)))


def _cumtrapz(y: np.ndarray, t: np.ndarray) -> np.ndarray:
    out = np.zeros_like(y, dtype=float)
    if t.size >= 2:
        out[1:] = np.cumsum(0.5 * (y[1:] + y[:-1]) * np.diff(t))
    return out


def _window_mean(tw: np.ndarray, xw: np.ndarray) -> float | None:
    """Time-average (trapezoidal) of samples xw at times tw; None if they span no time."""
    if tw.size >= 2 and tw[-1] > tw[0]:
        return _trapz(xw, tw) / (tw[-1] - tw[0])
    return None


def _select(t: np.ndarray, x: np.ndarray, t_start: float | None, t_end: float | None):
    """Samples with t_start <= t <= t_end (None = open end)."""
    m = np.ones(t.shape, dtype=bool)
    if t_start is not None and np.isfinite(t_start):
        m &= t >= t_start
    if t_end is not None and np.isfinite(t_end):
        m &= t <= t_end
    return t[m], x[m]


# --------------------------------------------------------------------------- eq. 2.2

def vdv(t, accel, t_start: float | None = None, t_end: float | None = None) -> float:
    """Vibration Dose Value, seed eq. (2.2): ``VDV = (integral a(t)^4 dt)^(1/4)``.

    Unweighted: ``accel`` is used as given (the seed says the signal should be
    "properly filtered"; pass an ISO 2631-1 W_d-weighted signal to get the
    weighted VDV).  The integral runs over [t_start, t_end] (default: the whole
    record) with the trapezoidal rule, so non-uniform sampling is fine.

    Returns m/s^1.75 for accel in m/s^2; nan (not measured) if fewer than two samples,
    or if time does not increase or a sample is not finite (a mixed or damaged record).
    """
    t, a = _as_arrays(t, accel)
    t, a = _select(t, a, t_start, t_end)
    if t.size < 2 or not (np.all(np.diff(t) > 0.0) and np.all(np.isfinite(a))):
        return float("nan")
    with np.errstate(over="ignore"):
        dose = _trapz(a ** 4, t)
    return float(dose ** 0.25) if math.isfinite(dose) else float("nan")


# --------------------------------------------------------------------------- eq. 2.1

def map_metric(t, accel, mass: float | None = None, *, window: float = MAP_WINDOW_S,
               gain: float | None = None, t_start: float | None = None,
               t_end: float | None = None, a_mean: float | None = None,
               partial_windows: bool = True) -> float:
    """Maximum Average Power, seed eq. (2.1), exactly as written there::

        MAP = max( 10 * integral_{t_o-0.1}^{t_o} [a - a_mean]^2 dt ),   0 < t_o <= T

    "a is acceleration, a_mean is the mean acceleration during shift event,
    t_o is time of observation and T is shift duration."

    Implementation (``tau = t - t_start`` is time since the start of the shift
    window, ``T = t_end - t_start``):

    * ``a_mean`` = time average of ``accel`` over [t_start, t_end]
      (trapezoidal), unless given;
    * ``F(tau)`` = cumulative trapezoidal integral of ``(a - a_mean)^2``;
    * for every sample ``0 < tau_o <= T``: ``W(tau_o) = F(tau_o) - F(max(tau_o - window, 0))``
      (F interpolated linearly at ``tau_o - window``);
    * ``MAP = gain * max W``, with ``gain = 1/window`` by default (= 10 for the
      seed's 0.1 s window), so MAP is the largest 0.1 s running mean of the
      squared deviation of acceleration from its shift mean.

    Interpretations I had to make (the seed gives only the formula):

    * The integrand is the *acceleration* deviation (not jerk, not power), as
      eq. 2.1 writes it; there is no mass in eq. 2.1.  Its units are then
      m^2/s^4, which is consistent with the seed's reported magnitudes
      (0.2419 for the open-loop 1-2 upshift = an rms deviation of ~0.5 m/s^2
      over 0.1 s; with a ~1500 kg vehicle mass multiplied in it would be ~360).
      ``mass`` is therefore optional: ``None`` (default) gives the seed's
      number; a float multiplies the result by it (kg*m^2/s^4 = W/s) for
      readers who want a mass-scaled "power".
    * "10" is taken as the reciprocal of the 0.1 s window (turning the
      integral into a running mean); if you change ``window`` the gain follows
      unless ``gain`` is given explicitly.
    * For ``t_o < 0.1 s`` the window would start before the shift; the
      integrand is taken as zero there (window truncated at the shift start,
      gain unchanged) so that all ``0 < t_o <= T`` are admitted as written.
      ``partial_windows=False`` admits only full windows (``t_o >= window``).
    * "mean acceleration during shift event" is the mean over the same window
      the MAP is taken over ([t_start, t_end]).

    Returns nan if fewer than two samples lie in the window.
    """
    t, a = _as_arrays(t, accel)
    t, a = _select(t, a, t_start, t_end)
    if t.size < 2:
        return float("nan")
    if window <= 0:
        raise ValueError("window must be > 0")
    tau = t - t[0]
    T = tau[-1]
    if T <= 0:
        return float("nan")
    if a_mean is None:
        a_mean = _trapz(a, tau) / T
    g = (a - a_mean) ** 2
    F = _cumtrapz(g, tau)
    obs = tau > 0
    if not partial_windows and T >= window:
        obs &= tau >= window - 1e-12 * max(1.0, window)
    tau_o = tau[obs]
    lower = np.interp(np.maximum(tau_o - window, 0.0), tau, F)
    W = F[obs] - lower
    k = (1.0 / window) if gain is None else float(gain)
    result = k * float(np.max(W))
    if mass is not None:
        result *= float(mass)
    return result


# --------------------------------------------------------------------------- jerk

def jerk(t, accel) -> np.ndarray:
    """Jerk da/dt (m/s^3) by central differences (``np.gradient``, second order
    in the interior, one-sided at the ends; non-uniform ``t`` allowed).

    The seed (2.4, "Derivative of Acceleration (jerk)") uses jerk overshoot and
    oscillation as a shift-quality measure.  No filtering is done here: on
    noisy measured acceleration, filter first.
    """
    t, a = _as_arrays(t, accel)
    if t.size < 2:
        return np.full(t.shape, np.nan)
    return np.gradient(a, t)


def peak_jerk(t, accel, t_start: float | None = None, t_end: float | None = None) -> float:
    """Largest |jerk| (m/s^3) over [t_start, t_end].

    Jerk is differentiated over the whole record and then windowed, so the
    window edges get central, not one-sided, differences.
    """
    t, a = _as_arrays(t, accel)
    j = jerk(t, a)
    _, jw = _select(t, j, t_start, t_end)
    if jw.size == 0:
        return float("nan")
    return float(np.max(np.abs(jw)))


# --------------------------------------------------------------------------- overshoot / oscillation

def settled_value(t, signal, t_end: float, settle_window: float = SETTLE_WINDOW_S) -> float:
    """Time-average of ``signal`` over [t_end - settle_window, t_end] (the
    post-shift settled value).  Falls back to the last sample at or before
    ``t_end`` if the window holds fewer than two samples."""
    t, x = _as_arrays(t, signal)
    mean = _window_mean(*_select(t, x, t_end - settle_window, t_end))
    if mean is not None:
        return mean
    before = np.flatnonzero(t <= t_end)
    if before.size == 0:
        return float("nan")
    return float(x[before[-1]])


def overshoot_pct(t, signal, t_start: float, t_end: float,
                  settle_window: float = SETTLE_WINDOW_S, *, settled: float | None = None,
                  direction: str = "up") -> float:
    """Overshoot of ``signal`` beyond its settled value, in percent of |settled|.

    As the seed reports it (Tables 6.2-6.4, e.g. "Output Torque overshoot
    ~172 %"): ``100 * (peak - settled) / |settled|`` where

    * ``settled`` = mean of the signal over the last ``settle_window`` seconds
      of the window, [t_end - settle_window, t_end] (or the value given), so
      ``t_end`` should be the end of the *analysis* window, i.e. the shift end
      plus some settling time;
    * ``peak`` = extreme of the signal over [t_start, t_end] in ``direction``:
      ``"up"`` (default: max above the settled value -- the inertia-phase
      torque/acceleration peak of a power-on shift), ``"down"`` (min below it)
      or ``"abs"`` (largest |signal - settled|).

    For an upshift start the window at the inertia phase, not at the command:
    the pre-shift (lower-gear) level of output torque or acceleration lies
    above the new settled value and is not overshoot.

    Returns 0.0 if the signal never passes the settled value in that
    direction ("none" in the seed's tables) and inf if it does but the settled
    value is exactly zero; nan for an empty window.
    """
    t, x = _as_arrays(t, signal)
    if settled is None:
        settled = settled_value(t, x, t_end, settle_window)
    _, xw = _select(t, x, t_start, t_end)
    if xw.size == 0 or not np.isfinite(settled):
        return float("nan")
    dev = xw - settled
    if direction == "up":
        excess = float(np.max(dev))
    elif direction == "down":
        excess = float(-np.min(dev))
    elif direction == "abs":
        excess = float(np.max(np.abs(dev)))
    else:
        raise ValueError(f"direction must be 'up', 'down' or 'abs', not {direction!r}")
    if excess <= 0.0:
        return 0.0
    if settled == 0.0:
        return float("inf")
    return float(100.0 * excess / abs(settled))


def oscillation_count(t, signal, t_start: float, t_end: float,
                      settle_window: float = SETTLE_WINDOW_S, *, settled: float | None = None,
                      hysteresis: float = HYSTERESIS, abs_hysteresis: float = 0.0) -> int:
    """Number of oscillation cycles of ``signal`` about its settled value over
    [t_start, t_end] -- the seed's "frequency (cycle/shift duration)"
    (Tables 6.2-6.4), i.e. cycles counted per shift, not per second.

    ``d = signal - settled`` (settled as in :func:`overshoot_pct`) is passed
    through a Schmitt trigger with band ``+-h``, ``h = max(hysteresis *
    max|d|, abs_hysteresis)``, so noise and tiny ripples around the settled
    value are not counted; every change of side (+h to -h or back) is one
    crossing and ``cycles = ceil(crossings / 2)``: two crossings of the
    settled value make one cycle, and a trailing unpaired crossing counts as
    one (a lone overshoot is one cycle).  A decaying sinusoid of N whole
    periods gives N whatever its phase.
    """
    t, x = _as_arrays(t, signal)
    if settled is None:
        settled = settled_value(t, x, t_end, settle_window)
    _, xw = _select(t, x, t_start, t_end)
    if xw.size < 2 or not np.isfinite(settled):
        return 0
    d = xw - settled
    dmax = float(np.max(np.abs(d)))
    if dmax == 0.0:
        return 0
    h = max(hysteresis * dmax, abs_hysteresis)
    side = np.where(d > h, 1, np.where(d < -h, -1, 0))
    side = side[side != 0]
    crossings = int(np.count_nonzero(np.diff(side))) if side.size > 1 else 0
    return int(math.ceil(crossings / 2))


# --------------------------------------------------------------------------- torque-phase dip

@dataclass(frozen=True)
class Dip:
    """The acceleration's fall in the torque phase (m/s^2): ``level`` the pre-shift
    mean, ``floor`` the lowest value in the torque phase, ``depth = level - floor``."""

    level: float
    floor: float

    @property
    def depth(self) -> float:
        return self.level - self.floor


def torque_phase_dip(t, accel, t_command: float, t_torque_start: float, t_inertia_start: float,
                     pre_window: float) -> Dip:
    """Pre-shift level = time-average of ``accel`` over [t_command - pre_window,
    t_command]; floor = min of ``accel`` over [t_torque_start, t_inertia_start]
    (the torque phase: the ratio is still the old gear's while the output torque
    falls towards the new gear's). nan where either window is empty."""
    t, a = _as_arrays(t, accel)
    tp, ap = _select(t, a, t_command - pre_window, t_command)
    level = _window_mean(tp, ap)
    if level is None:
        level = float(ap[-1]) if ap.size else float("nan")
    if not (math.isfinite(t_torque_start) and math.isfinite(t_inertia_start)):
        return Dip(level, float("nan"))
    _, aw = _select(t, a, t_torque_start, t_inertia_start)
    if aw.size == 0:        # a zero-length torque phase between two samples
        aw = np.interp([t_torque_start], t, a)
    return Dip(level, float(np.min(aw)))


# --------------------------------------------------------------------------- per-shift summary

#: Keys of the dict returned by :func:`shift_quality`, in order.
SHIFT_QUALITY_KEYS: tuple[str, ...] = (
    "from_gear", "to_gear", "oncoming", "offgoing", "complete", "status",
    "t_command", "t_torque_start", "t_inertia_start", "t_ratio_change", "t_end",
    "duration_s", "delay_s", "torque_phase_s", "inertia_phase_s", "window_start", "window_end",
    "peak_jerk", "jerk_peak", "output_torque_overshoot_pct", "output_torque_oscillations",
    "accel_overshoot_pct", "accel_oscillations", "jerk_oscillations",
    "accel_peak_to_peak", "accel_pre_shift", "accel_dip", "accel_dip_pct", "accel_dip_below_settled",
    "map", "map_inertia_phase", "vdv", "vdv_weighted",
)


def shift_quality(t, accel, output_torque, shift: Shift, *, settle: float = SETTLE_S,
                  settle_window: float = SETTLE_WINDOW_S, map_window: float = MAP_WINDOW_S,
                  hysteresis: float = HYSTERESIS, overshoot_direction: str = "up",
                  window_end: float | None = None, pre_window: float | None = None,
                  extra_signals: Mapping[str, np.ndarray | None] | None = None) -> dict:
    """Shift-quality figures for one shift (seed 2.4, Tables 6.2-6.4).

    The analysis window is [t_command, t_end + settle] (for an incomplete
    shift: up to ``window_end`` or the end of the record).  Over it:

    * ``map`` -- eq. 2.1 via :func:`map_metric` (window ``map_window``) over the
      shift *event*: T is the shift duration and a_mean the mean acceleration
      "during shift event" (2.1). We take the event as the ratio change, from
      the ratio leaving the old gear's (``t_ratio_change``) to lock-up: the
      torque phase's drop in acceleration is the unavoidable change of gear,
      and with it in the window no 1-2 shift could score the seed's
      closed-loop 0.0083 (it would be >= ~0.1 for the 0.8 m/s^2 step alone);
      without it our PID 1-2 scores 0.02 and our open loop 0.32 (seed 0.0083
      and 0.2419). For a shift that never reached its inertia phase or
      lock-up, the whole analysis window;
    * ``map_inertia_phase`` -- the same from the off-going element's let-go
      (``t_inertia_start``): it also sees the interval, if any, in which
      neither element holds and the ratio has not yet moved (a gap in the
      torque transfer), which the ratio-change MAP does not;
      ``vdv`` -- eq. 2.2, unweighted, over the analysis window;
    * ``peak_jerk`` -- max |da/dt|; ``accel_peak_to_peak`` -- max a - min a;
    * ``*_overshoot_pct`` -- :func:`overshoot_pct` of output torque and
      acceleration over [t_inertia_start, window end] (the pre-shift level
      of an upshift is not overshoot), settled value = mean of the last
      ``settle_window`` s of the window, direction ``overshoot_direction``;
    * ``*_oscillations`` -- :func:`oscillation_count` over the whole window
      (cycles per shift, the seed's "frequency (cycle/shift duration)");
      ``extra_signals`` (name -> signal, e.g. the oncoming element's torque)
      add ``<name>_overshoot_pct`` and ``<name>_oscillations`` on the same
      windows after the standard keys (nan for a signal given as None);
    * ``accel_dip`` -- :func:`torque_phase_dip`: pre-shift acceleration (mean
      over ``pre_window`` before the command, default the detection's) minus
      the lowest acceleration of the torque phase; ``accel_dip_pct`` the same
      in % of the pre-shift level; ``accel_dip_below_settled`` -- how far the
      floor lies below the new gear's settled acceleration (> 0: the torque
      hole undershoots the next gear, which the seed says it should not;
      upshifts only: after a downshift the new gear's level lies above).

    Overshoot and oscillation need a settled value, so they are nan for an
    incomplete shift unless ``window_end`` is given.  ``output_torque`` may
    be None (its keys are then nan).  Keys: :data:`SHIFT_QUALITY_KEYS`.
    """
    t, a = _as_arrays(t, accel)
    tq = None if output_torque is None else _as_arrays(t, output_torque)[1]
    nan = float("nan")
    w0 = shift.t_command
    if window_end is not None:
        w1 = float(window_end)
    elif shift.complete:
        w1 = shift.t_end + settle
    else:
        w1 = float(t[-1]) if t.size else nan
    if t.size:
        w1 = min(w1, float(t[-1]))
    settled_ok = shift.complete or window_end is not None
    t_os = shift.t_inertia_start if np.isfinite(shift.t_inertia_start) else w0
    if pre_window is None:
        pre_window = default_detection().pre_window
    dip = torque_phase_dip(t, a, shift.t_command, shift.t_torque_start, shift.t_inertia_start, pre_window)
    settled_accel = settled_value(t, a, w1, settle_window) if settled_ok else nan

    j = jerk(t, a)

    def _os(x):
        if x is None or not settled_ok:
            return nan
        return overshoot_pct(t, x, t_os, w1, settle_window, direction=overshoot_direction)

    def _osc(x):
        if x is None or not settled_ok:
            return nan
        return oscillation_count(t, x, w0, w1, settle_window, hysteresis=hysteresis)

    _, aw = _select(t, a, w0, w1)
    _, jw = _select(t, j, w0, w1)
    jerk_max = float(np.max(np.abs(jw))) if jw.size else nan
    if shift.complete and math.isfinite(shift.t_ratio_change):
        m0, m1 = shift.t_ratio_change, shift.t_end           # the shift event (ratio change)
    elif shift.complete and math.isfinite(shift.t_inertia_start):
        m0, m1 = shift.t_inertia_start, shift.t_end
    else:
        m0, m1 = w0, w1
    out = {
        "from_gear": shift.from_gear,
        "to_gear": shift.to_gear,
        "oncoming": shift.oncoming,
        "offgoing": shift.offgoing,
        "complete": shift.complete,
        "status": shift.status,
        "t_command": shift.t_command,
        "t_torque_start": shift.t_torque_start,
        "t_inertia_start": shift.t_inertia_start,
        "t_ratio_change": shift.t_ratio_change,
        "t_end": shift.t_end,
        "duration_s": shift.duration,
        "delay_s": shift.delay_s,
        "torque_phase_s": shift.torque_phase_s,
        "inertia_phase_s": shift.inertia_phase_s,
        "window_start": w0,
        "window_end": w1,
        "peak_jerk": jerk_max,
        "jerk_peak": jerk_max,      # the same, the report's key
        "output_torque_overshoot_pct": _os(tq),
        "output_torque_oscillations": _osc(tq),
        "accel_overshoot_pct": _os(a),
        "accel_oscillations": _osc(a),
        "jerk_oscillations": _osc(j),
        "accel_peak_to_peak": float(np.max(aw) - np.min(aw)) if aw.size else nan,
        "accel_pre_shift": dip.level,
        "accel_dip": dip.depth,
        "accel_dip_pct": 100.0 * dip.depth / abs(dip.level) if dip.level else nan,
        "accel_dip_below_settled": settled_accel - dip.floor if shift.upshift else nan,
        "map": map_metric(t, a, window=map_window, t_start=m0, t_end=m1),
        "map_inertia_phase": (map_metric(t, a, window=map_window, t_start=shift.t_inertia_start,
                                         t_end=shift.t_end) if shift.complete else nan),
        "vdv": vdv(t, a, w0, w1),
        # ISO 2631-1 W_d-weighted fore-aft acceleration, filtered over the window from the
        # steady state of its first sample: the score does not depend on where the record began
        "vdv_weighted": vdv(*_weighted_window(t, a, w0, w1)),
    }
    for name, x in (extra_signals or {}).items():
        x = None if x is None else _as_arrays(t, x)[1]
        out[f"{name}_overshoot_pct"] = _os(x)
        out[f"{name}_oscillations"] = _osc(x)
    return out


def _weighted_window(t, a, t_start, t_end):
    """(t, W_d-weighted a) over [t_start, t_end], filtered from the window's first sample;
    nan where the samples are too sparse for W_d's 100 Hz corner (not measured)."""
    from .weighting import min_sample_rate_hz, weight_wd
    t, a = _select(t, a, t_start, t_end)
    if t.size > 1 and (t.size - 1) / (t[-1] - t[0]) <= min_sample_rate_hz():
        return t, np.full_like(a, np.nan)
    try:
        return t, weight_wd(t, a)
    except ValueError:               # not uniformly sampled: resample, filter, sample back
        grid = np.linspace(t[0], t[-1], len(t))
        return t, np.interp(t, grid, weight_wd(grid, np.interp(grid, t, a)))


def json_ready(value):
    """``value`` with every non-finite float (nan: not measured, e.g. an incomplete
    shift's overshoot) as None, numpy scalars as Python numbers: strict JSON."""
    if isinstance(value, dict):
        return {k: json_ready(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_ready(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    return value
