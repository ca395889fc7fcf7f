"""The plant's output row (trace.csv and /hm440/truth): the one owner of its layout.

One row per output step, SI units (README, "trace.csv"): time, member speeds,
vehicle speed and acceleration, the torques, throttle and manifold pressure, then
pressure, capacity, torque, mode and slip of every element (ELEMENTS order), the
road torque and the energy accounting. trace.csv adds ``jerk`` after
``vehicle_accel`` (TRACE_COLUMNS).
"""
from __future__ import annotations

import numpy as np

from .friction import ELEMENTS

COLUMNS = (
    ["t", "omega_engine", "omega_turbine", "omega_sun1", "omega_carrier1_ring2", "omega_sun2",
     "omega_carrier2_ring1", "omega_wheel", "vehicle_speed", "vehicle_accel", "torque_output_shaft",
     "torque_transmission_output", "torque_turbine", "torque_pump", "torque_indicated", "throttle",
     "manifold_pressure"]
    + [f"{q}_{e}" for q in ("pressure", "capacity", "torque", "mode", "slip") for e in ELEMENTS]
    + ["torque_road", "work_indicated", "work_engine_friction", "work_converter", "work_clutches",
       "work_road", "energy_reset", "kinetic_energy"]
)
COL = {name: i for i, name in enumerate(COLUMNS)}
C_PRESSURE, C_CAPACITY, C_TORQUE, C_MODE, C_SLIP = (COL[f"{q}_c1"] for q in
                                                    ("pressure", "capacity", "torque", "mode", "slip"))
ELEMENT_TORQUES = slice(C_TORQUE, C_TORQUE + len(ELEMENTS))    # every element's torque in a row
JERK_AT = COL["vehicle_accel"] + 1          # trace.csv inserts jerk here
TRACE_COLUMNS = COLUMNS[:JERK_AT] + ["jerk"] + COLUMNS[JERK_AT:]


def with_jerk(rows: np.ndarray, jerk: np.ndarray) -> np.ndarray:
    """Plant rows (COLUMNS) -> trace rows (TRACE_COLUMNS)."""
    return np.column_stack([rows[:, :JERK_AT], jerk, rows[:, JERK_AT:]])
