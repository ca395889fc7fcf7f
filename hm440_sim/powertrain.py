"""The one place that composes the subsystems into the HM440 vehicle plant.

Engine (engine.py) -- converter (converter.py) -- turbine -- clutches/bands
(friction.py, actuated by hydraulics.py) -- coupled planetary sets (gearset.py)
-- final drive, shaft, vehicle (driveline.py), integrated by hybrid.py.

Mechanism velocities v = (omega_turbine, omega_carrier2_ring1, omega_carrier1_ring2,
omega_wheel) with M = blockdiag(I_t, E_G, I_V). The engine/pump inertia is
joined to the turbine only through the converter's fluid torques, so it is an
ordinary state. Friction rows: C1 C2 C3 C4 B12 BR, then the road's rolling
resistance (a Coulomb row on the wheel), then the stiff-shaft constraint
omega_C2R1/R_FD - omega_wheel = 0 (bilateral only for the stiff variant; its
torque is then the drive-shaft torque T_D).

State x (SI units): see X_* below. Inputs u: throttle (deg), A/F (-), spark
advance from MBT (deg), then one actuator command per element (valve opening
in [-1, 1], pressure in Pa, or torque capacity in N*m, by the actuator variant).
"""
from __future__ import annotations

import math
from collections import namedtuple
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from . import converter, driveline, engine, hydraulics
from .config import ConfigError, ParamTree, load_params
from .delay import history_advance, history_read, history_store, make_history
from .friction import (ELEMENTS, FRICTION_MODELS, MODEL_WOODS, FrictionLaw, clamp_force_for_capacity,
                       elements_from_config, friction_coefficient, torque_box)
from .hybrid import N_STATS, STAT_RESET_ENERGY, Mechanism, advance_scratch, make_advance_with, make_mechanism, \
    make_stepper
from .columns import C_CAPACITY, C_MODE, C_PRESSURE, C_SLIP, C_TORQUE, COL, COLUMNS  # noqa: F401 (re-exported)
from .identity_cache import IdentityCache
from .jit import make_record, njit
from .kinematics import N_ROWS, ROW_ROAD, ROW_STIFF_SHAFT, Kinematics

# state layout
X_MASS_AIR, X_OMEGA_ENGINE, X_FUEL_FLOW = 0, 1, 2
X_VEL = 3                      # 4 mechanism velocities
X_OMEGA_TURBINE, X_OMEGA_C2R1, X_OMEGA_C1R2, X_OMEGA_WHEEL = 3, 4, 5, 6
X_SHAFT_TORQUE = 7
X_ACTUATOR = 8                 # 6 actuator states
X_WORK_INDICATED, X_WORK_ENGINE_FRICTION, X_WORK_CONVERTER, X_WORK_CLUTCHES, X_WORK_ROAD = 14, 15, 16, 17, 18
X_IDLE_INTEGRAL = 19           # the ECU's idle-speed integrator (engine.idle_bypass)
NX = 20
N_ELEMENTS = 6
# inputs
U_THROTTLE, U_AIR_FUEL, U_SPARK, U_ACTUATOR = 0, 1, 2, 3
N_INPUTS = 9
# delay history channels
H_INTAKE, H_SPARK = 0, 1

SHAFTS = ("compliant", "stiff")
ACTUATORS = tuple(hydraulics.ACTUATORS)

PlantSystem = namedtuple("PlantSystem", "ep cp hp dp elems misc rows_sun mass wear")
# the same, with every parameter record held in a one-element structured array: numba
# takes an array from Python in ~0.2 us, a numpy record in ~2 us (its type is worked out
# in Python every call), so the per-step calls pass this and rebuild PlantSystem inside
PlantArrays = namedtuple("PlantArrays", PlantSystem._fields)


@dataclass(frozen=True)
class Variants:
    friction: str = "woods"      # classical | woods
    shaft: str = "compliant"     # compliant | stiff
    actuator: str = "fast"       # valve | fast | capacity

    def check(self, where: str = "scenario"):
        for name, options in (("friction", tuple(FRICTION_MODELS)), ("shaft", SHAFTS),
                              ("actuator", ACTUATORS)):
            if getattr(self, name) not in options:
                raise ConfigError(where, f"model.{name}",
                                  f"expected one of {', '.join(options)}, got {getattr(self, name)!r}")


