"""Time stepper for rigid mechanisms with stick-slip friction rows (the Woods model).

A *mechanism* has generalized velocities v (mass matrix M, constant) and m
friction rows with slips dw = J v. Each row carries a torque T inside a box
[lo, hi] that the system computes from its state (actuator force, mu(dw)); a
row with lo = -inf, hi = +inf is a bilateral constraint (a stiff shaft). The
equations of motion are M v_dot = f - J^T T.

Modes (seed Table 4.4) are settled at the start of every step:

* rows that slip (|dw| > tol) carry their dynamic torque T_d = hi or lo by the
  sign of the slip (mode 1, *in motion*; 0 when that is zero: an open element or
  a free-wheeling sprag);
* the rows at zero slip are the *captured* candidates. With W = J M^-1 J^T and
  the free relative accelerations a, their torques solve the box-constrained
  linear complementarity problem: a row with lo < T < hi has zero relative
  acceleration (mode 3, *captured static*, T = throughput torque T_tp); a row at
  a bound accelerates out of capture in the direction that bound opposes (mode
  2, *captured accelerating*, T = T_d sign(T_tp)). This is the generic form of
  (4.126)-(4.136): any combination of captured elements -- all 3^n -- is one
  linear solve, and an active-set loop settles which stay captured.
* Rows that join the same two members (C1 and C3) make W singular when both
  are captured; a tiny constraint compliance (eps I, "constraint force mixing")
  makes the solution the minimum-norm split, after which the boxes decide it:
  a sprag that would carry torque against its free direction goes to its zero
  bound, so C1 takes positive and C3 negative throughput. Deterministic.

On capture the velocities are projected onto J_S v = 0 in the M^-1 metric:
v+ = v - M^-1 J_S^T (J_S M^-1 J_S^T)^-1 J_S v. This is a perfectly inelastic
impact that conserves the generalized momentum (the seed instead resets the
lighter shaft to the heavier one's speed); the kinetic energy it removes is
tallied so that the power balance closes.

Between mode decisions the smooth dynamics are integrated with classical RK4,
modes frozen. A slipping row whose slip crosses zero inside a step is an event:
the step is cut at the crossing (linear interpolation of the slip), the row
becomes a capture candidate and the rest of the step is taken afresh. Nothing
chatters: a row's torque never flips sign inside a step, and a row can only
leave capture through the complementarity test.

A system plugs in five compiled functions through ``make_stepper``:
forces(sysp, t, x, u, ws, f), limits(sysp, t, x, u, ws, slip, lo, hi),
derivs(sysp, t, x, u, ws, slip, torque, vdot, dx), grid_hook(sysp, t, x, u, ws),
record(sysp, t, x, u, ws, slip, lo, hi, torque, vdot, modes, stats, row).
A system whose five create no arrays says so (``allocation_free``) and gets a
stepper that counts no references: the powertrain's step takes ~40 % less time
(docs/performance.md).
"""
from __future__ import annotations

import types
from collections import namedtuple

import numpy as np

from .jit import njit

MODE_OPEN, MODE_IN_MOTION, MODE_CAPTURED_ACCELERATING, MODE_CAPTURED_STATIC = 0, 1, 2, 3

Mechanism = namedtuple("Mechanism", "M Minv J W MinvJt vel_offset eps capture_tolerance")

STAT_RESET_ENERGY, STAT_EVENTS, STAT_LCP_FALLBACKS, STAT_STEPS = 0, 1, 2, 3
N_STATS = 4
MAX_EVENTS_PER_STEP = 12


def make_mechanism(M: np.ndarray, J: np.ndarray, vel_offset: int, capture_tolerance: float,
                   compliance: float = 1e-10) -> Mechanism:
    Minv = np.linalg.inv(M)
    W = J @ Minv @ J.T
    eps = compliance * max(float(np.trace(W)) / max(W.shape[0], 1), 1e-300)
    return Mechanism(np.ascontiguousarray(M), np.ascontiguousarray(Minv), np.ascontiguousarray(J),
                     np.ascontiguousarray(W), np.ascontiguousarray(Minv @ J.T), int(vel_offset),
                     float(eps), float(capture_tolerance))


