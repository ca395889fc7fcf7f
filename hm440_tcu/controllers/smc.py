"""``smc``: sliding-mode shift control on element torques (seed 6.3, (6.12)-(6.58)),
for all six shifts. Design, reasons and the seed comparison: docs/smc.md.

Every controlled element k of a shift has a sliding surface on its slip s_k
(6.12), (6.27), (6.30), in the shift's two-degree-of-freedom model
(kinematics.ShiftModel, from the Lagrange model (4.63)-(4.65)):

    e_k = integral (s_k - s_k,ref) dt,   r_k = (s_k - s_k,ref) + lambda e_k,
    s_k,ref = w_out (d_k,from + (d_k,to - d_k,from) p_ref(tau))

the slip planned from the source gear's kinematics to the target gear's. With
s_k = alpha_k w_t + beta_k w_out and J_in dw_t/dt + J_io dw_out/dt = T_t - sum_j alpha_j T_j,
asking dr_k/dt = -kappa r_k - eta sat(r_k / phi) (6.23)-(6.24) gives the turbine-
coordinate torque Q_k the shifting elements must supply, (6.22), (6.45), (6.52):

    dw_t,des = (ds_ref/dt - lambda (s_k - s_ref) - kappa r_k - eta sat(r_k/phi) - beta_k dw_out/dt) / alpha_k
    Q_k = T_t - J_io dw_out/dt - J_in dw_t,des

The *ratio element* c (the oncoming element in an upshift or a power-off shift,
the off-going one in a power-on downshift) closes the loop on the torques the
others measurably carry: alpha_c T_c = Q_c - sum_(j != c) alpha_j T_j -- the torque
feedback; the *handover element* of a swap shift takes its planned share of its own
surface's demand less what the uncontrolled elements carry, alpha_h T_h = share (Q_h -
sum_(j uncontrolled) alpha_j T_j) (by time in an upshift, by progress in a power-on
downshift, as the PID's feed-forward). Torques become pressures through the believed
capacity law (6.26), (6.57)-(6.58) (model.ElementModel). Without six finite torques the
shift in progress goes on under the PID law (pid_law_take_over). After lock-up the TCU takes the
elements to holding / zero over ``lockup_ramp``; a power-on downshift's off-going element
along f = (1 - exp(-sigma x)) / (1 - exp(-sigma lockup_ramp)), sigma = ``release_decay``
(``lockup_fraction``), so the shaft ringing of its release cancels that of lock-up.
The arithmetic is compiled (numba) on the family's SmcTables and each law's SmcState, so
the TCU's Python step and the compiled loop (hm440.fast_loop) run the same kernels.
"""
from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np

from hm440_sim.config import ConfigError, ParamTree
from hm440_sim.converter import converter_torques
from hm440_sim.friction import ELEMENTS
from hm440_sim.gearset import GEAR_ELEMENTS
from hm440_sim.jit import float_record_dtype, make_records, njit, record_rows
from hm440_sim.kinematics import Kinematics, ShiftModel

from ..interface import TORQUE_FEEDBACK, TORQUE_TRUTH, CompiledLaw, Measurements, ShiftLaw, ShiftLawFamily
from ..layout import N_ELEMENTS
from ..model import EIDX, ElementModel, TurbineTorqueEstimator, element_pressure_for
from ..params import I_ENGINE, I_TURBINE, SHIFT_KEYS, ElementSlip, element_list, element_slip, line_pressure, \
    shift_pair, tcu_section
from .damping import ShiftControlSettings, shaft_damping_torque
from .pid import PidFamily, fill_fraction, new_pid_state, pid_kernel_start, pid_law_pressures, pid_law_take_over


@dataclass(frozen=True)
class SmcDesign:
    """``tcu.smc.<shift>``: the surfaces' gains and the shift's plan (units and reasons in hm440.yaml)."""

    surface_slope: float      # lambda, 1/s (6.12)
    reaching_rate: float      # kappa, 1/s (6.23)
    delay: float              # s, plan start after the command
    duration: float           # s, plan length (power-on)
    power_off_duration: float # s, plan length of a power-off shift (the element drives the engine)
    plan_edge: float          # fraction of the duration: the plan's blends in and out (slip_plan)
    fill_time: float          # s, torque phase: the handover share moves over this time
    fill_delay: float         # s, ... starting this long after the command
    handover_progress: float  # power-on downshift: the oncoming element takes over from this progress
    lockup_ramp: float        # s, to holding / zero after lock-up
    release_decay: float      # 1/s, power-on downshift: the off-going element's release rate decays so (0: linear)


