"""The seed's modified Thau observer (section 6.4.2, eqs. 6.69-6.77), without ROS.

State x_hat = (omega_turbine, omega_C2R1, omega_C1R2, omega_wheel, T_D): the
mechanism's velocities (M and J of hm440_sim.kinematics, from the observer's own
parameter tree) and the drive-shaft torque. The model is

    M v_dot = f(x_hat) - J^T T_f2(x_hat, P_hat) + K_v (y - C x_hat)
    T_D_dot = k (omega_C2R1 / R_FD - omega_wheel) + K_T (omega_wheel_meas - omega_wheel)

with f the turbine torque from the converter map at the *measured* engine speed,
the aerodynamic road load and the shaft torque, and f_2 the classical friction
model (4.77): torque capacity from the TCU's own pressure commands passed through
the actuator model (6.2) and the friction coefficient at zero slip, saturated
with a linear band of ``speed_tolerance``. The torque estimates are f_2 at the
estimated state -- exactly why the seed found they do not converge: f_2 is not
the Woods model the plant uses, and inside the band the estimate is the slip
times a huge slope. It is kept as the seed built it, behind the estimator interface
(estimator.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hm440_sim import converter, driveline
from hm440_sim.config import ParamTree, load_params
from hm440_sim.friction import ELEMENTS, FrictionLaw, elements_from_config, torque_box
from hm440_sim.jit import njit
from hm440_sim.kinematics import ROW_ROAD, Kinematics
from hm440_sim.powertrain import Variants

from .estimator import TorqueEstimator

N_ELEMENTS = len(ELEMENTS)


@dataclass(frozen=True)
class ThauConfig:
    speed_tolerance: float
    velocity_gain: float
    shaft_torque_gain: float
    substeps: int

    @classmethod
    def from_params(cls, params: ParamTree) -> "ThauConfig":
        sec = params.section("observer")
        return cls(sec.number("speed_tolerance", positive=True), sec.number("velocity_gain", positive=True),
                   sec.number("shaft_torque_gain", minimum=0.0), sec.integer("substeps"))


@njit
def _saturation(slip, lo, hi, tol):
    """f_TC (4.77): capacity outside +-tol, linear through zero inside."""
    if slip > tol:
        return hi
    if slip < -tol:
        return lo
    return (hi if slip >= 0.0 else -lo) * slip / tol


@njit
def _thau_step(x, y_vel, omega_engine, pressures, dt, substeps, Minv, J, elems, cp, dp, mu0, tol,
               k_v, k_t, torques):
    nv = 4
    m = J.shape[0]
    h = dt / substeps
    v = np.zeros(nv)
    g = np.zeros(nv)
    for _ in range(substeps):
        for j in range(nv):
            v[j] = x[j]
        t_pump, t_turb = converter.converter_torques(cp, omega_engine, v[0])
        g[0] = t_turb
        g[1] = -x[4] / dp.final_drive_ratio
        g[2] = 0.0
        g[3] = x[4] - driveline.road_torque(dp, v[3])
        for k in range(m):
            slip = 0.0
            for j in range(nv):
                slip += J[k, j] * v[j]
            if k < N_ELEMENTS:
                e = elems[k]
                lo, hi = torque_box(e.kind, e.radius, e.surfaces, e.wrap_angle, e.energizing,
                                    max(pressures[k], 0.0) * e.area, mu0)
            elif k == ROW_ROAD:
                lo, hi = -dp.rolling_torque, dp.rolling_torque
            else:
                continue
            tk = _saturation(slip, lo, hi, tol)
            if k < N_ELEMENTS:
                torques[k] = tk
            for j in range(nv):
                g[j] -= J[k, j] * tk
        for j in range(nv):
            acc = 0.0
            for l in range(nv):
                acc += Minv[j, l] * g[l]
            x[j] += h * (acc + k_v * (y_vel[j] - v[j]))
        x[4] += h * (dp.shaft_stiffness * (v[1] / dp.final_drive_ratio - v[3]) + k_t * (y_vel[3] - v[3]))


class ThauObserver(TorqueEstimator):
    """Modified Thau observer; ``update`` takes the measured speeds (topics.SPEED_NAMES order)."""

    def __init__(self, params: ParamTree | None = None, variants: Variants = Variants()):
        params = params or load_params()
        kinematics = Kinematics.from_params(params)
        self.Minv = np.ascontiguousarray(np.linalg.inv(kinematics.mass_matrix))
        self.J = np.ascontiguousarray(kinematics.jacobian())
        self.elems, _ = elements_from_config(params.section("friction"))
        self.cp = converter.params_from_config(params.section("converter"))
        self.dp = driveline.params_from_config(params.section("driveline"))
        self.config = ThauConfig.from_params(params)
        self.mu0 = FrictionLaw.from_params(params).at_rest
        self.tau = params.section("hydraulics").number("fast_time_constant", positive=True)
        self.x = np.zeros(5)
        self.pressures = np.zeros(N_ELEMENTS)
        self.torques = np.zeros(N_ELEMENTS)
        self.t = None

    def update(self, t: float, speeds: np.ndarray, command: np.ndarray) -> np.ndarray:
        # speeds: engine, turbine, sun1, carrier1_ring2, sun2, carrier2_ring1, wheel
        y_vel = np.array([speeds[1], speeds[5], speeds[3], speeds[6]], dtype=float)
        if self.t is None:
            self.x[:4] = y_vel
            self.t = t
            return self.torques.copy()
        dt = t - self.t
        self.t = t
        if dt <= 0.0:
            return self.torques.copy()
        # the TCU's commands through the actuator model (6.2)
        self.pressures += (np.clip(command, 0.0, None) - self.pressures) * (1.0 - np.exp(-dt / self.tau))
        c = self.config
        _thau_step(self.x, y_vel, float(speeds[0]), self.pressures, dt, c.substeps, self.Minv,
                   self.J, self.elems, self.cp, self.dp, self.mu0, c.speed_tolerance,
                   c.velocity_gain, c.shaft_torque_gain, self.torques)
        return self.torques.copy()

