"""Where a plant step's time goes (``hm440 bench``'s breakdown): each compiled part of
hm440_sim.hybrid's step timed alone, at a given state, on copies of it.

The timer is compiled in the plant's own stepper scope (hybrid.system_scope), so it
calls the very functions a run calls; the physics modules carry no timing code.
"""
from __future__ import annotations

import numpy as np

from hm440_sim.columns import COLUMNS
from hm440_sim.hybrid import in_scope, system_scope
from hm440_sim.jit import njit, wall_seconds
from hm440_sim.powertrain import ALLOCATION_FREE, PLANT_FUNCTIONS, PlantState, PlantSystem, Powertrain

PART_NAMES = ("inputs", "forces", "limits", "mode_decision", "derivative", "derivs", "record", "grid_hook")
TIMING_PERTURBATION = 1e-12     # _time_parts: call i sees the state and time moved by i times this


def _time_parts(sysp, mech, x, modes, flags, ws, stats, t, prof_t, prof_v, prof_n, repeats, row, seconds):
    """Wall seconds of ``repeats`` calls of each part of a step at (t, x), into ``seconds``
    (compiled in the plant's stepper scope, _timer; PART_NAMES order): the profiles'
    interpolation, the system's forces and torque boxes, the mode decision (_classify: a prologue and the box LCP), one RK4 derivative
    (_evaluate: a prologue, the captured rows' solve and derivs), derivs alone, a trace
    row, the grid hook. Works on copies: the state is left as it was."""
    xc, modes_c, flags_c, ws_c, stats_c = x.copy(), modes.copy(), flags.copy(), ws.copy(), stats.copy()
    u, f, g, vdot, slip, lo, hi, a, lam, torque, rhs, sol, state, side, cand, sidx, L, dx, spare = \
        _scratch(mech.J.shape[0], mech.J.shape[1], x.shape[0], prof_n.shape[0])
    ns = _classify(sysp, mech, t, xc, u, ws_c, prof_t, prof_v, prof_n, flags_c, modes_c, side, sidx, L, f, g,
                   slip, lo, hi, a, cand, state, lam, rhs, sol, stats_c)
    _evaluate(sysp, mech, t, xc, u, ws_c, prof_t, prof_v, prof_n, modes_c, side, sidx, ns, L, f, g, slip, lo,
              hi, torque, vdot, rhs, sol, spare, dx)
    # every call sees a slightly different state (TIMING_PERTURBATION apart), so the compiler cannot
    # hoist a call with loop-invariant inputs out of its loop; what the perturbation
    # itself costs is measured alone and taken off
    xb = xc.copy()
    start = wall_seconds()
    for i in range(repeats):
        _perturb(xc, xb, i)
    base = wall_seconds() - start
    start = wall_seconds()
    for i in range(repeats):
        _perturb(xc, xb, i)
        eval_inputs(prof_t, prof_v, prof_n, t + TIMING_PERTURBATION * i, u)
    seconds[0] = wall_seconds() - start
    start = wall_seconds()
    for i in range(repeats):
        _perturb(xc, xb, i)
        forces(sysp, t, xc, u, ws_c, f)
    seconds[1] = wall_seconds() - start
    start = wall_seconds()
    for i in range(repeats):
        _perturb(xc, xb, i)
        limits(sysp, t, xc, u, ws_c, slip, lo, hi)
    seconds[2] = wall_seconds() - start
    start = wall_seconds()
    for i in range(repeats):
        _perturb(xc, xb, i)
        modes_c[:] = modes
        flags_c[:] = flags
        ns = _classify(sysp, mech, t, xc, u, ws_c, prof_t, prof_v, prof_n, flags_c, modes_c, side, sidx, L, f, g,
                       slip, lo, hi, a, cand, state, lam, rhs, sol, stats_c)
    seconds[3] = wall_seconds() - start
    start = wall_seconds()
    for i in range(repeats):
        _perturb(xc, xb, i)
        _evaluate(sysp, mech, t, xc, u, ws_c, prof_t, prof_v, prof_n, modes_c, side, sidx, ns, L, f, g, slip, lo,
                  hi, torque, vdot, rhs, sol, spare, dx)
    seconds[4] = wall_seconds() - start
    start = wall_seconds()
    for i in range(repeats):
        _perturb(xc, xb, i)
        derivs(sysp, t, xc, u, ws_c, slip, torque, vdot, dx)
    seconds[5] = wall_seconds() - start
    start = wall_seconds()
    for i in range(repeats):
        _perturb(xc, xb, i)
        record(sysp, t, xc, u, ws_c, slip, lo, hi, torque, vdot, state, stats_c, row)
    seconds[6] = wall_seconds() - start
    start = wall_seconds()
    for i in range(repeats):
        _perturb(xc, xb, i)
        grid_hook(sysp, t, xc, u, ws_c)
    seconds[7] = wall_seconds() - start
    for k in range(seconds.shape[0]):
        seconds[k] = max(seconds[k] - base, 0.0)


@njit
def _perturb(x, base, i):
    for j in range(x.shape[0]):
        x[j] = base[j] + TIMING_PERTURBATION * i



@njit
def _perturb(x, base, i):
    for j in range(x.shape[0]):
        x[j] = base[j] + TIMING_PERTURBATION * i


def _timer():
    """_time_parts compiled with the plant's stepper functions as its globals."""
    scope = dict(system_scope(*PLANT_FUNCTIONS, allocation_free=ALLOCATION_FREE))
    scope.update(wall_seconds=wall_seconds, _perturb=_perturb, TIMING_PERTURBATION=TIMING_PERTURBATION)
    return njit(in_scope(_time_parts, scope))


_plant_timer = _timer()


@njit
def _time_parts_arrays(sa, mech, x, modes, flags, ws, stats, t, prof_t, prof_v, prof_n, repeats, row, seconds):
    sp = PlantSystem(sa.ep[0], sa.cp[0], sa.hp[0], sa.dp[0], sa.elems, sa.misc[0], sa.rows_sun, sa.mass, sa.wear)
    _plant_timer(sp, mech, x, modes, flags, ws, stats, t, prof_t, prof_v, prof_n, repeats, row, seconds)


def part_costs(plant: Powertrain, state: PlantState, profiles, repeats: int = 200) -> dict:
    """Microseconds per call of each part of a step at ``state`` (PART_NAMES: the inputs'
    interpolation, forces, torque boxes, the mode decision, one RK4 derivative, derivs
    alone, a trace row, the grid hook); the state is not changed."""
    seconds = np.zeros(len(PART_NAMES))
    prof_t, prof_v, prof_n = profiles
    _time_parts_arrays(plant.system_arrays, plant.mech, state.x, state.modes, state.flags, state.ws, state.stats,
                       state.t, prof_t, prof_v, prof_n, int(repeats), np.zeros(len(COLUMNS)), seconds)
    return {name: 1e6 * s / repeats for name, s in zip(PART_NAMES, seconds)}