# --------------------------------------------------------------------------- inputs

def make_profiles(channels: list[tuple[np.ndarray, np.ndarray]]):
    """Pack piecewise-linear input channels (times, values) into padded arrays."""
    width = max(len(t) for t, _ in channels)
    times = np.zeros((len(channels), width))
    values = np.zeros((len(channels), width))
    counts = np.zeros(len(channels), dtype=np.int64)
    for c, (t, v) in enumerate(channels):
        n = len(t)
        times[c, :n], values[c, :n], counts[c] = t, v, n
    return times, values, counts


@njit
def eval_inputs(prof_t, prof_v, prof_n, t, u):
    """Linear interpolation, held constant outside; equal times make a step (right-continuous)."""
    for c in range(prof_n.shape[0]):
        n = prof_n[c]
        if t >= prof_t[c, n - 1]:
            u[c] = prof_v[c, n - 1]
            continue
        if t < prof_t[c, 0]:
            u[c] = prof_v[c, 0]
            continue
        lo, hi = 0, n - 1          # prof_t[c, lo] <= t < prof_t[c, hi]
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if prof_t[c, mid] <= t:
                lo = mid
            else:
                hi = mid
        t0, t1 = prof_t[c, lo], prof_t[c, hi]
        u[c] = prof_v[c, lo] + (prof_v[c, hi] - prof_v[c, lo]) * (t - t0) / (t1 - t0)


# --------------------------------------------------------------------------- linear algebra

@njit
def _cholesky(W, idx, n, eps, L):
    """L L^T = W[idx, idx] + eps I (W symmetric positive semi-definite)."""
    for i in range(n):
        for j in range(i + 1):
            s = W[idx[i], idx[j]]
            if i == j:
                s += eps
            for k in range(j):
                s -= L[i, k] * L[j, k]
            if i == j:
                L[i, i] = np.sqrt(max(s, eps))
            else:
                L[i, j] = s / L[j, j]


@njit(inline='always')
def cholesky_solve(L, n, b, out):
    """Solve L L^T out = b for the leading n x n of a lower-triangular L (forward, then back)."""
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= L[i, k] * out[k]
        out[i] = s / L[i, i]
    for i in range(n - 1, -1, -1):
        s = out[i]
        for k in range(i + 1, n):
            s -= L[k, i] * out[k]
        out[i] = s / L[i, i]


@njit
def _solve_static(W, a, cand, nc, state, lam, lo, hi, eps, sidx, L, rhs, sol):
    """Torques of the static candidates given the bound ones; returns their count."""
    ns = 0
    for i in range(nc):
        k = cand[i]
        if state[k] == 0:
            sidx[ns] = k
            ns += 1
        else:
            lam[k] = hi[k] if state[k] > 0 else lo[k]
    if ns == 0:
        return 0
    _cholesky(W, sidx, ns, eps, L)
    for i in range(ns):
        k = sidx[i]
        s = a[k]
        for j in range(nc):
            kb = cand[j]
            if state[kb] != 0:
                s -= W[k, kb] * lam[kb]
        rhs[i] = s
    cholesky_solve(L, ns, rhs, sol)
    for i in range(ns):
        lam[sidx[i]] = sol[i]
    return ns


@njit
def _violation(W, a, cand, nc, state, lam, lo, hi, tol_lam, tol_acc):
    """First candidate (least index) that breaks complementarity, or -1."""
    for i in range(nc):
        k = cand[i]
        if state[k] == 0:
            if lam[k] > hi[k] + tol_lam * (1.0 + abs(hi[k])):
                return i
            if lam[k] < lo[k] - tol_lam * (1.0 + abs(lo[k])):
                return i
        else:
            acc = a[k]
            for j in range(nc):
                acc -= W[k, cand[j]] * lam[cand[j]]
            if state[k] > 0 and acc < -tol_acc:
                return i
            if state[k] < 0 and acc > tol_acc:
                return i
    return -1


