"""The seed's two test systems for the Woods friction model (sections 4.6 and 4.7).

Both are driven through hybrid's stepper, the same one as the vehicle plant
(powertrain.py): compiled system functions ``forces``, ``limits``, ``derivs``,
``grid_hook`` and ``record`` over a namedtuple of parameter records and arrays,
bound by :func:`hm440_sim.hybrid.make_stepper`, a
:class:`~hm440_sim.hybrid.Mechanism` and piecewise-linear input profiles. Both
are one *shaft chain*: n shafts in a row, clutch k joining shaft k and shaft
k+1, so a single compiled stepper serves both examples.

* **Two shafts and one clutch** (Fig. 4.23, (4.85)-(4.89), Table 4.4). Mechanism
  velocities v = (omega_1, omega_2), M = diag(I_1, I_2), one friction row
  dw = omega_1 - omega_2 whose torque T_f acts -T_f on shaft 1 and +T_f on
  shaft 2 (hybrid's generalized force -J^T T), so with f = (T_in - b_1 omega_1,
  -T_load - b_2 omega_2) the equations of motion are exactly (4.85)-(4.86):
  T_load > 0 opposes shaft 2's rotation.
* **Three shafts and two clutches** (Fig. 4.31, (4.90)-(4.101), Table 4.5).
  v = (omega_1, omega_2, omega_3), M = diag(I_1, I_2, I_3), rows
  dw_1 = omega_1 - omega_2 (clutch 1) and dw_2 = omega_2 - omega_3 (clutch 2),
  f = (T_in, 0, T_load), no dampers: (4.90)-(4.92), where T_load enters shaft 3
  with a plus sign (a resisting load is negative).

Each clutch is actuated by the seed's spool valve (hydraulics.valve_stroke_rate,
(4.71)-(4.76), opening +1 to line pressure, -1 to the sump); its clamp force is
the wave-spring force and its torque box the two-way clutch box of
friction.torque_box with mu(dw) of friction_coefficient (6.11), so the capacity
at zero slip is the breakaway torque T_h = T_d(0) as in the seed. The stepper
settles the modes (Table 4.4): 0 open (no clamp force), 1 in motion, 2 captured
accelerating, 3 captured static; on capture it projects the speeds onto equal
speeds conserving angular momentum (the seed instead resets the lighter shaft
to the heavier one's speed).

The ``throughput_k`` column is the torque that would hold clutch k static
(zero relative acceleration, (4.87)/(4.98)) with every other clutch as it is:
static ones held static too, the rest carrying their present torque. With
omega_1 = omega_2 it is (4.88) for two shafts; for three it is (4.99) when the
other clutch is static and (4.100)/(4.101) when it is not.

A row shows the modes that hybrid settled at the start of its last step and the
speeds, torques and capacities at its end, so a row at a mode change can mix
the two (a clutch still labelled open whose plates were reached inside the
step carries T_d; a static row whose capacity fell below its throughput inside
the step carries its bound, and the next row is captured accelerating).

The seed gives no numbers for the shafts, dampers, torques or the clutch pack of
these examples; the defaults in :class:`TwoShaftParams` and
:class:`ThreeShaftParams` are assumed, chosen so that the runs show the mode
sequences of Figs. 4.27-4.30 and 4.35-4.39. The hydraulic and friction-
coefficient parameters come from the parameter file (Table 4.3, (6.11)).
"""
from __future__ import annotations

from collections import namedtuple
from dataclasses import asdict, dataclass

import numpy as np

from . import hydraulics
from .config import ParamTree, load_params
from .friction import (KIND_CLUTCH, MODE_CAPTURED_STATIC, MODE_NAMES, friction_coefficient,
                       torque_box)
from .hybrid import (N_STATS, STAT_EVENTS, STAT_LCP_FALLBACKS, STAT_RESET_ENERGY, make_mechanism,
                     make_profiles, make_stepper)
from .jit import make_record, njit

# sysp: hydraulics record, misc record, shaft inertias and dampers (length n)
ChainSystem = namedtuple("ChainSystem", "hp misc inertia damping")

# inputs u
U_TORQUE_IN, U_TORQUE_LOAD, U_VALVE = 0, 1, 2   # then one valve opening per clutch


@dataclass
class ExampleResult:
    """A run: ``data[i, j]`` is column ``columns[j]`` at output row i; ``result["omega_1"]``."""

    name: str
    columns: tuple
    data: np.ndarray
    params: dict
    stats: dict

    def __getitem__(self, column: str) -> np.ndarray:
        return self.data[:, self.columns.index(column)]

    @property
    def t(self) -> np.ndarray:
        return self["t"]


