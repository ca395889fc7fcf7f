"""TCU logic (hm440_tcu): schedule, PID, sequencer and the closed loop with the plant.

Shift acceptance (every single-shift scenario under PID, checked on the plant's
ground truth):

* the new gear ratio is held at the end (w_t / w_out within 0.1 % of the gear's);
* the oncoming element is captured-static (analysis.shift_phases);
* duration (command -> oncoming held) within DURATION_BAND: the seed's PID 1-2
  shifts last 0.68 s on average, 0.71 s at most (Monte Carlo, section 6.2); the
  upper bound adds ~10 %. The lower bound excludes a slammed engagement (the
  literal Table 6.1 gains lock C2 in ~0.1 s);
* no flare: the turbine never runs more than FLARE_LIMIT above the faster of the
  two gears' turbine speeds (the seed's flare, Fig. 1.6, is ~3x);
* no tie-up: the output torque never falls below TIEUP_FRACTION of its value at
  the command (an upshift's torque phase itself drops it to about the ratio of
  the two gears, 0.54 in 1-2), and the off-going element carries nothing once
  the shift is over;
* shift quality: peak jerk below JERK_LIMIT and at most half the open-loop
  profile's on the same scenario (the seed's Monte Carlo PID 1-2: 8-13 m/s^3).
"""
from __future__ import annotations

import copy
import math

import numpy as np
import pytest

from hm440_sim.analysis import shift_elements, shift_phases
from hm440_sim.config import ConfigError, ParamTree, load_params
from hm440_sim.friction import ELEMENTS, MODE_CAPTURED_STATIC
from hm440_sim.scenario import Shift, load_scenario
from hm440_sim.topics import SPEED_NAMES
from conftest import closed_loop
from hm440.closed_loop import run_closed_loop
from hm440_tcu.controllers import make_controller
from hm440_tcu.controllers.pid import PID, PidFamily, load_pid_designs, progress_plan
from hm440_tcu.interface import Measurements
from hm440_sim.kinematics import Kinematics, ShiftModel
from hm440_tcu.schedule import ScheduleTracker, ShiftSchedule
from hm440_tcu.sequencer import COMPLETE, IDLE, LOCKUP, TORQUE
from hm440_tcu.tcu import TransmissionControlUnit

SHIFT_SCENARIOS = ["shift-12", "shift-23", "shift-34", "shift-43", "shift-32", "shift-21"]
DURATION_BAND = (0.3, 0.8)      # s
FLARE_LIMIT = 10.0              # rad/s
TIEUP_FRACTION = 0.35
JERK_LIMIT = 20.0               # m/s^3



@pytest.fixture(scope="module")
def params():
    return load_params()


@pytest.fixture(scope="module")
def kin(params):
    return Kinematics.from_params(params)


# --------------------------------------------------------------------------- schedule

def _schedule(debounce=0.2):
    th = (0.0, 90.0)
    up = {("1", "2"): (4.0, 6.0), ("2", "3"): (8.0, 10.0), ("3", "4"): (12.0, 14.0)}
    down = {("2", "1"): (3.0, 4.0), ("3", "2"): (6.0, 8.0), ("4", "3"): (10.0, 12.0)}
    return ShiftSchedule(th, up, down, debounce, min_hysteresis=1.0)


def test_schedule_lines_and_hysteresis():
    s = _schedule()
    assert s.upshift_speed("1", 45.0) == pytest.approx(5.0)       # linear in throttle
    assert s.upshift_speed("1", 200.0) == pytest.approx(6.0)      # held outside the table
    assert s.desired("1", 45.0, 5.1) == "2"
    assert s.desired("1", 45.0, 4.9) == "1"
    # inside the band between the 2-1 line (3.5 at 45 deg) and the 1-2 line (5.0): keep the gear
    assert s.desired("2", 45.0, 4.0) == "2"
    assert s.desired("1", 45.0, 4.0) == "1"
    assert s.desired("2", 45.0, 3.4) == "1"
    # one gear at a time, never below 1st or above 4th, never out of N
    assert s.desired("1", 0.0, 30.0) == "2"
    assert s.desired("4", 0.0, 30.0) == "4"
    assert s.desired("1", 0.0, 0.0) == "1"
    assert s.desired("N", 90.0, 30.0) == "N"


