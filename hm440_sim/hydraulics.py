"""Clutch and band actuators (seed 4.2, Table 4.3, and chapter 6 (6.2)).

Three variants, one state per element:

* ``valve`` -- the seed's spool valve (4.71)-(4.76). State: piston stroke x_C (m).
  The valve opening u in [-1, 1] connects the cavity to line pressure (u > 0)
  or to the sump (u < 0) through an orifice of area A_v^o |u|. With an
  incompressible fluid the flow moves the piston (4.73); the piston is quasi-
  static (4.74): P_C = (k_C x_C + F)/A_C with the wave-spring force F of (4.75).
  The plates are clamped only by F (the return spring takes the rest), so the
  torque capacity uses F, and a clutch carries nothing during its fill stroke.
  Orifice flow (4.71)-(4.72) is turbulent, Q ~ sqrt(dP); below a small
  ``laminar_pressure`` drop it blends into laminar flow, Q ~ dP, so the
  conductance stays finite as P_C reaches line pressure (assumed; standard
  orifice practice).
* ``fast`` -- the chapter-6 actuator: P_C follows the commanded pressure through
  1/(tau s + 1) (6.2), command clamped to [0, line pressure]. Clamp force P_C A.
* ``capacity`` -- section 5.1: the torque-capacity command passes a first-order
  filter; the state is the capacity itself (N*m) and no pressure is modelled.
"""
from __future__ import annotations

import math

from .config import ConfigError, ParamSection
from .jit import make_record, njit

ACTUATOR_VALVE, ACTUATOR_FAST, ACTUATOR_CAPACITY = 0, 1, 2
ACTUATORS = {"valve": ACTUATOR_VALVE, "fast": ACTUATOR_FAST, "capacity": ACTUATOR_CAPACITY}

FIELDS = ("return_spring_rate", "return_spring_stroke", "stroke_max", "wave_spring_rate",
          "orifice_area", "fluid_density", "discharge_coefficient", "line_pressure",
          "reservoir_pressure", "laminar_pressure", "fast_time_constant", "capacity_time_constant")


def params_from_config(sec: ParamSection, piston_area: float):
    values = [(name, sec.number(name, minimum=0.0 if name == "reservoir_pressure" else None,
                                positive=name != "reservoir_pressure")) for name in FIELDS]
    values.append(("piston_area", piston_area))
    hp = make_record(values)
    if hp.stroke_max <= hp.return_spring_stroke:
        raise ConfigError(sec.path, f"{sec.prefix}.stroke_max", "must exceed return_spring_stroke")
    if hp.line_pressure > pressure_at_stroke(hp, hp.stroke_max):
        raise ConfigError(sec.path, f"{sec.prefix}.line_pressure",
                          f"{hp.line_pressure:.0f} Pa would push the piston past stroke_max "
                          f"(which needs {pressure_at_stroke(hp, hp.stroke_max):.0f} Pa)")
    return hp


@njit
def wave_spring_force(hp, stroke):
    """F (4.75): zero while the return spring strokes, k_w (x - x_stk) after."""
    if stroke <= hp.return_spring_stroke:
        return 0.0
    return hp.wave_spring_rate * (stroke - hp.return_spring_stroke)


@njit
def pressure_at_stroke(hp, stroke):
    """P_C (4.74) for a quasi-static piston."""
    return (hp.return_spring_rate * stroke + wave_spring_force(hp, stroke)) / hp.piston_area


@njit
def stroke_at_pressure(hp, pressure):
    """Inverse of pressure_at_stroke (piecewise linear), for initial conditions."""
    p_touch = pressure_at_stroke(hp, hp.return_spring_stroke)
    if pressure <= p_touch:
        return max(pressure, 0.0) * hp.piston_area / hp.return_spring_rate
    return (pressure * hp.piston_area + hp.wave_spring_rate * hp.return_spring_stroke) / (
        hp.return_spring_rate + hp.wave_spring_rate)


@njit
def orifice_flow(hp, area, pressure_drop):
    """Q = C_d A sqrt(2|dP|/rho) sign(dP), laminar below ``laminar_pressure``."""
    scale = hp.discharge_coefficient * area * math.sqrt(2.0 / hp.fluid_density)
    root = math.sqrt(math.sqrt(pressure_drop * pressure_drop + hp.laminar_pressure * hp.laminar_pressure))
    return scale * pressure_drop / root


@njit
def valve_stroke_rate(hp, stroke, opening):
    """x_C dot = Q / A_C (4.73), Q from (4.71) for u >= 0 or (4.72) for u < 0."""
    u = min(max(opening, -1.0), 1.0)
    if u == 0.0:
        return 0.0          # both ports closed: the piston holds
    pressure = pressure_at_stroke(hp, stroke)
    if u >= 0.0:
        flow = orifice_flow(hp, hp.orifice_area * u, hp.line_pressure - pressure)
    else:
        flow = -orifice_flow(hp, -hp.orifice_area * u, pressure - hp.reservoir_pressure)
    return flow / hp.piston_area


@njit
def first_order_rate(value, command, upper, time_constant):
    """1/(tau s + 1) with the command clamped to [0, upper]."""
    target = min(max(command, 0.0), upper)
    return (target - value) / time_constant


@njit
def actuator_rate(hp, actuator, state, command):
    if actuator == ACTUATOR_VALVE:
        return valve_stroke_rate(hp, state, command)
    if actuator == ACTUATOR_FAST:
        return first_order_rate(state, command, hp.line_pressure, hp.fast_time_constant)
    return first_order_rate(state, command, 1e300, hp.capacity_time_constant)


@njit
def actuator_pressure(hp, actuator, state):
    """Cavity pressure P_C (Pa); 0 for the capacity variant, which has none."""
    if actuator == ACTUATOR_VALVE:
        return pressure_at_stroke(hp, state)
    if actuator == ACTUATOR_FAST:
        return state
    return 0.0


@njit
def clamp_force(hp, actuator, state):
    """Force pressing the plates (N); -1 flags the capacity variant (no force model)."""
    if actuator == ACTUATOR_VALVE:
        return wave_spring_force(hp, state)
    if actuator == ACTUATOR_FAST:
        return max(state, 0.0) * hp.piston_area
    return -1.0
