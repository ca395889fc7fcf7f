"""The 'kalman' torque estimator (hm440_observer/kalman.py) on the real closed loop.

Every run: the six single-shift scenarios under the PID, the plant's speed sensors with
0.05 rad/s of noise (the truth tree's sensors section), the estimator on the nominal
belief (the packaged file: it never sees the plant's overrides). Scored with
hm440_metrics.estimation over each shift, command to completion (a shift that never
completes: 0.8 s): the oncoming and the off-going element's RMS error as a percentage of
their peak |true torque| in the window. docs/estimator.md has the full table.
"""
from __future__ import annotations

import math

import numpy as np
import pytest

from hypothesis import given, settings
from hypothesis import strategies as st

from hm440_metrics.estimation import ElementScore, aligned_closed_loop, score_shift, score_window, shift_window
from hm440_observer.estimator import make_estimator
from hm440_observer.kalman import KalmanConfig
from hm440_sim.config import ConfigError, load_params
from hm440_sim.friction import ELEMENTS
from hm440_sim.scenario import load_scenario

NOISE = 0.05                 # rad/s, the assumed sensor (sensors.speed_noise_sd)
TARGET = 10.0                # % of the element's peak |true torque|, RMS over the shift
NOTHING = 1.0                # N*m: an element whose true torque never leaves this carries nothing
MU_A, MU_B = 0.0631, 0.0504  # (6.11), the packaged nominal

# shift scenario -> (oncoming, off-going)
SHIFTS = {"shift-12": ("c2", "c1"), "shift-23": ("c3", "b12"), "shift-34": ("c4", "c3"),
          "shift-43": ("c3", "c4"), "shift-32": ("b12", "c3"), "shift-21": ("c1", "c2")}

_RUNS = {}
# the Python loop: these tests check the estimator's accuracy, and tests/test_fast_loop.py
# holds the compiled loop to the Python loop; the PID's and the open loop's compiled loops
# with the estimator are not among those the warm-up compiles (hm440.warmup.FUSED_LOOPS)
FUSED = False


def run(scenario: str, mu_scale: float = 1.0, noise: float = NOISE, estimator: str = "kalman", cache=True,
        sensor=(), belief=(), controller: str = "pid"):
    """The shift with the plant's mu scaled and its sensors (noise, then ``sensor``
    overrides), the estimator on the packaged belief (with ``belief`` overrides), beside
    the PID or under the sliding-mode TCU acting on its estimates (``smc``)."""
    from hm440.closed_loop import run_closed_loop
    key = (scenario, mu_scale, noise, estimator, tuple(sensor), tuple(belief), controller)
    if cache and key in _RUNS:
        return _RUNS[key]
    overrides = {"sensors.speed_noise_sd": noise, **dict(sensor)}
    if mu_scale != 1.0:
        overrides.update({"friction.mu_a": MU_A * mu_scale, "friction.mu_b": MU_B * mu_scale})
    truth = load_params(None, overrides)
    result = run_closed_loop(load_scenario(scenario), params=truth, controller=controller,
                             belief=load_params(None, dict(belief)), estimator=estimator,
                             torques="estimate" if controller == "smc" else "truth", fused=FUSED)
    if cache:
        _RUNS[key] = result
    return result


def test_the_packaged_mu_is_the_one_scaled():
    tree = load_params()
    assert (tree.value("friction.mu_a"), tree.value("friction.mu_b")) == (MU_A, MU_B)


@pytest.mark.parametrize("controller", ["pid", "smc"])
@pytest.mark.parametrize("mu_scale", [1.0, 0.6, 1.4], ids=["nominal-mu", "plant-mu-x0.6", "plant-mu-x1.4"])
@pytest.mark.parametrize("scenario", list(SHIFTS))
def test_oncoming_and_offgoing_torques_tracked_within_10_percent(scenario, mu_scale, controller):
    """... under the PID, and under the sliding-mode TCU acting on these very estimates."""
    r = run(scenario, mu_scale, controller=controller)
    assert len(r.shifts) == 1 and "fallback" not in r.shifts[0].note
    if controller == "smc":     # on these estimates SMC completes every shift (the PID fails 3 of 6 at x0.6, x1.4)
        assert math.isfinite(r.shifts[0].t_complete)
    scores = score_shift(r)
    for element in SHIFTS[scenario]:
        s = scores[element]
        if s.peak_true > NOTHING:
            assert s.rms_percent < TARGET, (scenario, mu_scale, s)
        else:
            # the shift never reached this element's sync (PID with the plant's mu x1.4: 4-3 and
            # 2-1 stay in the old gear): it carries nothing and the estimate must say so
            assert s.peak_error < NOTHING, (scenario, mu_scale, s)
    assert r.observer.overdetermined_steps == 0        # at most three unpinned rows throughout