def test_schedule_rejects_lines_without_hysteresis():
    up = {("1", "2"): (4.0,), ("2", "3"): (8.0,), ("3", "4"): (12.0,)}
    down = {("2", "1"): (3.5,), ("3", "2"): (6.0,), ("4", "3"): (10.0,)}
    with pytest.raises(ValueError, match="below"):
        ShiftSchedule((0.0,), up, down, 0.2, min_hysteresis=1.0)


def test_schedule_debounce():
    tr = ScheduleTracker(_schedule(debounce=0.2))
    dt = 1e-3
    # above the 1-2 line for 0.15 s, then back below: no shift
    for k in range(150):
        assert tr.update(k * dt, "1", 90.0, 6.5) is None
    assert tr.update(0.150, "1", 90.0, 5.5) is None
    # above again: the shift comes 0.2 s after the crossing, not before
    t0 = 0.151
    fired = None
    for k in range(400):
        t = t0 + k * dt
        if tr.update(t, "1", 90.0, 6.5) is not None:
            fired = t
            break
    assert fired == pytest.approx(t0 + 0.2, abs=1.5 * dt)
    # a throttle lift that moves the line under the speed restarts nothing it should not
    tr.reset()
    assert tr.update(0.0, "2", 90.0, 3.0) is None          # below 2-1 at WOT (4.0)
    assert tr.update(0.1, "2", 0.0, 3.0) is None           # closed throttle: 2-1 line at 3.0 -> keep 2nd
    assert tr.pending is None


def test_schedule_from_params_wot_launch_points(params):
    s = ShiftSchedule.from_params(params)
    # WOT lines sit where the chapter-5 launch is at ~2.3, 5.8 and 13.8 s (Fig. 5.3's 2.5, 6, 14 s
    # less debounce and filter lag) and closed-throttle downshifts keep the engine above idle
    assert 4.2 < s.upshift_speed("1", 90.0) < 5.0
    assert 8.0 < s.upshift_speed("2", 90.0) < 9.0
    assert 13.0 < s.upshift_speed("3", 90.0) < 14.2
    assert s.downshift_speed("2", 0.0) < s.downshift_speed("3", 0.0) < s.downshift_speed("4", 0.0)


# --------------------------------------------------------------------------- PID

def test_pid_clamps_output():
    pid = PID(kp=1e5, ki=4e5, kd=1e4, lo=0.0, hi=1e6, derivative_filter=0.005)
    rng = np.random.default_rng(1)
    for _ in range(2000):
        u = pid.update(float(rng.normal(0.0, 50.0)), 1e-3)
        assert 0.0 <= u <= 1e6
    assert 0.0 <= pid.integral <= 1e6


def test_pid_anti_windup_recovers_at_once():
    dt = 1e-3
    pid = PID(kp=1000.0, ki=5e4, kd=0.0, lo=0.0, hi=1e6)
    out = [pid.update(50.0, dt) for _ in range(3000)]      # 3 s of a large positive error
    assert out[-1] == 1e6 and out.index(1e6) < 500          # saturated within 0.4 s, held there
    # a plain integrator would now hold ki * 50 * 3 = 7.5e6 Pa and need ~3 s to unwind;
    # with conditional integration the integral stopped at the clamp
    assert pid.integral <= 1e6
    steps = 0
    while pid.update(-50.0, dt) >= 1e6:                     # the error reverses
        steps += 1
        assert steps < 5                                     # leaves the clamp at once
    assert pid.output < 1e6 - 1000.0 * 50.0 * 1.5


def test_pid_conditional_integration_at_lower_clamp():
    pid = PID(kp=0.0, ki=1e4, kd=0.0, lo=0.0, hi=1e6)
    for _ in range(1000):
        assert pid.update(-10.0, 1e-3) == 0.0
    assert pid.integral == 0.0
    u = pid.update(10.0, 1e-3)
    assert u == pytest.approx(1e4 * 10.0 * 1e-3)


def test_pid_bumpless_reset():
    pid = PID(kp=2000.0, ki=100.0, kd=0.0, lo=0.0, hi=1e6)
    pid.reset(output=3e5, error=10.0)
    assert pid.update(10.0, 1e-3) == pytest.approx(3e5 + 100.0 * 10.0 * 1e-3)