def mode_sequence(result: ExampleResult, clutch: int | str = 1) -> list[tuple[int, float]]:
    """Consecutive distinct modes of a clutch as (mode, start time) pairs.

    ``clutch`` is the clutch number (1, 2) or a column name such as ``"mode_1"``.
    The start time is that of the first output row showing the mode.
    """
    column = clutch if isinstance(clutch, str) else f"mode_{int(clutch)}"
    modes = np.rint(result[column]).astype(int)
    t = result.t
    seq: list[tuple[int, float]] = []
    for i, m in enumerate(modes):
        if not seq or seq[-1][0] != m:
            seq.append((int(m), float(t[i])))
    return seq


def describe_sequence(seq: list[tuple[int, float]]) -> str:
    return " -> ".join(f"{MODE_NAMES[m]} ({m}) at {t:.3f} s" for m, t in seq)


# =========================================================================== compiled chain

def chain_columns(n: int) -> tuple:
    k = range(1, n)
    return tuple(
        ["t"] + [f"omega_{i}" for i in range(1, n + 1)] + [f"slip_{j}" for j in k]
        + ["torque_in", "torque_load"] + [f"valve_{j}" for j in k]
        + [f"{q}_{j}" for q in ("pressure", "capacity", "torque", "throughput", "mode") for j in k]
        + ["momentum", "kinetic_energy", "work_sources", "work_damping", "work_clutch",
           "energy_reset", "impulse_external"])


# state x = (omega_1..omega_n, stroke_1..stroke_{n-1}, W_sources, W_damping, W_clutch,
#            H_ext): works of the sources, dampers and clutches, and the angular impulse
#            of the external torques (friction is internal: d/dt sum I_i omega_i = sum f_i)
N_INTEGRALS = 4


@njit
def _clutch_box(sp, stroke, slip):
    """(lo, hi) of a two-way clutch with its valve actuator at ``stroke``."""
    m = sp.misc
    mu = friction_coefficient(m.mu_a, m.mu_b, m.mu_c, slip)
    force = hydraulics.wave_spring_force(sp.hp, stroke)
    return torque_box(KIND_CLUTCH, m.clutch_radius, m.clutch_surfaces, 0.0, 0.0, force, mu)


@njit
def _chain_forces(sp, t, x, u, ws, f):
    n = sp.inertia.shape[0]
    for i in range(n):
        f[i] = -sp.damping[i] * x[i]
    f[0] += u[U_TORQUE_IN]
    f[n - 1] += sp.misc.load_sign * u[U_TORQUE_LOAD]


@njit
def _chain_limits(sp, t, x, u, ws, slip, lo, hi):
    n = sp.inertia.shape[0]
    for k in range(n - 1):
        lo[k], hi[k] = _clutch_box(sp, x[n + k], slip[k])


@njit
def _chain_derivs(sp, t, x, u, ws, slip, torque, vdot, dx):
    n = sp.inertia.shape[0]
    base = 2 * n - 1
    for k in range(n - 1):
        dx[n + k] = hydraulics.valve_stroke_rate(sp.hp, x[n + k], u[U_VALVE + k])
    dx[base] = u[U_TORQUE_IN] * x[0] + sp.misc.load_sign * u[U_TORQUE_LOAD] * x[n - 1]
    p_damp = 0.0
    for i in range(n):
        p_damp += sp.damping[i] * x[i] * x[i]
    dx[base + 1] = p_damp
    p_clutch = 0.0
    for k in range(n - 1):
        p_clutch += torque[k] * slip[k]
    dx[base + 2] = p_clutch
    f = np.empty(n)
    _chain_forces(sp, t, x, u, ws, f)
    h = 0.0
    for i in range(n):
        h += f[i]
    dx[base + 3] = h


@njit
def _grid_hook_none(sp, t, x, u, ws):
    pass


@njit
def chain_throughput(inertia, f, static, torque, k):
    """Torque that holds clutch k static, others static if ``static[j]``, else as they are.

    Solves the rows S = {k} + {static clutches} of (4.98): W_SS T_S = a_S - W_SF T_F
    with W = J M^-1 J^T and a = J M^-1 f for the chain (clutch j joins shafts j, j+1).
    """
    m = inertia.shape[0] - 1
    rows = np.empty(m, dtype=np.int64)
    ns = 0
    for j in range(m):
        if j == k or static[j]:
            rows[ns] = j
            ns += 1
    A = np.zeros((ns, ns))
    b = np.zeros(ns)
    for r in range(ns):
        j = rows[r]
        b[r] = f[j] / inertia[j] - f[j + 1] / inertia[j + 1]
        for q in range(m):
            # W[j, q]: 1/I_j + 1/I_{j+1} on the diagonal, -1/I_{j+1} / -1/I_j beside it
            if q == j:
                w = 1.0 / inertia[j] + 1.0 / inertia[j + 1]
            elif q == j + 1:
                w = -1.0 / inertia[j + 1]
            elif q == j - 1:
                w = -1.0 / inertia[j]
            else:
                w = 0.0
            inside = -1
            for c in range(ns):
                if rows[c] == q:
                    inside = c
            if inside >= 0:
                A[r, inside] = w
            else:
                b[r] -= w * torque[q]
    sol = _gauss_solve(A, b)
    for r in range(ns):
        if rows[r] == k:
            return sol[r]
    return 0.0


