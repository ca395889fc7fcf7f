"""Plant physics: held gears, static friction, sprags, power balance, holding margins."""
import numpy as np
import pytest

from conftest import constant, make_scenario
from hm440_sim.friction import (ELEMENTS, MODE_CAPTURED_STATIC, MODE_IN_MOTION, MODE_OPEN)
from hm440_sim.gearset import GEAR_ELEMENTS
from hm440_sim.powertrain import InitialConditions, Powertrain, Variants
from hm440_sim.simulate import run

LINE = 1.0e6
FAST = Variants(friction="woods", shaft="compliant", actuator="fast")
# Table 4.1 with the over-running sprags applied too (the circle-cross entries)
APPLIED = {"1": ("c1", "b12"), "2": ("c1", "c2", "b12"), "3": ("c2", "c3"), "4": ("c2", "c3", "c4"),
           "R": ("c1", "br")}
OVERRUNNING = {"2": ("c1",), "4": ("c3",)}


def held_gear(gear: str, throttle=40.0, duration=3.0, variants=FAST, pressures=None, speed=None,
              omega_engine=300.0):
    pressures = pressures or {e: LINE for e in APPLIED[gear]}
    states = tuple(pressures.get(e, 0.0) for e in ELEMENTS)
    if speed is None:
        speed = -2.0 if gear == "R" else 8.0
    # by default the engine runs above the turbine: the converter drives from the first step
    initial = InitialConditions(omega_engine=omega_engine, throttle=throttle, vehicle_speed=speed, gear=gear,
                                actuator_states=states)
    scn = make_scenario(duration, variants, initial,
                        actuators={e: constant(p) for e, p in pressures.items()},
                        driver={"throttle": constant(throttle)})
    return run(scn)


@pytest.mark.parametrize("gear", ["1", "2", "3", "4", "R"])
def test_held_gear_settles_at_its_ratio(gear, plant):
    r = held_gear(gear)
    late = r.column("t") > 1.0
    ratio = r.column("omega_turbine")[late] / r.column("omega_carrier2_ring1")[late]
    np.testing.assert_allclose(ratio, plant.ratios()[gear], rtol=1e-6)
    for e in ELEMENTS:
        modes = r.column(f"mode_{e}")[late]
        if e in GEAR_ELEMENTS[gear]:
            assert np.all(modes == MODE_CAPTURED_STATIC), e
            assert np.all(np.abs(r.column(f"torque_{e}")[late]) < r.column(f"capacity_{e}")[late])
        else:
            # free: open, or an applied sprag over-running (no torque either way)
            assert np.all(modes == MODE_OPEN), e
            np.testing.assert_array_equal(r.column(f"torque_{e}")[late], 0.0)
    for e in OVERRUNNING.get(gear, ()):
        slip = r.column(f"slip_{e}")[late]
        assert np.all(slip < 0) if e == "c1" else np.all(slip > 0)