@dataclass(frozen=True)
class SmcSettings:
    """``tcu.smc`` settings shared by every shift, with tcu.shift_control's."""

    switching_gain: float           # eta, rad/s^2
    boundary_layer: float           # phi, rad/s
    acceleration_filter: float      # s
    shared: ShiftControlSettings    # tcu.shift_control: the shaft damping and the sync latch

    @classmethod
    def from_params(cls, params: ParamTree) -> "SmcSettings":
        sec = tcu_section(params).sub("smc")
        return cls(sec.number("switching_gain", minimum=0.0), sec.number("boundary_layer", positive=True),
                   sec.number("acceleration_filter", minimum=0.0), ShiftControlSettings.from_params(params))


def load_smc_designs(params: ParamTree) -> dict:
    """``tcu.smc``: {(from, to): SmcDesign} for the six shifts. A shift has only the fields
    its kind uses (a field it does not use is an error, so a value never sits there
    unread): the torque phase's ``fill_time`` and ``fill_delay`` in an upshift, the
    ``handover_progress`` and ``release_decay`` in a downshift with a controlled oncoming element (3-2), the
    ``power_off_duration`` where a power-off shift has a plan (not the free-wheel 4-3, 2-1)."""
    sec = tcu_section(params).sub("smc")
    gsec = tcu_section(params).sub("gear_elements")
    apply_sets = {g: element_list(gsec, g) for g in ("1", "2", "3", "4")}
    out = {}
    for key in SHIFT_KEYS:
        s = sec.sub(key)
        a, b = shift_pair(key)
        on, _ = controlled_elements(apply_sets, a, b)
        upshift = int(b) > int(a)
        uses = {"fill_time": upshift, "fill_delay": upshift, "handover_progress": not upshift and on is not None,
                "release_decay": not upshift and on is not None, "power_off_duration": upshift or on is not None}
        for name, used in uses.items():
            if used != (name in s.node):
                raise ConfigError(s.path, f"{s.prefix}.{name}", f"{'missing' if used else 'not used in a'} "
                                                                f"{key} shift")
        duration = s.number("duration", positive=True)
        unused = {"fill_time": 0.0, "fill_delay": 0.0, "handover_progress": 0.0, "release_decay": 0.0,
                  "power_off_duration": duration}

        def field(name: str, **bounds) -> float:
            return s.number(name, **bounds) if uses[name] else unused[name]
        out[(a, b)] = SmcDesign(
            surface_slope=s.number("surface_slope", positive=True), reaching_rate=s.number("reaching_rate", positive=True),
            delay=s.number("delay", minimum=0.0), duration=duration,
            power_off_duration=field("power_off_duration", positive=True),
            plan_edge=s.number("plan_edge", positive=True, maximum=0.5),
            fill_time=field("fill_time", minimum=0.0), fill_delay=field("fill_delay", minimum=0.0),
            handover_progress=field("handover_progress", minimum=0.0, maximum=0.99),
            lockup_ramp=s.number("lockup_ramp", minimum=0.0), release_decay=field("release_decay", minimum=0.0))
    return out


def controlled_elements(apply_sets: dict, a: str, b: str) -> tuple[str | None, str | None]:
    """(oncoming, off-going) elements the TCU commands in a shift a -> b: those whose
    application changes between the gears' apply sets (tcu.gear_elements); a sprag that
    stays applied (C1 in 1-2 and 2-1, C3 in 3-4 and 4-3) engages or over-runs by itself."""
    on = [e for e in GEAR_ELEMENTS[b] if e not in GEAR_ELEMENTS[a] and e not in apply_sets[a]]
    off = [e for e in GEAR_ELEMENTS[a] if e not in GEAR_ELEMENTS[b] and e not in apply_sets[b]]
    return (on[0] if on else None), (off[0] if off else None)


@njit
def slip_plan(tau, delay, duration, edge):
    """Planned shift progress p_ref in [0, 1] and its rate, 1/s: 0 until ``delay``, then a
    constant rate reached and left through half-cosine blends of ``edge`` s (edge =
    duration / 2: the cycloidal plan), so the planned turbine acceleration -- the inertia
    torque the shift adds to the output -- stays flat between the blends."""
    x = tau - delay
    if x <= 0.0:
        return 0.0, 0.0
    if x >= duration:
        return 1.0, 0.0
    rate = 1.0 / (duration - edge)
    if x < edge:
        return _plan_blend(rate, edge, x)
    if x > duration - edge:
        p, dp = _plan_blend(rate, edge, duration - x)
        return 1.0 - p, dp
    return rate * (x - 0.5 * edge), rate


