"""Engine protection a real ECU and TCU give (issue 13, item 9): a rev limiter, idle-speed
control, and a TCU that refuses a downshift that would over-rev the engine."""
from __future__ import annotations

import numpy as np
import pytest
from conftest import constant, make_scenario

from hm440_sim.powertrain import InitialConditions, Powertrain, Variants
from hm440_sim.simulate import run

EP = Powertrain().ep
FAST = Variants(friction="woods", shaft="compliant", actuator="fast")


def neutral(throttle: float, omega_engine: float, duration: float = 10.0):
    return run(make_scenario(duration, FAST, InitialConditions(omega_engine=omega_engine, throttle=throttle, gear="N"),
                             driver={"throttle": constant(throttle)}))


def test_the_rev_limiter_holds_a_free_revving_engine():
    """Wide-open throttle in neutral (the fail-safe): the seed's engine free-revved to 5720 rpm."""
    r = neutral(90.0, 100.0, duration=6.0)
    w = r.column("omega_engine")
    assert w.max() > EP.rev_limit_start                      # it gets there ...
    assert w.max() < EP.rev_limit                            # ... and no further
    late = r.column("t") > 3.0
    assert np.ptp(w[late]) < 0.1 * (EP.rev_limit - EP.rev_limit_start)   # held, not bouncing off it


@pytest.mark.parametrize("start", [150.0, 40.0])
def test_a_closed_throttle_idles_instead_of_stalling(start):
    r = neutral(0.0, start)
    w, t = r.column("omega_engine"), r.column("t")
    assert w.min() > 0.5 * EP.idle_speed                     # never near a stall
    late = t > 7.0
    assert abs(w[late].mean() - EP.idle_speed) < 0.5 and np.ptp(w[late]) < 0.5   # at idle, no hunting


def test_without_the_idle_control_the_same_engine_stalls():
    """The case the control exists for (what the seed's engine did with the throttle closed)."""
    from hm440_sim.config import load_params
    plant = Powertrain(load_params(None, [("engine.idle_bypass_base", 0.0), ("engine.idle_bypass_gain", 0.0),
                                          ("engine.idle_bypass_integral_gain", 0.0)]), FAST)
    scn = make_scenario(10.0, FAST, InitialConditions(omega_engine=150.0, throttle=0.0, gear="N"),
                        driver={"throttle": constant(0.0)})
    assert run(scn, plant=plant).column("omega_engine")[-1] < 1.0


def test_the_tcu_refuses_a_downshift_that_would_over_rev_the_engine():
    from hm440.closed_loop import run_closed_loop
    from hm440_sim.scenario import load_scenario
    scn = load_scenario("shift-21")
    fast = InitialConditions(**{**scn.initial.__dict__, "vehicle_speed": 19.0, "omega_engine": 290.0})
    scn.initial = fast                                        # 2nd at 68 km/h: 1st would turn 508 rad/s
    r = run_closed_loop(scn, controller="pid")
    refused = [e for e in r.events if e.note.startswith("refused")]
    assert len(refused) == 1 and (refused[0].from_gear, refused[0].to_gear) == ("2", "1")
    assert r.tcu.gear == "2" and r.shifts == []
    assert r.column("omega_engine").max() < EP.rev_limit_start