def test_static_friction_holds_below_capacity_and_slips_above_in_the_right_direction():
    """B12 holding 1st at wide-open throttle: enough pressure holds, too little slips."""
    held = held_gear("1", throttle=90.0, pressures={"c1": LINE, "b12": LINE})
    late = held.column("t") > 0.5
    need = np.abs(held.column("torque_b12")[late])
    assert np.all(held.column("mode_b12")[late] == MODE_CAPTURED_STATIC)
    assert need.max() < held.column("capacity_b12")[late].min()
    # the same drive with B12's pressure at 40 % of what it needs
    low = 0.4 * LINE * need.max() / held.column("capacity_b12")[late].min()
    slipping = held_gear("1", throttle=90.0, pressures={"c1": LINE, "b12": low})
    t = slipping.column("t")
    mode = slipping.column("mode_b12")
    torque = slipping.column("torque_b12")
    slip = slipping.column("slip_b12")
    capacity = slipping.column("capacity_b12")
    assert t[np.argmax(mode == MODE_IN_MOTION)] < 0.3            # breaks away at once
    moving = mode == MODE_IN_MOTION
    assert moving[t > 0.3].mean() > 0.5                          # and mostly keeps slipping
    # (as the engine flares the converter's torque falls, so it sticks again now and then)
    # while the engine drives it slips the way the held torque pointed; the flare reaches the
    # rev limiter, whose fuel cut lets the band slip back now and then, never past the limit
    engine_speed = slipping.column("omega_engine")
    ep = Powertrain().ep
    assert engine_speed.max() > ep.rev_limit_start and engine_speed.max() < ep.rev_limit
    driving = moving & (engine_speed < ep.rev_limit_start) & (t < t[np.argmax(engine_speed > ep.rev_limit_start)])
    assert driving.sum() > 100
    assert np.all(np.sign(slip[driving]) == np.sign(held.column("torque_b12")[-1]))
    np.testing.assert_allclose(np.abs(torque[driving]), capacity[driving], rtol=1e-9)
    assert np.all(torque[driving] * slip[driving] > 0)           # friction takes power out
    stuck = mode == MODE_CAPTURED_STATIC
    assert np.all(np.abs(torque[stuck]) <= capacity[stuck] * (1 + 1e-9))


@pytest.mark.parametrize("name", ["seed-5.1", "seed-5.2", "seed-5.3", "flare-2-3", "tieup-2-3"])
def test_sprags_never_carry_torque_in_their_free_direction(name, seed_run):
    r = seed_run(name)
    c1, c3 = r.column("torque_c1"), r.column("torque_c3")
    assert c1.min() >= 0.0 and c3.max() <= 0.0
    np.testing.assert_array_equal(c1[r.column("slip_c1") < -1e-3], 0.0)
    np.testing.assert_array_equal(c3[r.column("slip_c3") > 1e-3], 0.0)


@pytest.mark.parametrize("name", ["seed-5.1", "seed-5.2", "seed-5.3", "flare-2-3", "tieup-2-3"])
@pytest.mark.parametrize("window", [(0.0, None), (0.0, 1.0), (2.5, 4.0), (6.0, 7.5)])
def test_power_balance(name, window, seed_run):
    """Engine work = kinetic-energy change + losses (clutches, converter, engine friction) + road work."""
    r = seed_run(name)
    t = r.column("t")
    i = np.searchsorted(t, window[0])
    j = len(t) - 1 if window[1] is None else np.searchsorted(t, window[1])
    d = {c: r.column(c)[j] - r.column(c)[i] for c in r.columns if c.startswith("work_")
         or c in ("kinetic_energy", "energy_reset")}
    engine_work = d["work_indicated"]
    accounted = (d["kinetic_energy"] + d["work_clutches"] + d["work_converter"]
                 + d["work_engine_friction"] + d["work_road"] + d["energy_reset"])
    assert engine_work > 0
    assert abs(engine_work - accounted) < 0.01 * engine_work
    # every loss is a loss
    for loss in ("work_clutches", "work_converter", "work_engine_friction", "work_road", "energy_reset"):
        assert d[loss] >= -1e-6 * engine_work, loss


def test_clutch_dissipation_is_never_negative(seed_run):
    for name in ("seed-5.1", "seed-5.3"):
        r = seed_run(name)
        power = sum(r.column(f"torque_{e}") * r.column(f"slip_{e}") for e in ELEMENTS)
        assert power.min() >= 0.0


