"""The robust PID (docs/model.md, "The PID shift law in detail"; docs/tuning.md): a plan that
waits for a lagging element, and integral authority not tied to the derivative loop's
stability, make the 1-2 lock up over the friction spread of the seed's section 6.2."""
import pytest

from hm440.closed_loop import run_closed_loop
from hm440.report import Scoring, run_from_result, score
from hm440_sim.config import load_params
from hm440_sim.scenario import load_scenario
from hm440_tcu.controllers.pid import plan_rate

# Table 6.1's gains on the hand-set scales, the plan by time alone: the PID before the tune
HAND_SET = {"tcu.pid.1-2.gain_scale": 0.005, "tcu.pid.1-2.proportional_authority": 1.0,
            "tcu.pid.1-2.integral_authority": 1.0, "tcu.pid.1-2.plan_slow_error": 0.0,
            "tcu.pid.1-2.plan_hold_error": 0.0, "tcu.pid.1-2.duration": 0.5}


def test_the_plan_rate_is_one_below_the_slow_error_and_zero_at_the_hold_error():
    assert plan_rate(3.0, 4.0, 8.0) == 1.0
    assert plan_rate(6.0, 4.0, 8.0) == pytest.approx(0.5)
    assert plan_rate(8.0, 4.0, 8.0) == 0.0 and plan_rate(50.0, 4.0, 8.0) == 0.0
    assert plan_rate(50.0, 0.0, 0.0) == 1.0              # hold 0: the plan runs by time alone


def one_two(truth_factor: float, belief_overrides: dict) -> dict:
    """shift-12's 1-2 with both of the friction law's A and B (6.11) times ``truth_factor`` on the plant."""
    nominal = load_params(None)
    truth = nominal.with_overrides({name: nominal.value(name) * truth_factor
                                    for name in ("friction.mu_a", "friction.mu_b")})
    belief = nominal.with_overrides(belief_overrides)
    run = run_closed_loop(load_scenario("shift-12"), truth, "pid", belief=belief)
    return score(run_from_result(run, "shift-12"), Scoring.from_params(truth))[0]


def test_a_clutch_with_a_quarter_less_friction_still_locks_smoothly_where_the_hand_set_pid_never_locks():
    """mu 25 % low (A and B, 2.5 sd of Table 6.5's spread): the hand-set PID leaves C2 slipping
    (its integral adds ~20 kPa/s per 10 rad/s of lag); the tuned one locks within the seed's
    0.71 s with a peak jerk in the seed's 8-13 m/s^3."""
    low = one_two(0.75, {})
    assert low["complete"] and low["duration_s"] <= 0.71 and low["peak_jerk"] <= 13.0
    assert not one_two(0.75, HAND_SET)["complete"]
    nominal = one_two(1.0, {})
    assert nominal["complete"] and nominal["peak_jerk"] <= 13.0
    assert abs(low["duration_s"] - nominal["duration_s"]) < 0.05       # the integral made up the friction
