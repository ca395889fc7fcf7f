"""Subsystems against their equations and closed forms: converter, engine, hydraulics, friction laws."""
import math

import numpy as np
import pytest

from conftest import constant, make_scenario
from hm440_sim import converter, engine, hydraulics
from hm440_sim.config import load_params
from hm440_sim.friction import KIND_BAND, KIND_CLUTCH, KIND_SPRAG_NEGATIVE, KIND_SPRAG_POSITIVE, torque_box
from hm440_sim.powertrain import InitialConditions, Powertrain, Variants
from hm440_sim.simulate import run

PARAMS = load_params()
CP = converter.params_from_config(PARAMS.section("converter"))
EP = engine.params_from_config(PARAMS.section("engine"))
HP = hydraulics.params_from_config(PARAMS.section("hydraulics"), 9.5411e-3)


def test_converter_modes_follow_the_seed_fits():
    we, wt = 200.0, 100.0            # speed ratio 0.5: converter mode (3.18)
    tp, tt = converter.converter_torques(CP, we, wt)
    assert tp == pytest.approx(3.4325e-3 * we ** 2 + 2.2210e-3 * we * wt - 4.6041e-3 * wt ** 2)
    assert tt == pytest.approx(5.7656e-3 * we ** 2 + 0.3107e-3 * we * wt - 5.4323e-3 * wt ** 2)
    assert tt > tp                   # torque multiplication
    tp, tt = converter.converter_torques(CP, 200.0, 190.0)   # ratio 0.95: coupling (3.19)
    assert tp == tt == pytest.approx(-6.7644e-3 * 200 ** 2 + 32.0084e-3 * 200 * 190 - 25.2441e-3 * 190 ** 2)


def test_converter_over_run_brakes_the_turbine_and_is_smooth_at_ratio_one():
    w = 300.0
    assert converter.converter_torques(CP, w, w)[0] == pytest.approx(0.0, abs=1e-2)
    for over in (1.01, 1.05, 1.2, 2.0, 10.0):
        tp, tt = converter.converter_torques(CP, w, w * over)
        assert tp == tt < 0.0        # the turbine drives the engine: engine braking
    # continuous through omega_t = omega_p up to the fits' own residual there
    # ((c_ee + c_et + c_tt) w^2 = -1e-7 w^2, 0.009 N*m at 300 rad/s), and with the same slope
    seam = converter.converter_torques(CP, w, w + 1e-9)[1] - converter.converter_torques(CP, w, w - 1e-9)[1]
    assert abs(seam) < 0.05
    h = 1.0
    below = (converter.converter_torques(CP, w, w)[1] - converter.converter_torques(CP, w, w - h)[1]) / h
    above = (converter.converter_torques(CP, w, w + h)[1] - converter.converter_torques(CP, w, w)[1]) / h
    assert above == pytest.approx(below, rel=0.02)


def test_engine_curve_fits_in_degrees():
    assert engine.throttle_characteristic(EP, 0.0) == pytest.approx(1 - math.cos(math.radians(1.06)))
    assert engine.throttle_characteristic(EP, 90.0) == 1.0
    assert engine.air_fuel_influence(EP, 13.5) == 1.0
    assert 0.9 < engine.air_fuel_influence(EP, 14.7) < 1.0
    assert engine.spark_influence(EP, 0.0) == 1.0
    assert engine.spark_influence(EP, 20.0) == pytest.approx(math.cos(math.radians(20.0)) ** 2.875)


def test_manifold_steady_state_balances_air_flow():
    m = engine.steady_manifold_mass(EP, 200.0, 30.0)
    assert engine.air_flow_in(EP, m, 30.0, 200.0) == pytest.approx(engine.air_flow_out(EP, m, 200.0), rel=1e-9)
    assert engine.manifold_pressure(EP, m) < EP.pressure_atmospheric


def test_indicated_torque_answers_a_spark_step_after_the_spark_delay():
    """SI(t - dt_st) in (3.13): a spark retard step shows up 1.30/omega_e later."""
    fast = Variants(actuator="fast")
    step_t = 0.5
    initial = InitialConditions(omega_engine=200.0, throttle=30.0)

    def indicated(spark):
        r = run(make_scenario(0.7, fast, initial, driver={"throttle": constant(30.0), "spark": spark}))
        return r.column("t"), r.column("torque_indicated"), r.column("omega_engine")
    t, base, we = indicated(constant(0.0))
    _, retarded, _ = indicated((np.array([0.0, step_t, step_t]), np.array([0.0, 0.0, -30.0])))
    changed = t[np.argmax(np.abs(retarded - base) > 1e-3 * np.abs(base))]
    expected = step_t + EP.delay_spark_to_torque / we[np.searchsorted(t, step_t)]
    assert changed == pytest.approx(expected, abs=0.0015)   # one 1 ms sample either way