@pytest.mark.parametrize("gear", ["1", "2", "3", "4", "R"])
def test_every_element_holds_its_gear_at_wide_open_throttle_with_margin(gear):
    """At stall-to-coupling WOT turbine torque, the engaged elements hold at line pressure."""
    # near stall: the engine at its WOT stall speed, the car barely rolling; static torque,
    # so the stiff shaft (the compliant one rings after the artificial start, see seed-5.3)
    r = held_gear(gear, throttle=90.0, duration=2.0, speed=-0.5 if gear == "R" else 0.5, omega_engine=190.0,
                  variants=Variants(friction="woods", shaft="stiff", actuator="fast"))
    t = r.column("t")
    for e in GEAR_ELEMENTS[gear]:
        margin = r.column(f"capacity_{e}") / np.maximum(np.abs(r.column(f"torque_{e}")), 1e-9)
        assert margin[t > 0.2].min() > 1.2, (gear, e, margin.min())


def test_parallel_sprags_split_torque_deterministically(plant):
    """C1 and C3 join the same members: with both applied the sign decides who carries it."""
    both = {"c1": LINE, "c2": 0.0, "c3": LINE, "b12": LINE}
    r1 = held_gear("1", pressures=both)
    r2 = held_gear("1", pressures=both)
    late = r1.column("t") > 0.5
    np.testing.assert_array_equal(r1.data, r2.data)
    # driving in 1st, turbine -> sun-1 throughput is positive: all of it on C1
    assert np.all(r1.column("torque_c1")[late] > 0)
    np.testing.assert_array_equal(r1.column("torque_c3")[late], 0.0)
    only_c1 = held_gear("1", pressures={"c1": LINE, "b12": LINE})
    # equal up to the solver's constraint compliance (1e-10 of the Delassus diagonal)
    np.testing.assert_allclose(r1.column("torque_c1")[late], only_c1.column("torque_c1")[late], rtol=1e-7)


def test_stiff_shaft_keeps_the_wheel_on_the_final_drive(seed_run, plant):
    r = seed_run("seed-5.2")
    np.testing.assert_allclose(r.column("omega_carrier2_ring1") / plant.dp.final_drive_ratio,
                               r.column("omega_wheel"), rtol=1e-6, atol=1e-6)


def test_road_load_holds_a_car_at_rest_in_neutral():
    r = run(make_scenario(2.0, FAST, InitialConditions(omega_engine=80.0, throttle=10.0),
                          driver={"throttle": constant(10.0)}))
    np.testing.assert_array_equal(r.column("vehicle_speed"), 0.0)


def test_coasting_car_decelerates_by_road_load(plant):
    """Neutral, rolling at 20 m/s: I_V dw/dt = -(158.2 + 4.479e-2 V_kmh^2) r, closed form."""
    initial = InitialConditions(omega_engine=80.0, throttle=10.0, vehicle_speed=20.0)
    r = run(make_scenario(1.0, FAST, initial, driver={"throttle": constant(10.0)}))
    v = r.column("vehicle_speed")[0]
    dp = plant.dp
    expected = -(dp.road_load_constant + dp.road_load_quadratic * (3.6 * v) ** 2) * dp.wheel_radius ** 2 \
        / dp.inertia_vehicle
    # the free gear set (0.2 % of the reflected inertia) rides along on the shaft's spring
    a = r.column("vehicle_accel")[:200].mean()
    assert a == pytest.approx(expected, rel=0.02)