def test_progress_plan():
    assert progress_plan(0.0, 0.1, 0.5) == 0.0
    assert progress_plan(0.35, 0.1, 0.5) == pytest.approx(0.5)
    assert progress_plan(0.7, 0.1, 0.5) == 1.0
    assert progress_plan(0.0, 0.0, 0.0) == 1.0          # no plan: the seed's s -> 0 regulator


def test_pid_designs_keep_table_6_1(params):
    d = load_pid_designs(params)
    c2 = d[("1", "2")].channels[0]
    assert (c2.element, c2.reference, c2.desired, c2.role) == ("c2", "carrier1_ring2", "turbine", "apply")
    assert (c2.kp, c2.ki, c2.kd) == (1e5, 4e5, 1e4)                 # 100 kPa/(rad/s), 400, 10
    elems = {k: {c.element: c.role for c in v.channels} for k, v in d.items()}
    assert elems[("2", "3")] == {"c3": "apply", "b12": "release"}
    assert elems[("3", "2")] == {"c3": "release", "b12": "apply"}
    assert elems[("4", "3")] == {"c4": "release"} and elems[("2", "1")] == {"c2": "release"}
    c3 = [c for c in d[("3", "2")].channels if c.element == "c3"][0]
    assert c3.desired_factor == pytest.approx(1.863)
    assert all(design.gain_scale > 0.0 and design.integral_authority > 0.0 for design in d.values())


def test_kinematics_from_design(kin):
    assert kin.ratio("1") == pytest.approx(2.921, abs=1e-3)
    assert kin.ratio("4") == pytest.approx(0.705, abs=1e-3)
    assert kin.per_output["2"]["sun1"] / kin.ratio("2") == pytest.approx(1.863, abs=1e-3)
    m = ShiftModel.build(kin, "3", "4")
    assert 1.0 / m.alpha["c4"] == pytest.approx(-0.295, abs=1e-3)    # C4 holds 0.295 T_t in 4th


# --------------------------------------------------------------------------- TCU object

def make_tcu(params, shifts=(), gear="1", schedule=False):
    """The PID TCU on ``params``, 1 ms control period."""
    return TransmissionControlUnit(params, PidFamily(params, Kinematics.from_params(params), 1e-3), list(shifts),
                                   gear, 1e-3, schedule=schedule)


def step(tcu, t, speeds, throttle=90.0):
    return tcu.step(Measurements(t, speeds, np.array([throttle, 13.5, 0.0])))


def _speeds(kin, gear, w_out, w_e=200.0):
    m = kin.per_output[gear]
    v = {n: m[n] * w_out for n in ("turbine", "sun1", "carrier1_ring2", "sun2", "carrier2_ring1")}
    v["engine"] = w_e
    v["wheel"] = w_out / kin.final_drive_ratio
    return np.array([v[n] for n in SPEED_NAMES])


def test_tcu_holds_gear_and_rejects_bad_inputs(params, kin):
    tcu = make_tcu(params, gear="2")
    cmd = step(tcu, 0.0, _speeds(kin, "2", 50.0))
    assert list(cmd) == [1e6, 1e6, 0.0, 0.0, 1e6, 0.0]               # C1 C2 B12 (gear_elements)
    assert (tcu.gear, tcu.target_gear, tcu.phase) == ("2", "2", IDLE)
    bad = _speeds(kin, "2", 50.0)
    bad[2] = math.nan
    for args in ((0.001, bad, 90.0), (0.002, _speeds(kin, "2", 50.0), math.nan), (0.003, [1.0, 2.0], 90.0),
                 (0.004, None, 90.0)):
        out = step(tcu, *args)
        assert np.array_equal(out, cmd)
    assert tcu.bad_inputs == 4
    assert tcu.gear == "2" and tcu.events == []


def test_tcu_nan_mid_shift_holds_last_command(params, kin):
    tcu = make_tcu(params, [Shift(0.0, "1", "2")])
    for k in range(50):
        last = step(tcu, k * 1e-3, _speeds(kin, "1", 40.0, 195.0))
    assert tcu.phase == TORQUE
    nan = np.full(7, math.nan)
    assert np.array_equal(step(tcu, 0.05, nan), last)
    assert tcu.phase == TORQUE


