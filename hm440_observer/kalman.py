"""Clutch/band torques by an augmented-state Kalman filter, without the friction law.

Model (docs/estimator.md): the rigid-body mechanism of hm440_sim.kinematics,

    M v_dot = f(y) + b_D T_D - sum_r J_r^T tau_r        v = (w_t, w_C2R1, w_C1R2, w_wheel)
    T_D_dot = k (w_C2R1 / R_FD - w_wheel)                (compliant shaft; stiff: a random walk)

f the converter's turbine torque at the measured engine and turbine speeds, the road
load (aerodynamic, grade, rolling) at the measured wheel speed; b_D T_D the drive-shaft
torque on the output and the wheel. The friction rows r are the elements' slip rows with
identical rows merged (C1 and C3 both join turbine and sun-1: only their sum is seen,
and the sprags split it, C1 the positive part, C3 the negative). State
x = (v, T_D, one state per row); each row is in one of three modes, decided every step
from the measured slip and the commanded pressures (through the actuator model):

* pinned: it can carry nothing -- its capacity at the highest believed mu is below
  ``pin_torque``, or it is a sprag row over-running (slip past ``overrun_slip`` in its
  free direction). Its torque is 0 and its state is dropped from the dynamics.
* locked (|slip| small): its state is its torque, a random walk. This carries the
  reaction torques of the elements that hold, which the pressures say nothing about.
* slipping (|slip| > ``slip_on``, back to locked below ``slip_off``): its torque is
  sign(slip) * c(P) * s, c the capacity at the believed mu at rest for the pressure the
  actuator model gives, s a random-walk scale for the unknown (slip- and wear-dependent)
  mu, bounded by the believed mu range. A slipping element's torque then follows its
  pressure at once; only the slowly changing s is learned from the speeds.

The measurement is all six member speeds (turbine, sun-1, carrier-1/ring-2, sun-2,
carrier-2/ring-1, wheel: the suns are redundant rows over v). Element torques enter
only the three transmission rows of M, so at most three rows may be unpinned at once
(T_D is the fourth unknown, fixed by its own dynamics and the wheel); with more, the
slipping rows' scales are frozen at their estimates (their torque is then the pressure
model's) and ``overdetermined_steps`` counts the steps. The estimates are clipped to
each element's box at the highest believed mu (a soft bound: the state is projected).

Deterministic (no randomness, fixed arithmetic order). A non-finite or out-of-range
speed or command, or a time that does not advance, leaves the state untouched and
returns the last estimate: the estimate is never NaN.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from hm440_sim import converter, driveline, hydraulics
from hm440_sim.config import ConfigError, ParamTree, load_params
from hm440_sim.friction import ELEMENTS, FrictionLaw, clamp_force_for_capacity, elements_from_config, torque_box
from hm440_sim.jit import make_record, njit
from hm440_sim.kinematics import N_VELOCITIES, Kinematics
from hm440_sim.powertrain import Variants
from hm440_sim.topics import SPEED_LIMIT

from .estimator import TorqueEstimator

N_ELEMENTS = len(ELEMENTS)
N_TRANSMISSION = N_VELOCITIES - 1            # element torques act on (w_t, w_C2R1, w_C1R2) only
I_SHAFT = N_VELOCITIES                       # T_D's place in the state
ROW0 = N_VELOCITIES + 1                      # the first row state
PINNED, LOCKED, SLIPPING = 0, 1, 2
MU_NOMINAL, MU_LOW, MU_HIGH = 0, 1, 2
# the measured speeds the filter reads (topics.SPEED_NAMES order: engine is index 0)
MEASURED_MEMBERS = ("turbine", "sun1", "carrier1_ring2", "sun2", "carrier2_ring1", None)   # None: the wheel
SPEED_ENGINE, SPEED_TURBINE, SPEED_WHEEL = 0, 1, 6


@dataclass(frozen=True)
class KalmanConfig:
    """The ``torque_estimator`` section (hm440.yaml: each value's reason is its source)."""

    speed_noise_sd: float
    force_noise: float
    shaft_noise: float
    locked_torque_noise: float
    slip_scale_noise: float
    initial_torque_sd: float
    initial_shaft_sd: float
    initial_scale_sd: float
    pinned_sd: float
    mu_low: float
    mu_high: float
    pin_torque: float
    overrun_slip: float
    slip_on: float
    slip_off: float
    rolling_band: float
    actuator_step: float
    max_step: float

    @classmethod
    def from_params(cls, params: ParamTree) -> "KalmanConfig":
        sec = params.section("torque_estimator")
        values = {f.name: sec.number(f.name, positive=True) for f in fields(cls)}
        if values["mu_low"] >= 1.0 or values["mu_high"] <= 1.0:
            raise ConfigError(params.path, "torque_estimator.mu_low/mu_high",
                              "the believed mu range must hold the nominal mu (mu_low < 1 < mu_high)")
        if values["slip_off"] >= values["slip_on"]:
            raise ConfigError(params.path, "torque_estimator.slip_off", "must be below slip_on (hysteresis)")
        return cls(**values)

    def record(self):
        return np.array([make_record([(f.name, float(getattr(self, f.name))) for f in fields(self)])])


def merged_rows(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct element rows of J (6 x 4) and each element's row index (equal rows merge)."""
    rows: list[np.ndarray] = []
    row_of = np.zeros(N_ELEMENTS, dtype=np.int64)
    for k in range(N_ELEMENTS):
        for r, row in enumerate(rows):
            if np.allclose(row, J[k], rtol=0.0, atol=1e-12 * max(1.0, float(np.abs(row).max()))):
                row_of[k] = r
                break
        else:
            row_of[k] = len(rows)
            rows.append(J[k].copy())
    return np.ascontiguousarray(np.vstack(rows)), row_of


# --------------------------------------------------------------------------- compiled step

@njit
def _forces(hp, actuator, elems, act, mu0, out):
    """Clamp force of every element from its actuator state (as the plant's _limits)."""
    for k in range(act.shape[0]):
        f = hydraulics.clamp_force(hp, actuator, act[k])
        if f < 0.0:     # capacity variant: the state is the capacity at zero slip
            e = elems[k]
            f = clamp_force_for_capacity(e.kind, e.radius, e.surfaces, e.wrap_angle, max(act[k], 0.0), mu0)
        out[k] = max(f, 0.0)


@njit
def _advance_actuators(hp, actuator, act, command, dt, h_max):
    """The actuator model (hydraulics.actuator_rate) over dt with the command held, RK4."""
    n = max(1, int(math.ceil(dt / h_max - 1e-9)))
    h = dt / n
    for k in range(act.shape[0]):
        s = act[k]
        u = command[k]
        for _ in range(n):
            k1 = hydraulics.actuator_rate(hp, actuator, s, u)
            k2 = hydraulics.actuator_rate(hp, actuator, s + 0.5 * h * k1, u)
            k3 = hydraulics.actuator_rate(hp, actuator, s + 0.5 * h * k2, u)
            k4 = hydraulics.actuator_rate(hp, actuator, s + h * k3, u)
            s += h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        act[k] = s


@njit
def _row_capacity(force, unit, row_of, r, mu, side):
    """Sum over row r's elements of the box bound ``side`` (0 lo, 1 hi) at ``mu``."""
    c = 0.0
    for k in range(row_of.shape[0]):
        if row_of[k] == r:
            c += force[k] * unit[k, mu, side]
    return c


@njit
def _gain(mode, sign, c_lo, c_hi):
    """Torque per unit of a row state: 1 locked, the capacity in the slip's direction slipping."""
    if mode == LOCKED:
        return 1.0
    if mode == SLIPPING:
        return c_hi if sign > 0 else c_lo
    return 0.0


@njit
def _scale_row(P, x, i, g, n):
    """State i becomes g times itself (x_i, and row and column i of P)."""
    x[i] *= g
    for j in range(n):
        P[i, j] *= g
        P[j, i] *= g


@njit
def _kf_step(x, P, act, force_prev, modes, signs, speeds, command, dt, Minv, Jr, H, Hp, row_of, unit, s_lo, s_hi,
             elems, cp_a, dp_a, hp_a, actuator, stiff, cfg_a, mu0, torques, stats):
    cp, dp, hp, cfg = cp_a[0], dp_a[0], hp_a[0], cfg_a[0]
    nv = Minv.shape[0]
    nr = Jr.shape[0]
    n = x.shape[0]
    nm = H.shape[0]
    # ---------------------------------------------------------------- pressures, slips, modes
    _advance_actuators(hp, actuator, act, command, dt, cfg.actuator_step)
    force = np.zeros(act.shape[0])
    _forces(hp, actuator, elems, act, mu0, force)
    y = np.zeros(nm)
    for i in range(nm):
        y[i] = speeds[i + 1]
    v_meas = np.zeros(nv)
    for j in range(nv):
        s = 0.0
        for i in range(nm):
            s += Hp[j, i] * y[i]
        v_meas[j] = s
    g_now = np.zeros(nr)          # torque per unit state at t_k
    g_avg = np.zeros(nr)          # ... averaged over the step (the capacity moves with the pressure)
    n_active = 0
    for r in range(nr):
        slip = 0.0
        for j in range(nv):
            slip += Jr[r, j] * v_meas[j]
        hi_max = _row_capacity(force, unit, row_of, r, MU_HIGH, 1)
        lo_max = _row_capacity(force, unit, row_of, r, MU_HIGH, 0)
        old = modes[r]
        if max(hi_max, -lo_max) < cfg.pin_torque:
            mode = PINNED
        elif -lo_max < cfg.pin_torque and slip < -cfg.overrun_slip:
            mode = PINNED                                   # a positive sprag over-running
        elif hi_max < cfg.pin_torque and slip > cfg.overrun_slip:
            mode = PINNED                                   # a negative sprag over-running
        elif old == SLIPPING and abs(slip) > cfg.slip_off and slip * signs[r] > 0.0:
            mode = SLIPPING
        elif abs(slip) > cfg.slip_on:
            mode = SLIPPING
        else:
            mode = LOCKED
        sign = 1 if slip > 0.0 else -1
        c_lo = _row_capacity(force, unit, row_of, r, MU_NOMINAL, 0)
        c_hi = _row_capacity(force, unit, row_of, r, MU_NOMINAL, 1)
        c_lo_prev = _row_capacity(force_prev, unit, row_of, r, MU_NOMINAL, 0)
        c_hi_prev = _row_capacity(force_prev, unit, row_of, r, MU_NOMINAL, 1)
        i = ROW0 + r
        if mode != old or (mode == SLIPPING and sign != signs[r]):
            # re-parameterise the row's state (a linear map: the covariance follows)
            if mode == PINNED:
                x[i] = 0.0
                for j in range(n):
                    P[i, j] = 0.0
                    P[j, i] = 0.0
                P[i, i] = cfg.pinned_sd * cfg.pinned_sd
            elif old == PINNED:
                for j in range(n):
                    P[i, j] = 0.0
                    P[j, i] = 0.0
                if mode == LOCKED:
                    x[i] = 0.0
                    P[i, i] = cfg.initial_torque_sd * cfg.initial_torque_sd
                else:
                    x[i] = 1.0
                    P[i, i] = cfg.initial_scale_sd * cfg.initial_scale_sd
            elif mode == LOCKED:                    # slipping -> locked: torque = c s
                _scale_row(P, x, i, _gain(old, signs[r], c_lo_prev, c_hi_prev), n)
            else:                                   # locked -> slipping: s = T / c
                c = _gain(SLIPPING, sign, c_lo_prev, c_hi_prev)
                if abs(c) > cfg.pin_torque:
                    _scale_row(P, x, i, 1.0 / c, n)
                    lo = s_lo[r, 1 if sign > 0 else 0]
                    hi = s_hi[r, 1 if sign > 0 else 0]
                    x[i] = min(max(x[i], lo), hi)
                    if P[i, i] > cfg.initial_scale_sd * cfg.initial_scale_sd:
                        g = cfg.initial_scale_sd / math.sqrt(P[i, i])
                        _scale_row(P, x, i, g, n)
                        x[i] /= g
                else:
                    for j in range(n):
                        P[i, j] = 0.0
                        P[j, i] = 0.0
                    x[i] = 1.0
                    P[i, i] = cfg.initial_scale_sd * cfg.initial_scale_sd
        modes[r] = mode
        signs[r] = sign
        g_now[r] = _gain(mode, sign, c_lo, c_hi)
        g_avg[r] = 0.5 * (g_now[r] + _gain(mode, sign, c_lo_prev, c_hi_prev))
        if mode != PINNED:
            n_active += 1
    frozen = n_active > nv - 1
    if frozen:
        stats[0] += 1
    # ---------------------------------------------------------------- prediction
    # known generalized forces at the measured speeds (averaged over the step with the last)
    t_pump, t_turb = converter.converter_torques(cp, speeds[SPEED_ENGINE], speeds[SPEED_TURBINE])
    w = speeds[SPEED_WHEEL]
    roll = dp.rolling_torque * min(max(w / cfg.rolling_band, -1.0), 1.0)
    f = np.zeros(nv)
    f[0] = t_turb
    f[nv - 1] = -driveline.road_torque(dp, w) - roll
    A = np.zeros((n, n))
    b = np.zeros(n)
    bd = np.zeros(nv)
    bd[1] = -1.0 / dp.final_drive_ratio
    bd[nv - 1] = 1.0
    for j in range(nv):
        s = 0.0
        sd = 0.0
        for l in range(nv):
            s += Minv[j, l] * f[l]
            sd += Minv[j, l] * bd[l]
        b[j] = s
        A[j, I_SHAFT] = sd
        for r in range(nr):
            if g_avg[r] != 0.0:
                s = 0.0
                for l in range(nv):
                    s += Minv[j, l] * Jr[r, l]
                A[j, ROW0 + r] = -s * g_avg[r]
    if stiff == 0:
        A[I_SHAFT, 1] = dp.shaft_stiffness / dp.final_drive_ratio
        A[I_SHAFT, nv - 1] = -dp.shaft_stiffness
    # F = I + A h + (A h)^2 / 2, Gamma = h (I + A h / 2)
    h = dt
    A2 = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            s = 0.0
            for l in range(n):
                s += A[i, l] * A[l, j]
            A2[i, j] = s
    F = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            F[i, j] = A[i, j] * h + 0.5 * A2[i, j] * h * h
        F[i, i] += 1.0
    xn = np.zeros(n)
    for i in range(n):
        s = 0.0
        for j in range(n):
            s += F[i, j] * x[j] + (A[i, j] * 0.5 * h * h) * b[j]
        xn[i] = s + h * b[i]
    # P = F P F^T + Q
    FP = np.zeros((n, n))
    for i in range(n):
        for j in range(n):
            s = 0.0
            for l in range(n):
                s += F[i, l] * P[l, j]
            FP[i, j] = s
    for i in range(n):
        for j in range(i, n):
            s = 0.0
            for l in range(n):
                s += FP[i, l] * F[j, l]
            P[i, j] = s
            P[j, i] = s
    qf = cfg.force_noise * cfg.force_noise * h        # generalized-force noise, through M^-1
    for i in range(nv):
        for j in range(nv):
            s = 0.0
            for l in range(nv):
                s += Minv[i, l] * Minv[j, l]
            P[i, j] += qf * s
    # compliant: T_D follows its twist (model error only); stiff: the shaft's constraint torque, a reaction
    q_shaft = cfg.shaft_noise if stiff == 0 else cfg.locked_torque_noise
    P[I_SHAFT, I_SHAFT] += q_shaft * q_shaft * h
    for r in range(nr):
        i = ROW0 + r
        if modes[r] == LOCKED:
            P[i, i] += cfg.locked_torque_noise * cfg.locked_torque_noise * h
        elif modes[r] == SLIPPING and not frozen:
            P[i, i] += cfg.slip_scale_noise * cfg.slip_scale_noise * h
    # ---------------------------------------------------------------- measurement update
    PHt = np.zeros((n, nm))
    for i in range(n):
        for m in range(nm):
            s = 0.0
            for j in range(nv):
                s += P[i, j] * H[m, j]
            PHt[i, m] = s
    S = np.zeros((nm, nm))
    for a in range(nm):
        for c in range(nm):
            s = 0.0
            for j in range(nv):
                s += H[a, j] * PHt[j, c]
            S[a, c] = s
        S[a, a] += cfg.speed_noise_sd * cfg.speed_noise_sd
    L = np.zeros((nm, nm))
    for i in range(nm):
        for j in range(i + 1):
            s = S[i, j]
            for l in range(j):
                s -= L[i, l] * L[j, l]
            if i == j:
                L[i, i] = math.sqrt(max(s, 1e-300))
            else:
                L[i, j] = s / L[j, j]
    nu = np.zeros(nm)
    for m in range(nm):
        s = y[m]
        for j in range(nv):
            s -= H[m, j] * xn[j]
        nu[m] = s
    # K = P H^T S^-1: solve S K^T = (P H^T)^T column by column
    K = np.zeros((n, nm))
    z = np.zeros(nm)
    for i in range(n):
        for m in range(nm):
            s = PHt[i, m]
            for l in range(m):
                s -= L[m, l] * z[l]
            z[m] = s / L[m, m]
        for m in range(nm - 1, -1, -1):
            s = z[m]
            for l in range(m + 1, nm):
                s -= L[l, m] * K[i, l]
            K[i, m] = s / L[m, m]
    for i in range(n):
        s = 0.0
        for m in range(nm):
            s += K[i, m] * nu[m]
        x[i] = xn[i] + s
    # P = P - K H P (symmetrised): (K H P)_ij = sum_m K_im (PHt_jm)
    for i in range(n):
        for j in range(i, n):
            s = 0.0
            for m in range(nm):
                s += K[i, m] * PHt[j, m]
            pij = P[i, j] - s
            P[i, j] = pij
            P[j, i] = pij
    # ---------------------------------------------------------------- bounds and the estimate
    for r in range(nr):
        i = ROW0 + r
        if modes[r] == SLIPPING:
            side = 1 if signs[r] > 0 else 0
            x[i] = min(max(x[i], s_lo[r, side]), s_hi[r, side])
        elif modes[r] == LOCKED:
            x[i] = min(max(x[i], _row_capacity(force, unit, row_of, r, MU_HIGH, 0)),
                       _row_capacity(force, unit, row_of, r, MU_HIGH, 1))
    for k in range(row_of.shape[0]):
        r = row_of[k]
        tau = g_now[r] * x[ROW0 + r]
        # a merged row's torque goes to its elements by their share of its capacity that way
        side = 1 if tau > 0.0 else 0
        total = _row_capacity(force, unit, row_of, r, MU_HIGH, side)
        mine = force[k] * unit[k, MU_HIGH, side]
        share = mine / total if total != 0.0 else 0.0
        torques[k] = tau * share
    for k in range(act.shape[0]):
        force_prev[k] = force[k]


@njit
def _all_finite(a):
    for v in a.ravel():
        if not math.isfinite(v):
            return False
    return True


OK, BAD_INPUT, LOST = 0, 1, 2


@njit
def _kf_update(x, P, act, force_prev, modes, signs, work_x, work_P, work_act, work_fp, work_modes, work_signs,
               speeds, command, dt, Minv, Jr, H, Hp, row_of, unit, s_lo, s_hi, elems, cp_a, dp_a, hp_a, actuator,
               stiff, cfg_a, mu0, speed_limit, torques, stats):
    """One step on copies of the state, committed only if every input and result is finite:
    OK, BAD_INPUT (nothing changed) or LOST (the step went non-finite: nothing changed)."""
    if speeds.shape[0] != H.shape[0] + 1 or command.shape[0] != act.shape[0] or not math.isfinite(dt):
        return BAD_INPUT
    for v in speeds:
        if not math.isfinite(v) or abs(v) > speed_limit:
            return BAD_INPUT
    if not _all_finite(command):
        return BAD_INPUT
    work_x[:] = x
    work_P[:, :] = P
    work_act[:] = act
    work_fp[:] = force_prev
    work_modes[:] = modes
    work_signs[:] = signs
    out = np.zeros(torques.shape[0])
    _kf_step(work_x, work_P, work_act, work_fp, work_modes, work_signs, speeds, command, dt, Minv, Jr, H, Hp, row_of,
             unit, s_lo, s_hi, elems, cp_a, dp_a, hp_a, actuator, stiff, cfg_a, mu0, out, stats)
    if not (_all_finite(work_x) and _all_finite(work_P) and _all_finite(work_act) and _all_finite(out)):
        return LOST
    x[:] = work_x
    P[:, :] = work_P
    act[:] = work_act
    force_prev[:] = work_fp
    modes[:] = work_modes
    signs[:] = work_signs
    torques[:] = out
    return OK


@njit
def _initial_forces(hp, actuator, elems, act, mu0, out):
    _forces(hp, actuator, elems, act, mu0, out)


class KalmanEstimator(TorqueEstimator):
    """Augmented-state Kalman filter on the rigid-body model (module docstring)."""

    def __init__(self, params: ParamTree | None = None, variants: Variants = Variants()):
        params = params or load_params()
        variants.check()
        kin = Kinematics.from_params(params)
        self.config = KalmanConfig.from_params(params)
        self.Minv = np.ascontiguousarray(np.linalg.inv(kin.mass_matrix))
        J = kin.jacobian()[:N_ELEMENTS]
        self.Jr, self.row_of = merged_rows(J)
        n_rows = self.Jr.shape[0]
        self.H = np.ascontiguousarray(np.vstack([kin.member_row(m) if m else np.eye(N_VELOCITIES)[-1]
                                                 for m in MEASURED_MEMBERS]))
        self.Hp = np.ascontiguousarray(np.linalg.pinv(self.H))
        self.elems, _ = elements_from_config(params.section("friction"))
        self.cp = np.array([converter.params_from_config(params.section("converter"))])
        self.dp = np.array([driveline.params_from_config(params.section("driveline"))])
        areas = set(float(a) for a in self.elems["area"])
        self.hp = np.array([hydraulics.params_from_config(params.section("hydraulics"), areas.pop())])
        self.actuator = int(hydraulics.ACTUATORS[variants.actuator])
        self.stiff = 1 if variants.shaft == "stiff" else 0
        self.mu0 = FrictionLaw.from_params(params).at_rest
        c = self.config
        # each element's box per newton of clamp force at the nominal, lowest and highest believed mu
        self.unit = np.zeros((N_ELEMENTS, 3, 2))
        for k, e in enumerate(self.elems):
            for m, mu in ((MU_NOMINAL, self.mu0), (MU_LOW, self.mu0 * c.mu_low), (MU_HIGH, self.mu0 * c.mu_high)):
                self.unit[k, m] = torque_box(e["kind"], e["radius"], e["surfaces"], e["wrap_angle"], e["energizing"],
                                             1.0, mu)
        # bounds of a slipping row's scale s, per direction: box(mu) / box(mu at rest)
        self.s_lo = np.zeros((n_rows, 2))
        self.s_hi = np.zeros((n_rows, 2))
        ones = np.ones(N_ELEMENTS)
        for r in range(n_rows):
            for side in (0, 1):
                nominal = _row_capacity(ones, self.unit, self.row_of, r, MU_NOMINAL, side)
                if nominal != 0.0:
                    self.s_lo[r, side] = _row_capacity(ones, self.unit, self.row_of, r, MU_LOW, side) / nominal
                    self.s_hi[r, side] = _row_capacity(ones, self.unit, self.row_of, r, MU_HIGH, side) / nominal
                else:
                    self.s_lo[r, side], self.s_hi[r, side] = c.mu_low, c.mu_high
        self.cfg = c.record()
        self.n = ROW0 + n_rows
        self.x = np.zeros(self.n)
        self.P = np.zeros((self.n, self.n))
        self.act = np.zeros(N_ELEMENTS)
        self.force_prev = np.zeros(N_ELEMENTS)
        self.modes = np.full(n_rows, LOCKED, dtype=np.int64)
        self.signs = np.ones(n_rows, dtype=np.int64)
        self.stats = np.zeros(1, dtype=np.int64)
        self.torques = np.zeros(N_ELEMENTS)
        self._work = (np.zeros(self.n), np.zeros((self.n, self.n)), np.zeros(N_ELEMENTS), np.zeros(N_ELEMENTS),
                      np.zeros(n_rows, dtype=np.int64), np.zeros(n_rows, dtype=np.int64))
        self.t = None

    @property
    def overdetermined_steps(self) -> int:
        """Steps with more than three unpinned rows (their slipping scales frozen)."""
        return int(self.stats[0])

    @property
    def shaft_torque(self) -> float:
        """The estimated drive-shaft torque T_D, N*m."""
        return float(self.x[I_SHAFT])

    def _start(self, t, speeds, command):
        c = self.config
        self.x[:] = 0.0
        self.P[:] = 0.0
        self.x[:N_VELOCITIES] = self.Hp @ speeds[1:]
        for j in range(N_VELOCITIES):
            self.P[j, j] = c.speed_noise_sd ** 2
        dp = self.dp[0]
        self.x[I_SHAFT] = driveline.road_torque(dp, speeds[SPEED_WHEEL]) + dp.rolling_torque
        self.P[I_SHAFT, I_SHAFT] = c.initial_shaft_sd ** 2
        for r in range(self.Jr.shape[0]):
            self.P[ROW0 + r, ROW0 + r] = c.initial_torque_sd ** 2
        self.modes[:] = LOCKED
        self.signs[:] = 1
        # the actuators in steady state at the first command (the run's initial actuator states)
        self.act[:] = np.clip(command, 0.0, None) if self.actuator != hydraulics.ACTUATOR_VALVE else 0.0
        _initial_forces(self.hp[0], self.actuator, self.elems, self.act, self.mu0, self.force_prev)
        self.t = t

    def update(self, t: float, speeds: np.ndarray, command: np.ndarray) -> np.ndarray:
        """Torques of the state at ``t`` (ELEMENTS order, N*m); a bad input: the last estimate."""
        try:
            t = float(t)
            y = np.ascontiguousarray(speeds, dtype=np.float64).reshape(-1)
            u = np.ascontiguousarray(command, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            return self.torques.copy()
        if self.t is None or not math.isfinite(t) or not t > self.t or t - self.t > self.config.max_step:
            # the first state, or a gap: start afresh from this one (if it is good)
            if math.isfinite(t) and (self.t is None or t - self.t > self.config.max_step) \
                    and y.shape[0] == len(MEASURED_MEMBERS) + 1 and u.shape[0] == N_ELEMENTS \
                    and np.all(np.isfinite(y)) and np.all(np.isfinite(u)) and np.all(np.abs(y) <= SPEED_LIMIT):
                self._start(t, y, u)
            return self.torques.copy()
        w = self._work
        status = _kf_update(self.x, self.P, self.act, self.force_prev, self.modes, self.signs, *w, y, u, t - self.t,
                            self.Minv, self.Jr, self.H, self.Hp, self.row_of, self.unit, self.s_lo, self.s_hi,
                            self.elems, self.cp, self.dp, self.hp, self.actuator, self.stiff, self.cfg, self.mu0,
                            SPEED_LIMIT, self.torques, self.stats)
        if status == OK:
            self.t = t
        elif status == LOST:                    # numerically lost: start again from this state
            self._start(t, y, u)
        return self.torques.copy()