def test_a_grade_adds_g_sin_theta_to_the_coasting_deceleration():
    """Rolling in neutral up a 5 % grade: the car loses g sin(theta) more per second than on
    the level (I_V = (m_V + m_l) r^2, so the mass drops out); downhill it gains as much."""
    from hm440_sim.config import load_params
    initial = InitialConditions(omega_engine=80.0, throttle=10.0, vehicle_speed=20.0)
    scenario = make_scenario(1.0, FAST, initial, driver={"throttle": constant(10.0)})
    flat = run(scenario)
    level = flat.column("vehicle_accel")[:200].mean()
    level_road_work = flat.column("work_road")[-1] - flat.column("work_road")[0]
    theta = 0.05
    g = load_params().value("driveline.gravity")
    for sign in (1.0, -1.0):
        sloped = run(scenario, load_params(overrides={"driveline.road_grade": sign * theta}))
        a = sloped.column("vehicle_accel")[:200].mean()
        assert a - level == pytest.approx(-sign * g * np.sin(theta), rel=0.01)
        assert np.all(np.isfinite(sloped.data))
        # the energy still closes: work_road holds the potential energy gained (lost downhill)
        d = {c: sloped.column(c)[-1] - sloped.column(c)[0] for c in sloped.columns
             if c.startswith("work_") or c in ("kinetic_energy", "energy_reset")}
        accounted = (d["kinetic_energy"] + d["work_clutches"] + d["work_converter"] + d["work_engine_friction"]
                     + d["work_road"] + d["energy_reset"])
        assert abs(d["work_indicated"] - accounted) < 1e-3 * abs(d["kinetic_energy"])
        distance = np.trapezoid(sloped.column("vehicle_speed"), sloped.column("t"))
        mass = load_params().value("driveline.mass_vehicle") + load_params().value("driveline.mass_load")
        # the grade adds m g sin(theta) per metre; the rest is the level road's (a little
        # more aero downhill, where the car is faster)
        rolling = d["work_road"] - sign * mass * g * np.sin(theta) * distance
        assert rolling == pytest.approx(level_road_work, rel=0.03)


def test_timing_a_steps_parts_leaves_the_run_as_it_was():
    """hm440.bench_parts.part_costs (hm440 bench's breakdown of a step) works on copies: the state
    after it, and the trace the run goes on to write, are bit for bit those of a run never
    timed; every part's cost is a finite, non-negative number of microseconds."""
    from hm440.bench_parts import PART_NAMES, part_costs
    from hm440_sim.hybrid import make_profiles
    from hm440_sim.powertrain import COLUMNS
    from hm440_sim.scenario import load_scenario
    scenario = load_scenario("shift-12")
    profiles = make_profiles(scenario.channels())
    rows = {}
    for name in ("plain", "timed"):     # the plain run first, on a plant of its own
        plant = Powertrain(variants=scenario.variants)
        state = plant.initial_state(scenario.initial)
        out = np.zeros((600, len(COLUMNS)))
        plant.advance(state, 1100, profiles, None)      # into the 1-2 shift's torque phase
        if name == "timed":
            before = state.copy()
            costs = part_costs(plant, state, profiles, repeats=20)
            for field in ("x", "modes", "flags", "ws", "stats"):
                np.testing.assert_array_equal(getattr(state, field), getattr(before, field))
            assert state.t == before.t
            assert set(costs) == set(PART_NAMES)
            assert all(np.isfinite(v) and v >= 0.0 for v in costs.values())
        plant.advance(state, 600, profiles, out, 1)
        rows[name] = out
    np.testing.assert_array_equal(rows["timed"], rows["plain"])


def test_the_plain_python_physics_is_the_compiled_physics(tmp_path):
    """HM440_NO_JIT=1 (hm440_sim/jit.py: the physics as plain Python, for a debugger) runs and
    gives the compiled trace to the bit, into the 1-2 shift's torque phase."""
    import os
    import subprocess
    import sys

    from hm440.bench import _short_scenario
    from hm440_sim.scenario import load_scenario
    path = _short_scenario("shift-12", 1.2, str(tmp_path))
    out = tmp_path / "plain.npy"
    code = ("import sys, numpy as np\nfrom hm440_sim.scenario import load_scenario\n"
            "from hm440_sim.simulate import run\nnp.save(sys.argv[2], run(load_scenario(sys.argv[1])).data)\n")
    done = subprocess.run([sys.executable, "-c", code, path, str(out)], capture_output=True, text=True,
                          timeout=300, env=dict(os.environ, HM440_NO_JIT="1"))
    assert done.returncode == 0, done.stderr[-2000:]
    np.testing.assert_array_equal(np.load(out), run(load_scenario(path)).data)
