"""The sliding-mode TCU (hm440_tcu/controllers/smc.py, seed 6.3) on the plant's true
element torques, and the two-degree-of-freedom shift model it is built on."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hm440.closed_loop import run_closed_loop
from hm440.compare import SHIFT_SCENARIOS
from hm440.report import run_from_result, score
from hm440_sim.config import load_params
from hm440_sim.friction import ELEMENTS, MODE_OPEN
from hm440_sim.kinematics import Kinematics, ShiftModel
from hm440_sim.scenario import load_scenario
from hm440_tcu.controllers import controller_measures, make_controller
from hm440_tcu.controllers.smc import controlled_elements, slip_plan
from hm440_tcu.interface import TORQUE_ESTIMATE, TORQUE_TRUTH
from hm440_tcu.params import tcu_section

SHIFTS = SHIFT_SCENARIOS
FLARE_LIMIT = 10.0          # rad/s above the turbine speed of the gear it should be in (issue 10)
TIE_UP_FRACTION = 0.35      # a downshift's output torque never falls below this of its pre-shift value


@pytest.fixture(scope="module")
def runs():
    cache = {}

    def get(shift: str, controller: str):
        if (shift, controller) not in cache:
            r = run_closed_loop(load_scenario(SHIFTS[shift]), controller=controller)
            cache[(shift, controller)] = (r, score(run_from_result(r, controller))[0])
        return cache[(shift, controller)]
    return get


@pytest.fixture(scope="module")
def kin():
    return Kinematics.from_params(load_params())


@pytest.mark.parametrize("shift", SHIFTS)
def test_the_two_dof_shift_model_holds_on_the_plant(shift, runs, kin):
    """J_in dw_t/dt + J_io dw_out/dt = T_t - sum alpha_e T_e (kinematics.ShiftModel) on the
    plant's own inertia phase (the full Lagrange model, every element's torque): the model
    the sliding surfaces are derived from. Without the coupling J_io the 2-3, 4-3 and 3-2
    residuals are 10-30 times larger."""
    r, _ = runs(shift, "pid")
    s = r.shifts[0]
    m = ShiftModel.build(kin, s.from_gear, s.to_gear)
    t = r.column("t")
    lhs = m.inertia * np.gradient(r.column("omega_turbine"), t) + \
        m.coupling * np.gradient(r.column("omega_carrier2_ring1"), t)
    rhs = r.column("torque_turbine") - sum(m.alpha[e] * r.column(f"torque_{e}") for e in ELEMENTS)
    # up to the capture of the oncoming element (lock_hold before lock-up), a step in the accelerations
    w = (t > s.t_inertia + 0.02) & (t < s.t_lockup - 0.01)
    assert w.sum() > 100
    assert np.max(np.abs(lhs - rhs)[w]) < 2e-3 * np.max(np.abs(r.column("torque_turbine")[w]))


def test_the_slip_plan_goes_from_zero_to_one_smoothly_at_a_flat_rate():
    delay, duration, edge = 0.05, 0.5, 0.075
    ts = np.linspace(0.0, 0.7, 70001)
    p, dp = np.array([slip_plan(t, delay, duration, edge) for t in ts]).T
    assert p[0] == 0.0 and p[-1] == 1.0 and np.all(np.diff(p) >= 0.0)
    np.testing.assert_allclose(np.gradient(p, ts), dp, atol=1e-3)      # dp is p's rate
    flat = (ts > delay + edge + 1e-3) & (ts < delay + duration - edge - 1e-3)
    np.testing.assert_allclose(dp[flat], 1.0 / (duration - edge))       # flat between the blends
    assert np.max(np.abs(np.diff(dp))) < 1e-3                            # no step in the rate
    p_half, _ = slip_plan(delay + duration / 2, delay, duration, duration / 2)
    assert p_half == pytest.approx(0.5)                                  # the cycloidal plan's middle


def test_the_controlled_elements_are_table_6_1s(kin):
    """The elements whose application changes between the gears' apply sets are the ones
    Table 6.1's PIDs command (tcu.pid lists them per shift)."""
    params = load_params()
    sec = tcu_section(params)
    apply_sets = {g: tuple(sec.sub("gear_elements")._leaf(g)["value"]) for g in ("1", "2", "3", "4")}
    pid = sec.sub("pid")
    for key in SHIFTS:
        a, b = key.split("-")
        on, off = controlled_elements(apply_sets, a, b)
        pid_elements = {e for e in ELEMENTS if e in pid.sub(key).node}
        assert {e for e in (on, off) if e} == pid_elements, key