def test_tcu_is_deterministic_and_uses_only_its_inputs(params):
    """Replaying what the TCU measured in a closed-loop run into a fresh TCU gives the same commands."""
    seen = []

    def record(t, speeds):
        seen.append((t, speeds.copy()))
        return speeds

    sc = load_scenario("shift-23")
    r = run_closed_loop(sc, speed_filter=record)
    tcu = make_controller("pid", params, sc, 1e-3)
    replay = np.array([step(tcu, t, speeds) for t, speeds in seen])
    assert np.array_equal(replay, r.commands)
    assert [(e.t, e.phase) for e in tcu.events] == [(e.t, e.phase) for e in r.events]


def test_unknown_controllers_and_skipping_shifts_are_refused(params):
    with pytest.raises(ConfigError, match="unknown controller 'nope'.*registered: profile, open, pid"):
        make_controller("nope", params, load_scenario("shift-12"), 1e-3)
    with pytest.raises(ValueError, match="one gear"):
        make_tcu(params, [Shift(1.0, "4", "2")], "4")


def test_tcu_commanded_shift_from_another_gear_is_skipped(params, kin):
    tcu = make_tcu(params, [Shift(0.0, "2", "3")])
    step(tcu, 0.0, _speeds(kin, "1", 40.0))
    assert tcu.gear == "1" and tcu.phase == IDLE
    assert tcu.events[0].phase == IDLE and "skipped" in tcu.events[0].note


def test_tcu_engages_from_neutral_at_once(params, kin):
    tcu = make_tcu(params, [Shift(0.0, "N", "1")], "N", schedule=True)
    cmd = step(tcu, 0.0, np.array([60.0, 0, 0, 0, 0, 0, 0]))
    assert tcu.gear == "1" and list(cmd) == [1e6, 0.0, 0.0, 0.0, 1e6, 0.0]


def test_tcu_param_errors_name_the_field(params):
    raw = copy.deepcopy(dict(params.raw))
    del raw["tcu"]["pid"]["1-2"]["c2"]["kd"]
    with pytest.raises(ConfigError, match=r"tcu\.pid\.1-2\.c2\.kd"):
        make_tcu(ParamTree("x.yaml", raw))
    raw = copy.deepcopy(dict(params.raw))
    raw["tcu"]["schedule"]["down_21"]["value"] = [9.0] * 6
    with pytest.raises(ConfigError, match="tcu.schedule"):
        make_tcu(ParamTree("x.yaml", raw), schedule=True)


# --------------------------------------------------------------------------- closed loop, single shifts

def _check_shift(r):
    sc = r.scenario
    shift = sc.shifts[0]
    t = r.column("t")
    ph = shift_phases(r, shift)
    oncoming, offgoing = shift_elements(shift.from_gear, shift.to_gear)
    kin = r.tcu.kin
    ratio = r.column("omega_turbine") / r.column("omega_carrier2_ring1")
    end = t >= t[-1] - 0.3
    out = {"duration": ph.duration}
    out["ratio_error"] = float(np.max(np.abs(ratio[end] / kin.ratio(shift.to_gear) - 1.0)))
    out["captured"] = bool(np.all(r.column(f"mode_{oncoming}")[end] == MODE_CAPTURED_STATIC))
    win = (t >= shift.t) & (t <= ph.t_end)
    top = np.maximum(kin.ratio(shift.from_gear), kin.ratio(shift.to_gear)) * r.column("omega_carrier2_ring1")
    out["flare"] = float(np.max((r.column("omega_turbine") - top)[win]))
    tq = r.column("torque_output_shaft")
    out["tq_ratio_min"] = float(tq[win].min() / tq[np.searchsorted(t, shift.t)])
    out["offgoing_after"] = float(np.max(np.abs(r.column(f"torque_{offgoing}")[end])))
    out["jerk"] = float(np.max(np.abs(r.column("jerk")[(t >= shift.t) & (t <= ph.t_end + 0.5)])))
    return out