def test_valve_fills_strokes_then_compresses_the_wave_spring():
    """(4.71)-(4.76): at u = 1 the piston strokes against k_C, then F = k_w (x - x_stk)."""
    assert hydraulics.pressure_at_stroke(HP, HP.return_spring_stroke) == pytest.approx(
        HP.return_spring_rate * HP.return_spring_stroke / HP.piston_area)
    assert hydraulics.wave_spring_force(HP, HP.return_spring_stroke) == 0.0
    x, dt, t = 0.0, 1e-4, 0.0
    touched = None
    while t < 2.0:
        x += dt * hydraulics.valve_stroke_rate(HP, x, 1.0)
        t += dt
        if touched is None and x >= HP.return_spring_stroke:
            touched = t
    # fill time of the stroke, closed form for the turbulent orifice at ~ line pressure drop
    flow = HP.discharge_coefficient * HP.orifice_area * math.sqrt(2 * HP.line_pressure / HP.fluid_density)
    assert touched == pytest.approx(HP.return_spring_stroke * HP.piston_area / flow, rel=0.05)
    assert hydraulics.pressure_at_stroke(HP, x) == pytest.approx(HP.line_pressure, rel=1e-3)
    assert hydraulics.stroke_at_pressure(HP, hydraulics.pressure_at_stroke(HP, x)) == pytest.approx(x)


def test_valve_holds_with_the_ports_closed_and_drains_to_the_sump():
    x = hydraulics.stroke_at_pressure(HP, 500e3)
    assert hydraulics.valve_stroke_rate(HP, x, 0.0) == 0.0
    assert hydraulics.valve_stroke_rate(HP, x, -1.0) < 0.0
    assert hydraulics.valve_stroke_rate(HP, 0.0, -1.0) == pytest.approx(0.0, abs=1e-12)


def test_fast_actuator_is_a_first_order_lag_with_tau_0_02():
    p, dt = 0.0, 1e-5
    for _ in range(int(round(HP.fast_time_constant / dt))):
        p += dt * hydraulics.first_order_rate(p, 800e3, HP.line_pressure, HP.fast_time_constant)
    assert p == pytest.approx(800e3 * (1 - math.exp(-1)), rel=1e-3)
    # commands are clamped to [0, line pressure]
    assert hydraulics.first_order_rate(0.0, 5e6, HP.line_pressure, 1.0) == HP.line_pressure
    assert hydraulics.first_order_rate(0.0, -1.0, HP.line_pressure, 1.0) == 0.0


def test_torque_boxes_of_each_kind():
    force, r, n, mu = 1000.0, 0.07, 6.0, 0.1
    cap = force * r * n * mu
    assert torque_box(KIND_CLUTCH, r, n, 0.0, 0.0, force, mu) == pytest.approx((-cap, cap))
    assert torque_box(KIND_SPRAG_POSITIVE, r, n, 0.0, 0.0, force, mu) == pytest.approx((0.0, cap))
    assert torque_box(KIND_SPRAG_NEGATIVE, r, n, 0.0, 0.0, force, mu) == pytest.approx((-cap, 0.0))
    lo, hi = torque_box(KIND_BAND, 0.09, 1.0, 5.9, 1.0, force, mu)
    assert hi == pytest.approx(force * 0.09 * (math.exp(mu * 5.9) - 1))            # (4.79)
    assert -lo == pytest.approx(force * 0.09 * (1 - math.exp(-mu * 5.9)))
    assert hi / -lo == pytest.approx(math.exp(mu * 5.9))                            # capstan ratio
    assert torque_box(KIND_BAND, 0.09, 1.0, 5.9, -1.0, force, mu) == pytest.approx((-hi, -lo))
    assert torque_box(KIND_CLUTCH, r, n, 0.0, 0.0, 0.0, mu) == (0.0, 0.0)


def test_line_pressure_beyond_the_piston_stop_is_rejected():
    import copy
    from hm440_sim.config import ConfigError, ParamTree
    raw = copy.deepcopy(dict(PARAMS.raw))
    raw["hydraulics"] = dict(raw["hydraulics"])
    raw["hydraulics"]["line_pressure"] = {"value": 2.0e6, "unit": "Pa", "source": "test"}
    with pytest.raises(ConfigError, match="hydraulics.line_pressure"):
        Powertrain(ParamTree("p.yaml", raw))


def test_profiles_interpolate_linearly_and_step_at_repeated_times():
    from hm440_sim.hybrid import eval_inputs, make_profiles
    prof = make_profiles([(np.array([0.0, 1.0, 1.0, 2.0]), np.array([0.0, 1.0, 5.0, 7.0])),
                          (np.array([0.0]), np.array([3.0]))])
    u = np.zeros(2)
    expected = {-1.0: 0.0, 0.5: 0.5, 0.999: 0.999, 1.0: 5.0, 1.5: 6.0, 2.0: 7.0, 9.0: 7.0}
    for t, value in expected.items():
        eval_inputs(*prof, t, u)
        assert u[0] == pytest.approx(value) and u[1] == 3.0