@njit
def _gauss_solve(A, b):
    """A x = b by Gaussian elimination with partial pivoting (small dense A, no LAPACK)."""
    n = b.shape[0]
    A = A.copy()
    x = b.copy()
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        if p != c:
            for q in range(n):
                A[c, q], A[p, q] = A[p, q], A[c, q]
            x[c], x[p] = x[p], x[c]
        for r in range(c + 1, n):
            g = A[r, c] / A[c, c]
            for q in range(c, n):
                A[r, q] -= g * A[c, q]
            x[r] -= g * x[c]
    for c in range(n - 1, -1, -1):
        s = x[c]
        for q in range(c + 1, n):
            s -= A[c, q] * x[q]
        x[c] = s / A[c, c]
    return x


@njit
def _chain_record(sp, t, x, u, ws, slip, lo, hi, torque, vdot, modes, stats, row):
    n = sp.inertia.shape[0]
    m = n - 1
    f = np.empty(n)
    _chain_forces(sp, t, x, u, ws, f)
    c = 0
    row[c] = t
    c += 1
    for i in range(n):
        row[c] = x[i]
        c += 1
    for k in range(m):
        row[c] = slip[k]
        c += 1
    row[c] = u[U_TORQUE_IN]
    row[c + 1] = u[U_TORQUE_LOAD]
    c += 2
    for k in range(m):
        row[c] = u[U_VALVE + k]
        c += 1
    # static: captured static with the torque inside its box. The modes were settled at
    # the start of the step; a captured row whose throughput passed its capacity inside
    # the step is held at the bound by hybrid (break-away) and carries a known torque.
    static = np.zeros(m, dtype=np.bool_)
    for k in range(m):
        lo, hi = _clutch_box(sp, x[n + k], slip[k])
        static[k] = modes[k] == MODE_CAPTURED_STATIC and lo < torque[k] < hi
        row[c + k] = hydraulics.pressure_at_stroke(sp.hp, x[n + k])
        row[c + m + k] = max(hi, -lo)
        row[c + 2 * m + k] = torque[k]
        row[c + 4 * m + k] = modes[k]
    for k in range(m):
        row[c + 3 * m + k] = chain_throughput(sp.inertia, f, static, torque, k)
    c += 5 * m
    momentum = 0.0
    energy = 0.0
    for i in range(n):
        momentum += sp.inertia[i] * x[i]
        energy += 0.5 * sp.inertia[i] * x[i] * x[i]
    base = 2 * n - 1
    row[c] = momentum
    row[c + 1] = energy
    row[c + 2] = x[base]
    row[c + 3] = x[base + 1]
    row[c + 4] = x[base + 2]
    row[c + 5] = stats[STAT_RESET_ENERGY]
    row[c + 6] = x[base + 3]


# hybrid's advance bound to the chain's functions (sysp type ChainSystem is unique to it)
_chain_advance, _chain_observe = make_stepper(
    _chain_forces, _chain_limits, _chain_derivs, _grid_hook_none, _chain_record)


def _valve_profile(open_time: float, release_time: float | None):
    """Opening -1 (drained) before ``open_time``, +1 until ``release_time``, -1 after."""
    if release_time is None:
        return np.array([open_time, open_time]), np.array([-1.0, 1.0])
    if release_time <= open_time:
        raise ValueError(f"valve release at {release_time} s must follow its opening at {open_time} s")
    return (np.array([open_time, open_time, release_time, release_time]),
            np.array([-1.0, 1.0, 1.0, -1.0]))


def _step_profile(t_step: float, before: float, after: float):
    return np.array([0.0, t_step, t_step]), np.array([before, before, after])