@njit
def _plan_blend(rate, edge, y):
    """The plan's progress and rate ``y`` s into its blend-in."""
    return rate * (0.5 * y - edge / (2.0 * math.pi) * math.sin(math.pi * y / edge)), \
        rate * 0.5 * (1.0 - math.cos(math.pi * y / edge))


# the compiled law's records (interface.CompiledLaw). Per shift (the family's shift_index):
# the design's fields the law reads, the shift model's inertia and coupling, its controlled
# elements (index, -1: none) and direction; per shift and element the model's alpha and beta
# and the element's slip per output speed in the source and the target gear.
SMC_DESIGN_FIELDS = ("surface_slope", "reaching_rate", "delay", "duration", "power_off_duration", "plan_edge",
                     "fill_time", "fill_delay", "handover_progress", "inertia", "coupling", "oncoming", "offgoing",
                     "upshift")
SMC_SETTINGS_FIELDS = ("switching_gain", "boundary_layer", "acceleration_filter", "sync_slip", "sync_progress",
                       "p_line", "dt")
# one shift's scalars (NaN plan_start: the plan waits for the off-going element to let go;
# note: 0, or the NOTE_* the law reports)
SMC_LAW_FIELDS = ("shift", "power_on", "upshift", "oncoming", "offgoing", "ratio", "handover", "duration",
                  "w_out_previous", "w_out_started", "dw_out", "synced", "commanded", "plan_start", "note")
# SmcFamily.law_notes: what the law says of itself, by code
NOTE_NOT_FINITE, NOTE_MISSING = 1, 2
# the PID family's tables (PidTables) for the fallback, and the shaft damping's settings
SmcTables = namedtuple("SmcTables", "design alpha beta d_from d_to slip_a slip_b settings geometry mu converter pid")
# per element (ELEMENTS order): the surface's integral and r, the integral's blocked
# direction (anti-windup), the last pressure and the torque asked; the PID fallback's
# state (PidState), whose shaft damping both laws use
SmcState = namedtuple("SmcState", "law integral r saturated last demand pid")


@njit
def smc_kernel_start(tables, state, shift, power_on):
    """CompiledLaw.start: a shift commanded now -- its surfaces at rest, the element that
    carries the ratio and the handover element (module docstring), the plan's start, and
    the PID fallback started as the PID family starts it."""
    d = tables.design[shift]
    law = state.law[0]
    for a in (state.integral, state.r, state.saturated, state.last, state.demand):
        a[:] = 0.0
    on, off = int(d.oncoming), int(d.offgoing)
    upshift = d.upshift != 0.0
    law.shift, law.power_on, law.upshift = shift, 1.0 if power_on else 0.0, d.upshift
    law.oncoming, law.offgoing = on, off
    ratio = on if ((upshift or not power_on) and on >= 0) else off
    if ratio < 0:
        ratio = on
    law.ratio = ratio
    law.handover = off if ratio == on else on
    law.duration = d.duration if power_on else d.power_off_duration
    law.w_out_previous = law.w_out_started = law.dw_out = 0.0
    law.synced = law.commanded = law.note = 0.0
    # a power-off downshift with a controlled off-going element: the plan waits (smc_kernel_pressures)
    law.plan_start = math.nan if (not power_on and not upshift and off >= 0 and ratio == on) else 0.0
    pid_kernel_start(tables.pid, state.pid, shift, power_on)