# --------------------------------------------------------------------------- compiled system

@njit
def _forces(sp, t, x, u, ws, f):
    t_pump, t_turb = converter.converter_torques(sp.cp, x[X_OMEGA_ENGINE], x[X_OMEGA_TURBINE])
    shaft = x[X_SHAFT_TORQUE] if sp.misc.stiff == 0.0 else 0.0
    f[0] = t_turb
    f[1] = -shaft / sp.dp.final_drive_ratio
    f[2] = 0.0
    f[3] = shaft - driveline.road_torque(sp.dp, x[X_OMEGA_WHEEL])


@njit
def _limits(sp, t, x, u, ws, slip, lo, hi):
    misc = sp.misc
    mu0 = misc.mu_a + misc.mu_b
    actuator = int(misc.actuator)
    for k in range(N_ELEMENTS):
        e = sp.elems[k]
        force = hydraulics.clamp_force(sp.hp, actuator, x[X_ACTUATOR + k])
        if force < 0.0:   # capacity variant: the state is the capacity at zero slip
            force = clamp_force_for_capacity(e.kind, e.radius, e.surfaces, e.wrap_angle,
                                             max(x[X_ACTUATOR + k], 0.0), mu0)
        if force <= 0.0:
            lo[k], hi[k] = 0.0, 0.0
            continue
        mu = (friction_coefficient(misc.mu_a, misc.mu_b, misc.mu_c, slip[k])
              if misc.friction_model == MODEL_WOODS else mu0) * sp.wear[k]
        lo[k], hi[k] = torque_box(e.kind, e.radius, e.surfaces, e.wrap_angle, e.energizing, force, mu)
    lo[ROW_ROAD], hi[ROW_ROAD] = -sp.dp.rolling_torque, sp.dp.rolling_torque
    if misc.stiff != 0.0:
        lo[ROW_STIFF_SHAFT], hi[ROW_STIFF_SHAFT] = -np.inf, np.inf
    else:
        lo[ROW_STIFF_SHAFT], hi[ROW_STIFF_SHAFT] = 0.0, 0.0


@njit
def _indicated_torque(sp, t, x, ws):
    """T_i (3.13) from the delayed history; the rev limiter cuts combustion at once (engine.fuel_cut)."""
    d_it, d_st = engine.delays(sp.ep, x[X_OMEGA_ENGINE])
    cap = int(sp.misc.history_capacity)
    intake = history_read(ws, cap, H_INTAKE, sp.misc.time_step, t - d_it)
    spark = history_read(ws, cap, H_SPARK, sp.misc.time_step, t - d_st)
    return intake * spark * engine.fuel_cut(sp.ep, x[X_OMEGA_ENGINE])


@njit
def _derivs(sp, t, x, u, ws, slip, torque, vdot, dx):
    ep = sp.ep
    w_e = x[X_OMEGA_ENGINE]
    w_t = x[X_OMEGA_TURBINE]
    t_pump, t_turb = converter.converter_torques(sp.cp, w_e, w_t)
    t_ind = _indicated_torque(sp, t, x, ws)
    air_fuel = max(u[U_AIR_FUEL], 1e-3)
    dm, dw, dfuel, didle = engine.engine_derivatives(ep, x[X_MASS_AIR], w_e, x[X_FUEL_FLOW], u[U_THROTTLE],
                                                     air_fuel, t_ind, t_pump, x[X_IDLE_INTEGRAL])
    dx[X_MASS_AIR] = dm
    dx[X_OMEGA_ENGINE] = dw
    dx[X_FUEL_FLOW] = dfuel
    dx[X_IDLE_INTEGRAL] = didle
    if sp.misc.stiff == 0.0:
        dx[X_SHAFT_TORQUE] = driveline.shaft_torque_rate(sp.dp, x[X_OMEGA_C2R1], x[X_OMEGA_WHEEL])
    else:
        dx[X_SHAFT_TORQUE] = 0.0
    actuator = int(sp.misc.actuator)
    for k in range(N_ELEMENTS):
        dx[X_ACTUATOR + k] = hydraulics.actuator_rate(sp.hp, actuator, x[X_ACTUATOR + k],
                                                      u[U_ACTUATOR + k])
    w_run = w_e if w_e > 0.0 else 0.0
    dx[X_WORK_INDICATED] = t_ind * w_run
    dx[X_WORK_ENGINE_FRICTION] = engine.friction_torque(ep, w_e) * w_run
    dx[X_WORK_CONVERTER] = t_pump * w_e - t_turb * w_t
    p_clutch = 0.0
    for k in range(N_ELEMENTS):
        p_clutch += torque[k] * slip[k]
    dx[X_WORK_CLUTCHES] = p_clutch
    dx[X_WORK_ROAD] = (torque[ROW_ROAD] * slip[ROW_ROAD]
                       + driveline.road_torque(sp.dp, x[X_OMEGA_WHEEL]) * x[X_OMEGA_WHEEL])


