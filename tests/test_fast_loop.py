"""The fused closed loop (hm440.fast_loop) against the Python loop it replaces, and the
per-run setup the studies lean on (parameter trees, kinematics, stamps, gear keys)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hm440.closed_loop import run_closed_loop
from hm440.fast_loop import EVENT_HEADROOM
from hm440_metrics.shifts import _gear_events, gear_key
from hm440_sim.config import load_params
from hm440_sim.kinematics import Kinematics
from hm440_sim.powertrain import Powertrain
from hm440_sim.scenario import load_scenario
from hm440_sim.topics import seconds_of, stamp_ns_of, stamp_time
from hm440_tcu.controllers import make_controller
from hm440_tcu.layout import EV_WIDTH

ARRAYS = ("data", "commands", "gear", "target_gear", "control_t", "control_speeds")


def assert_same_run(a, b):
    for name in ARRAYS:
        assert np.array_equal(getattr(a, name), getattr(b, name)), name
    assert a.phase == b.phase
    assert repr(a.events) == repr(b.events)
    assert repr(a.shifts) == repr(b.shifts)
    assert (a.tcu.gear, a.tcu.target_gear, a.tcu.phase) == (b.tcu.gear, b.tcu.target_gear, b.tcu.phase)


@pytest.mark.parametrize("shift", ["12", "23", "34", "43", "32", "21"])
@pytest.mark.parametrize("controller", ["pid", "open", "smc"])
def test_fused_loop_is_the_python_loop(shift, controller):
    """Every trace value, command, phase, event and shift record bit for bit."""
    scenario = load_scenario(f"shift-{shift}")
    python = run_closed_loop(scenario, controller=controller, fused=False)
    fused = run_closed_loop(scenario, controller=controller, fused=True)
    assert not python.stats["fused_loop"] and fused.stats["fused_loop"]
    assert fused.shifts and math.isfinite(fused.shifts[0].t_complete)     # a shift ran to its end
    assert_same_run(python, fused)


@pytest.mark.parametrize("name", ["drive-wot", "coastdown"])
def test_fused_loop_runs_the_shift_schedule(name):
    """The schedule's shifts (three upshifts at full throttle, three coasting downshifts)
    come at the same step, with the same events and records, in both loops."""
    scenario = load_scenario(name)
    python = run_closed_loop(scenario, fused=False)
    fused = run_closed_loop(scenario, fused=True)
    assert [s.source for s in fused.shifts].count("schedule") == 3
    assert_same_run(python, fused)


@pytest.mark.parametrize("sensors", [{"sensors.speed_noise_sd": 0.05},
                                     {"sensors.speed_noise_sd": 0.02, "sensors.speed_resolution": 0.01,
                                      "sensors.speed_lag": 0.002}])
@pytest.mark.parametrize("shift", ["12", "32"])
def test_fused_loop_runs_the_estimator_on_what_the_sensors_read(shift, sensors):
    """SMC on the Kalman filter's estimates of noisy, lagged, quantised speeds: every
    reading, estimate and command bit for bit, and the estimator's final state."""
    scenario = load_scenario(f"shift-{shift}")
    truth = load_params().with_overrides(sensors)
    runs = {fused: run_closed_loop(scenario, truth, controller="smc", estimator="kalman", torques="estimate",
                                   fused=fused) for fused in (False, True)}
    assert runs[True].stats["fused_loop"] and not runs[False].stats["fused_loop"]
    assert_same_run(runs[False], runs[True])
    assert np.array_equal(runs[False].estimates, runs[True].estimates)
    assert np.array_equal(runs[False].observer.x, runs[True].observer.x)
    assert np.ptp(runs[True].estimates) > 0.0 and math.isfinite(runs[True].shifts[0].t_complete)


def test_fused_loop_empties_a_full_event_log():
    """A log with room for one step's events only: the loop hands back to Python each time
    it fills, and nothing is lost or reordered."""
    scenario = load_scenario("shift-43")
    params = load_params()
    python = run_closed_loop(scenario, params, "open", fused=False)
    tcu = make_controller("open", params, scenario, 1e-3)
    tcu.arrays.ev = np.zeros((EVENT_HEADROOM + 1, EV_WIDTH))
    fused = run_closed_loop(scenario, params, tcu=tcu, fused=True)
    assert_same_run(python, fused)
    assert len(fused.events) > 2