@njit
def _surface_turbine_acceleration(tables, state, shift, k, w_t, w_out, dw_out, p_ref, dp_ref):
    """dw_t/dt that makes element ``k``'s surface obey dr/dt = -kappa r - eta sat(r/phi)
    (6.12), (6.21)-(6.24). A change of the integral that would push the element's pressure
    further into the limit it met at the last step (state.saturated) is not made (anti-windup)."""
    d, st = tables.design[shift], tables.settings[0]
    alpha, beta = tables.alpha[shift, k], tables.beta[shift, k]
    d_from = tables.d_from[shift, k]
    span = tables.d_to[shift, k] - d_from
    lam = d.surface_slope
    s = alpha * w_t + beta * w_out             # the slip below the drive-shaft mode
    s_ref = w_out * (d_from + span * p_ref)
    ds_ref = dw_out * (d_from + span * p_ref) + w_out * span * dp_ref
    err = s - s_ref
    blocked = state.saturated[k]
    if not (blocked != 0.0 and err * blocked > 0.0):
        state.integral[k] += err * st.dt
    r = err + lam * state.integral[k]
    state.r[k] = r
    sat = max(-1.0, min(1.0, r / st.boundary_layer))
    ds_des = ds_ref - lam * err - d.reaching_rate * r - st.switching_gain * sat
    return (ds_des - beta * dw_out) / alpha


@njit
def _element_pressure(tables, law, k, torque, slip):
    """(6.26), (6.57)-(6.58): (pressure, limited) at which element ``k`` carries ``torque`` at
    its slip with the believed mu, clamped to [0, line pressure] -- 0 for a torque against its
    slip (it cannot make one), except for a power-on downshift's oncoming element, made ready
    to hold at sync -- and whether it met a limit (more torque in its own sign would only push
    it further in: to line pressure, or deeper against the slip)."""
    st = tables.settings[0]
    ready = k == int(law.oncoming) and k == int(law.handover) and law.power_on != 0.0
    if torque * slip < 0.0 and abs(slip) > st.sync_slip and not ready:
        return 0.0, True
    p = element_pressure_for(tables.geometry, tables.mu, k, torque, slip)
    return (st.p_line, True) if p >= st.p_line else (p, False)


@njit
def smc_kernel_pressures(tables, state, tau, speeds, torques, w_out, progress, out):
    """CompiledLaw.pressures: the controlled elements' pressures ``tau`` s after the command
    (module docstring); without six finite ``torques`` the PID law finishes the shift, taking
    over from this law's last pressures if it had commanded. Returns the law's note (0, or
    NOTE_NOT_FINITE once it has fallen back)."""
    law = state.law[0]
    shift = int(law.shift)
    d, st = tables.design[shift], tables.settings[0]
    finite = torques.shape[0] == N_ELEMENTS
    for k in range(torques.shape[0]):
        if not math.isfinite(torques[k]):
            finite = False
    if law.note != 0.0 or not finite:
        if law.note == 0.0:
            law.note = NOTE_NOT_FINITE
            if law.commanded != 0.0:         # else the PID starts the shift as it always does
                pid_law_take_over(state.pid.law, state.last)
        pid_law_pressures(tables.pid, state.pid, tau, speeds, w_out, progress, out)
        return int(law.note)
    out[:] = math.nan
    on, off, c, h = int(law.oncoming), int(law.offgoing), int(law.ratio), int(law.handover)
    w_t = speeds[I_TURBINE]
    # dw_out/dt of the low-passed output speed, through acceleration_filter
    if law.w_out_started == 0.0:
        law.w_out_previous, law.w_out_started = w_out, 1.0
    raw = (w_out - law.w_out_previous) / st.dt
    law.w_out_previous = w_out
    law.dw_out += (raw - law.dw_out) * (st.dt / (st.acceleration_filter + st.dt))
    dw_out = law.dw_out
    if math.isnan(law.plan_start):
        # a power-off downshift: the plan waits until the off-going element, ramped out by
        # the TCU, has let go (its slip leaves zero), so no surface error builds against it
        if abs(element_slip(speeds, tables.slip_a[off], tables.slip_b[off])) > st.sync_slip:
            law.plan_start = tau
    start = tau if math.isnan(law.plan_start) else law.plan_start
    p_ref, dp_ref = slip_plan(tau - start, d.delay, law.duration, d.plan_edge * law.duration)
    t_turbine = converter_torques(tables.converter[0], speeds[I_ENGINE], w_t)[1] - d.coupling * dw_out
    carried = 0.0           # what the uncontrolled elements carry (sprags, drag), alpha-weighted
    for k in range(N_ELEMENTS):
        if k != on and k != off and tables.alpha[shift, k] != 0.0:
            carried += tables.alpha[shift, k] * torques[k]
    # Q_k of each surface (6.22), (6.45), (6.52)
    demand_c = t_turbine - d.inertia * _surface_turbine_acceleration(tables, state, shift, c, w_t, w_out, dw_out,
                                                                      p_ref, dp_ref)
    q_c = demand_c - carried
    if h >= 0:
        demand_h = t_turbine - d.inertia * _surface_turbine_acceleration(tables, state, shift, h, w_t, w_out, dw_out,
                                                                          p_ref, dp_ref)
        alpha_h = tables.alpha[shift, h]
        q_c -= alpha_h * torques[h]
        # the handover element's share of its demand: an upshift's off-going element lets go
        # over the torque phase; a power-on downshift's oncoming element takes over as sync
        # approaches (by measured progress). (A power-off downshift's off-going element gets 0
        # at once: the TCU ramps it out over tcu.release_ramp whatever the law says.)
        if h == off:
            share = 1.0 - fill_fraction(tau, d.fill_delay, d.fill_time)
        else:
            share = min(1.0, max(0.0, (progress - d.handover_progress) / (1.0 - d.handover_progress)))
        state.demand[h] = share * (demand_h - carried) / alpha_h
    if c == on and law.upshift != 0.0:
        # an upshift's torque phase: the oncoming element takes up its planned share whatever
        # the others still carry (a holding sprag's reaction would otherwise cancel it); in a
        # downshift it takes only what the torque feedback leaves it
        floor = fill_fraction(tau, d.fill_delay, d.fill_time) * demand_c
        q_c = max(q_c, floor) if floor >= 0.0 else min(q_c, floor)
    state.demand[c] = q_c / tables.alpha[shift, c]
    damping = shaft_damping_torque(tables.pid.shaft_settings, state.pid.shaft, speeds)
    alpha_c, beta_c = tables.alpha[shift, c], tables.beta[shift, c]
    if beta_c != 0.0 and law.synced == 0.0 and abs(alpha_c * w_t + beta_c * w_out) > st.sync_slip:
        state.demand[c] += damping / beta_c      # the slipping element damps the shaft (damping.py)
    for k in (on, off):
        if k < 0:
            continue
        slip = tables.alpha[shift, k] * w_t + tables.beta[shift, k] * w_out
        if k == on and abs(element_slip(speeds, tables.slip_a[k], tables.slip_b[k])) < st.sync_slip and \
                progress > st.sync_progress:
            law.synced = 1.0
        torque = state.demand[k]
        u, limited = _element_pressure(tables, law, k, torque, slip)
        if law.synced != 0.0 and k == on and u < state.last[k]:
            u = state.last[k]        # the oncoming element has reached sync: never let go before lock-up
        # the integral's direction that pushes a limited pressure further in: the demand
        # grows with the integral (dT/de_int = J_in kappa lambda / alpha^2 > 0), so T's sign
        state.saturated[k] = (1.0 if torque >= 0.0 else -1.0) if limited else 0.0
        state.last[k] = u
        out[k] = u
    law.commanded = 1.0
    return 0