def test_the_torque_feedback_decides_what_the_tcu_measures():
    assert TORQUE_TRUTH in controller_measures("smc", "truth")
    assert TORQUE_ESTIMATE in controller_measures("smc", "estimate")
    assert not {TORQUE_TRUTH, TORQUE_ESTIMATE} & controller_measures("pid", "estimate")
    with pytest.raises(Exception, match="unknown torque feedback"):
        make_controller("smc", load_params(), load_scenario("shift-12"), 1e-3, "oracle")


@pytest.mark.parametrize("shift", SHIFTS)
def test_smc_on_true_torques_completes_every_shift(shift, runs, kin):
    """Ratio held, oncoming element captured, no flare above 10 rad/s, no tie-up."""
    r, q = runs(shift, "smc")
    s = r.shifts[0]
    assert q["complete"] and math.isfinite(s.t_complete) and not s.note, (q["status"], s.note)
    t = r.column("t")
    w_t, w_out = r.column("omega_turbine"), r.column("omega_carrier2_ring1")
    after = (t > s.t_complete + 0.1) & (t < s.t_complete + 0.4)
    np.testing.assert_allclose(w_t[after] / w_out[after], kin.ratio(s.to_gear), rtol=5e-3)   # the new gear
    assert np.all(r.column(f"mode_{q['oncoming']}")[after] != MODE_OPEN)    # captured, holding
    during = (t >= s.t_command) & (t <= s.t_complete)
    upshift = int(s.to_gear) > int(s.from_gear)
    # flare: the turbine above the speed of the gear it should be in (the source gear until the
    # ratio moves in an upshift, the target gear in a downshift)
    reference = kin.ratio(s.from_gear if upshift else s.to_gear) * w_out
    assert np.max((w_t - reference)[during]) < FLARE_LIMIT
    if not upshift:
        pre = r.column("torque_output_shaft")[(t > s.t_command - 0.1) & (t < s.t_command)].mean()
        assert np.min(r.column("torque_output_shaft")[during]) > TIE_UP_FRACTION * pre


@pytest.mark.parametrize("shift", ["1-2", "3-2"])
def test_smc_shifts_as_well_as_pid_and_far_better_than_open_loop(shift, runs):
    """MAP and output-torque overshoot no worse than PID's and at least 50 % below open loop's
    (the seed: ~50 % less acceleration magnitude, Fig. 6.52)."""
    smc, pid, open_loop = (runs(shift, c)[1] for c in ("smc", "pid", "open"))
    assert smc["map"] <= pid["map"]
    assert smc["map"] <= 0.5 * open_loop["map"]
    assert smc["output_torque_overshoot_pct"] <= 0.5 * open_loop["output_torque_overshoot_pct"]
    if shift == "1-2":
        assert smc["output_torque_overshoot_pct"] <= pid["output_torque_overshoot_pct"]


def test_smc_3_2_output_torque_overshoot_no_worse_than_pid(runs):
    """C3's release after lock-up shaped on the shaft mode (release_decay, docs/smc.md): 0.33 %
    against the PID's 0.46 % (0.81 % with the PID's linear 0.15 s release)."""
    smc, pid = (runs("3-2", c)[1] for c in ("smc", "pid"))
    assert smc["output_torque_overshoot_pct"] <= pid["output_torque_overshoot_pct"]


def test_smc_3_2_output_torque_overshoot_stays_where_it_is(runs):
    """A regression bound on the criterion above (measured 0.33 %)."""
    assert runs("3-2", "smc")[1]["output_torque_overshoot_pct"] < 0.38


def test_the_3_2_release_is_shaped_and_the_others_linear():
    """The off-going C3 of a power-on 3-2 lets go from 0 to 1 over lockup_ramp at a rate decaying
    as exp(-release_decay t); the oncoming element and the other shifts' elements go linearly."""
    params = load_params()
    family = make_controller("smc", params, load_scenario(SHIFTS["3-2"]), 1e-3).family
    law = family.start("3", "2", True)
    ramp, sigma = law.lockup_ramp, law.design.release_decay
    assert sigma > 0.0
    x = np.linspace(0.0, ramp, 11)
    f = [law.lockup_fraction("c3", v) for v in x]
    assert f[0] == 0.0 and f[-1] == pytest.approx(1.0) and law.lockup_fraction("c3", 2 * ramp) == 1.0
    assert np.all(np.diff(f) > 0.0) and np.all(np.diff(f, 2) < 0.0)        # a decaying rate
    assert f[5] == pytest.approx((1 - math.exp(-sigma * ramp / 2)) / (1 - math.exp(-sigma * ramp)))
    assert law.lockup_fraction("b12", ramp / 2) == pytest.approx(0.5)
    up = family.start("1", "2", True)
    assert up.lockup_fraction("c2", up.lockup_ramp / 4) == pytest.approx(0.25)