@njit
def solve_box_lcp(W, a, cand, nc, lo, hi, eps, state, lam, sidx, L, rhs, sol):
    """Box LCP on the candidate rows: a - W lam = acc, lam in [lo, hi], complementary.

    ``state`` gets 0 (interior: acc = 0), +1 (lam = hi, acc >= 0), -1 (lam = lo,
    acc <= 0). Returns 0 when the active-set loop converged, 1 when it needed
    the exhaustive fallback (3^nc assignments, deterministic order).
    """
    scale = 1.0
    for i in range(nc):
        scale = max(scale, abs(a[cand[i]]))
    tol_lam, tol_acc = 1e-9, 1e-10 * scale
    for i in range(nc):
        state[cand[i]] = 0
    for _ in range(4 * nc + 4):
        _solve_static(W, a, cand, nc, state, lam, lo, hi, eps, sidx, L, rhs, sol)
        i = _violation(W, a, cand, nc, state, lam, lo, hi, tol_lam, tol_acc)
        if i < 0:
            return 0
        k = cand[i]
        if state[k] == 0:
            state[k] = 1 if lam[k] > hi[k] else -1
        else:
            state[k] = 0
    # fallback: exhaustive search over the assignments
    total = 3 ** nc
    for code in range(total):
        c = code
        for i in range(nc):
            digit = c % 3
            c //= 3
            k = cand[i]
            if digit == 0:
                state[k] = 0
            elif digit == 1:
                state[k] = 1 if hi[k] < 1e300 else 0
            else:
                state[k] = -1 if lo[k] > -1e300 else 0
        _solve_static(W, a, cand, nc, state, lam, lo, hi, eps, sidx, L, rhs, sol)
        if _violation(W, a, cand, nc, state, lam, lo, hi, 1e-6, 1e-6 * scale) < 0:
            return 1
    _solve_static(W, a, cand, nc, state, lam, lo, hi, eps, sidx, L, rhs, sol)
    return 1


# --------------------------------------------------------------------------- stepping

# The system's five functions: the stepper below calls them as globals, bound per
# system by make_stepper (these placeholders are never called).
forces = limits = derivs = grid_hook = record = None

@njit(inline='always')
def _matvec(A, v, out):
    n, k = A.shape
    for i in range(n):
        s = 0.0
        for j in range(k):
            s += A[i, j] * v[j]
        out[i] = s


@njit(inline='always')
def _row_dot(A, i, v):
    s = 0.0
    for j in range(A.shape[1]):
        s += A[i, j] * v[j]
    return s


def _prologue(sysp, mech, t, x, u, ws, prof_t, prof_v, prof_n, f, g, slip, lo, hi):
    """Inputs, slips, applied forces and torque boxes at (t, x); g starts as f."""
    eval_inputs(prof_t, prof_v, prof_n, t, u)
    _slips(mech.J, x, mech.vel_offset, slip)
    forces(sysp, t, x, u, ws, f)
    limits(sysp, t, x, u, ws, slip, lo, hi)
    for j in range(f.shape[0]):
        g[j] = f[j]


@njit(inline='always')
def _slips(J, x, off, slip):
    m, nv = J.shape
    for k in range(m):
        s = 0.0
        for j in range(nv):
            s += J[k, j] * x[off + j]
        slip[k] = s


@njit(inline='always')
def _kinetic_energy(M, x, off):
    nv = M.shape[0]
    e = 0.0
    for i in range(nv):
        for j in range(nv):
            e += 0.5 * x[off + i] * M[i, j] * x[off + j]
    return e


@njit
def _reported_modes(modes, torque, lo, hi, slip, tol, out):
    """Modes as seen at the end of a step, for the trace.

    A captured row that reached its bound inside the step is captured-
    accelerating; a slipping row shows in-motion or open by the torque it carries.
    """
    for k in range(modes.shape[0]):
        mode = modes[k]
        tk = torque[k]
        if mode == MODE_CAPTURED_STATIC:
            if (tk >= hi[k] or tk <= lo[k]) and tk != 0.0:
                mode = MODE_CAPTURED_ACCELERATING
        elif mode != MODE_CAPTURED_ACCELERATING or abs(slip[k]) > tol:
            mode = MODE_IN_MOTION if tk != 0.0 else MODE_OPEN
        out[k] = mode