def new_smc_state() -> SmcState:
    return SmcState(record_rows(np.zeros(1, dtype=float_record_dtype(SMC_LAW_FIELDS))),
                    *[np.zeros(N_ELEMENTS) for _ in range(5)], new_pid_state())


class SmcShiftLaw(ShiftLaw):
    """The sliding-mode law of one shift in progress (module docstring): the compiled
    smc_kernel_pressures on this law's state and its family's tables."""

    def __init__(self, family: "SmcFamily", from_gear: str, to_gear: str, power_on: bool):
        self.family = family
        self.design = family.designs[(from_gear, to_gear)]
        self.oncoming, self.offgoing = controlled_elements(family.apply_sets, from_gear, to_gear)
        self.controlled = tuple(e for e in (self.oncoming, self.offgoing) if e is not None)
        self.fallback_controlled = tuple(c.element for c in family.pid.designs[(from_gear, to_gear)].channels)
        self.lockup_ramp = self.design.lockup_ramp
        self.power_on = power_on
        self.state = new_smc_state()
        smc_kernel_start(family.tables, self.state, family.shift_index[(from_gear, to_gear)], power_on)
        self._out = np.zeros(N_ELEMENTS)
        self._no_torques = np.full(N_ELEMENTS, math.nan)

    @property
    def synced(self) -> bool:
        return bool(self.state.law["synced"][0])

    def pressures(self, tau: float, m: Measurements, w_out: float, progress: float) -> dict:
        f = self.family
        torques = m.torque_truth if f.feedback == TORQUE_TRUTH else m.torque_estimate
        missing = torques is None or len(torques) != N_ELEMENTS
        note = smc_kernel_pressures(f.tables, self.state, float(tau), np.asarray(m.speeds, dtype=float),
                                    self._no_torques if missing else np.asarray(torques, dtype=float), float(w_out),
                                    float(progress), self._out)
        if note and not self.note:
            self.note = f.law_notes[NOTE_MISSING if missing else note]
        return {e: float(self._out[EIDX[e]]) for e in (self.fallback_controlled if note else self.controlled)}

    def lockup_decay(self, element: str) -> float:
        """sigma = release_decay for the off-going element of a power-on downshift: it lets go at
        a rate decaying as exp(-sigma x), so the drive-shaft ringing its release makes cancels
        what lock-up left (docs/smc.md); else 0 (linear)."""
        sigma = self.design.release_decay
        return sigma if (element == self.offgoing and self.power_on and sigma > 0.0) else 0.0