@pytest.mark.parametrize("scenario", list(SHIFTS))
def test_a_lagging_coarse_sensor_believed_as_such(scenario):
    """The plant's sensors also lag 2 ms and read in 0.1 rad/s steps; the estimator believes
    the lag (torque_estimator.speed_lag: the six lagged readings become states). Without
    that belief the worst element is off by 22 % (docs/estimator.md)."""
    r = run(scenario, sensor=(("sensors.speed_lag", 0.002), ("sensors.speed_resolution", 0.1)),
            belief=(("torque_estimator.speed_lag", 0.002),))
    assert r.observer.n == r.observer.n_base + 6
    scores = score_shift(r)
    for element in SHIFTS[scenario]:
        s = scores[element]
        if s.peak_true > NOTHING:
            assert s.rms_percent < TARGET, (scenario, s)
        else:       # 2-1: with the lag the PID never reaches C1's sync (the sprag carries nothing)
            assert s.peak_error < NOTHING, (scenario, s)


@pytest.mark.parametrize("scenario", list(SHIFTS))
def test_independent_of_the_controller(scenario):
    """The calibrated open-loop profiles instead of the PID (the sliding-mode controller will
    come): the estimator knows nothing of the controller but its commands."""
    from hm440.closed_loop import run_closed_loop
    truth = load_params(None, {"sensors.speed_noise_sd": NOISE})
    r = run_closed_loop(load_scenario(scenario), params=truth, controller="open", belief=load_params(),
                        estimator="kalman", fused=FUSED)
    scores = score_shift(r)
    for element in SHIFTS[scenario]:
        assert scores[element].rms_percent < TARGET, (scenario, scores[element])


def test_held_elements_reaction_torques_are_tracked_too():
    """The element that holds through a shift carries a reaction the pressures say nothing
    about: B12 in the 1-2 and 2-1, C2 in the others."""
    held = {"shift-12": "b12", "shift-21": "b12", "shift-23": "c2", "shift-34": "c2", "shift-43": "c2",
            "shift-32": "c2"}
    for scenario, element in held.items():
        s = score_shift(run(scenario))[element]
        assert s.rms_percent < TARGET, (scenario, s)


def test_two_runs_give_identical_estimates():
    a = run("shift-23")
    b = run("shift-23", cache=False)
    assert np.array_equal(a.estimates, b.estimates)


def _estimator_mid_shift():
    """A fresh estimator fed the first 1.2 s of the 1-2 (mid torque phase: C1, C2, B12 all loaded)."""
    r = run("shift-12")
    est = make_estimator("kalman", load_params())
    previous = np.array(r.scenario.initial.actuator_states, dtype=float)
    k_stop = int(np.searchsorted(r.control_t, 1.2))
    for k in range(k_stop):
        last = est.update(r.control_t[k], r.control_speeds[k], previous)
        previous = r.commands[k]
    assert np.array_equal(last, r.estimates[k_stop - 1])       # the same as in the loop
    return r, est, k_stop, previous, last


@pytest.mark.parametrize("bad", ["speed-nan", "speed-inf", "speed-huge", "command-nan", "command-inf", "time-nan",
                                 "time-back", "short-speeds", "short-command"])
def test_a_bad_input_keeps_the_last_estimate(bad):
    r, est, k, previous, last = _estimator_mid_shift()
    t, speeds, command = r.control_t[k], r.control_speeds[k].copy(), previous.copy()
    if bad == "speed-nan":
        speeds[3] = math.nan
    elif bad == "speed-inf":
        speeds[0] = math.inf
    elif bad == "speed-huge":
        speeds[6] = 1e9
    elif bad == "command-nan":
        command[1] = math.nan
    elif bad == "command-inf":
        command[4] = -math.inf
    elif bad == "time-nan":
        t = math.nan
    elif bad == "time-back":
        t = r.control_t[k - 2]
    elif bad == "short-speeds":
        speeds = speeds[:5]
    elif bad == "short-command":
        command = command[:3]
    out = est.update(t, speeds, command)
    assert np.all(np.isfinite(out))
    assert np.array_equal(out, last)
    # and the filter goes on as if the bad sample had not come
    good = est.update(r.control_t[k], r.control_speeds[k], previous)
    assert np.array_equal(good, r.estimates[k])


finite = st.floats(-1e3, 1e3, allow_nan=False)
anything = st.floats(allow_nan=True, allow_infinity=True) | finite


@settings(max_examples=40, deadline=None)
@given(st.lists(st.tuples(st.floats(-0.01, 0.2) | st.just(math.nan), st.lists(anything, min_size=7, max_size=7),
                          st.lists(st.floats(-1e7, 1e7) | anything, min_size=6, max_size=6)), min_size=1, max_size=40))
def test_any_input_sequence_gives_a_finite_estimate(steps):
    est = make_estimator("kalman", load_params())
    t = 0.0
    for dt, speeds, command in steps:
        t = t + dt
        out = est.update(t, np.array(speeds), np.array(command))
        assert out.shape == (len(ELEMENTS),) and np.all(np.isfinite(out))


@settings(max_examples=30, deadline=None)
@given(st.sampled_from([f.name for f in KalmanConfig.__dataclass_fields__.values()]),
       st.floats(allow_nan=True, allow_infinity=True) | st.sampled_from([0.0, -1.0, 1e-300, 1e300]))
