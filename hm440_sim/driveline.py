"""Final drive, drive shaft and vehicle (seed section 3.3, Table 3.2).

* Final drive (3.23): omega_FD = omega_C2R1 / R_FD, torque multiplied by R_FD.
* Drive shaft: compliant, T_D dot = k (omega_FD - omega_V) (3.25), or stiff,
  omega_FD = omega_V (3.28), where T_D becomes the constraint torque.
* Vehicle (3.21)-(3.22): I_V = (m_V + m_l) r^2, I_V omega_V dot = T_D - T_L.
* Road load (3.27): T_L = (158.2 + 4.479e-2 V_kmh^2) r. The seed's T_L never
  changes sign; we apply it against the motion. Its constant (rolling) part is a
  Coulomb force, so at standstill it holds the car like a clutch holds a shaft:
  the composition gives it a friction row of its own with capacity 158.2 N * r,
  solved with the clutches (no creep, no reversing at rest on a level road; on a
  grade steeper than 158.2 N / ((m_V + m_l) g), about 0.9 %, the car rolls back).
  The quadratic (aerodynamic) part is smooth.
* Road grade (not in the seed, whose road is level): T_G = (m_V + m_l) g sin(theta) r,
  theta > 0 uphill, a constant torque against forward travel (smooth, like gravity).
  ``work_road`` includes its work, the potential energy gained (negative downhill).
"""
from __future__ import annotations

import math

from .config import ParamSection
from .jit import make_record, njit

FIELDS = ("shaft_stiffness", "mass_vehicle", "mass_load", "wheel_radius", "final_drive_ratio",
          "road_load_constant", "road_load_quadratic", "gravity")
GRADE_LIMIT = math.pi / 4       # rad: a 100 % slope is beyond any road
MS_TO_KMH = 3.6


def params_from_config(sec: ParamSection):
    values = [(name, sec.number(name, positive=name not in ("mass_load", "road_load_constant",
                                                            "road_load_quadratic"),
                                minimum=0.0)) for name in FIELDS]
    d = dict(values)
    grade = sec.number("road_grade", minimum=-GRADE_LIMIT, maximum=GRADE_LIMIT)
    values.append(("road_grade", grade))
    values.append(("grade_torque", (d["mass_vehicle"] + d["mass_load"]) * d["gravity"] * math.sin(grade)
                   * d["wheel_radius"]))
    values.append(("inertia_vehicle", (d["mass_vehicle"] + d["mass_load"]) * d["wheel_radius"] ** 2))
    values.append(("rolling_torque", d["road_load_constant"] * d["wheel_radius"]))
    return make_record(values)


@njit
def vehicle_speed(dp, omega_wheel):
    """Vehicle speed (m/s) from the wheel speed."""
    return omega_wheel * dp.wheel_radius


@njit
def aero_torque(dp, omega_wheel):
    """Quadratic part of (3.27), against the motion."""
    v_kmh = vehicle_speed(dp, omega_wheel) * MS_TO_KMH
    t = dp.road_load_quadratic * v_kmh * v_kmh * dp.wheel_radius
    return t if omega_wheel >= 0.0 else -t


@njit
def road_torque(dp, omega_wheel):
    """The smooth part of the road's torque on the wheel: aerodynamic (3.27) plus grade."""
    return aero_torque(dp, omega_wheel) + dp.grade_torque


@njit
def shaft_torque_rate(dp, omega_carrier2_ring1, omega_wheel):
    """T_D dot (3.25) with omega_FD = omega_C2R1 / R_FD (3.23)."""
    return dp.shaft_stiffness * (omega_carrier2_ring1 / dp.final_drive_ratio - omega_wheel)
