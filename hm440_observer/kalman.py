"""Clutch/band torques by an augmented-state Kalman filter, without the friction law.

Model (docs/estimator.md): the rigid-body mechanism of hm440_sim.kinematics,

    M v_dot = f(y) + b_D T_D - sum_r J_r^T tau_r        v = (w_t, w_C2R1, w_C1R2, w_wheel)
    T_D_dot = k (w_C2R1 / R_FD - w_wheel)                (compliant shaft; stiff: a random walk)

f is the converter's turbine torque at the measured engine and turbine speeds and the
road load (aerodynamic, grade, rolling) at the measured wheel speed; b_D T_D the
drive-shaft torque on the output and on the wheel. The friction rows r are the
elements' slip rows with identical rows merged: C1 and C3 both join turbine and sun-1,
so only their sum is seen, and the sprags split it (C1 the positive part, C3 the
negative). State x = (v, T_D, one state per row[, the six lagged sensor readings]).
Every step each row takes one of three modes from the measured slip and the pressures
that the commands give through the actuator model (hydraulics.actuator_rate):

* pinned: it can carry nothing -- its capacity at the highest believed mu is below
  ``pin_torque``, or it is a sprag row over-running (slip past ``overrun_slip`` in its
  free direction for ``overrun_time``). Its torque is 0 and it leaves the dynamics (its
  last torque is kept, so a sprag that over-ran for a moment takes it up again).
* locked (|slip| small): its state is its torque, a random walk. This carries the
  reaction torques of the elements that hold, about which the pressures say nothing.
* slipping (|slip| > ``slip_on``, back to locked below ``slip_off``): its torque is
  c(P) * s, c the capacity in the slip's direction at the believed mu at rest for the
  actuator model's pressure, s a random-walk scale for the unknown (slip-, temperature-,
  wear-dependent) mu, bounded by the believed mu range. Its torque follows its pressure
  at once; only the slowly changing s is learned from the speeds.

The measurement is all six member speeds (turbine, sun-1, carrier-1/ring-2, sun-2,
carrier-2/ring-1, wheel; the suns are redundant rows over v), read through a believed
first-order sensor lag when ``speed_lag`` > 0 (then the lagged readings are states, as
hm440_sim.sensors lags them). Element torques enter only the three transmission rows of
M, so at most three rows can be told apart at once (T_D is the fourth unknown, fixed by
its own dynamics and the wheel); with more unpinned rows, the slipping rows' scales get
no process noise (the pressure model carries them) and ``overdetermined_steps`` counts
the steps. The estimates are clipped to each element's box at the highest believed mu.

Deterministic (no randomness, fixed arithmetic order). A non-finite or out-of-range
speed, a non-finite command, a wrong length, or a time that is not finite or does not
advance leaves the state untouched and returns the last estimate; a step whose result
is not finite starts the filter afresh. The estimate is never NaN.
"""
from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass, fields

import numpy as np

from hm440_sim import converter, driveline, hydraulics
from hm440_sim.config import ConfigError, ParamTree, load_params
from hm440_sim.friction import ELEMENTS, FrictionLaw, clamp_force_for_capacity, elements_from_config, torque_box
from hm440_sim.hybrid import cholesky_solve
from hm440_sim.jit import float_record_dtype, make_record, make_records, njit, record_rows
from hm440_sim.kinematics import N_VELOCITIES, Kinematics
from hm440_sim.powertrain import Variants
from hm440_sim.topics import SPEED_LIMIT, SPEED_NAMES

from .estimator import CompiledEstimator, TorqueEstimator

N_ELEMENTS = len(ELEMENTS)
N_TRANSMISSION = N_VELOCITIES - 1            # element torques act on (w_t, w_C2R1, w_C1R2) only
I_SHAFT = N_VELOCITIES                       # T_D's place in the state
ROW0 = N_VELOCITIES + 1                      # the first row state
PINNED, LOCKED, SLIPPING = 0, 1, 2           # row modes
MU_NOMINAL, MU_LOW, MU_HIGH = 0, 1, 2        # the believed mu: at rest, lowest, highest
LO, HI = 0, 1                                # the two sides of a torque box
# the speeds the filter reads: SPEED_NAMES after the engine's (the engine speed only feeds
# the converter map); each is a member's row over v, the wheel the last velocity
MEASURED = SPEED_NAMES[1:]
SPEED_ENGINE, SPEED_TURBINE, SPEED_WHEEL = (SPEED_NAMES.index(n) for n in ("engine", "turbine", "wheel"))
OK, BAD_INPUT, LOST = 0, 1, 2                # what a compiled update did


