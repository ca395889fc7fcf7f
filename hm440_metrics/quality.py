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

Shifts are found from what a TCU or a recorder has -- the commanded gear and
the measured speed ratio omega_turbine / omega_carrier2_ring1 -- with no plant
ground truth (see :func:`detect_shifts`; ``hm440_sim.analysis`` is the
truth-based counterpart used by the plant's own tests).

Units: time s, acceleration m/s^2, jerk m/s^3, torque N*m; VDV m/s^1.75;
MAP (as the seed defines it, without a mass) m^2/s^4.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Mapping

import numpy as np

__all__ = [
    "GEAR_RATIOS",
    "Shift",
    "vdv",
    "map_metric",
    "jerk",
    "peak_jerk",
    "settled_value",
    "overshoot_pct",
    "oscillation_count",
    "detect_shifts",
    "shift_quality",
    "SHIFT_QUALITY_KEYS",
]

#: Speed ratio omega_turbine / omega_carrier2_ring1 in each forward gear (seed Table 4.1 gearing).
GEAR_RATIOS: dict[str, float] = {"1": 2.921, "2": 1.568, "3": 1.0, "4": 0.705}

# Defaults (see the docstrings for what each one means).
MAP_WINDOW_S = 0.1          # eq. 2.1 integration window (t_o - 0.1 .. t_o)
LEAVE_THRESHOLD = 0.02      # inertia phase starts: ratio left the old ratio by > 2 %
ARRIVE_THRESHOLD = 0.02     # shift ends: ratio within 2 % of the new ratio ...
HOLD_TIME_S = 0.1           # ... for at least 0.1 s
LEAVE_HOLD_S = 0.01         # the departure must persist this long (noise rejection)
SETTLE_S = 0.5              # analysis window runs to t_end + SETTLE_S
SETTLE_WINDOW_S = 0.2       # settled value = mean over the last SETTLE_WINDOW_S of the window
HYSTERESIS = 0.05           # oscillation counting: band = 5 % of the largest deviation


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

    Returns m/s^1.75 for accel in m/s^2; nan if fewer than two samples.
    """
    t, a = _as_arrays(t, accel)
    t, a = _select(t, a, t_start, t_end)
    if t.size < 2:
        return float("nan")
    return float(_trapz(a ** 4, t) ** 0.25)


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
    tw, xw = _select(t, x, t_end - settle_window, t_end)
    if tw.size >= 2 and tw[-1] > tw[0]:
        return _trapz(xw, tw) / (tw[-1] - tw[0])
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


# --------------------------------------------------------------------------- shift detection

@dataclass(frozen=True)
class Shift:
    """One commanded shift found by :func:`detect_shifts`.

    * ``t_command`` -- the commanded (target) gear changed to ``to_gear``;
    * ``t_inertia_start`` -- the speed ratio left the old gear's ratio (end of
      the torque phase of an upshift); nan if it never did;
    * ``t_end`` -- the ratio arrived at the new gear's ratio and held there;
      nan if that never happened (incomplete shift);
    * ``duration`` = ``t_end - t_command`` (nan if incomplete);
    * ``status`` -- ``"complete"``, ``"no_inertia_phase"`` (the ratio never
      left the old ratio) or ``"not_locked"`` (left, never held the new one);
    * ``superseded`` -- another gear command came before this shift finished.
    """

    from_gear: str
    to_gear: str
    t_command: float
    t_inertia_start: float
    t_end: float
    duration: float
    status: str = "complete"
    superseded: bool = False

    @property
    def complete(self) -> bool:
        return bool(np.isfinite(self.t_end))

    @property
    def upshift(self) -> bool:
        try:
            return int(self.to_gear) > int(self.from_gear)
        except ValueError:
            return False

    @property
    def torque_phase_s(self) -> float:
        """Command to inertia-phase start (the torque phase of an upshift)."""
        return self.t_inertia_start - self.t_command

    @property
    def inertia_phase_s(self) -> float:
        return self.t_end - self.t_inertia_start

    def as_dict(self) -> dict:
        d = asdict(self)
        d["complete"] = self.complete
        return d


def _gear_key(g) -> str | None:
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
            f = float(s)
        except ValueError:
            return s
        g = f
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
    """Indices where the commanded gear changes, and the gear key at each
    index (index 0 included, as the initial state)."""
    arr = np.asarray(gear_cmd)
    if arr.dtype.kind in "biuf":
        g = arr.astype(float).ravel()
        nan = ~np.isfinite(g)
        gz = np.where(nan, -1e300, np.round(g, 9))
        change = np.flatnonzero(gz[1:] != gz[:-1]) + 1
        idx = [0] + change.tolist()
        keys = [_gear_key(g[i]) for i in idx]
    else:
        keys_all = [_gear_key(v) for v in arr.ravel().tolist()]
        idx, keys = [], []
        prev = object()
        for i, k in enumerate(keys_all):
            if i == 0 or k != prev:
                idx.append(i)
                keys.append(k)
            prev = k
    # merge changes that are no change after normalisation ('2' vs 2.0)
    out_i, out_k = [], []
    for i, k in zip(idx, keys):
        if out_k and k == out_k[-1]:
            continue
        out_i.append(i)
        out_k.append(k)
    return out_i, out_k


def _first_held_run(t: np.ndarray, mask: np.ndarray, i0: int, i_limit: int, hold: float) -> int | None:
    """First index i, i0 <= i < i_limit, that starts a run of True in ``mask``
    lasting at least ``hold`` seconds (t[last] - t[i] >= hold; the run may
    extend past i_limit).  None if there is none."""
    m = mask[i0:]
    idx = np.flatnonzero(m)
    if idx.size == 0:
        return None
    breaks = np.flatnonzero(np.diff(idx) > 1)
    starts = idx[np.r_[0, breaks + 1]] + i0
    ends = idx[np.r_[breaks, idx.size - 1]] + i0
    ok = (starts < i_limit) & (t[ends] - t[starts] >= hold - 1e-9 * max(1.0, abs(hold)))
    hit = np.flatnonzero(ok)
    if hit.size == 0:
        return None
    return int(starts[hit[0]])


def _smooth(t: np.ndarray, x: np.ndarray, smooth_time: float) -> np.ndarray:
    """Centred moving average over ~smooth_time (no lag); nan samples ignored."""
    if smooth_time <= 0 or t.size < 3:
        return x
    dt = float(np.median(np.diff(t)))
    n = int(round(smooth_time / dt)) if dt > 0 else 1
    if n < 2:
        return x
    if n % 2 == 0:
        n += 1
    good = np.isfinite(x)
    k = np.ones(n)
    num = np.convolve(np.where(good, x, 0.0), k, mode="same")
    den = np.convolve(good.astype(float), k, mode="same")
    with np.errstate(invalid="ignore", divide="ignore"):
        y = num / den
    y[~good] = np.nan
    return y


def detect_shifts(t, gear_cmd, ratio, ratios: Mapping = GEAR_RATIOS, *,
                  leave_threshold: float = LEAVE_THRESHOLD,
                  arrive_threshold: float = ARRIVE_THRESHOLD,
                  hold_time: float = HOLD_TIME_S,
                  leave_hold: float = LEAVE_HOLD_S,
                  smooth_time: float = 0.0) -> list[Shift]:
    """Find shifts from the commanded gear and the measured speed ratio.

    Parameters
    ----------
    t : sample times (s), increasing.
    gear_cmd : commanded/target gear at each sample (the TCU's gear topic held
        between messages); ints, floats or strings ('1'..'4'); nan/None/''
        means no command yet.  Gears not in ``ratios`` (N, P, ...) delimit
        shifts but are not reported as shifts themselves.
    ratio : measured omega_turbine / omega_carrier2_ring1 at each sample
        (nan/inf where undefined, e.g. standing still).
    ratios : gear -> ratio table, default :data:`GEAR_RATIOS`.
    leave_threshold : the inertia phase starts at the first sample where the
        ratio has moved from the old ratio *towards the new one* by more than
        ``leave_threshold * |r_old|`` and stays so for ``leave_hold`` s.
    arrive_threshold, hold_time : the shift ends at the first sample (after
        the inertia start) from which ``|ratio - r_new| <= arrive_threshold *
        |r_new|`` holds for at least ``hold_time`` s.  ``t_end`` is the start
        of that held run (the lock-up moment), not the end of the hold.
    smooth_time : optional centred moving average of the ratio (s) before
        thresholding, for very noisy speed signals (0 = off).

    A shift starts at every change of the commanded gear.  Its search ends at
    the next command: if the inertia phase has not started, or the new ratio
    has not been reached, by then (or by the end of the record) the shift is
    reported incomplete (``t_end = duration = nan``, ``superseded`` set if a
    new command cut it short).  A held run that starts before the next
    command may finish its hold after it.

    Returns a list of :class:`Shift` in command order.
    """
    t = np.asarray(t, dtype=float).ravel()
    r = np.asarray(ratio, dtype=float).ravel()
    if r.shape != t.shape:
        raise ValueError("t and ratio differ in length")
    table = {_gear_key(k): float(v) for k, v in ratios.items()}
    r = np.where(np.isfinite(r), r, np.nan)
    r = _smooth(t, r, smooth_time)
    idx, keys = _gear_events(gear_cmd)
    if len(np.asarray(gear_cmd).ravel()) != t.size:
        raise ValueError("t and gear_cmd differ in length")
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
            sgn = 1.0 if r_old > r_new else -1.0
            t_cmd = float(t[i_cmd])
            leave = sgn * (r_old - r) > leave_threshold * abs(r_old)
            i_in = _first_held_run(t, leave, i_cmd, i_next, leave_hold)
            if i_in is None:
                shifts.append(Shift(g_old, g_new, t_cmd, float("nan"), float("nan"), float("nan"),
                                    status="no_inertia_phase", superseded=i_next < n))
                continue
            arrive = np.abs(r - r_new) <= arrive_threshold * abs(r_new)
            i_end = _first_held_run(t, arrive, i_in, i_next, hold_time)
            if i_end is None:
                shifts.append(Shift(g_old, g_new, t_cmd, float(t[i_in]), float("nan"), float("nan"),
                                    status="not_locked", superseded=i_next < n))
                continue
            t_end = float(t[i_end])
            shifts.append(Shift(g_old, g_new, t_cmd, float(t[i_in]), t_end, t_end - t_cmd))
    return shifts


# --------------------------------------------------------------------------- per-shift summary

#: Keys of the dict returned by :func:`shift_quality`, in order.
SHIFT_QUALITY_KEYS: tuple[str, ...] = (
    "from_gear", "to_gear", "complete", "t_command", "t_inertia_start", "t_end",
    "duration_s", "torque_phase_s", "inertia_phase_s", "window_start", "window_end",
    "peak_jerk", "jerk_peak", "output_torque_overshoot_pct", "output_torque_oscillations",
    "accel_overshoot_pct", "accel_oscillations", "jerk_oscillations",
    "accel_peak_to_peak", "map", "vdv", "vdv_weighted",
)


def shift_quality(t, accel, output_torque, shift: Shift, *, settle: float = SETTLE_S,
                  settle_window: float = SETTLE_WINDOW_S, map_window: float = MAP_WINDOW_S,
                  hysteresis: float = HYSTERESIS, overshoot_direction: str = "up",
                  window_end: float | None = None) -> dict:
    """Shift-quality figures for one shift (seed 2.4, Tables 6.2-6.4).

    The analysis window is [t_command, t_end + settle] (for an incomplete
    shift: up to ``window_end`` or the end of the record).  Over it:

    * ``map`` -- eq. 2.1 via :func:`map_metric` (window ``map_window``) over the
      shift *event*: T is the shift duration and a_mean the mean acceleration
      "during shift event" (2.1). We take the event as the ratio change, from
      the inertia phase's start to lock-up: the torque phase's drop in
      acceleration is the unavoidable change of gear, and with it in the
      window no 1-2 shift could score the seed's closed-loop 0.0083 (it would
      be >= ~0.1 for the 0.8 m/s^2 step alone); without it our PID 1-2 scores
      0.02 and our open loop 0.32 (seed 0.0083 and 0.2419). For a shift that
      never reached its inertia phase or lock-up, the whole analysis window;
      ``vdv`` -- eq. 2.2, unweighted, over the analysis window;
    * ``peak_jerk`` -- max |da/dt|; ``accel_peak_to_peak`` -- max a - min a;
    * ``*_overshoot_pct`` -- :func:`overshoot_pct` of output torque and
      acceleration over [t_inertia_start, window end] (the pre-shift level
      of an upshift is not overshoot), settled value = mean of the last
      ``settle_window`` s of the window, direction ``overshoot_direction``;
    * ``*_oscillations`` -- :func:`oscillation_count` over the whole window
      (cycles per shift, the seed's "frequency (cycle/shift duration)").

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
    if shift.complete and math.isfinite(shift.t_inertia_start):
        m0, m1 = shift.t_inertia_start, shift.t_end          # the shift event (ratio change)
    else:
        m0, m1 = w0, w1
    out = {
        "from_gear": shift.from_gear,
        "to_gear": shift.to_gear,
        "complete": shift.complete,
        "t_command": shift.t_command,
        "t_inertia_start": shift.t_inertia_start,
        "t_end": shift.t_end,
        "duration_s": shift.duration,
        "torque_phase_s": shift.torque_phase_s,
        "inertia_phase_s": shift.inertia_phase_s,
        "window_start": w0,
        "window_end": w1,
        "peak_jerk": float(np.max(np.abs(jw))) if jw.size else nan,
        "jerk_peak": float(np.max(np.abs(jw))) if jw.size else nan,     # the same, the report's key
        "output_torque_overshoot_pct": _os(tq),
        "output_torque_oscillations": _osc(tq),
        "accel_overshoot_pct": _os(a),
        "accel_oscillations": _osc(a),
        "jerk_oscillations": _osc(j),
        "accel_peak_to_peak": float(np.max(aw) - np.min(aw)) if aw.size else nan,
        "map": map_metric(t, a, window=map_window, t_start=m0, t_end=m1),
        "vdv": vdv(t, a, w0, w1),
        # ISO 2631-1 W_d-weighted fore-aft acceleration, filtered over the whole record
        # (the filter's memory reaches back before the window), then integrated on it
        "vdv_weighted": vdv(t, _weighted(t, a), w0, w1),
    }
    return out


def _weighted(t, a):
    from .weighting import weight_wd
    try:
        return weight_wd(t, a)
    except ValueError:               # not uniformly sampled: resample, filter, sample back
        grid = np.linspace(t[0], t[-1], len(t))
        return np.interp(t, grid, weight_wd(grid, np.interp(grid, t, a)))
