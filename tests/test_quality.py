"""Known-answer tests for hm440_metrics.quality (seed eqs. 2.1, 2.2; Tables 6.2-6.4)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hm440_metrics.quality import (
    SHIFT_QUALITY_KEYS,
    Shift,
    detect_shifts,
    jerk,
    map_metric,
    oscillation_count,
    overshoot_pct,
    peak_jerk,
    settled_value,
    shift_quality,
    torque_phase_dip,
    vdv,
)
from hm440_metrics.shifts import default_detection, default_kinematics, phases_in_order

GEAR_RATIOS = default_kinematics().ratios()        # derived from the gear set's parameters

R1, R2, R3 = GEAR_RATIOS["1"], GEAR_RATIOS["2"], GEAR_RATIOS["3"]
DT = 1e-3


# ----------------------------------------------------------------------------- VDV (eq. 2.2)

def test_vdv_constant():
    a, T = 1.7, 2.5
    t = np.linspace(0.0, T, 501)
    assert vdv(t, np.full_like(t, a)) == pytest.approx(a * T ** 0.25, rel=1e-12)
    # negative acceleration: a^4 is even
    assert vdv(t, np.full_like(t, -a)) == pytest.approx(a * T ** 0.25, rel=1e-12)


def test_vdv_sine_whole_periods():
    A, f, n_periods = 0.8, 3.0, 5
    T = n_periods / f
    t = np.linspace(0.0, T, 20001)
    got = vdv(t, A * np.sin(2 * np.pi * f * t))
    assert got == pytest.approx(A * (3 * T / 8) ** 0.25, rel=1e-6)


def test_vdv_window_and_nonuniform():
    rng = np.random.default_rng(0)
    t = np.sort(np.r_[0.0, rng.uniform(0, 4, 3000), 1.0, 3.0, 4.0])
    a = np.where((t >= 1.0) & (t <= 3.0), 2.0, 0.0)
    assert vdv(t, a, 1.0, 3.0) == pytest.approx(2.0 * 2.0 ** 0.25, rel=1e-12)
    assert math.isnan(vdv([0.0], [1.0]))


# ----------------------------------------------------------------------------- MAP (eq. 2.1)

def _pulse(t0: float, width: float, A: float, T: float = 1.0, dt: float = 1e-4):
    """Rectangular pulse sampled so both edges fall on samples (duplicated time points)."""
    base = np.linspace(0.0, T, int(round(T / dt)) + 1)
    base = base[(np.abs(base - t0) > dt / 2) & (np.abs(base - t0 - width) > dt / 2)]
    t = np.sort(np.r_[base, t0, t0, t0 + width, t0 + width])
    a = np.zeros_like(t)
    inside = (t > t0) & (t < t0 + width)
    a[inside] = A
    # at each duplicated edge, the first copy is outside, the second inside (and vice versa)
    i0 = np.flatnonzero(t == t0)
    i1 = np.flatnonzero(t == t0 + width)
    a[i0[1]] = A
    a[i1[0]] = A
    return t, a


def test_map_long_pulse_by_hand():
    # a = 2 m/s^2 for 0.3 s inside a 1 s shift, 0 elsewhere.
    # a_mean = 2 * 0.3 / 1 = 0.6.  Any 0.1 s window inside the pulse gives
    # 10 * (2 - 0.6)^2 * 0.1 = 1.96, and no window can do better.
    t, a = _pulse(0.3, 0.3, 2.0)
    assert map_metric(t, a) == pytest.approx(1.96, rel=1e-9)


def test_map_short_pulse_by_hand():
    # a = 2 m/s^2 for 0.05 s in a 1 s shift: a_mean = 0.1.  The best 0.1 s window
    # holds the whole pulse and 0.05 s of zero:
    # 10 * [(2 - 0.1)^2 * 0.05 + (0 - 0.1)^2 * 0.05] = 1.81
    t, a = _pulse(0.4, 0.05, 2.0)
    assert map_metric(t, a) == pytest.approx(1.81, rel=1e-9)
    # a window of 0.2 s: 5 * [3.61 * 0.05 + 0.01 * 0.15] = 0.91
    assert map_metric(t, a, window=0.2) == pytest.approx(0.91, rel=1e-9)
    # mass is only a multiplier (eq. 2.1 has none)
    assert map_metric(t, a, mass=1500.0) == pytest.approx(1500.0 * 1.81, rel=1e-9)


def test_map_pulse_at_start_uses_truncated_window():
    # pulse on [0, 0.05]: windows with t_o < 0.1 are truncated at the shift start
    t = np.linspace(0.0, 1.0, 10001)
    a = np.where(t <= 0.05, 2.0, 0.0)
    a_mean = 0.1
    # full window at t_o = 0.1 s: 10 * [3.61 * 0.05 + 0.01 * 0.05] = 1.81
    assert map_metric(t, a, a_mean=a_mean) == pytest.approx(1.81, rel=2e-3)
    assert map_metric(t, a, a_mean=a_mean, partial_windows=False) == pytest.approx(1.81, rel=2e-3)


def test_map_sine_is_half_square_amplitude():
    # whole-period sine of period = window: running mean of a^2 is A^2/2 everywhere
    A = 1.5
    t = np.linspace(0.0, 1.0, 10001)
    assert map_metric(t, A * np.sin(2 * np.pi * 10.0 * t)) == pytest.approx(A ** 2 / 2, rel=1e-4)
    # a constant acceleration has no deviation from its mean
    assert map_metric(t, np.full_like(t, 3.0)) == pytest.approx(0.0, abs=1e-12)


def test_map_time_window_arguments():
    t = np.linspace(0.0, 3.0, 30001)
    a = np.zeros_like(t)
    a[(t > 1.3) & (t < 1.6)] = 2.0
    a[t > 2.5] = 50.0  # outside the window: must not count
    tw, aw = t[(t >= 1.0) & (t <= 2.0)], a[(t >= 1.0) & (t <= 2.0)]
    assert map_metric(t, a, t_start=1.0, t_end=2.0) == pytest.approx(map_metric(tw, aw), rel=1e-12)
    assert map_metric(t, a, t_start=1.0, t_end=2.0) == pytest.approx(1.96, rel=2e-3)


# ----------------------------------------------------------------------------- jerk

def test_jerk_of_ramp_is_slope():
    rng = np.random.default_rng(1)
    t = np.sort(np.r_[0.0, rng.uniform(0, 2, 500), 2.0])
    a = 0.5 + 4.0 * t
    assert np.allclose(jerk(t, a), 4.0, rtol=1e-9)
    assert peak_jerk(t, a) == pytest.approx(4.0, rel=1e-9)
    assert peak_jerk(t, -a, 0.5, 1.5) == pytest.approx(4.0, rel=1e-9)


def test_jerk_central_differences_interior():
    t = np.linspace(0.0, 1.0, 101)
    j = jerk(t, t ** 2)
    assert np.allclose(j[1:-1], 2 * t[1:-1], atol=1e-12)


# ----------------------------------------------------------------------------- overshoot

def test_overshoot_of_step_response_with_known_peak():
    t = np.arange(0.0, 2.0 + DT / 2, DT)
    y = np.minimum(t / 0.1, 1.0) + 0.6 * np.exp(-(((t - 0.3) / 0.05) ** 2))
    assert settled_value(t, y, 2.0, 0.2) == pytest.approx(1.0, abs=1e-9)
    assert overshoot_pct(t, y, 0.0, 2.0, 0.2) == pytest.approx(60.0, abs=1e-6)
    # the seed's ~172 %: peak 2.72 x the settled value
    assert overshoot_pct(t, 5 * (np.minimum(t / 0.1, 1) + 1.72 * np.exp(-(((t - 0.3) / 0.05) ** 2))),
                         0.0, 2.0) == pytest.approx(172.0, abs=1e-6)
    # mirrored signal: overshoot below a negative settled value
    assert overshoot_pct(t, -y, 0.0, 2.0, direction="down") == pytest.approx(60.0, abs=1e-6)
    assert overshoot_pct(t, -y, 0.0, 2.0, direction="abs") == pytest.approx(100.0, abs=1e-6)  # the pre-step 0
    assert overshoot_pct(t, y, 0.0, 2.0, settled=1.2) == pytest.approx(100 * 0.4 / 1.2, abs=1e-6)


def test_overshoot_none_for_first_order_response():
    t = np.arange(0.0, 3.0, DT)
    y = 1.0 - np.exp(-t / 0.2)
    assert overshoot_pct(t, y, 0.0, t[-1], settled=1.0) == 0.0


# ----------------------------------------------------------------------------- oscillations

@pytest.mark.parametrize("phase", [0.0, np.pi / 2, 1.0])
def test_oscillation_count_decaying_sinusoid(phase):
    f, n_cycles, tau = 5.0, 6, 1.0
    T = n_cycles / f
    t = np.arange(0.0, T + 0.6, DT)
    osc = np.where(t <= T, np.exp(-t / tau) * np.cos(2 * np.pi * f * t + phase), 0.0)
    y = 3.0 + osc
    assert oscillation_count(t, y, 0.0, t[-1], settled=3.0) == n_cycles
    # settled value from the flat tail
    assert oscillation_count(t, y, 0.0, t[-1], 0.3) == n_cycles
    # noise well inside the hysteresis band adds nothing
    rng = np.random.default_rng(2)
    assert oscillation_count(t, y + rng.normal(0, 0.005, t.size), 0.0, t[-1], 0.3) == n_cycles


def test_oscillation_count_trivial_cases():
    t = np.arange(0.0, 1.0, DT)
    assert oscillation_count(t, np.ones_like(t), 0.0, 1.0) == 0
    y = 1.0 - np.exp(-t / 0.1)                     # monotone: no crossing
    assert oscillation_count(t, y, 0.0, 1.0, settled=1.0) == 0


# ----------------------------------------------------------------------------- shift detection

def _transition(t, t_a, dur, r_from, r_to):
    s = np.clip((t - t_a) / dur, 0.0, 1.0)
    return r_from - (r_from - r_to) * 0.5 * (1 - np.cos(np.pi * s))


def _tau_for(s, dur):
    """Time into a cosine transition where its progress reaches s."""
    return dur / np.pi * np.arccos(1 - 2 * s)


def test_detect_12_upshift_with_noise():
    rng = np.random.default_rng(3)
    t = np.arange(0.0, 3.0, DT)
    gear = np.where(t < 1.0, 1, 2)
    t_a, dur = 1.3, 0.4
    ratio = _transition(t, t_a, dur, R1, R2) + rng.normal(0.0, 0.001, t.size)
    shifts = detect_shifts(t, gear, ratio, GEAR_RATIOS)
    assert len(shifts) == 1
    s = shifts[0]
    assert (s.from_gear, s.to_gear) == ("1", "2") and s.complete and s.upshift
    assert s.status == "complete" and not s.superseded
    t_leave = t_a + _tau_for(0.02 * R1 / (R1 - R2), dur)
    t_arrive = t_a + _tau_for(1 - 0.02 * R2 / (R1 - R2), dur)
    assert s.t_command == pytest.approx(1.0, abs=DT / 2)
    assert s.t_inertia_start == pytest.approx(t_leave, abs=2.5 * DT)
    assert s.t_end == pytest.approx(t_arrive, abs=2.5 * DT)
    assert s.duration == pytest.approx(s.t_end - s.t_command)
    assert s.t_ratio_change == s.t_inertia_start        # no slips given: the ratio alone
    assert math.isnan(s.t_torque_start) and math.isnan(s.torque_phase_s)   # no acceleration given


def test_detect_incomplete_shifts():
    t = np.arange(0.0, 3.0, DT)
    gear = np.where(t < 1.0, 1, 2)
    # ratio starts moving but stalls at 2.2: never reaches second
    stalled = detect_shifts(t, gear, _transition(t, 1.3, 0.4, R1, 2.2))
    assert len(stalled) == 1
    s = stalled[0]
    assert not s.complete and s.status == "not_locked"
    assert np.isfinite(s.t_inertia_start) and math.isnan(s.t_end) and math.isnan(s.duration)
    # ratio never moves at all
    stuck = detect_shifts(t, gear, np.full_like(t, R1))[0]
    assert stuck.status == "no_inertia_phase" and math.isnan(stuck.t_inertia_start)
    # reaches the new ratio but the record ends before the hold time is up
    late = detect_shifts(t, gear, _transition(t, 2.6, 0.4, R1, R2))[0]
    assert late.status == "not_locked" and not late.complete


def test_detect_consecutive_and_superseded_shifts():
    t = np.arange(0.0, 5.0, DT)
    gear = np.select([t < 1.0, t < 2.5], [1, 2], 3)
    ratio = np.where(t < 2.5, _transition(t, 1.2, 0.4, R1, R2), _transition(t, 2.8, 0.3, R2, R3))
    shifts = detect_shifts(t, gear, ratio)
    assert [(s.from_gear, s.to_gear) for s in shifts] == [("1", "2"), ("2", "3")]
    assert all(s.complete for s in shifts)
    assert shifts[1].t_command == pytest.approx(2.5, abs=DT / 2)
    assert 2.8 < shifts[1].t_inertia_start < shifts[1].t_end < 3.1

    # 1-2 commanded, then 2-3 before anything moved: the 1-2 is cut short
    gear = np.select([t < 1.0, t < 1.1], [1, 2], 3)
    ratio = _transition(t, 1.3, 0.5, R1, R3)
    a, b = detect_shifts(t, gear, ratio)
    assert a.status == "no_inertia_phase" and a.superseded and not a.complete
    assert b.complete and (b.from_gear, b.to_gear) == ("2", "3")


def test_detect_accepts_string_and_nan_commands():
    t = np.arange(0.0, 3.0, DT)
    gear_f = np.where(t < 0.5, np.nan, np.where(t < 1.0, 1.0, 2.0))
    gear_s = np.where(t < 0.5, "", np.where(t < 1.0, "1", "2")).astype(object)
    ratio = _transition(t, 1.3, 0.4, R1, R2)
    ratio[:100] = np.nan  # standing still: ratio undefined
    for g in (gear_f, gear_s):
        shifts = detect_shifts(t, g, ratio, {1: R1, 2: R2, 3: R3, 4: GEAR_RATIOS["4"]})
        assert [(s.from_gear, s.to_gear, s.complete) for s in shifts] == [("1", "2", True)]


# ----------------------------------------------------------------------------- per-shift summary

def test_shift_quality_summary():
    t = np.arange(0.0, 3.0, DT)
    gear = np.where(t < 1.0, 1, 2)
    ratio = _transition(t, 1.3, 0.4, R1, R2)
    shift = detect_shifts(t, gear, ratio)[0]
    # output torque: 1st-gear level 300, torque-phase dip, inertia peak, settles at 160
    base = np.where(t < 1.0, 300.0, np.where(t < 1.3, 300 - (t - 1.0) / 0.3 * 140, 160.0))
    bump = 120.0 * np.exp(-(((t - 1.6) / 0.05) ** 2))
    tq = base + bump
    accel = tq / 100.0
    q = shift_quality(t, accel, tq, shift, settle=0.5, settle_window=0.2)
    assert tuple(q) == SHIFT_QUALITY_KEYS
    assert q["from_gear"] == "1" and q["to_gear"] == "2" and q["complete"]
    assert q["duration_s"] == pytest.approx(shift.duration)
    assert q["window_end"] == pytest.approx(shift.t_end + 0.5)
    assert q["output_torque_overshoot_pct"] == pytest.approx(100 * 120 / 160, rel=1e-3)
    assert q["accel_overshoot_pct"] == pytest.approx(100 * 120 / 160, rel=1e-3)
    assert q["accel_peak_to_peak"] == pytest.approx(3.0 - 1.6, rel=1e-3)  # 1st-gear level - dip floor
    w0, w1 = q["window_start"], q["window_end"]
    assert q["vdv"] == pytest.approx(vdv(t, accel, w0, w1))
    # MAP over the shift event (inertia phase to lock-up), eq. 2.1's T and a_mean
    assert q["map"] == pytest.approx(map_metric(t, accel, t_start=shift.t_inertia_start, t_end=shift.t_end))
    assert q["peak_jerk"] == pytest.approx(peak_jerk(t, accel, w0, w1))
    assert isinstance(q["output_torque_oscillations"], int)

    # incomplete shift: no settled value, so no overshoot; MAP/VDV still computed
    inc = Shift("1", "2", 1.0, 1.3, float("nan"), float("nan"), status="not_locked")
    qi = shift_quality(t, accel, None, inc)
    assert math.isnan(qi["duration_s"]) and math.isnan(qi["accel_overshoot_pct"])
    assert math.isnan(qi["output_torque_overshoot_pct"]) and np.isfinite(qi["vdv"])
    assert qi["window_end"] == pytest.approx(t[-1])


# ----------------------------------------------------------------------------- phases from slips and acceleration

def _synthetic_12(t, *, t_torque=1.05, t_letgo=1.20, t_ratio=1.25, dur=0.35, noise=0.0, seed=0):
    """A 1-2 upshift with known phase times: the acceleration starts to fall at
    t_torque (torque phase), the off-going C1 starts to slip at t_letgo, the ratio
    starts to move at t_ratio and the oncoming C2's slip closes at t_ratio + dur."""
    rng = np.random.default_rng(seed)
    out = np.full_like(t, 40.0)                                        # carrier-2/ring-1, rad/s
    ratio = _transition(t, t_ratio, dur, R1, R2)
    turbine = ratio * out
    kinematics = default_kinematics()
    # member speeds consistent with the element slips the detector reads
    slip_c1 = np.where(t < t_letgo, 0.0, -30.0 * np.clip((t - t_letgo) / 0.1, 0, 1))   # sun-1 over-runs
    slip_c2 = turbine - R2 * out
    speeds = {"turbine": turbine, "carrier2_ring1": out, "sun1": turbine - slip_c1,
              "carrier1_ring2": turbine - slip_c2, "sun2": np.zeros_like(t)}
    # the acceleration falls by 0.7 m/s^2 from t_torque until the ratio moves, then stays
    accel = np.where(t < t_torque, 1.8, np.where(t < t_ratio, 1.8 - (t - t_torque) / (t_ratio - t_torque) * 0.7,
                                                  1.1))
    accel = accel + rng.normal(0.0, noise, t.size)
    return speeds, accel, kinematics