def test_fused_loop_runs_only_what_it_can():
    scenario = load_scenario("shift-12")
    assert run_closed_loop(scenario, controller="pid", stop_after=5).stats["fused_loop"]
    with pytest.raises(ValueError, match="not a shift-by-shift TCU"):
        run_closed_loop(scenario, controller="profile", stop_after=5, fused=True)
    with pytest.raises(ValueError, match="ThauObserver is not compiled"):
        run_closed_loop(scenario, controller="pid", estimator="thau", stop_after=5, fused=True)
    tcu = make_controller("smc", load_params(), scenario, 1e-3)
    tcu.step = tcu.step                 # a step replaced on the instance (a test's fault injection) runs in Python
    assert not run_closed_loop(scenario, tcu=tcu, stop_after=5).stats["fused_loop"]
    with pytest.raises(ValueError, match="speed filter"):
        run_closed_loop(scenario, controller="pid", stop_after=5, fused=True, speed_filter=lambda t, y: y)
    assert not run_closed_loop(scenario, controller="pid", stop_after=5, speed_filter=lambda t, y: y).stats["fused_loop"]


def test_compiled_stamp_time_is_the_stamp_round_trip():
    rng = np.random.default_rng(7)
    times = np.concatenate([rng.uniform(0.0, 1e3, 20000), (np.arange(5000) + 0.5) * 1e-9, np.arange(0.0, 3.0, 1e-3)])
    for t in times.tolist():
        assert stamp_time(t) == seconds_of(stamp_ns_of(t))
    with pytest.raises(ValueError):
        stamp_time(math.nan)


def test_overrides_copy_only_what_they_change():
    base = load_params()
    mu_a = base.value("friction.mu_a")
    tree = base.with_overrides({"friction.mu_a": mu_a + 0.01})
    assert tree.value("friction.mu_a") == mu_a + 0.01 and base.value("friction.mu_a") == mu_a
    assert tree.raw["gearset"] is base.raw["gearset"]              # untouched: shared
    assert tree.raw["friction"] is not base.raw["friction"]
    again = tree.with_overrides({"friction.mu_b": 0.07, "friction.mu_c": 0.02})
    assert (again.value("friction.mu_a"), again.value("friction.mu_b")) == (mu_a + 0.01, 0.07)
    assert tree.value("friction.mu_b") == base.value("friction.mu_b")


def test_kinematics_follow_the_sections_they_read():
    base = load_params()
    assert Kinematics.from_params(base) is Kinematics.from_params(base)
    sampled = base.with_overrides({"friction.mu_a": 0.05})        # a new friction section, the same kinematics
    assert Kinematics.from_params(sampled).per_output == Kinematics.from_params(base).per_output
    other = base.with_overrides({"driveline.final_drive_ratio": 2.0 * base.value("driveline.final_drive_ratio")})
    assert Kinematics.from_params(other).final_drive_ratio == 2.0 * Kinematics.from_params(base).final_drive_ratio


def test_plant_records_follow_the_sections_they_read():
    base = load_params()
    nominal = Powertrain(base)
    mass = base.value("driveline.mass_vehicle")
    heavier = Powertrain(base.with_overrides({"driveline.mass_vehicle": 1.2 * mass,
                                              "hydraulics.line_pressure": 0.9e6}))
    assert heavier.dp.mass_vehicle == 1.2 * mass and nominal.dp.mass_vehicle == mass
    assert heavier.hp.line_pressure == 0.9e6 and nominal.hp.line_pressure == base.value("hydraulics.line_pressure")
    assert heavier.dp.inertia_vehicle > nominal.dp.inertia_vehicle                 # derived fields too
    assert heavier.ep is nominal.ep and heavier.cp is nominal.cp                    # untouched sections: shared
    sampled = Powertrain(base.with_overrides({"friction.mu_a": 0.05}))             # a new friction section
    assert sampled.elems is nominal.elems and sampled.friction_law.mu_a == 0.05


def test_gear_events_key_every_change():
    def naive(gears):
        idx, keys = [], []
        for i, g in enumerate(np.asarray(gears, dtype=object).ravel().tolist()):
            k = gear_key(g)
            if not keys or k != keys[-1]:
                idx.append(i)
                keys.append(k)
        return idx, keys
    rng = np.random.default_rng(3)
    for _ in range(300):
        n = int(rng.integers(1, 40))
        numbers = rng.choice([np.nan, 0.0, 1.0, 2.0, 2.5, -1.0, -0.0], size=n)
        texts = rng.choice(["1", "2", "2.0", " 3", "", "nan", "R"], size=n)
        for gears in (numbers, numbers.tolist(), texts, [None] * n):
            assert _gear_events(gears) == naive(gears)


def test_a_full_event_log_is_counted_and_reported():
    """A log too small for one step's events loses some: the TCU says how many."""
    scenario = load_scenario("shift-12")
    params = load_params()
    tcu = make_controller("pid", params, scenario, 1e-3)
    tcu.arrays.ev = np.zeros((1, EV_WIDTH))
    run_closed_loop(scenario, params, tcu=tcu, fused=False)
    lost = [w for w in tcu.warnings if "lost" in w]
    assert lost and "event log was full" in lost[0]