@dataclass(frozen=True)
class KalmanConfig:
    """The ``torque_estimator`` section (hm440.yaml: each value's reason is its source)."""

    speed_noise_sd: float
    speed_lag: float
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
    overrun_time: float
    slip_on: float
    slip_off: float
    rolling_band: float
    actuator_step: float
    max_step: float

    MAY_BE_ZERO = ("speed_lag",)
    ABSURD = 1.0e9          # no tuning value comes near (a square of it stays finite)
    MU_HIGH_LIMIT = 10.0    # times the believed mu at rest: beyond any friction pair

    @classmethod
    def from_params(cls, params: ParamTree) -> "KalmanConfig":
        sec = params.section("torque_estimator")
        values = {f.name: sec.number(f.name, minimum=0.0, maximum=cls.ABSURD) if f.name in cls.MAY_BE_ZERO
                  else sec.number(f.name, positive=True, maximum=cls.ABSURD) for f in fields(cls)}
        if values["mu_high"] > cls.MU_HIGH_LIMIT:
            raise ConfigError(params.path, "torque_estimator.mu_high", f"must be <= {cls.MU_HIGH_LIMIT:g}")
        if values["mu_low"] >= 1.0 or values["mu_high"] <= 1.0:
            raise ConfigError(params.path, "torque_estimator.mu_low/mu_high",
                              "the believed mu range must hold the nominal mu (mu_low < 1 < mu_high)")
        if values["slip_off"] >= values["slip_on"]:
            raise ConfigError(params.path, "torque_estimator.slip_off", "must be below slip_on (hysteresis)")
        return cls(**values)

    def record(self) -> np.ndarray:
        """The values as a one-element structured array (numba reads it as cfg[0].name)."""
        return np.array([make_record([(f.name, float(getattr(self, f.name))) for f in fields(self)])])