@njit
def breakaway_scratch(m):
    """_break_away's work arrays for ``m`` rows: fixed and free row indices, the free rows'
    Cholesky factor, right-hand side and solution."""
    return (np.zeros(m, dtype=np.int64), np.zeros(m, dtype=np.int64), np.zeros((m, m)), np.zeros(m),
            np.zeros(m))


@njit
def _break_away(mech, sidx, ns, lo, hi, rhs, sol, spare):
    """Captured rows whose torque reaches its box inside a step: hold them at the bound.

    The modes are settled at step starts; between them a captured row's
    throughput may pass its capacity (break-away) or a sprag's zero. From that
    instant the row carries its bound and the other captured rows are solved
    again, so no torque ever leaves its box and a sprag never pulls the wrong
    way. The next mode decision then finds the row captured-accelerating.
    ``rhs`` holds the captured rows' free accelerations J a_free; ``sol`` holds
    the unconstrained solution on entry and the result on exit. ``spare`` is
    breakaway_scratch's (nothing here allocates: see make_stepper).
    """
    W = mech.W
    fixed, free_idx, L2, rhs2, sol2 = spare
    for i in range(ns):
        fixed[i] = 0
    for _ in range(ns):
        worst, worst_excess = -1, 0.0
        for i in range(ns):
            if fixed[i] != 0:
                continue
            k = sidx[i]
            excess = max(sol[i] - hi[k], lo[k] - sol[i])
            if excess > worst_excess:
                worst, worst_excess = i, excess
        if worst < 0:
            return
        k = sidx[worst]
        sol[worst] = hi[k] if sol[worst] > hi[k] else lo[k]
        fixed[worst] = 1
        nf = 0
        for i in range(ns):
            if fixed[i] == 0:
                free_idx[nf] = sidx[i]
                nf += 1
        if nf == 0:
            return
        _cholesky(W, free_idx, nf, mech.eps, L2)
        ii = 0
        for i in range(ns):
            if fixed[i] == 0:
                acc = rhs[i]
                for q in range(ns):
                    if fixed[q] != 0:
                        acc -= W[sidx[i], sidx[q]] * sol[q]
                rhs2[ii] = acc
                ii += 1
        cholesky_solve(L2, nf, rhs2, sol2)
        ii = 0
        for i in range(ns):
            if fixed[i] == 0:
                sol[i] = sol2[ii]
                ii += 1


def _evaluate(sysp, mech, t, x, u, ws, prof_t, prof_v, prof_n,
              modes, side, sidx, ns, L, f, g, slip, lo, hi, torque, vdot, rhs, sol, spare, dx):
    """Derivative dx at (t, x) with the modes frozen; also leaves slip, torque, vdot."""
    J, Minv = mech.J, mech.Minv
    m, nv = J.shape
    off = mech.vel_offset
    _prologue(sysp, mech, t, x, u, ws, prof_t, prof_v, prof_n, f, g, slip, lo, hi)
    for k in range(m):
        if modes[k] == MODE_CAPTURED_STATIC:
            continue
        tk = 0.0 if side[k] == 0 else (hi[k] if side[k] > 0 else lo[k])
        if tk > 1e300 or tk < -1e300:
            tk = 0.0
        torque[k] = tk
        if tk != 0.0:
            for j in range(nv):
                g[j] -= J[k, j] * tk
    if ns > 0:
        _matvec(Minv, g, vdot)   # free accelerations, before the captured rows' torques
        for i in range(ns):
            rhs[i] = _row_dot(J, sidx[i], vdot)
        cholesky_solve(L, ns, rhs, sol)
        clipped = False
        for i in range(ns):
            if sol[i] > hi[sidx[i]] or sol[i] < lo[sidx[i]]:
                clipped = True
        if clipped:
            _break_away(mech, sidx, ns, lo, hi, rhs, sol, spare)
        for i in range(ns):
            k = sidx[i]
            torque[k] = sol[i]
            for j in range(nv):
                g[j] -= J[k, j] * sol[i]
    _matvec(Minv, g, vdot)
    derivs(sysp, t, x, u, ws, slip, torque, vdot, dx)
    for j in range(nv):
        dx[off + j] = vdot[j]