class SmcFamily(ShiftLawFamily):
    """The sliding-mode laws of the six shifts on the TCU's believed models, reading
    element torques from ``feedback`` (TORQUE_FEEDBACK: the plant's truth, an oracle, or
    an estimator's)."""

    name = "smc"

    def __init__(self, params: ParamTree, kinematics: Kinematics, dt: float, feedback: str = "truth"):
        self.feedback = TORQUE_FEEDBACK[feedback]
        self.measures = frozenset({self.feedback})
        self.designs = load_smc_designs(params)
        self.settings = SmcSettings.from_params(params)
        self.models = {k: ShiftModel.build(kinematics, *k) for k in self.designs}
        self.element_model = ElementModel(params)
        self.turbine_torque = TurbineTorqueEstimator(params)
        self.p_line = line_pressure(params)
        gsec = tcu_section(params).sub("gear_elements")
        self.apply_sets = {g: element_list(gsec, g) for g in ("1", "2", "3", "4")}
        self.dt = dt
        self.pid = PidFamily(params, kinematics, dt)      # the fallback without torques

        self.shift_index = {shift_pair(key): s for s, key in enumerate(SHIFT_KEYS)}
        self.law_notes = ("", f"fallback to pid: {self.feedback} not finite", f"fallback to pid: {self.feedback} missing")
        self.tables = self._tables(kinematics)

    def _tables(self, kin: Kinematics) -> SmcTables:
        """The compiled law's tables (SmcTables) of the six shifts."""
        n = len(SHIFT_KEYS)
        alpha, beta, d_from, d_to = (np.zeros((n, N_ELEMENTS)) for _ in range(4))
        rows = [None] * n
        for (a, b), s in self.shift_index.items():
            d, model = self.designs[(a, b)], self.models[(a, b)]
            on, off = controlled_elements(self.apply_sets, a, b)
            rows[s] = (d.surface_slope, d.reaching_rate, d.delay, d.duration, d.power_off_duration, d.plan_edge,
                       d.fill_time, d.fill_delay, d.handover_progress, model.inertia, model.coupling,
                       EIDX[on] if on else -1, EIDX[off] if off else -1, 1.0 if int(b) > int(a) else 0.0)
            for k, e in enumerate(ELEMENTS):
                alpha[s, k], beta[s, k] = model.alpha[e], model.beta[e]
                d_from[s, k], d_to[s, k] = kin.slip(a, e), kin.slip(b, e)
        slips = [ElementSlip(kin, e) for e in ELEMENTS]
        st = self.settings
        settings = make_records(SMC_SETTINGS_FIELDS, [(st.switching_gain, st.boundary_layer, st.acceleration_filter,
                                                       st.shared.sync_slip, st.shared.sync_progress, self.p_line,
                                                       self.dt)])
        return SmcTables(make_records(SMC_DESIGN_FIELDS, rows), alpha, beta, d_from, d_to,
                         np.array([x.i_a for x in slips], dtype=np.int64),
                         np.array([x.i_b for x in slips], dtype=np.int64), settings, self.element_model.geometry,
                         self.element_model.mu, self.turbine_torque.records, self.pid.tables)

    def compiled_law(self) -> CompiledLaw:
        return CompiledLaw(self.tables, new_smc_state, smc_kernel_start, smc_kernel_pressures)

    def covers(self, from_gear: str, to_gear: str) -> bool:
        return (from_gear, to_gear) in self.designs

    def start(self, from_gear: str, to_gear: str, power_on: bool) -> SmcShiftLaw:
        return SmcShiftLaw(self, from_gear, to_gear, power_on)