def run_chain(name: str, inertia, damping, load_sign: float, omega_initial, profiles,
              clutch_radius: float, clutch_surfaces: float, duration: float,
              time_step: float | None = None, output_step: float = 1e-3,
              config: ParamTree | None = None, extra_params: dict | None = None,
              stroke_initial=None) -> ExampleResult:
    """n shafts joined in a row by n-1 valve-actuated two-way clutches, through hybrid's stepper.

    ``profiles``: (times, values) for T_in, T_load and each clutch's valve opening.
    ``load_sign``: -1 when T_load opposes the last shaft (4.86), +1 when it adds (4.92).
    ``stroke_initial``: each actuator's piston stroke at t = 0 (m; default 0, drained).
    Output rows are at t = output_step, 2 output_step, ... (none at t = 0).
    """
    tree = config or load_params()
    fric = tree.section("friction")
    mu = (fric.number("mu_a", minimum=0.0), fric.number("mu_b", minimum=0.0),
          fric.number("mu_c", minimum=0.0))
    tol = fric.number("capture_tolerance", positive=True)
    if time_step is None:
        time_step = tree.section("solver").number("time_step", positive=True)
    # Table 4.3 A_C, as the parameter file gives it for the two-way clutch C2
    area = fric.sub("elements").sub("c2").number("area", positive=True)
    hp = hydraulics.params_from_config(tree.section("hydraulics"), area)
    inertia = np.ascontiguousarray(inertia, dtype=float)
    damping = np.ascontiguousarray(damping, dtype=float)
    n = inertia.shape[0]
    if n < 2 or damping.shape != (n,) or len(omega_initial) != n or len(profiles) != n + 1:
        raise ValueError("a chain needs n >= 2 shafts, n dampers, n speeds and n+1 input profiles")
    misc = make_record([
        ("mu_a", mu[0]), ("mu_b", mu[1]), ("mu_c", mu[2]), ("clutch_radius", clutch_radius),
        ("clutch_surfaces", clutch_surfaces), ("load_sign", float(load_sign)),
    ])
    sysp = ChainSystem(hp, misc, inertia, damping)
    J = np.zeros((n - 1, n))
    for k in range(n - 1):
        J[k, k], J[k, k + 1] = 1.0, -1.0
    mech = make_mechanism(np.diag(inertia), J, 0, tol)
    prof_t, prof_v, prof_n = make_profiles(list(profiles))

    x = np.zeros(2 * n - 1 + N_INTEGRALS)
    x[:n] = omega_initial
    if stroke_initial is not None:
        x[n:2 * n - 1] = stroke_initial
    modes = np.zeros(n - 1, dtype=np.int64)
    flags = np.zeros(n - 1, dtype=np.int64)
    ws = np.zeros(1)
    stats = np.zeros(N_STATS)
    n_steps = int(round(duration / time_step))
    every = max(1, int(round(output_step / time_step)))
    columns = chain_columns(n)
    out = np.zeros((n_steps // every, len(columns)))
    rows = _chain_advance(sysp, mech, x, modes, flags, ws, stats, 0.0, time_step, n_steps,
                          prof_t, prof_v, prof_n, out, every, 0)
    params = dict(extra_params or {})
    params.update(capture_tolerance=tol, time_step=time_step, output_step=every * time_step,
                  mu_a=mu[0], mu_b=mu[1], mu_c=mu[2], piston_area=area)
    stats_d = {"energy_reset": float(stats[STAT_RESET_ENERGY]), "events": int(stats[STAT_EVENTS]),
               "lcp_fallbacks": int(stats[STAT_LCP_FALLBACKS])}
    return ExampleResult(name, columns, out[:rows], params, stats_d)


# =========================================================================== section 4.6

@dataclass(frozen=True)
class TwoShaftParams:
    """Section 4.6, Figs. 4.24-4.30. Assumed: the seed gives no values for any of these."""

    inertia_1: float = 0.5            # kg*m^2, input shaft (heavier, as in the seed's text)
    inertia_2: float = 0.25           # kg*m^2, output shaft
    damping_1: float = 0.02           # N*m*s/rad, b_1 in (4.85)
    damping_2: float = 0.04           # N*m*s/rad, b_2 in (4.86)
    omega_1_initial: float = 100.0    # rad/s: the shafts turn at different speeds at t = 0
    omega_2_initial: float = 30.0     # rad/s
    torque_in: float = 40.0           # N*m on shaft 1 from t = 0 ...
    torque_in_off_time: float = 6.0   # s ... removed here (Fig. 4.24)
    torque_load: float = 5.0          # N*m against shaft 2 ((4.86) sign), acting throughout ...
    torque_load_changed: float = 6.0  # N*m ... slightly changed ...
    load_change_time: float = 5.0     # s ... when the valve is released
    valve_open_time: float = 0.0      # s, opening +1 (Fig. 4.25)
    valve_release_time: float = 5.0   # s, opening -1: the pressure falls, the clutch breaks away
    clutch_radius: float = 0.05       # m, r in (4.79)
    clutch_surfaces: float = 2.0      # n in (4.79): ~102 N*m capacity at 1000 kPa, mu(0) = 0.1135
    stroke_initial: float = 0.0       # m, piston stroke at t = 0 (0: cavity drained)


def run_two_shaft(params: TwoShaftParams = TwoShaftParams(), duration: float = 8.0,
                  time_step: float | None = None, output_step: float = 1e-3,
                  config: ParamTree | None = None) -> ExampleResult:
    """Two shafts coupled by a valve-actuated clutch (seed 4.6).

    Columns: t, omega_1, omega_2, slip_1, torque_in, torque_load, valve_1,
    pressure_1 (Pa), capacity_1, torque_1 (T_f), throughput_1 (T_tp), mode_1,
    momentum, kinetic_energy, work_sources, work_damping, work_clutch, energy_reset,
    impulse_external (the integral of T_in - T_load - b1 omega_1 - b2 omega_2).
    """
    p = params
    profiles = [
        _step_profile(p.torque_in_off_time, p.torque_in, 0.0),
        _step_profile(p.load_change_time, p.torque_load, p.torque_load_changed),
        _valve_profile(p.valve_open_time, p.valve_release_time),
    ]
    return run_chain("two_shaft", [p.inertia_1, p.inertia_2], [p.damping_1, p.damping_2], -1.0,
                     [p.omega_1_initial, p.omega_2_initial], profiles, p.clutch_radius,
                     p.clutch_surfaces, duration, time_step, output_step, config, asdict(p),
                     stroke_initial=[p.stroke_initial])


# =========================================================================== section 4.7

@dataclass(frozen=True)
class ThreeShaftParams:
    """Section 4.7, Figs. 4.32-4.39 (no dampers). Assumed: the seed gives no values for these."""

    inertia_1: float = 0.3            # kg*m^2
    inertia_2: float = 0.1            # kg*m^2
    inertia_3: float = 0.4            # kg*m^2
    torque_in: float = 20.0           # N*m on shaft 1 from t = 0; the shafts start at rest
    torque_load: float = -8.0         # N*m on shaft 3, (4.92) sign: negative resists ...
    load_ramp_start: float = 3.0      # s ... ramped in from 0 as clutch 2 engages
    load_ramp_end: float = 4.0        # s   (shaft 3 rests until clutch 2 takes it up)
    valve_1_open_time: float = 0.0    # s
    valve_1_release_time: float = 6.0  # s: clutch 1 breaks away
    valve_2_open_time: float = 3.0    # s: clutch 1 still holds, so both end up captured
    clutch_radius: float = 0.05       # m, both clutches
    clutch_surfaces: float = 2.0


def run_three_shaft(params: ThreeShaftParams = ThreeShaftParams(), duration: float = 9.0,
                    time_step: float | None = None, output_step: float = 1e-3,
                    config: ParamTree | None = None) -> ExampleResult:
    """Three shafts coupled by two valve-actuated clutches (seed 4.7).

    Columns: t, omega_1..3, slip_1, slip_2, torque_in, torque_load, valve_1, valve_2,
    pressure_k, capacity_k, torque_k (T_fk), throughput_k, mode_k (k = 1, 2),
    momentum, kinetic_energy, work_sources, work_damping (0), work_clutch, energy_reset,
    impulse_external (the integral of T_in + T_load).
    """
    p = params
    profiles = [
        (np.array([0.0]), np.array([p.torque_in])),
        (np.array([p.load_ramp_start, p.load_ramp_end]), np.array([0.0, p.torque_load])),
        _valve_profile(p.valve_1_open_time, p.valve_1_release_time),
        _valve_profile(p.valve_2_open_time, None),
    ]
    return run_chain("three_shaft", [p.inertia_1, p.inertia_2, p.inertia_3], [0.0, 0.0, 0.0], 1.0,
                     [0.0, 0.0, 0.0], profiles, p.clutch_radius, p.clutch_surfaces, duration,
                     time_step, output_step, config, asdict(p))


def main() -> None:  # pragma: no cover - a quick look at the runs
    r2 = run_two_shaft()
    print("two shafts, clutch:", describe_sequence(mode_sequence(r2, 1)), r2.stats)
    r3 = run_three_shaft()
    print("three shafts, clutch 1:", describe_sequence(mode_sequence(r3, 1)))
    print("three shafts, clutch 2:", describe_sequence(mode_sequence(r3, 2)), r3.stats)


if __name__ == "__main__":  # pragma: no cover
    main()