@njit
def _grid_hook(sp, t, x, u, ws):
    capacity = int(sp.misc.history_capacity)
    head = history_advance(ws, capacity, t)
    history_store(ws, capacity, H_INTAKE, head,
                  engine.torque_production_terms(sp.ep, x[X_MASS_AIR], x[X_OMEGA_ENGINE], x[X_FUEL_FLOW],
                                                 u[U_AIR_FUEL]))
    history_store(ws, capacity, H_SPARK, head, engine.spark_influence(sp.ep, u[U_SPARK]))


@njit
def _record(sp, t, x, u, ws, slip, lo, hi, torque, vdot, modes, stats, row):
    dp = sp.dp
    w_e = x[X_OMEGA_ENGINE]
    t_pump, t_turb = converter.converter_torques(sp.cp, w_e, x[X_OMEGA_TURBINE])
    shaft = x[X_SHAFT_TORQUE] if sp.misc.stiff == 0.0 else torque[ROW_STIFF_SHAFT]
    rs = sp.rows_sun
    th1, th2 = x[X_OMEGA_C2R1], x[X_OMEGA_C1R2]
    row[0] = t
    row[1] = w_e
    row[2] = x[X_OMEGA_TURBINE]
    row[3] = rs[0, 0] * th1 + rs[0, 1] * th2
    row[4] = th2
    row[5] = rs[1, 0] * th1 + rs[1, 1] * th2
    row[6] = th1
    row[7] = x[X_OMEGA_WHEEL]
    row[8] = driveline.vehicle_speed(dp, x[X_OMEGA_WHEEL])
    row[9] = vdot[3] * dp.wheel_radius
    row[10] = shaft
    row[11] = shaft / dp.final_drive_ratio
    row[12] = t_turb
    row[13] = t_pump
    row[14] = _indicated_torque(sp, t, x, ws)
    row[15] = u[U_THROTTLE]
    row[16] = engine.manifold_pressure(sp.ep, x[X_MASS_AIR])
    actuator = int(sp.misc.actuator)
    for k in range(N_ELEMENTS):
        row[C_PRESSURE + k] = hydraulics.actuator_pressure(sp.hp, actuator, x[X_ACTUATOR + k])
        row[C_CAPACITY + k] = max(hi[k], -lo[k])
        row[C_TORQUE + k] = torque[k]
        row[C_MODE + k] = modes[k]
        row[C_SLIP + k] = slip[k]
    base = C_SLIP + N_ELEMENTS
    row[base] = torque[ROW_ROAD]
    row[base + 1] = x[X_WORK_INDICATED]
    row[base + 2] = x[X_WORK_ENGINE_FRICTION]
    row[base + 3] = x[X_WORK_CONVERTER]
    row[base + 4] = x[X_WORK_CLUTCHES]
    row[base + 5] = x[X_WORK_ROAD]
    row[base + 6] = stats[STAT_RESET_ENERGY]
    ke = 0.5 * sp.ep.inertia_total * w_e * w_e
    if sp.misc.stiff == 0.0:
        ke += 0.5 * x[X_SHAFT_TORQUE] ** 2 / dp.shaft_stiffness
    M = sp.mass
    for i in range(M.shape[0]):
        for j in range(M.shape[0]):
            ke += 0.5 * x[X_VEL + i] * M[i, j] * x[X_VEL + j]
    row[base + 7] = ke