def test_smc_power_off_3_2_waits_for_the_release():
    """Closed throttle (coastdown), B12 pulls the driven turbine up only once C3 has let go:
    no tie-up jerk (the plan starting at the command gave 78 m/s^3)."""
    r = run_closed_loop(load_scenario("coastdown"), controller="smc")
    qs = {(q["from_gear"], q["to_gear"]): q for q in score(run_from_result(r, "smc"))}
    q = qs[("3", "2")]
    assert q["complete"] and q["peak_jerk"] < 5.0


@pytest.mark.parametrize("shift", SHIFTS)
def test_smc_on_the_kalman_estimates_shifts_like_smc_on_the_truth(shift, runs):
    """SMC(estimator): every shift completes without a fallback, MAP within 25 % of the
    oracle's, with the speed sensors' assumed noise (0.05 rad/s) on."""
    _, oracle = runs(shift, "smc")
    truth = load_params(None, {"sensors.speed_noise_sd": 0.05})
    r = run_closed_loop(load_scenario(SHIFTS[shift]), params=truth, belief=load_params(), controller="smc",
                        torques="estimate", estimator="kalman")
    (q,) = score(run_from_result(r, "smc-kalman"))
    assert q["complete"] and not r.shifts[0].note
    assert abs(q["map"] - oracle["map"]) <= 0.25 * oracle["map"]


def test_the_seeds_thau_observer_fails_beside_smc_on_true_torques():
    """Seed 6.4.2 (Figs. 6.61-6.64): SMC runs on the true torques, the Thau observer beside
    it; its C2 estimate is off by more than 50 % of C2's peak torque during the 1-2."""
    from hm440_metrics.estimation import score_shift
    r = run_closed_loop(load_scenario("shift-12"), controller="smc", torques="truth", estimator="thau")
    assert r.shifts[0].note == ""                        # the oracle's shift, untouched by the observer
    assert score_shift(r)["c2"].peak_percent > 50.0


def test_hm440_compare_writes_the_table_the_json_and_the_figures(tmp_path):
    from conftest import hm440
    out = hm440("compare", "--shifts", "3-2", "--out", str(tmp_path))
    assert out.returncode == 0, out.stderr
    import json
    data = json.load(open(tmp_path / "comparison.json"))
    rows = {row["variant"]: row for row in data["shifts"]["3-2"]}
    assert list(rows) == ["open", "pid", "smc-truth", "smc-thau", "smc-kalman"]
    assert "estimator" in rows["smc-kalman"] and "estimator" not in rows["smc-truth"]
    table = (tmp_path / "comparison.md").read_text()
    assert "| smc-kalman | yes |" in table
    for name in ("smc_vs_open", "smc_pressures", "estimates"):
        assert (tmp_path / f"3-2_{name}.png").stat().st_size > 10_000
    assert hm440("compare", "--shifts", "1-5").returncode == 2


def test_a_switching_term_with_a_boundary_layer_keeps_the_shift():
    """eta > 0 (6.23 with a switching term, linear within +-phi of the surface): the 1-2
    still completes and shifts about as well (the packaged eta = 0, the seed's law)."""
    tree = load_params(None, {"tcu.smc.switching_gain": 50.0, "tcu.smc.boundary_layer": 2.0})
    r = run_closed_loop(load_scenario("shift-12"), params=tree, belief=tree, controller="smc")
    (q,) = score(run_from_result(r, "smc-eta"))
    assert q["complete"] and not r.shifts[0].note and q["peak_jerk"] < 20.0


def test_torques_for_a_controller_that_reads_none_is_one_line_and_exit_2(tmp_path):
    from conftest import hm440
    out = hm440("sim", "shift-12", "--plant-only", "--controller", "pid", "--torques", "kalman",
                "--out", str(tmp_path), "--no-plots")
    assert out.returncode == 2 and "reads no element torques" in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1
