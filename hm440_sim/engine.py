"""Mean-value engine model (seed section 3.1, Table 3.1).

States: m_a (air mass in the intake manifold, kg), omega_e (engine + pump speed,
rad/s), m_dot_fi (fuel flow entering the cylinders, kg/s).

The indicated torque (3.13) reads the air flow per radian and the A/F influence
at t - dt_it and the spark influence at t - dt_st, with dt_it = 5.48/omega_e and
dt_st = 1.30/omega_e (3.16-3.17). The composition (powertrain.py) keeps the time
history in a ring buffer (delay.py) and passes the delayed values in here.

Curve fits (3.3), (3.14), (3.15) take their arguments in degrees: with radians
(3.3) would give TC = 0.51 at a closed throttle and (3.14) a negative torque at a
stoichiometric 14.7 A/F.  The A/F that (3.14) sees is the cylinder's actual
ratio m_dot_ao / m_dot_fi, which is where the fuel lag (3.9) acts.
"""
from __future__ import annotations

import math

from .config import ConfigError, ParamSection
from .jit import make_record, njit

FIELDS = (
    "max_air_flow", "pressure_atmospheric", "temperature_manifold", "volume_manifold",
    "gas_constant_air", "displacement", "fuel_time_constant", "inertia_engine", "inertia_pump",
    "torque_constant", "throttle_gain", "throttle_offset", "throttle_full_open",
    "pressure_ratio_gain", "volumetric_a1", "volumetric_a0", "volumetric_b1", "volumetric_b0",
    "volumetric_c1", "volumetric_c0", "friction_viscous", "friction_static", "air_fuel_best",
    "air_fuel_gain", "spark_exponent", "delay_intake_to_torque", "delay_spark_to_torque",
    "omega_min_for_delay", "idle_speed", "idle_bypass_base", "idle_bypass_gain", "idle_bypass_integral_gain",
    "idle_bypass_max",
    "rev_limit_start", "rev_limit",
)
POSITIVE = {"max_air_flow", "pressure_atmospheric", "temperature_manifold", "volume_manifold",
            "gas_constant_air", "displacement", "fuel_time_constant", "inertia_engine",
            "torque_constant", "throttle_gain", "throttle_full_open", "delay_intake_to_torque",
            "delay_spark_to_torque", "omega_min_for_delay", "idle_speed", "rev_limit_start", "rev_limit"}


def params_from_config(sec: ParamSection):
    values = [(name, sec.number(name, positive=name in POSITIVE)) for name in FIELDS]
    derived = dict(values)
    # (3.7) c_1 = V_e / (4 pi V_m); (3.5) P_m = (R T_m / V_m) m_a
    values.append(("c1", derived["displacement"] / (4.0 * math.pi * derived["volume_manifold"])))
    values.append(("pressure_per_mass", derived["gas_constant_air"] * derived["temperature_manifold"]
                   / derived["volume_manifold"]))
    values.append(("inertia_total", derived["inertia_engine"] + derived["inertia_pump"]))
    if derived["rev_limit"] <= derived["rev_limit_start"]:
        raise ConfigError(sec.path, f"{sec.prefix}.rev_limit", "must exceed rev_limit_start")
    if not derived["idle_speed"] < derived["rev_limit_start"]:
        raise ConfigError(sec.path, f"{sec.prefix}.idle_speed", "must be below rev_limit_start")
    return make_record(values)


@njit
def throttle_characteristic(ep, throttle_deg):
    """TC, normalized throttle area (3.3); throttle angle in degrees."""
    if throttle_deg > ep.throttle_full_open:
        return 1.0
    angle = ep.throttle_gain * throttle_deg - ep.throttle_offset
    return 1.0 - math.cos(math.radians(angle))


@njit
def manifold_pressure(ep, mass_air):
    return ep.pressure_per_mass * mass_air


@njit
def pressure_ratio_influence(ep, mass_air):
    """PRI (3.4); zero (no flow) once the manifold reaches ambient pressure."""
    ratio = manifold_pressure(ep, mass_air) / ep.pressure_atmospheric
    if ratio >= 1.0:
        return 0.0
    return 1.0 - math.exp(ep.pressure_ratio_gain * (ratio - 1.0))


@njit
def volumetric_efficiency(ep, mass_air, omega_engine):
    """eta_vol (3.8)."""
    a = ep.volumetric_a1 * omega_engine + ep.volumetric_a0
    b = ep.volumetric_b1 * omega_engine + ep.volumetric_b0
    c = ep.volumetric_c1 * omega_engine + ep.volumetric_c0
    return a * mass_air * mass_air + b * mass_air + c


@njit
def idle_bypass(ep, omega_engine, integral):
    """Idle-air bypass opening (fraction of the throttle's area), the ECU's PI idle-speed
    control: base + k_p (w_idle - w_e) + I, within [0, idle_bypass_max] (I: the integrator
    state, idle_integral_rate), so a closed throttle holds the engine at idle instead of stalling."""
    opening = ep.idle_bypass_base + ep.idle_bypass_gain * (ep.idle_speed - omega_engine) + integral
    return min(max(opening, 0.0), ep.idle_bypass_max)