def test_phases_from_slips_and_acceleration_are_found_where_they_were_made():
    from hm440_metrics.shifts import detect_from_speeds
    t = np.arange(0.0, 3.0, DT)
    gear = np.where(t < 1.0, 1, 2)
    speeds, accel, kinematics = _synthetic_12(t)
    (s,) = detect_from_speeds(t, gear, speeds, accel, kinematics=kinematics)
    d = default_detection()
    assert (s.oncoming, s.offgoing) == ("c2", "c1")
    # the acceleration passes the 0.02 m/s^2 band (0.7 m/s^2 over 0.2 s) a few ms after 1.05
    assert s.t_torque_start == pytest.approx(1.05 + d.accel_departure / (0.7 / 0.2), abs=1.5 * DT)
    # C1's slip passes 1 rad/s (30 rad/s over 0.1 s) at 1.2033
    assert s.t_inertia_start == pytest.approx(1.20 + d.offgoing_slip / 300.0, abs=1.5 * DT)
    assert s.t_ratio_change > s.t_inertia_start + 0.04          # the ratio moves later
    # C2's slip (ratio - R2) * 40 rad/s is within 1 rad/s once the ratio is within 0.025 of R2
    t_lock = 1.25 + _tau_for(1 - d.oncoming_lock_slip / 40.0 / (R1 - R2), 0.35)
    assert s.t_end == pytest.approx(t_lock, abs=1.5 * DT)
    assert phases_in_order(s)
    assert s.delay_s == pytest.approx(s.t_torque_start - 1.0)
    assert s.torque_phase_s == pytest.approx(s.t_inertia_start - s.t_torque_start)
    # MAP over the ratio change; from the let-go it also sees the end of the torque-phase fall
    q = shift_quality(t, accel, None, s)
    assert q["map"] == pytest.approx(map_metric(t, accel, t_start=s.t_ratio_change, t_end=s.t_end))
    assert q["map_inertia_phase"] == pytest.approx(map_metric(t, accel, t_start=s.t_inertia_start, t_end=s.t_end))
    assert q["map"] == 0.0 < q["map_inertia_phase"]      # flat once the ratio moves, falling before


