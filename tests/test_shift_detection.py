"""Shift phases found from measured signals (hm440_metrics.shifts) on recorded shifts --
the reference bags and all six single shifts, open and closed loop -- against the
plant's ground truth (friction modes and element torques), which the detector never sees.

Truth: the torque phase starts when the oncoming element first carries torque
(> 1 N*m), the inertia phase when the off-going element leaves capture (seed 5.1:
"the sprag is overrun"), the shift ends when the oncoming element is captured and
stays so (hm440_sim.analysis.shift_phases).
"""
from __future__ import annotations

import os
from types import SimpleNamespace

import numpy as np
import pytest
from conftest import closed_loop

from hm440.report import detect, load_run, run_from_result
from hm440_metrics.shifts import phases_in_order
from hm440_sim.analysis import TORQUE_THRESHOLD_NM, shift_phases
from hm440_sim.friction import MODE_CAPTURED_STATIC

BAGS = os.path.join(os.path.dirname(__file__), "..", "bags")
SHIFTS = ["shift-12", "shift-23", "shift-34", "shift-43", "shift-32", "shift-21"]
# Upshift torque phase: the acceleration answers the oncoming element's torque through
# the drive shaft (first mode ~12 Hz, a quarter period ~20 ms), so it lags by up to that.
TORQUE_LAG_S = (0.0, 0.030)
# Let-go: the off-going slip has to grow to metrics.detection.offgoing_slip (1 rad/s).
LETGO_LAG_S = (0.0, 0.025)
# Lock-up: the oncoming slip inside 1 rad/s against exact capture, either side.
END_TOLERANCE_S = 0.015


def truth(run, shift):
    t = run.column("t")
    after = t >= shift.t_command
    letgo = t[after & (run.column(f"mode_{shift.offgoing}") != MODE_CAPTURED_STATIC)][0]
    carries = t[after & (np.abs(run.column(f"torque_{shift.oncoming}")) > TORQUE_THRESHOLD_NM)][0]
    end = shift_phases(run, SimpleNamespace(t=shift.t_command, from_gear=shift.from_gear,
                                            to_gear=shift.to_gear)).t_end
    return carries, letgo, end


def check_against_truth(run, shift, step: float):
    assert shift.complete and phases_in_order(shift), shift
    assert shift.t_ratio_change >= shift.t_inertia_start, shift
    carries, letgo, end = truth(run, shift)
    if shift.upshift:
        assert TORQUE_LAG_S[0] <= shift.t_torque_start - carries <= TORQUE_LAG_S[1] + step, (shift, carries)
    assert LETGO_LAG_S[0] <= shift.t_inertia_start - letgo <= LETGO_LAG_S[1] + step, (shift, letgo)
    assert abs(shift.t_end - end) <= END_TOLERANCE_S + step, (shift, end)


@pytest.mark.parametrize("controller", ["open", "pid"])
@pytest.mark.parametrize("name", SHIFTS)
def test_phases_of_every_single_shift_match_the_plant_truth(name, controller):
    result = closed_loop(name, controller)
    run = run_from_result(result, f"{name}-{controller}")
    shifts = detect(run)
    scenario_shift = result.scenario.shifts[0]
    assert [(s.from_gear, s.to_gear) for s in shifts] == [(scenario_shift.from_gear, scenario_shift.to_gear)]
    check_against_truth(run, shifts[0], step=1e-3)


@pytest.mark.parametrize("bag, expected, step", [
    ("shift-12-pid", [("1", "2")], 1e-3),
    ("drive-wot-250hz", [("N", "1"), ("1", "2"), ("2", "3"), ("3", "4")], 4e-3),
])
def test_phases_of_the_recorded_bags_come_in_order_and_match_the_truth(bag, expected, step):
    run = load_run(os.path.join(BAGS, bag))
    shifts = detect(run)
    assert [(s.from_gear, s.to_gear) for s in shifts] == [e for e in expected if e[0] != "N"]
    for shift in shifts:
        check_against_truth(run, shift, step)