# the five create no arrays: the stepper compiles without reference counting (hybrid.make_stepper)
PLANT_FUNCTIONS = (_forces, _limits, _derivs, _grid_hook, _record)
ALLOCATION_FREE = True
_advance, _observe = make_stepper(*PLANT_FUNCTIONS, allocation_free=ALLOCATION_FREE)
_advance_with = make_advance_with(*PLANT_FUNCTIONS, allocation_free=ALLOCATION_FREE)


def plant_arrays(system: PlantSystem) -> PlantArrays:
    return PlantArrays(*[np.array([v]) if isinstance(v, np.record) else v for v in system])


@njit
def _advance_arrays(sa, mech, x, modes, flags, ws, stats, t0, dt, n_steps, prof_t, prof_v, prof_n, out,
                    out_every, out_first_row):
    """hybrid's advance on PlantArrays (the same compiled arithmetic: traces are bit-identical).
    PlantSystem is rebuilt here and in _observe_arrays: numba cannot compile a function
    that returns records, so the line cannot be one helper."""
    sp = PlantSystem(sa.ep[0], sa.cp[0], sa.hp[0], sa.dp[0], sa.elems, sa.misc[0], sa.rows_sun, sa.mass, sa.wear)
    return _advance(sp, mech, x, modes, flags, ws, stats, t0, dt, n_steps, prof_t, prof_v, prof_n,
                    out, out_every, out_first_row)


@njit(_nrt=False)
def advance_arrays_with(sa, mech, x, modes, flags, ws, stats, t0, dt, n_steps, prof_t, prof_v, prof_n, out,
                        out_every, out_first_row, work):
    """_advance_arrays in caller-kept work arrays (Powertrain.advance_work): a loop that steps the
    plant once per control step allocates them once, and this call counts no references
    (hybrid.make_stepper's allocation_free)."""
    sp = PlantSystem(sa.ep[0], sa.cp[0], sa.hp[0], sa.dp[0], sa.elems, sa.misc[0], sa.rows_sun, sa.mass, sa.wear)
    return _advance_with(sp, mech, x, modes, flags, ws, stats, t0, dt, n_steps, prof_t, prof_v, prof_n,
                         out, out_every, out_first_row, work)


@njit
def _observe_arrays(sa, mech, x, modes, flags, ws, stats, t, prof_t, prof_v, prof_n, row):
    sp = PlantSystem(sa.ep[0], sa.cp[0], sa.hp[0], sa.dp[0], sa.elems, sa.misc[0], sa.rows_sun, sa.mass, sa.wear)
    _observe(sp, mech, x, modes, flags, ws, stats, t, prof_t, prof_v, prof_n, row)


# --------------------------------------------------------------------------- Python side

@dataclass
class PlantState:
    """Everything that evolves: continuous state, modes, event flags, delay history, stats."""

    t: float
    x: np.ndarray
    modes: np.ndarray
    flags: np.ndarray
    ws: np.ndarray
    stats: np.ndarray

    def copy(self) -> "PlantState":
        return PlantState(self.t, self.x.copy(), self.modes.copy(), self.flags.copy(),
                          self.ws.copy(), self.stats.copy())


@dataclass(frozen=True)
class InitialConditions:
    omega_engine: float = 60.0          # rad/s, chapter 5
    throttle: float = 90.0              # deg, for the manifold's steady state
    air_fuel: float = 13.5
    vehicle_speed: float = 0.0          # m/s
    gear: str = "N"                     # speeds consistent with this gear
    omega_turbine: float | None = None  # rad/s; default: locked to the gear (0 in N)
    actuator_states: tuple = field(default_factory=lambda: (0.0,) * N_ELEMENTS)
    prefilled: tuple = ()               # valve actuators stroked to the touch point at t0


_RECORDS = IdentityCache(64)