def _classify(sysp, mech, t, x, u, ws, prof_t, prof_v, prof_n, flags, modes, side,
              sidx, L, f, g, slip, lo, hi, a, cand, state, lam, rhs, sol, stats):
    """Settle the modes at (t, x), project captured velocities; returns the static count."""
    J, Minv, W = mech.J, mech.Minv, mech.W
    m, nv = J.shape
    off = mech.vel_offset
    tol = mech.capture_tolerance
    _prologue(sysp, mech, t, x, u, ws, prof_t, prof_v, prof_n, f, g, slip, lo, hi)
    nc = 0
    for k in range(m):
        bilateral = lo[k] < -1e300 and hi[k] > 1e300
        active = hi[k] - lo[k] > 0.0
        if bilateral or (active and (abs(slip[k]) <= tol or flags[k] != 0)):
            cand[nc] = k
            nc += 1
            continue
        # an open row at zero slip gets no torque until the next mode decision,
        # whatever its capacity does inside this step (its slip sign is unknown)
        side[k] = 0 if abs(slip[k]) <= tol else (1 if slip[k] > 0.0 else -1)
        tk = 0.0 if side[k] == 0 else (hi[k] if side[k] > 0 else lo[k])
        modes[k] = MODE_IN_MOTION if tk != 0.0 else MODE_OPEN
        for j in range(nv):
            g[j] -= J[k, j] * tk
    for k in range(m):
        flags[k] = 0
    if nc == 0:
        return 0
    _matvec(Minv, g, rhs)     # free accelerations (rhs is scratch here)
    for i in range(nc):
        a[cand[i]] = _row_dot(J, cand[i], rhs)
    stats[STAT_LCP_FALLBACKS] += solve_box_lcp(W, a, cand, nc, lo, hi, mech.eps, state, lam,
                                               sidx, L, rhs, sol)
    ns = 0
    for i in range(nc):
        k = cand[i]
        if state[k] == 0:
            modes[k] = MODE_CAPTURED_STATIC
            sidx[ns] = k
            ns += 1
        else:
            side[k] = state[k]
            bound = hi[k] if state[k] > 0 else lo[k]
            modes[k] = MODE_CAPTURED_ACCELERATING if bound != 0.0 else MODE_OPEN
    if ns > 0:
        _cholesky(W, sidx, ns, mech.eps, L)
        # momentum-conserving projection onto J_S v = 0
        e0 = _kinetic_energy(mech.M, x, off)
        for i in range(ns):
            rhs[i] = slip[sidx[i]]
        cholesky_solve(L, ns, rhs, sol)
        for j in range(nv):
            s = 0.0
            for i in range(ns):
                s += mech.MinvJt[j, sidx[i]] * sol[i]
            x[off + j] -= s
        stats[STAT_RESET_ENERGY] += e0 - _kinetic_energy(mech.M, x, off)
    return ns


@njit
def advance_scratch(m, nv, nx, n_inputs):
    """_advance_with's work arrays for ``m`` rows, ``nv`` velocities, ``nx`` states and
    ``n_inputs`` input channels (float, then int, then the rows x rows matrix, then states,
    then breakaway_scratch's)."""
    return ((np.zeros(n_inputs), np.zeros(nv), np.zeros(nv), np.zeros(nv), np.zeros(m), np.zeros(m), np.zeros(m),
             np.zeros(m), np.zeros(m), np.zeros(m), np.zeros(m), np.zeros(m), np.zeros(m), np.zeros(m)),
            (np.zeros(m, dtype=np.int64), np.ones(m, dtype=np.int64), np.zeros(m, dtype=np.int64),
             np.zeros(m, dtype=np.int64), np.zeros(m, dtype=np.int64)),
            np.zeros((m, m)),
            (np.zeros(nx), np.zeros(nx), np.zeros(nx), np.zeros(nx), np.zeros(nx), np.zeros(nx)),
            breakaway_scratch(m))


