"""The seed's qualitative open-loop results (chapter 5) and the mistimed swaps of Fig. 1.6."""
import numpy as np
import pytest

from hm440_sim.analysis import shift_phases
from hm440_sim.friction import MODE_CAPTURED_STATIC, MODE_OPEN

SEED = ["seed-5.1", "seed-5.2", "seed-5.3"]
SPRAG_FREE_SIGN = {"c1": -1.0, "c3": 1.0}   # slip sign while over-running


def at(result, name, t):
    return float(np.interp(t, result.column("t"), result.column(name)))


@pytest.mark.parametrize("name", SEED)
def test_each_upshift_has_a_torque_phase_then_an_inertia_phase(name, seed_run):
    r = seed_run(name)
    assert [(s.from_gear, s.to_gear) for s in r.scenario.shifts] == [("1", "2"), ("2", "3"), ("3", "4")]
    for s in r.scenario.shifts:
        p = shift_phases(r, s)
        assert s.t <= p.t_torque_start < p.t_inertia_start < p.t_end, p
        # torque phase: torque moves from the off-going to the oncoming element at the old
        # ratio, the turbine keeps speeding up and the output torque sags
        assert at(r, f"torque_{p.offgoing}", p.t_inertia_start) ** 2 < at(r, f"torque_{p.offgoing}", p.t_torque_start) ** 2
        assert abs(at(r, f"torque_{p.oncoming}", p.t_inertia_start)) > 10.0
        assert at(r, "omega_turbine", p.t_inertia_start) > at(r, "omega_turbine", p.t_torque_start)
        window = (r.column("t") >= p.t_torque_start) & (r.column("t") <= p.t_inertia_start)
        assert r.column("torque_output_shaft")[window].min() < at(r, "torque_output_shaft", p.t_torque_start)


@pytest.mark.parametrize("name", SEED)
def test_the_turbine_speed_drops_to_the_new_ratio_in_the_inertia_phase(name, seed_run, plant):
    r = seed_run(name)
    ratios = plant.ratios()
    for s in r.scenario.shifts:
        p = shift_phases(r, s)
        last_held = p.t_inertia_start - 0.002   # the last samples before the off-going element lets go
        before = at(r, "omega_turbine", last_held) / at(r, "omega_carrier2_ring1", last_held)
        assert before == pytest.approx(ratios[s.from_gear], rel=1e-6)
        assert at(r, "omega_turbine", p.t_end) < at(r, "omega_turbine", p.t_inertia_start)
        settled = p.t_end + 0.5
        after = at(r, "omega_turbine", settled) / at(r, "omega_carrier2_ring1", settled)
        assert after == pytest.approx(ratios[s.to_gear], rel=1e-6)


@pytest.mark.parametrize("name", SEED)
def test_sprags_over_run_in_1_2_and_3_4_and_2_3_is_a_swap(name, seed_run):
    r = seed_run(name)
    t = r.column("t")
    for s in r.scenario.shifts:
        p = shift_phases(r, s)
        after = (t > p.t_end + 0.1) & (t < p.t_end + 1.0)
        if p.offgoing in SPRAG_FREE_SIGN:
            # the off-going element is still applied, yet carries nothing and over-runs
            assert np.all(r.column(f"capacity_{p.offgoing}")[after] > 100.0)
            assert np.all(r.column(f"mode_{p.offgoing}")[after] == MODE_OPEN)
            assert np.all(np.sign(r.column(f"slip_{p.offgoing}")[after]) == SPRAG_FREE_SIGN[p.offgoing])
        else:
            # the swap: B12 is released by its own profile while C3 takes over
            assert (s.from_gear, s.to_gear, p.offgoing, p.oncoming) == ("2", "3", "b12", "c3")
            during = (t >= p.t_torque_start) & (t <= p.t_inertia_start)
            both = (np.abs(r.column("torque_b12")[during]) > 5.0) & (np.abs(r.column("torque_c3")[during]) > 5.0)
            assert both.any()
            assert np.all(np.abs(r.column("torque_b12")[after]) < 1.0)
        assert np.all(r.column(f"mode_{p.oncoming}")[after] == MODE_CAPTURED_STATIC)


@pytest.mark.parametrize("name", SEED)
def test_shift_durations_and_speed_at_18_s_are_near_the_seed(name, seed_run):
    """Seed: shifts of about 1 s (section 5.1.1, 5.3.1), about 50 km/h at 18 s (Fig. 5.3)."""
    r = seed_run(name)
    for s in r.scenario.shifts:
        assert 0.6 < shift_phases(r, s).duration < 1.4
    assert 45.0 < 3.6 * at(r, "vehicle_speed", 18.0) < 62.0


def test_flare_when_the_band_lets_go_before_the_clutch_takes_over(seed_run):
    good, flare = seed_run("seed-5.3"), seed_run("flare-2-3")
    t0 = 6.0

    def rise(r):
        w = (r.column("t") > t0) & (r.column("t") < t0 + 1.5)
        return r.column("omega_turbine")[w].max() / at(r, "omega_turbine", t0)
    assert rise(good) < 1.1          # the calibrated swap keeps the turbine in check
    assert rise(flare) > 1.8         # flare: nothing holds, the turbine and engine race up
    w = (flare.column("t") > t0) & (flare.column("t") < t0 + 1.5)
    assert (np.abs(flare.column("torque_b12")[w]) + np.abs(flare.column("torque_c3")[w]) < 1.0).any()
    assert at(flare, "omega_engine", 6.8) > at(good, "omega_engine", 6.8) + 100.0


def test_tie_up_when_the_clutch_applies_before_the_band_lets_go(seed_run):
    good, tie = seed_run("seed-5.3"), seed_run("tieup-2-3")
    t0 = 6.0

    def dip(r):
        w = (r.column("t") > t0) & (r.column("t") < t0 + 1.5)
        return r.column("torque_output_shaft")[w].min()
    assert dip(good) > 0.3 * at(good, "torque_output_shaft", t0)
    assert dip(tie) < 0.0            # tie-up: both hold, the output torque collapses
    w = (tie.column("t") > t0) & (tie.column("t") < t0 + 1.0)
    fighting = (np.abs(tie.column("torque_b12")[w]) > 50.0) & (np.abs(tie.column("torque_c3")[w]) > 50.0)
    assert fighting.any()


@pytest.mark.parametrize("name", SEED + ["flare-2-3", "tieup-2-3"])
def test_no_chattering_and_nothing_non_finite(name, seed_run):
    """Modes change at physical events, never back and forth from one step to the next.

    (A tie-up drives C2 into a real stick-slip cycle at the shaft's frequency, ~40 Hz,
    so only the seed's calibrated runs get a cap on the number of switches.)
    """
    r = seed_run(name)
    assert np.all(np.isfinite(r.data))
    t = r.column("t")
    step = t[1] - t[0]
    for e in ("c1", "c2", "c3", "c4", "b12", "br"):
        switches = t[1:][np.diff(r.column(f"mode_{e}")) != 0]
        if name in SEED:
            assert len(switches) <= 12, (e, switches)
        flips = np.diff(switches) < 1.5 * step
        assert np.sum(flips[1:] & flips[:-1]) == 0, (e, switches)