def test_torque_phase_threshold_rises_above_the_noise():
    """Accelerometer noise of 0.01 m/s^2 rms must not start the torque phase early:
    the band becomes 3 sigma = 0.03 m/s^2, still met within ~9 ms of the real start."""
    from hm440_metrics.shifts import detect_from_speeds
    t = np.arange(0.0, 3.0, DT)
    gear = np.where(t < 1.0, 1, 2)
    speeds, accel, kinematics = _synthetic_12(t, noise=0.01, seed=5)
    (s,) = detect_from_speeds(t, gear, speeds, accel, kinematics=kinematics)
    assert 1.05 <= s.t_torque_start <= 1.05 + 0.015
    assert phases_in_order(s)


def test_no_acceleration_change_before_the_ratio_means_a_zero_length_torque_phase():
    from hm440_metrics.shifts import detect_from_speeds
    t = np.arange(0.0, 3.0, DT)
    gear = np.where(t < 1.0, 1, 2)
    speeds, _, kinematics = _synthetic_12(t)
    (s,) = detect_from_speeds(t, gear, speeds, np.full_like(t, 0.5), kinematics=kinematics)
    assert s.t_torque_start == s.t_inertia_start and s.torque_phase_s == 0.0


def test_torque_phase_dip_known_answer():
    t = np.arange(0.0, 3.0, DT)
    # 2.0 before, linear fall to 1.2 over the torque phase [1.1, 1.3], then 1.5 settled
    a = np.where(t < 1.1, 2.0, np.where(t < 1.3, 2.0 - (t - 1.1) / 0.2 * 0.8, 1.5))
    dip = torque_phase_dip(t, a, 1.0, 1.1, 1.3 - DT / 2, 0.1)
    assert dip.level == pytest.approx(2.0) and dip.floor == pytest.approx(1.2, abs=0.8 * DT / 0.2 + 1e-12)
    assert dip.depth == pytest.approx(0.8, abs=0.005)
    shift = Shift("1", "2", 1.0, 1.3 - DT / 2, 1.6, 0.6, t_torque_start=1.1)
    q = shift_quality(t, a, None, shift, settle=0.5, settle_window=0.2, pre_window=0.1)
    assert q["accel_pre_shift"] == pytest.approx(2.0)
    assert q["accel_dip"] == pytest.approx(0.8, abs=0.005)
    assert q["accel_dip_pct"] == pytest.approx(40.0, abs=0.25)
    assert q["accel_dip_below_settled"] == pytest.approx(0.3, abs=0.005)   # settled 1.5, floor 1.2
    # after a downshift the new gear's level lies above: no undershoot to speak of
    down = Shift("2", "1", 1.0, 1.3 - DT / 2, 1.6, 0.6, t_torque_start=1.1)
    q_down = shift_quality(t, a, None, down, pre_window=0.1)
    assert q_down["accel_dip"] == pytest.approx(0.8, abs=0.005) and math.isnan(q_down["accel_dip_below_settled"])
    # unknown torque phase: the level is still known, the floor is not
    q = shift_quality(t, a, None, Shift("1", "2", 1.0, 1.3, 1.6, 0.6), pre_window=0.1)
    assert q["accel_pre_shift"] == pytest.approx(2.0) and math.isnan(q["accel_dip"])


def test_json_ready_is_strict_json():
    import json

    from hm440_metrics.quality import json_ready
    value = {"a": float("nan"), "b": [np.float64(1.5), float("inf"), np.int64(3)], "c": "2", "d": True}
    assert json.loads(json.dumps(json_ready(value), allow_nan=False)) == \
        {"a": None, "b": [1.5, None, 3], "c": "2", "d": True}