def merged_rows(J: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct element rows of J (elements x velocities) and each element's row index:
    elements that join the same two members (C1 and C3) share a row."""
    rows: list[np.ndarray] = []
    row_of = np.zeros(J.shape[0], dtype=np.int64)
    for k in range(J.shape[0]):
        for r, row in enumerate(rows):
            if np.array_equal(row, J[k]):
                row_of[k] = r
                break
        else:
            row_of[k] = len(rows)
            rows.append(J[k].copy())
    return np.ascontiguousarray(np.vstack(rows)), row_of


# --------------------------------------------------------------------------- compiled parts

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
    """Sum over row r's elements of their box bound ``side`` (LO, HI) at ``mu``."""
    c = 0.0
    for k in range(row_of.shape[0]):
        if row_of[k] == r:
            c += force[k] * unit[k, mu, side]
    return c


@njit
def _gain(mode, sign, c_lo, c_hi):
    """Torque per unit of a row's state: 1 locked, the capacity in the slip's direction slipping."""
    if mode == LOCKED:
        return 1.0
    if mode == SLIPPING:
        return c_hi if sign > 0 else c_lo
    return 0.0


@njit
def _scale_state(P, x, i, g):
    """State i becomes g times itself (x_i, and row and column i of P)."""
    x[i] *= g
    for j in range(x.shape[0]):
        P[i, j] *= g
        P[j, i] *= g


@njit
def _restart_state(P, x, i, value, sd):
    """State i at ``value`` with standard deviation ``sd``, uncorrelated with the others."""
    for j in range(x.shape[0]):
        P[i, j] = 0.0
        P[j, i] = 0.0
    x[i] = value
    P[i, i] = sd * sd


@njit
def _modes(tables, filt, force, v_read, dt, g_now, g_avg):
    """Every row's mode from its slip and capacity, its state re-parameterised when the
    mode changes (a linear map: the covariance follows); g_now and g_avg get each row's
    torque per unit state at t_k and over the step. Returns the number of unpinned rows.
    (tables: KalmanTables; filt: FilterState.)"""
    x, P, modes, signs, overrun, force_prev = filt.x, filt.P, filt.modes, filt.signs, filt.overrun, filt.force_prev
    Jr, row_of, unit, s_lo, s_hi, cfg = tables.Jr, tables.row_of, tables.unit, tables.s_lo, tables.s_hi, tables.cfg[0]
    nv = Jr.shape[1]
    n_active = 0
    for r in range(Jr.shape[0]):
        slip = 0.0
        for j in range(nv):
            slip += Jr[r, j] * v_read[j]
        hi_max = _row_capacity(force, unit, row_of, r, MU_HIGH, HI)
        lo_max = _row_capacity(force, unit, row_of, r, MU_HIGH, LO)
        old = modes[r]
        # a sprag row over-running: slip past overrun_slip in its free direction for overrun_time
        # (one noisy reading past it must not pin a sprag that holds); it holds again at once
        running = ((-lo_max < cfg.pin_torque and slip < -cfg.overrun_slip)
                   or (hi_max < cfg.pin_torque and slip > cfg.overrun_slip))
        overrun[r] = overrun[r] + dt if running else 0.0
        if max(hi_max, -lo_max) < cfg.pin_torque:
            mode = PINNED
        elif running and (old == PINNED or overrun[r] >= cfg.overrun_time - 1e-9 * dt):
            mode = PINNED
        elif old == SLIPPING and abs(slip) > cfg.slip_off and slip * signs[r] > 0.0:
            mode = SLIPPING
        elif abs(slip) > cfg.slip_on:
            mode = SLIPPING
        else:
            mode = LOCKED
        sign = 1 if slip > 0.0 else -1
        side = HI if sign > 0 else LO
        c_lo = _row_capacity(force, unit, row_of, r, MU_NOMINAL, LO)
        c_hi = _row_capacity(force, unit, row_of, r, MU_NOMINAL, HI)
        c_lo_prev = _row_capacity(force_prev, unit, row_of, r, MU_NOMINAL, LO)
        c_hi_prev = _row_capacity(force_prev, unit, row_of, r, MU_NOMINAL, HI)
        i = ROW0 + r
        if mode == PINNED and old != PINNED:
            # keep the row's torque (within its box: ~0 without capacity), out of the dynamics
            tau = x[i] * _gain(old, signs[r], c_lo_prev, c_hi_prev)
            _restart_state(P, x, i, min(max(tau, lo_max), hi_max), cfg.pinned_sd)
        elif old == PINNED and mode == LOCKED:
            _restart_state(P, x, i, min(max(x[i], lo_max), hi_max), cfg.initial_torque_sd)
        elif old == PINNED and mode == SLIPPING:
            c = _gain(SLIPPING, sign, c_lo, c_hi)
            s = min(max(x[i] / c, s_lo[r, side]), s_hi[r, side]) if abs(c) > cfg.pin_torque else 1.0
            _restart_state(P, x, i, s, cfg.initial_scale_sd)
        elif old == SLIPPING and mode == LOCKED:          # torque = c s
            _scale_state(P, x, i, _gain(old, signs[r], c_lo_prev, c_hi_prev))
        elif mode == SLIPPING and (old == LOCKED or sign != signs[r]):       # s = T / c
            c = _gain(SLIPPING, sign, c_lo_prev, c_hi_prev)
            if abs(c) > cfg.pin_torque and old == LOCKED:
                _scale_state(P, x, i, 1.0 / c)
                x[i] = min(max(x[i], s_lo[r, side]), s_hi[r, side])
                if P[i, i] > cfg.initial_scale_sd * cfg.initial_scale_sd:     # no wider than a fresh one
                    g = cfg.initial_scale_sd / math.sqrt(P[i, i])
                    _scale_state(P, x, i, g)
                    x[i] /= g
            else:
                _restart_state(P, x, i, 1.0, cfg.initial_scale_sd)
        modes[r] = mode
        signs[r] = sign
        g_now[r] = _gain(mode, sign, c_lo, c_hi)
        g_avg[r] = 0.5 * (g_now[r] + _gain(mode, sign, c_lo_prev, c_hi_prev))
        if mode != PINNED:
            n_active += 1
    return n_active


@njit
def _mat_mul(A, B, out, inner):
    """out = A B over the first ``inner`` columns of A (the rest zero), each sum in index
    order (the same bits every run, unlike a BLAS call)."""
    for i in range(A.shape[0]):
        for j in range(B.shape[1]):
            s = 0.0
            for l in range(inner):
                s += A[i, l] * B[l, j]
            out[i, j] = s


@njit
def _mat_mul_bt(A, B, out, inner):
    """out = A B^T over the first ``inner`` columns of both."""
    for i in range(A.shape[0]):
        for j in range(B.shape[0]):
            s = 0.0
            for l in range(inner):
                s += A[i, l] * B[j, l]
            out[i, j] = s


@njit
def _predict(tables, filt, speeds, dt, g_avg, frozen, xn):
    """x_k- = F x + Gamma b into xn, P = F P F^T + G Q G^T (in place)."""
    x, P, modes = filt.x, filt.P, filt.modes
    Minv, Jr, H, cp, dp, cfg = tables.Minv, tables.Jr, tables.H, tables.cp[0], tables.dp[0], tables.cfg[0]
    stiff = tables.variant[1]
    nv = Minv.shape[0]
    nr = Jr.shape[0]
    n = x.shape[0]
    nb = ROW0 + nr                 # the base states; after them the lagged readings, if any
    nz = n - nb
    # known generalized forces, at the speeds read at t_k
    t_pump, t_turb = converter.converter_torques(cp, speeds[SPEED_ENGINE], speeds[SPEED_TURBINE])
    w = speeds[SPEED_WHEEL]
    roll = dp.rolling_torque * min(max(w / cfg.rolling_band, -1.0), 1.0)
    f = np.zeros(nv)
    f[0] = t_turb
    f[nv - 1] = -driveline.road_torque(dp, w) - roll
    bd = np.zeros(nv)              # where T_D acts: -1/R_FD on the output, +1 on the wheel
    bd[1] = -1.0 / dp.final_drive_ratio
    bd[nv - 1] = 1.0
    A = np.zeros((nb, nb))
    b = np.zeros(nb)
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
    # base: F = I + A h + (A h)^2 / 2, Gamma = h (I + A h / 2). A's rows past the shaft's
    # (the row states: random walks) are zero, so F's are the identity's, and only A's first
    # ROW0 rows enter A^2 (the terms left out are exact zeros: the sums are the same bits)
    h = dt
    F = np.zeros((n, n))
    for i in range(nb):
        if i < ROW0:
            for j in range(nb):
                s = 0.0
                for l in range(ROW0):
                    s += A[i, l] * A[l, j]
                F[i, j] = A[i, j] * h + 0.5 * s * h * h
        F[i, i] += 1.0
    for i in range(nb):
        s = 0.0
        for j in range(nb):
            s += F[i, j] * x[j] + (A[i, j] * 0.5 * h * h) * b[j]
        xn[i] = s + h * b[i]
    # lagged readings (hm440_sim.sensors): z_k = (1 - g) z_(k-1) + g H v_k
    g_lag = 1.0 - math.exp(-h / cfg.speed_lag) if nz > 0 else 1.0
    for m in range(nz):
        s = 0.0
        for j in range(nv):
            s += H[m, j] * xn[j]
        xn[nb + m] = (1.0 - g_lag) * x[nb + m] + g_lag * s
        for c in range(nb):
            s = 0.0
            for j in range(nv):
                s += H[m, j] * F[j, c]
            F[nb + m, c] = g_lag * s
        F[nb + m, nb + m] = 1.0 - g_lag
    # P = F P F^T, where F's row-state rows are the identity's (their products copy)
    FP = np.zeros((n, n))
    for i in range(n):
        if ROW0 <= i < nb:
            for j in range(n):
                FP[i, j] = P[i, j]
        else:
            for j in range(n):
                s = 0.0
                for l in range(n):
                    s += F[i, l] * P[l, j]
                FP[i, j] = s
    for i in range(n):
        for j in range(i, n):
            if ROW0 <= j < nb:
                s = FP[i, j]
            else:
                s = 0.0
                for l in range(n):
                    s += FP[i, l] * F[j, l]
            P[i, j] = s
            P[j, i] = s
    # process noise on the base states; G = [I; g H] carries it into the readings
    Q = np.zeros((nb, nb))
    qf = cfg.force_noise * cfg.force_noise * h        # generalized-force noise, through M^-1
    for i in range(nv):
        for j in range(nv):
            s = 0.0
            for l in range(nv):
                s += Minv[i, l] * Minv[j, l]
            Q[i, j] = qf * s
    # compliant: T_D follows its twist (model error only); stiff: the shaft's constraint torque, a reaction
    q_shaft = cfg.shaft_noise if stiff == 0 else cfg.locked_torque_noise
    Q[I_SHAFT, I_SHAFT] = q_shaft * q_shaft * h
    for r in range(nr):
        i = ROW0 + r
        if modes[r] == LOCKED:
            Q[i, i] = cfg.locked_torque_noise * cfg.locked_torque_noise * h
        elif modes[r] == SLIPPING and not frozen:
            Q[i, i] = cfg.slip_scale_noise * cfg.slip_scale_noise * h
    if nz == 0:                    # G = I: G Q G^T is Q
        for i in range(n):
            for j in range(i, n):
                P[i, j] += Q[i, j]
                if j != i:
                    P[j, i] += Q[i, j]
        return
    G = np.zeros((n, nb))
    for i in range(nb):
        G[i, i] = 1.0
    for m in range(nz):
        for j in range(nv):
            G[nb + m, j] = g_lag * H[m, j]
    for i in range(n):
        for j in range(i, n):
            s = 0.0
            for a in range(nb):
                if G[i, a] != 0.0:
                    for c in range(nb):
                        s += G[i, a] * Q[a, c] * G[j, c]
            P[i, j] += s
            if j != i:
                P[j, i] += s


@njit
def _correct(x, P, xn, y, H, lagged, sd):
    """The measurement update of the prior (xn, P) with the readings y, into x and P."""
    n = x.shape[0]
    nm = H.shape[0]
    nv = H.shape[1]
    Hm = np.zeros((nm, n))         # the readings: H v, or the lagged readings themselves
    for m in range(nm):
        if lagged:
            Hm[m, n - nm + m] = 1.0
        else:
            for j in range(nv):
                Hm[m, j] = H[m, j]
    # Hm's columns past the velocities are zero unless the readings are lagged states: the
    # products skip them (exact zeros: the same bits)
    cols = n if lagged else nv
    PHt = np.zeros((n, nm))
    _mat_mul_bt(P, Hm, PHt, cols)
    S = np.zeros((nm, nm))
    _mat_mul(Hm, PHt, S, cols)
    for a in range(nm):
        S[a, a] += sd * sd
    L = np.zeros((nm, nm))         # S = L L^T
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
        for j in range(cols):
            s -= Hm[m, j] * xn[j]
        nu[m] = s
    # K = P H^T S^-1: solve S K^T = (P H^T)^T, one row of K at a time
    K = np.zeros((n, nm))
    for i in range(n):
        cholesky_solve(L, nm, PHt[i], K[i])
    for i in range(n):
        s = 0.0
        for m in range(nm):
            s += K[i, m] * nu[m]
        x[i] = xn[i] + s
    # P = P - K H P, symmetric: (K H P)_ij = sum_m K_im PHt_jm
    for i in range(n):
        for j in range(i, n):
            s = 0.0
            for m in range(nm):
                s += K[i, m] * PHt[j, m]
            pij = P[i, j] - s
            P[i, j] = pij
            P[j, i] = pij


@njit
def _kf_step(tables, filt, speeds, command, dt, torques, stats):
    """One filter step from t_(k-1) to t_k with the readings of t_k and the command over the step."""
    x, P, act, force_prev, modes, signs = filt.x, filt.P, filt.act, filt.force_prev, filt.modes, filt.signs
    Minv, Jr, H, Hp, row_of, unit = tables.Minv, tables.Jr, tables.H, tables.Hp, tables.row_of, tables.unit
    s_lo, s_hi, elems, hp, cfg = tables.s_lo, tables.s_hi, tables.elems, tables.hp[0], tables.cfg[0]
    actuator, mu0 = tables.variant[0], tables.settings[0].mu0
    nv = Minv.shape[0]
    nr = Jr.shape[0]
    nm = H.shape[0]
    _advance_actuators(hp, actuator, act, command, dt, cfg.actuator_step)
    force = np.zeros(act.shape[0])
    _forces(hp, actuator, elems, act, mu0, force)
    y = np.zeros(nm)
    for i in range(nm):
        y[i] = speeds[i + 1]
    v_read = np.zeros(nv)          # the velocities the readings give (least squares), for the slips
    for j in range(nv):
        s = 0.0
        for i in range(nm):
            s += Hp[j, i] * y[i]
        v_read[j] = s
    g_now = np.zeros(nr)
    g_avg = np.zeros(nr)
    n_active = _modes(tables, filt, force, v_read, dt, g_now, g_avg)
    frozen = n_active > N_TRANSMISSION
    if frozen:
        stats[0] += 1
    xn = np.zeros(x.shape[0])
    _predict(tables, filt, speeds, dt, g_avg, frozen, xn)
    _correct(x, P, xn, y, H, x.shape[0] > ROW0 + nr, cfg.speed_noise_sd)
    # the believed bounds, then the estimate
    for r in range(nr):
        i = ROW0 + r
        if modes[r] == SLIPPING:
            side = HI if signs[r] > 0 else LO
            x[i] = min(max(x[i], s_lo[r, side]), s_hi[r, side])
        elif modes[r] == LOCKED:
            x[i] = min(max(x[i], _row_capacity(force, unit, row_of, r, MU_HIGH, LO)),
                       _row_capacity(force, unit, row_of, r, MU_HIGH, HI))
    for k in range(row_of.shape[0]):
        r = row_of[k]
        tau = g_now[r] * x[ROW0 + r]
        # a merged row's torque goes to its elements by their share of its capacity that way
        side = HI if tau > 0.0 else LO
        total = _row_capacity(force, unit, row_of, r, MU_HIGH, side)
        share = force[k] * unit[k, MU_HIGH, side] / total if total != 0.0 else 0.0
        torques[k] = tau * share
    for k in range(act.shape[0]):
        force_prev[k] = force[k]


@njit
def _all_finite(a):
    for v in a.ravel():
        if not math.isfinite(v):
            return False
    return True


@njit
def _kf_update(tables, filt, work, speeds, command, dt, torques, stats):
    """One step on a copy of the filter's state (``work``), committed only if every input and
    result is finite. Returns OK, BAD_INPUT or LOST (nothing changed)."""
    if not _good(tables, dt, speeds, command):
        return BAD_INPUT
    _copy_filter(work, filt)
    out = np.zeros(torques.shape[0])
    _kf_step(tables, work, speeds, command, dt, out, stats)
    if not (_all_finite(work.x) and _all_finite(work.P) and _all_finite(work.act) and _all_finite(out)):
        return LOST
    _copy_filter(filt, work)
    torques[:] = out
    return OK


@njit
def _copy_filter(dst, src):
    """Every array of the FilterState ``src`` into ``dst``'s."""
    for a, b in ((dst.x, src.x), (dst.act, src.act), (dst.force_prev, src.force_prev), (dst.overrun, src.overrun)):
        a[:] = b
    dst.P[:, :] = src.P
    dst.modes[:] = src.modes
    dst.signs[:] = src.signs


@njit
def _good(tables, t, speeds, command):
    """Inputs a step or a start can take: a finite time (or time step), seven finite speeds
    within range, six finite commands."""
    if not math.isfinite(t) or speeds.shape[0] != tables.H.shape[0] + 1 or command.shape[0] != N_ELEMENTS:
        return False
    for v in speeds:
        if not math.isfinite(v) or not abs(v) <= tables.settings[0].speed_limit:
            return False
    return _all_finite(command)


@njit
def _start(tables, est, t, speeds, command):
    """The filter started afresh on the state at ``t``: the velocities the speeds give, the
    shaft torque of cruising, every row locked on zero torque, the lagged readings as read,
    the actuators settled at ``command`` (the valve's command is an opening, not a state:
    its pistons start empty)."""
    filt, st, dp, hp = est.filter, tables.settings[0], tables.dp[0], tables.hp[0]
    x, P, act = filt.x, filt.P, filt.act
    x[:] = 0.0
    P[:, :] = 0.0
    nv = tables.Minv.shape[0]
    x[:nv] = np.dot(tables.Hp, speeds[1:].copy())      # numpy's `Hp @ y` to the bit (the same BLAS gemv)
    for j in range(nv):
        P[j, j] = st.speed_variance
    x[I_SHAFT] = driveline.road_torque(dp, speeds[SPEED_WHEEL]) + dp.rolling_torque    # cruising
    P[I_SHAFT, I_SHAFT] = st.shaft_variance
    for r in range(tables.Jr.shape[0]):
        P[ROW0 + r, ROW0 + r] = st.torque_variance
    n_base = ROW0 + tables.Jr.shape[0]
    for m in range(x.shape[0] - n_base):           # the lagged readings: as read
        x[n_base + m] = speeds[1 + m]
        P[n_base + m, n_base + m] = st.speed_variance
    filt.modes[:] = LOCKED
    filt.signs[:] = 1
    filt.overrun[:] = 0.0
    actuator = tables.variant[0]
    for k in range(act.shape[0]):
        if actuator == hydraulics.ACTUATOR_VALVE:
            act[k] = 0.0
        elif actuator == hydraulics.ACTUATOR_FAST:
            act[k] = min(max(command[k], 0.0), hp.line_pressure)
        else:
            act[k] = max(command[k], 0.0)
    _forces(hp, actuator, tables.elems, act, st.mu0, filt.force_prev)
    est.clock[0].t = t


@njit
def kalman_update(tables, est, t, speeds, command, torques):
    """KalmanEstimator.update on the records (EstimatorState) into ``torques``: the first
    good state, or one after a gap of more than max_step, starts the filter (the estimate:
    zeros); a bad input keeps the last estimate; a step numerically lost starts it afresh."""
    last = est.clock[0].t                          # NaN: not started
    if math.isnan(last) or (math.isfinite(t) and t - last > tables.cfg[0].max_step):
        if _good(tables, t, speeds, command):
            _start(tables, est, t, speeds, command)
    elif t > last:
        status = _kf_update(tables, est.filter, est.work, speeds, command, t - last, est.torques, est.stats)
        if status == OK:
            est.clock[0].t = t
        elif status == LOST:
            _start(tables, est, t, speeds, command)
    torques[:] = est.torques


# the compiled estimator's records: the model and the settings (read-only) ...
KalmanTables = namedtuple("KalmanTables", "Minv Jr H Hp row_of unit s_lo s_hi elems cp dp hp cfg variant settings")
KALMAN_SETTINGS_FIELDS = ("mu0", "speed_limit", "speed_variance", "shaft_variance", "torque_variance")
# ... the filter's state (x, P, the actuator states, the clamp forces at t_(k-1), each row's mode,
# sign and over-run time) ...
FilterState = namedtuple("FilterState", "x P act force_prev modes signs overrun")
# ... and the estimator's: the filter, a copy it steps, the time of its state (NaN: not
# started), the over-determined steps, the last estimate
EstimatorState = namedtuple("EstimatorState", "filter work clock stats torques")


class KalmanEstimator(TorqueEstimator):
    """Augmented-state Kalman filter on the rigid-body model (module docstring)."""

    def __init__(self, params: ParamTree | None = None, variants: Variants = Variants()):
        params = params or load_params()
        variants.check()
        kin = Kinematics.from_params(params)
        self.config = c = KalmanConfig.from_params(params)
        self.Minv = np.ascontiguousarray(np.linalg.inv(kin.mass_matrix))
        self.Jr, self.row_of = merged_rows(kin.jacobian()[:N_ELEMENTS])
        n_rows = self.Jr.shape[0]
        wheel = np.eye(N_VELOCITIES)[-1]
        self.H = np.ascontiguousarray(np.vstack([wheel if m == "wheel" else kin.member_row(m) for m in MEASURED]))
        self.Hp = np.ascontiguousarray(np.linalg.pinv(self.H))
        self.elems, _ = elements_from_config(params.section("friction"))
        self.cp = np.array([converter.params_from_config(params.section("converter"))])
        self.dp = np.array([driveline.params_from_config(params.section("driveline"))])
        area = float(self.elems["area"][0])      # one actuator model for all (the plant checks the areas agree)
        self.hp = np.array([hydraulics.params_from_config(params.section("hydraulics"), area)])
        self.actuator = int(hydraulics.ACTUATORS[variants.actuator])
        self.stiff = 1 if variants.shaft == "stiff" else 0
        self.mu0 = FrictionLaw.from_params(params).at_rest
        # each element's box per newton of clamp force at the believed mu at rest, lowest and highest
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
            for side in (LO, HI):
                nominal = _row_capacity(ones, self.unit, self.row_of, r, MU_NOMINAL, side)
                if nominal != 0.0:
                    self.s_lo[r, side] = _row_capacity(ones, self.unit, self.row_of, r, MU_LOW, side) / nominal
                    self.s_hi[r, side] = _row_capacity(ones, self.unit, self.row_of, r, MU_HIGH, side) / nominal
                else:
                    self.s_lo[r, side], self.s_hi[r, side] = c.mu_low, c.mu_high
        self.cfg = c.record()
        self.n_base = ROW0 + n_rows
        # a believed sensor lag makes the six lagged readings states (hm440_sim.sensors' lag)
        self.n = self.n_base + (len(MEASURED) if c.speed_lag > 0.0 else 0)
        self.tables = KalmanTables(self.Minv, self.Jr, self.H, self.Hp, self.row_of, self.unit, self.s_lo, self.s_hi,
                                   self.elems, self.cp, self.dp, self.hp, self.cfg,
                                   np.array([self.actuator, self.stiff], dtype=np.int64),
                                   make_records(KALMAN_SETTINGS_FIELDS, [(
                                       self.mu0, SPEED_LIMIT, c.speed_noise_sd ** 2, c.initial_shaft_sd ** 2,
                                       c.initial_torque_sd ** 2)]))
        self.state = self.new_state()
        self._compile()

    def new_state(self) -> EstimatorState:
        """The estimator's state (EstimatorState), not started."""
        n, n_rows = self.n, self.Jr.shape[0]

        def filter_state():
            return FilterState(np.zeros(n), np.zeros((n, n)), np.zeros(N_ELEMENTS), np.zeros(N_ELEMENTS),
                               np.zeros(n_rows, dtype=np.int64), np.zeros(n_rows, dtype=np.int64), np.zeros(n_rows))
        clock = record_rows(np.zeros(1, dtype=float_record_dtype(("t",))))
        clock["t"] = math.nan
        return EstimatorState(filter_state(), filter_state(), clock, np.zeros(1, dtype=np.int64), np.zeros(N_ELEMENTS))

    def _compile(self):
        """Run the filter's step once on scratch state: numba compiles it at its first call
        (seconds on a cold cache), which must not fall on a run's first states -- a TCU
        waits for the estimates only torque_timeout_s."""
        keep, self.state = self.state, self.new_state()
        speeds, command = np.zeros(len(MEASURED) + 1), np.zeros(N_ELEMENTS)
        self.update(0.0, speeds, command)
        self.update(self.config.max_step / 2.0, speeds, command)
        self.state = keep

    def compiled(self) -> CompiledEstimator:
        return CompiledEstimator(self.tables, self.state, kalman_update)

    @property
    def x(self) -> np.ndarray:
        return self.state.filter.x

    @property
    def modes(self) -> np.ndarray:
        """Each merged row's mode (PINNED, LOCKED, SLIPPING); ``row_of`` maps elements to rows."""
        return self.state.filter.modes

    @property
    def overdetermined_steps(self) -> int:
        """Steps with more than three unpinned rows (their slipping scales frozen)."""
        return int(self.state.stats[0])

    @property
    def shaft_torque(self) -> float:
        """The estimated drive-shaft torque T_D, N*m."""
        return float(self.state.filter.x[I_SHAFT])

    def update(self, t: float, speeds: np.ndarray, command: np.ndarray) -> np.ndarray:
        """Torques of the state at ``t`` (ELEMENTS order, N*m). The first good state starts
        the filter (its estimate: zeros); a bad input returns the last estimate."""
        out = np.zeros(N_ELEMENTS)
        try:
            t = float(t)
            y = np.ascontiguousarray(speeds, dtype=np.float64).reshape(-1)
            u = np.ascontiguousarray(command, dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            out[:] = self.state.torques
            return out
        kalman_update(self.tables, self.state, t, y, u, out)
        return out