@pytest.mark.parametrize("name", SHIFT_SCENARIOS)
def test_pid_shift_completes(name):
    r = closed_loop(name)
    m = _check_shift(r)
    shift = r.scenario.shifts[0]
    assert r.tcu.gear == shift.to_gear and r.tcu.phase == IDLE
    assert m["ratio_error"] < 1e-3, m
    assert m["captured"], m
    assert DURATION_BAND[0] <= m["duration"] <= DURATION_BAND[1], m
    assert m["flare"] < FLARE_LIMIT, m
    assert m["tq_ratio_min"] > TIEUP_FRACTION, m
    assert m["offgoing_after"] < 1.0, m
    assert m["jerk"] < JERK_LIMIT, m
    # the TCU saw the phases in order, from its measurements
    phases = [e.phase for e in r.events]
    assert phases[0] == TORQUE and phases[-1] == COMPLETE and LOCKUP in phases
    rec = r.shifts[0]
    assert rec.t_command == pytest.approx(shift.t, abs=1.5e-3)
    assert rec.t_command <= rec.t_inertia <= rec.t_lockup <= rec.t_complete
    # the TCU's own lock-up time is close to the plant's capture (within 0.1 s)
    assert abs(rec.t_lockup - shift_phases(r, shift).t_end) < 0.1


@pytest.mark.parametrize("name", SHIFT_SCENARIOS)
def test_pid_beats_open_loop_jerk(name):
    pid = _check_shift(closed_loop(name))
    opn = _check_shift(closed_loop(name, "open"))
    assert opn["captured"] and opn["ratio_error"] < 1e-3       # the open-loop profiles shift too
    assert pid["jerk"] <= 0.5 * opn["jerk"], (pid, opn)


def test_table_6_1_gains_unscaled_ring(params):
    """With gain_scale 1 (Table 6.1's 1-2 gains as printed, in SI) the C2 command is bang-bang."""
    raw = copy.deepcopy(dict(params.raw))
    raw["tcu"]["pid"]["1-2"]["gain_scale"]["value"] = 1.0
    r = run_closed_loop(load_scenario("shift-12"), params=ParamTree("literal.yaml", raw))
    rec = r.shifts[0]
    t = r.column("t")
    c2 = r.commands[:, ELEMENTS.index("c2")][(t > rec.t_command) & (t < rec.t_lockup)]
    at_limits = np.mean((c2 <= 1.0) | (c2 >= 0.99e6))
    toggles = np.count_nonzero(np.diff((c2 >= 0.99e6).astype(int)))
    assert at_limits > 0.5 and toggles > 20
    scaled = _check_shift(closed_loop("shift-12"))
    assert _check_shift(r)["jerk"] > 3.0 * scaled["jerk"]


def test_upshift_pressures_look_like_chapter_6():
    """1-2: C2 built up in the torque phase to a few hundred kPa, then to ~1000 kPa at lock-up (Fig. 6.4)."""
    r = closed_loop("shift-12")
    rec = r.shifts[0]
    t = r.column("t")
    p = r.column("pressure_c2")
    mid = (t > rec.t_inertia) & (t < rec.t_lockup)
    assert 2.5e5 < np.median(p[mid]) < 7e5
    assert p[-1] == pytest.approx(1e6, rel=0.01)
    # 2-3: B12 at zero by the end of the torque phase (Fig. 6.10)
    r = closed_loop("shift-23")
    rec = r.shifts[0]
    t = r.column("t")
    assert np.all(r.column("pressure_b12")[t > rec.t_inertia + 0.1] < 3e4)


# --------------------------------------------------------------------------- drives

def test_drive_wot_shifts_near_seed_times():
    r = closed_loop("drive-wot")
    ups = [s for s in r.shifts if s.source == "schedule"]
    assert [(s.from_gear, s.to_gear) for s in ups] == [("1", "2"), ("2", "3"), ("3", "4")]
    for s, target in zip(ups, (2.5, 6.0, 14.0)):
        assert abs(s.t_command - target) < 0.3, s
        assert not math.isnan(s.t_complete) and "timeout" not in s.note
    assert r.tcu.gear == "4"
    v18 = float(np.interp(18.0, r.column("t"), r.column("vehicle_speed"))) * 3.6
    assert 45.0 < v18 < 60.0                      # seed Fig. 5.3: ~50 km/h at 18 s


def test_coastdown_reaches_first():
    r = closed_loop("coastdown")
    downs = [(s.from_gear, s.to_gear) for s in r.shifts]
    assert downs == [("4", "3"), ("3", "2"), ("2", "1")]
    assert all(not s.power_on for s in r.shifts)
    assert r.tcu.gear == "1"
    assert r.column("omega_engine").min() > 40.0             # idles, never stalls
    assert np.max(np.abs(r.column("jerk"))) < JERK_LIMIT