def test_any_tuning_value_is_refused_in_one_line_or_gives_finite_estimates(name, value):
    try:
        tree = load_params(None, {f"torque_estimator.{name}": value})
        est = make_estimator("kalman", tree)
    except ConfigError:
        return
    r = run("shift-12")
    previous = np.array(r.scenario.initial.actuator_states, dtype=float)
    for k in range(1000, 1150):          # through the start of the torque phase
        out = est.update(r.control_t[k], r.control_speeds[k], previous)
        previous = r.commands[k]
        assert np.all(np.isfinite(out))


def test_nan_speeds_inside_the_closed_loop_never_make_a_nan_estimate():
    from hm440.closed_loop import run_closed_loop

    def drop(t, speeds):
        if 1.1 <= t < 1.11:
            speeds[2] = math.nan
        return speeds

    truth = load_params(None, {"sensors.speed_noise_sd": NOISE})
    r = run_closed_loop(load_scenario("shift-12"), params=truth, controller="pid", belief=load_params(),
                        estimator="kalman", speed_filter=drop)
    assert np.all(np.isfinite(r.estimates))
    assert score_shift(r)["c2"].rms_percent < TARGET


def test_the_estimate_is_aligned_with_the_state_it_estimates():
    """The estimate made at control_t[k] is scored against the trace row at that time: an
    "estimator" that reports the true torques at the times it is called lines up with the
    truth exactly, and one that reports them a control step late does not. (The kalman
    estimate itself lags the truth by a fraction of a step where the torque moves fast, so
    its own error is no test of the alignment.)"""
    from types import SimpleNamespace
    r = run("shift-12")
    t_row = r.column("t")
    columns = [r.column(f"torque_{e}") for e in ELEMENTS]

    def reporting(delay):
        return np.column_stack([np.interp(np.asarray(r.control_t) - delay, t_row, c) for c in columns])
    exact = SimpleNamespace(column=r.column, control_t=r.control_t, estimates=reporting(0.0))
    t, true, est = aligned_closed_loop(exact)
    assert len(t) >= len(r.control_t) - 1                        # every step but the first
    assert np.max(np.abs(est - true)) < 1e-6                     # N m
    dt = r.control_t[1] - r.control_t[0]
    late = SimpleNamespace(column=r.column, control_t=r.control_t, estimates=reporting(dt))
    _, true, est = aligned_closed_loop(late)
    start, end = shift_window(r.shifts[0])
    w = (t >= start) & (t <= end)
    k = ELEMENTS.index("c2")
    assert np.max(np.abs(est[w, k] - true[w, k])) > 1.0          # N m: a step late shows in the shift


def test_thau_observer_misses_the_c2_torque_of_the_1_2_as_the_seed_found():
    """Seed 6.4.2, Figs. 6.62-6.64: the modified Thau observer 'cannot properly estimate the
    torques'. Ours, as the seed built it, exact sensors, PID: C2's estimate is off by more
    than 50 % of C2's peak torque during the 1-2 (measured: peak error ~280 %, RMS ~56 %)."""
    r = run("shift-12", noise=0.0, estimator="thau")
    s = score_shift(r)["c2"]
    assert s.peak_percent > 50.0, s
    k = run("shift-12", noise=0.0)
    assert score_shift(k)["c2"].rms_percent < TARGET / 10      # where the Kalman filter is within 1 %


# ------------------------------------------------------------------ the scorer

def test_scorer_rms_and_peak_as_percentages_of_the_peak():
    t = np.linspace(0.0, 1.0, 101)
    true = np.zeros((101, len(ELEMENTS)))
    true[:, 1] = 100.0 * np.sin(np.pi * t)            # peak 100
    est = true.copy()
    est[:, 1] += 5.0                                   # constant 5 N*m off: RMS 5 %, peak 5 %
    est[50, 4] = 3.0                                   # an element that carries nothing
    s = score_window(t, true, est, 0.0, 1.0)
    assert isinstance(s["c2"], ElementScore)
    assert s["c2"].peak_true == pytest.approx(100.0)
    assert s["c2"].rms_percent == pytest.approx(5.0)
    assert s["c2"].peak_percent == pytest.approx(5.0)
    assert math.isnan(s["b12"].rms_percent) and s["b12"].peak_error == 3.0
    inside = score_window(t, true, est, 0.2, 0.4)      # the window bounds the peak too
    assert inside["c2"].peak_true == pytest.approx(100.0 * np.sin(0.4 * np.pi))
    with pytest.raises(ValueError):
        score_window(t, true, est, 2.0, 3.0)
    with pytest.raises(ValueError):
        score_window(t, true, est[:50], 0.0, 1.0)


def test_shift_window_ends_at_completion_or_after_lock_up_or_open():
    from hm440_tcu.tcu import ShiftRecord
    done = ShiftRecord("1", "2", 1.0, True, "commanded", 1.2, 1.5, 1.7, "")
    assert shift_window(done) == (1.0, 1.7)
    assert shift_window(done, margin=0.05) == (1.0, pytest.approx(1.55))
    flare = ShiftRecord("1", "2", 1.0, True, "commanded", 1.0, math.nan, math.nan, "inertia: flare")
    assert shift_window(flare) == (1.0, pytest.approx(1.8))