@njit
def idle_integral_rate(ep, omega_engine, integral):
    """dI/dt = k_i (w_idle - w_e), held while the bypass is saturated the way the error pushes
    (anti-windup) and I within [-idle_bypass_max, idle_bypass_max]."""
    rate = ep.idle_bypass_integral_gain * (ep.idle_speed - omega_engine)
    opening = ep.idle_bypass_base + ep.idle_bypass_gain * (ep.idle_speed - omega_engine) + integral
    if (rate > 0.0 and (opening >= ep.idle_bypass_max or integral >= ep.idle_bypass_max)) or \
            (rate < 0.0 and (opening <= 0.0 or integral <= -ep.idle_bypass_max)):
        return 0.0
    return rate


@njit
def fuel_cut(ep, omega_engine):
    """Fraction of the fuel injected and burnt: 1 up to ``rev_limit_start``, falling linearly
    to 0 at ``rev_limit`` (a soft rev limiter). It scales the injection (3.9) and, at once,
    the indicated torque (3.13): the cylinders stop firing whatever the delays."""
    return min(max((ep.rev_limit - omega_engine) / (ep.rev_limit - ep.rev_limit_start), 0.0), 1.0)


@njit
def air_flow_in(ep, mass_air, throttle_deg, omega_engine, idle_integral=0.0):
    """m_dot_ai (3.2), through the throttle and the idle bypass."""
    area = min(throttle_characteristic(ep, throttle_deg) + idle_bypass(ep, omega_engine, idle_integral), 1.0)
    return ep.max_air_flow * area * pressure_ratio_influence(ep, mass_air)


@njit
def air_flow_out(ep, mass_air, omega_engine):
    """m_dot_ao (3.6), into the cylinders; no flow with the engine stopped."""
    if omega_engine <= 0.0:
        return 0.0
    return ep.c1 * volumetric_efficiency(ep, mass_air, omega_engine) * mass_air * omega_engine


@njit
def air_fuel_influence(ep, air_fuel):
    """AFI (3.14), argument in degrees; no torque outside the fit's first lobe."""
    angle = ep.air_fuel_gain * (air_fuel - ep.air_fuel_best)
    if abs(angle) >= 90.0:
        return 0.0
    return math.cos(math.radians(angle))


@njit
def spark_influence(ep, spark_deg):
    """SI (3.15), spark advance from MBT in degrees."""
    if abs(spark_deg) >= 90.0:
        return 0.0
    return math.cos(math.radians(spark_deg)) ** ep.spark_exponent


@njit
def friction_torque(ep, omega_engine):
    """T_f (3.12); zero at standstill (the static part holds, it does not reverse)."""
    if omega_engine <= 0.0:
        return 0.0
    return ep.friction_viscous * omega_engine + ep.friction_static


@njit
def cylinder_air_fuel(ep, mass_air, omega_engine, fuel_flow, commanded_air_fuel):
    """Actual A/F in the cylinders, m_dot_ao / m_dot_fi; the command while no fuel flows."""
    flow = air_flow_out(ep, mass_air, omega_engine)
    if fuel_flow <= 1e-12 or flow <= 0.0:
        return commanded_air_fuel
    return flow / fuel_flow


@njit
def torque_production_terms(ep, mass_air, omega_engine, fuel_flow, commanded_air_fuel):
    """The intake-delayed factor of (3.13): c_T * m_dot_ao/omega_e * AFI, at the present time."""
    if omega_engine <= 0.0:
        return 0.0
    flow = air_flow_out(ep, mass_air, omega_engine)
    afi = air_fuel_influence(ep, cylinder_air_fuel(ep, mass_air, omega_engine, fuel_flow, commanded_air_fuel))
    return ep.torque_constant * flow / omega_engine * afi


@njit
def delays(ep, omega_engine):
    """(dt_it, dt_st) of (3.16)-(3.17)."""
    w = max(omega_engine, ep.omega_min_for_delay)
    return ep.delay_intake_to_torque / w, ep.delay_spark_to_torque / w


@njit
def engine_derivatives(ep, mass_air, omega_engine, fuel_flow, throttle_deg, air_fuel,
                       torque_indicated, torque_pump, idle_integral):
    """(m_a, omega_e, m_dot_fi, I) rates from (3.1), (3.9)-(3.11), with the idle bypass and
    the rev limiter's fuel cut; T_a = 0 as in the seed."""
    flow_out = air_flow_out(ep, mass_air, omega_engine)
    d_mass = air_flow_in(ep, mass_air, throttle_deg, omega_engine, idle_integral) - flow_out
    d_fuel = (flow_out / air_fuel * fuel_cut(ep, omega_engine) - fuel_flow) / ep.fuel_time_constant
    net = torque_indicated - friction_torque(ep, omega_engine) - torque_pump
    if omega_engine <= 0.0 and net < 0.0:
        net = 0.0  # a stalled engine does not turn backwards
    return d_mass, net / ep.inertia_total, d_fuel, idle_integral_rate(ep, omega_engine, idle_integral)


@njit
def steady_manifold_mass(ep, omega_engine, throttle_deg):
    """m_a at which (3.1) balances for a fixed speed and throttle (bisection)."""
    lo, hi = 0.0, ep.pressure_atmospheric / ep.pressure_per_mass
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if air_flow_in(ep, mid, throttle_deg, omega_engine) - air_flow_out(ep, mid, omega_engine) > 0.0:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)