def _advance(sysp, mech, x, modes, flags, ws, stats,
             t0, dt, n_steps, prof_t, prof_v, prof_n, out, out_every, out_first_row):
    """Integrate n_steps grid steps of length dt from t0; returns rows written to ``out``.

    x, modes, flags, ws and stats are updated in place (the caller keeps them
    between calls). A row is recorded after every ``out_every`` grid steps.
    """
    work = advance_scratch(mech.J.shape[0], mech.J.shape[1], x.shape[0], prof_n.shape[0])
    return _advance_with(sysp, mech, x, modes, flags, ws, stats, t0, dt, n_steps, prof_t, prof_v, prof_n, out,
                         out_every, out_first_row, work)


def _advance_with(sysp, mech, x, modes, flags, ws, stats,
                  t0, dt, n_steps, prof_t, prof_v, prof_n, out, out_every, out_first_row, work):
    """_advance in the work arrays of advance_scratch (a caller stepping often allocates them
    once); they start every call as advance_scratch makes them (break-away's spare arrays are
    written before they are read), so the arithmetic is _advance's."""
    m, nv = mech.J.shape
    nx = x.shape[0]
    off = mech.vel_offset
    tol = mech.capture_tolerance
    floats, ints, L, states, spare = work
    u, f, g, vdot, slip, slip0, slip1, lo, hi, a, lam, torque, rhs, sol = floats
    state, side, cand, sidx, event = ints
    k1, k2, k3, k4, xs, x_start = states
    for arr in floats:
        arr[:] = 0.0
    for arr in states:
        arr[:] = 0.0
    L[:, :] = 0.0
    state[:] = 0
    side[:] = 1
    cand[:] = 0
    sidx[:] = 0
    event[:] = 0
    rows = 0
    t = t0
    for step in range(n_steps):
        t_end = t0 + (step + 1) * dt
        n_sub = 0
        while t < t_end - 1e-9 * dt:
            h = t_end - t
            ns = _classify(sysp, mech, t, x, u, ws, prof_t, prof_v, prof_n, flags,
                           modes, side, sidx, L, f, g, slip, lo, hi, a, cand, state, lam, rhs,
                           sol, stats)
            _slips(mech.J, x, off, slip0)
            for i in range(nx):
                x_start[i] = x[i]
            frac = 1.0
            for attempt in range(2):
                hh = h * frac
                _evaluate(sysp, mech, t, x_start, u, ws, prof_t, prof_v,
                          prof_n, modes, side, sidx, ns, L, f, g, slip, lo, hi, torque, vdot, rhs,
                          sol, spare, k1)
                for i in range(nx):
                    xs[i] = x_start[i] + 0.5 * hh * k1[i]
                _evaluate(sysp, mech, t + 0.5 * hh, xs, u, ws, prof_t,
                          prof_v, prof_n, modes, side, sidx, ns, L, f, g, slip, lo, hi, torque,
                          vdot, rhs, sol, spare, k2)
                for i in range(nx):
                    xs[i] = x_start[i] + 0.5 * hh * k2[i]
                _evaluate(sysp, mech, t + 0.5 * hh, xs, u, ws, prof_t,
                          prof_v, prof_n, modes, side, sidx, ns, L, f, g, slip, lo, hi, torque,
                          vdot, rhs, sol, spare, k3)
                for i in range(nx):
                    xs[i] = x_start[i] + hh * k3[i]
                _evaluate(sysp, mech, t + hh, xs, u, ws, prof_t, prof_v,
                          prof_n, modes, side, sidx, ns, L, f, g, slip, lo, hi, torque, vdot, rhs,
                          sol, spare, k4)
                for i in range(nx):
                    x[i] = x_start[i] + hh / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
                if attempt == 1:
                    break
                # zero crossings of slipping rows that can carry torque
                frac = 1.0
                n_event = 0
                _slips(mech.J, x, off, slip1)
                for k in range(m):
                    event[k] = 0
                    if modes[k] == MODE_CAPTURED_STATIC or modes[k] == MODE_CAPTURED_ACCELERATING:
                        continue
                    if not (hi[k] - lo[k] > 0.0):
                        continue
                    s0, s1 = slip0[k], slip1[k]
                    if s0 * s1 < 0.0:
                        fk = s0 / (s0 - s1)
                    elif abs(s1) <= tol:
                        fk = 1.0
                    else:
                        continue
                    event[k] = 1
                    n_event += 1
                    if fk < frac:
                        frac = fk
                if n_event == 0:
                    break
                stats[STAT_EVENTS] += n_event
                if frac >= 1.0 - 1e-6 or frac * h < 1e-9 or n_sub >= MAX_EVENTS_PER_STEP:
                    for k in range(m):
                        if event[k] != 0:
                            flags[k] = 1
                    frac = 1.0
                    break
                # cut the step at the earliest crossing and flag those rows
                for k in range(m):
                    if event[k] != 0:
                        s0, s1 = slip0[k], slip1[k]
                        fk = s0 / (s0 - s1) if s0 * s1 < 0.0 else 1.0
                        if fk <= frac * (1.0 + 1e-6) + 1e-12:
                            flags[k] = 1
            t = t + h * frac if frac < 1.0 else t_end
            n_sub += 1
        t = t_end
        stats[STAT_STEPS] += 1
        eval_inputs(prof_t, prof_v, prof_n, t, u)
        grid_hook(sysp, t, x, u, ws)
        if out_every > 0 and (step + 1) % out_every == 0 and out_first_row + rows < out.shape[0]:
            # the step's modes still hold at its end (new events are classified next step);
            # the reported modes say what each row is doing there
            _evaluate(sysp, mech, t, x, u, ws, prof_t, prof_v, prof_n,
                      modes, side, sidx, ns, L, f, g, slip, lo, hi, torque, vdot, rhs, sol, spare, k1)
            _reported_modes(modes, torque, lo, hi, slip, tol, state)
            record(sysp, t, x, u, ws, slip, lo, hi, torque, vdot, state, stats, out[out_first_row + rows])
            rows += 1
    return rows