def _section_record(params: ParamTree, path: tuple, build, extra: tuple = ()):
    """``build()``'s record for the parameter section at ``path``, made once per section:
    trees made by with_overrides share every section no override touched, so a study's runs,
    which sample a few values, read the rest once (the records are read-only)."""
    node = params.raw
    for name in path:
        node = node.get(name) if isinstance(node, Mapping) else None
    return _RECORDS.get((node,), build, path + tuple(extra))


class Powertrain:
    """The composed plant for one set of parameters and model variants."""

    def __init__(self, params: ParamTree | None = None, variants: Variants = Variants(), wear=None):
        """``wear``: each element's friction coefficient scale (faults.Faults.wear; default 1)."""
        params = params or load_params()
        variants.check()
        self.params, self.variants = params, variants
        self.ep = _section_record(params, ("engine",), lambda: engine.params_from_config(params.section("engine")))
        self.cp = _section_record(params, ("converter",),
                                  lambda: converter.params_from_config(params.section("converter")))
        fric = params.section("friction")
        self.elems, _ = _section_record(params, ("friction", "elements"), lambda: elements_from_config(fric))
        areas = set(float(a) for a in self.elems["area"])
        if len(areas) != 1:
            raise ConfigError(params.path, "friction.elements.*.area",
                              "all elements share one actuator model (Table 4.3): use one area")
        area = areas.pop()
        self.hp = _section_record(params, ("hydraulics",),
                                  lambda: hydraulics.params_from_config(params.section("hydraulics"), area), (area,))
        self.dp = _section_record(params, ("driveline",),
                                  lambda: driveline.params_from_config(params.section("driveline")))
        self.kinematics = Kinematics.from_params(params)
        solver = params.section("solver")
        self.time_step = solver.number("time_step", positive=True, maximum=0.01)
        self.output_step = solver.number("output_step", positive=True)
        self.output_every = max(1, int(round(self.output_step / self.time_step)))
        tol = fric.number("capture_tolerance", positive=True)
        self.friction_law = FrictionLaw.from_params(params)
        max_delay = self.ep.delay_intake_to_torque / self.ep.omega_min_for_delay
        self.history_capacity = int(math.ceil(max_delay / self.time_step)) + 4

        self.J = self.kinematics.jacobian()
        self.mech: Mechanism = make_mechanism(self.kinematics.mass_matrix, self.J, X_VEL, tol)
        law = self.friction_law
        misc = make_record([
            ("mu_a", law.mu_a), ("mu_b", law.mu_b), ("mu_c", law.mu_c),
            ("friction_model", float(FRICTION_MODELS[variants.friction])),
            ("actuator", float(hydraulics.ACTUATORS[variants.actuator])),
            ("stiff", 1.0 if variants.shaft == "stiff" else 0.0),
            ("time_step", self.time_step), ("history_capacity", float(self.history_capacity)),
        ])
        self.wear = np.ones(N_ELEMENTS) if wear is None else np.array(wear, dtype=float)
        self.system = PlantSystem(self.ep, self.cp, self.hp, self.dp, self.elems, misc,
                                  self.kinematics.sun_rows, self.mech.M, self.wear)
        self.system_arrays = plant_arrays(self.system)
        # a control step's held inputs, filled in place (step, observe)
        self._held = (np.empty((N_INPUTS, 1)), np.empty((N_INPUTS, 1)), np.ones(N_INPUTS, dtype=np.int64))

    def ratios(self) -> dict:
        """Turbine-to-output (carrier-2/ring-1) speed ratio of every gear (kinematics.py)."""
        return self.kinematics.ratios()

    # ---------------------------------------------------------------- state
    def substeps_for(self, rate_hz: float | None) -> int:
        """Plant steps per control step at ``rate_hz`` (None: one); ValueError unless whole."""
        if rate_hz is None:
            return 1
        steps = 1.0 / (rate_hz * self.time_step) if rate_hz > 0 else 0.0
        if not math.isfinite(steps) or abs(steps - round(steps)) > 1e-9 or round(steps) < 1:
            raise ValueError(f"{rate_hz:g} Hz is not a whole number of {self.time_step * 1e3:g} ms plant steps")
        return int(round(steps))

    def initial_state(self, ic: InitialConditions = InitialConditions(), t0: float = 0.0) -> PlantState:
        ep = self.ep
        x = np.zeros(NX)
        x[X_OMEGA_ENGINE] = ic.omega_engine
        x[X_MASS_AIR] = engine.steady_manifold_mass(ep, float(ic.omega_engine), float(ic.throttle))
        flow = engine.air_flow_out(ep, x[X_MASS_AIR], ic.omega_engine)
        x[X_FUEL_FLOW] = flow / ic.air_fuel
        wheel = ic.vehicle_speed / self.dp.wheel_radius
        x[X_OMEGA_WHEEL] = wheel
        c2r1 = wheel * self.dp.final_drive_ratio
        if ic.gear == "N":
            x[X_OMEGA_C2R1] = c2r1
            x[X_OMEGA_C1R2] = c2r1
            x[X_OMEGA_TURBINE] = 0.0 if ic.omega_turbine is None else ic.omega_turbine
        else:
            speeds = self.kinematics.gear_speeds(ic.gear) * c2r1
            x[X_OMEGA_TURBINE], x[X_OMEGA_C2R1], x[X_OMEGA_C1R2] = speeds
            if ic.omega_turbine is not None:
                x[X_OMEGA_TURBINE] = ic.omega_turbine
        x[X_ACTUATOR:X_ACTUATOR + N_ELEMENTS] = ic.actuator_states
        if self.variants.actuator == "valve":
            for name in ic.prefilled:
                x[X_ACTUATOR + ELEMENTS.index(name)] = self.hp.return_spring_stroke
        intake = engine.torque_production_terms(ep, x[X_MASS_AIR], ic.omega_engine, x[X_FUEL_FLOW],
                                                ic.air_fuel)
        ws = make_history(2, self.history_capacity, t0, [intake, 1.0])
        return PlantState(t0, x, np.zeros(N_ROWS, dtype=np.int64), np.zeros(N_ROWS, dtype=np.int64),
                          ws, np.zeros(N_STATS))

    def _hold(self, t: float, driver, commands):
        """Profiles that hold driver = (throttle deg, A/F, spark deg) and the six commands
        from ``t``, in the plant's own arrays (no allocation per control step)."""
        prof_t, prof_v, prof_n = self._held
        n_driver = len(driver)
        if n_driver + len(commands) != N_INPUTS:
            raise ValueError(f"expected 3 driver inputs and {N_ELEMENTS} commands, got {n_driver + len(commands)}")
        prof_t.fill(t)
        prof_v[:n_driver, 0] = driver
        prof_v[n_driver:, 0] = commands
        return self._held

    def step(self, state: PlantState, n_steps: int, driver, commands, out: np.ndarray | None = None) -> int:
        """Advance ``n_steps`` with the inputs held (a control step); one row per step into out."""
        return self.advance(state, n_steps, self._hold(state.t, driver, commands), out,
                            1 if out is not None else None)

    def observe(self, state: PlantState, driver, commands) -> np.ndarray:
        """The trace row (COLUMNS) of the present state, without stepping."""
        row = np.zeros(len(COLUMNS))
        _observe_arrays(self.system_arrays, self.mech, state.x, state.modes, state.flags, state.ws, state.stats,
                        state.t, *self._hold(state.t, driver, commands), row)
        return row

    def advance_work(self, n_inputs: int = N_INPUTS) -> tuple:
        """Work arrays for advance_arrays_with (hybrid.advance_scratch)."""
        m, nv = self.mech.J.shape
        return advance_scratch(m, nv, NX, n_inputs)

    def advance(self, state: PlantState, n_steps: int, profiles, out: np.ndarray | None = None,
                out_every: int | None = None) -> int:
        """Integrate ``n_steps`` time steps in place; returns the number of rows written."""
        if out is None:
            out = np.zeros((0, len(COLUMNS)))
            out_every = 0
        elif out_every is None:
            out_every = self.output_every
        prof_t, prof_v, prof_n = profiles
        rows = _advance_arrays(self.system_arrays, self.mech,
                       state.x, state.modes, state.flags, state.ws, state.stats, state.t,
                       self.time_step, int(n_steps), prof_t, prof_v, prof_n, out, int(out_every), 0)
        state.t = state.t + n_steps * self.time_step
        return rows
