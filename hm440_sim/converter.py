"""Torque converter (seed section 3.2): pump torque T_p and turbine torque T_t.

Converter mode below the speed ratio 0.9 (3.18), fluid coupling above (3.19).

The seed is silent on the turbine over-running the pump (coasting, omega_t >
omega_p). There the stator free-wheels and the unit is a fluid coupling driven
from the turbine side, so we use the same fits with the roles of the two
members swapped and the sign reversed: T_p = T_t = -T(omega_t, omega_p). This is
continuous with (3.19) at omega_t = omega_p (both vanish there, up to the fit's
residual (c_ee + c_et + c_tt) w^2 = -1e-7 w^2, a 0.02 N*m seam at 300 rad/s) and
has the same slope, so a coasting car sees no kink; the reverse-driven fit follows
(3.19) down to a reverse speed ratio of 0.9 and (3.18)'s pump law below it.
A turbine turning backwards against a forward pump is treated at stall (speed
ratio clamped at 0), which is the fits' edge of validity.
"""
from __future__ import annotations

from .config import ParamSection
from .jit import make_record, njit

FIELDS = ("pump_ee", "pump_et", "pump_tt", "turbine_ee", "turbine_et", "turbine_tt",
          "coupling_ee", "coupling_et", "coupling_tt", "ratio_coupling", "inertia_turbine")


def params_from_config(sec: ParamSection):
    values = [(name, sec.number(name)) for name in FIELDS]
    sec.number("ratio_coupling", positive=True, maximum=1.0)
    sec.number("inertia_turbine", positive=True)
    return make_record(values)


@njit
def _quadratic(c_ee, c_et, c_tt, w_in, w_out):
    return c_ee * w_in * w_in + c_et * w_in * w_out + c_tt * w_out * w_out


@njit
def _forward(cp, w_pump, w_turbine):
    """(T_p, T_t) with the pump driving, 0 <= w_turbine <= w_pump."""
    if w_turbine < cp.ratio_coupling * w_pump:
        return (_quadratic(cp.pump_ee, cp.pump_et, cp.pump_tt, w_pump, w_turbine),
                _quadratic(cp.turbine_ee, cp.turbine_et, cp.turbine_tt, w_pump, w_turbine))
    t = _quadratic(cp.coupling_ee, cp.coupling_et, cp.coupling_tt, w_pump, w_turbine)
    return t, t


@njit
def converter_torques(cp, omega_pump, omega_turbine):
    """(T_p, T_t): T_p loads the engine, T_t drives the turbine (both N*m)."""
    w_p = max(omega_pump, 0.0)
    w_t = max(omega_turbine, 0.0)   # backwards turbine: evaluated at stall (see module doc)
    if w_t <= w_p:
        return _forward(cp, w_p, w_t)
    # turbine over-runs: coupling driven from the turbine side
    if w_p >= cp.ratio_coupling * w_t:
        t = _quadratic(cp.coupling_ee, cp.coupling_et, cp.coupling_tt, w_t, w_p)
    else:
        t = _quadratic(cp.pump_ee, cp.pump_et, cp.pump_tt, w_t, w_p)
    return -t, -t