def _observe(sysp, mech, x, modes, flags, ws, stats, t, prof_t, prof_v, prof_n, row):
    """Settle the modes at (t, x) and record one output row there, without stepping."""
    u, f, g, vdot, slip, lo, hi, a, lam, torque, rhs, sol, state, side, cand, sidx, L, dx, spare = \
        _scratch(mech.J.shape[0], mech.J.shape[1], x.shape[0], prof_n.shape[0])
    ns = _classify(sysp, mech, t, x, u, ws, prof_t, prof_v, prof_n, flags, modes, side, sidx, L, f, g,
                   slip, lo, hi, a, cand, state, lam, rhs, sol, stats)
    _evaluate(sysp, mech, t, x, u, ws, prof_t, prof_v, prof_n, modes, side, sidx, ns, L, f, g, slip, lo,
              hi, torque, vdot, rhs, sol, spare, dx)
    _reported_modes(modes, torque, lo, hi, slip, mech.capture_tolerance, state)
    record(sysp, t, x, u, ws, slip, lo, hi, torque, vdot, state, stats, row)


@njit
def _scratch(m, nv, nx, n_inputs):
    """Work arrays of one mode decision and derivative (_observe; hm440.bench_parts): inputs u;
    f, g, vdot (velocities); slip, lo, hi, a, lam, torque, rhs, sol (rows); state, side,
    cand, sidx (row indices; side starts at 1); L (rows x rows); dx (state); break-away's spare."""
    return (np.zeros(n_inputs), np.zeros(nv), np.zeros(nv), np.zeros(nv), np.zeros(m), np.zeros(m),
            np.zeros(m), np.zeros(m), np.zeros(m), np.zeros(m), np.zeros(m), np.zeros(m),
            np.zeros(m, dtype=np.int64), np.ones(m, dtype=np.int64), np.zeros(m, dtype=np.int64),
            np.zeros(m, dtype=np.int64), np.zeros((m, m)), np.zeros(nx), breakaway_scratch(m))


# --------------------------------------------------------------------------- per-system steppers

_SYSTEM_FUNCTIONS = ("forces", "limits", "derivs", "grid_hook", "record")
_STEPPER_FUNCTIONS = ("_prologue", "_evaluate", "_classify", "_advance_with", "_advance", "_observe")
# inlined into its callers at numba's IR level (a call boundary costs each array argument
# a reference count increment and decrement, and stops the compiler seeing through)
_INLINED = ("_prologue",)
# compiled without reference counting when the system is allocation-free (make_stepper)
_UNCOUNTED = ("_advance_with", "_evaluate", "_classify")


def make_stepper(forces, limits, derivs, grid_hook, record, allocation_free: bool = False):
    """Compile ``advance`` and ``observe`` for one system's five functions.

    The stepper's code is shared, but each system gets its own compiled copy in
    which ``forces`` ... ``record`` are global constants (numba inlines them).
    Passing them as first-class function arguments instead would key numba's
    on-disk cache by the dispatchers' identity: nothing would ever be reused and
    the index would break ("underlying object has vanished"). Systems differ in
    their parameter types, so their cache entries never collide.

    ``allocation_free``: the five functions (and all they call) create no arrays, so the
    stepping loop, the mode decision and the derivative compile with numba's reference
    counting off (the ``_nrt`` target option; its callees inherit it). Otherwise every
    array argument of every call is counted up and down, an atomic operation: ~25 arrays
    a derivative, six derivatives a step, ~40 % of the powertrain's step
    (docs/performance.md). The arithmetic is the same instructions either way.
    Returns (advance, observe):
    advance(sysp, mech, x, modes, flags, ws, stats, t0, dt, n_steps, prof_t, prof_v, prof_n,
    out, out_every, out_first_row) -> rows written;
    observe(sysp, mech, x, modes, flags, ws, stats, t, prof_t, prof_v, prof_n, row) records the
    present state into ``row``.
    """
    scope = system_scope(forces, limits, derivs, grid_hook, record, allocation_free)
    return scope["_advance"], scope["_observe"]


def make_advance_with(forces, limits, derivs, grid_hook, record, allocation_free: bool = False):
    """The same system's advance in caller-kept work arrays (advance_scratch), for a loop that
    steps the plant once per control step: advance_with(..., out_first_row, work) -> rows."""
    return system_scope(forces, limits, derivs, grid_hook, record, allocation_free)["_advance_with"]


_SCOPES: dict = {}


def system_scope(forces, limits, derivs, grid_hook, record, allocation_free: bool = False) -> dict:
    """The stepper's functions, each compiled (lazily) with the system's five as globals;
    one scope per system, so a tool compiled in it (hm440.bench_parts, compile_in_scope)
    calls the stepper's own compiled functions."""
    key = (forces, limits, derivs, grid_hook, record, bool(allocation_free))
    if key not in _SCOPES:
        _SCOPES[key] = _new_scope(*key)
    return _SCOPES[key]


def in_scope(py, scope: dict):
    """The Python function ``py`` with ``scope`` as its globals (to be compiled there)."""
    return types.FunctionType(py.__code__, scope, py.__name__, py.__defaults__, py.__closure__)


def _new_scope(forces, limits, derivs, grid_hook, record, allocation_free) -> dict:
    scope = dict(globals())
    scope.update(zip(_SYSTEM_FUNCTIONS, (forces, limits, derivs, grid_hook, record)))
    for name in _STEPPER_FUNCTIONS:
        fn = in_scope(globals()[name], scope)
        if name in _INLINED:
            scope[name] = njit(inline="always")(fn)
        elif allocation_free and name in _UNCOUNTED:
            scope[name] = njit(_nrt=False)(fn)
        else:
            scope[name] = njit(fn)
    return scope
