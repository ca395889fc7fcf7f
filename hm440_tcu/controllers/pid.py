"""``pid``: the PID controllers of Table 6.1 (seed 6.1, (6.1)), one per element a shift
lists, each on a planned speed trajectory, over a model feed-forward, with active
damping of the drive shaft. Design and reasons: docs/model.md ("The PID shift law in detail").

u = clamp(ff + K_P e + K_I int e dt + K_D de/dt, 0, line pressure) per element, the
desired pressure for the fast actuator (6.2); the plan's clock waits while an applied
element lags it (plan_rate), so a clutch short of capacity is never asked to catch up.
The arithmetic is compiled (numba) on the family's packed tables and each law's state
arrays, so the TCU's Python step and the compiled loop (hm440.fast_loop, through the
family's CompiledLaw kernels) run the same code.
"""
from __future__ import annotations

import math
from collections import namedtuple
from dataclasses import dataclass

import numpy as np

from hm440_sim.config import ConfigError, ParamTree
from hm440_sim.converter import converter_torques
from hm440_sim.friction import ELEMENTS, MEMBERS
from hm440_sim.jit import njit
from hm440_sim.kinematics import Kinematics, ShiftModel

from ..interface import CompiledLaw, Measurements, ShiftLaw, ShiftLawFamily
from ..layout import N_ELEMENTS
from ..model import EIDX, ElementModel, TurbineTorqueEstimator, element_pressure_for, element_torque_per_pressure
from ..params import I_ENGINE, I_TURBINE, SHIFT_KEYS, ElementSlip, element_slip, line_pressure, shift_pair, \
    tcu_section
from .damping import SHAFT_STATE_SIZE, ShaftDamping, ShiftControlSettings, shaft_damping_torque

ROLES = ("apply", "release")


# one PID's row: gains and limits, then its state
PR_KP, PR_KI, PR_KD, PR_LO, PR_HI, PR_TF, PR_INTEGRAL, PR_PREV, PR_D, PR_OUTPUT = range(10)
PR_SIZE = 10


class PID:
    """Discrete PID with output clamping and conditional-integration anti-windup.

    u = clamp(ff + kp e + I + kd d, lo, hi), I += ki e dt unless the output is
    clamped and e would drive it further; I itself stays within [lo, hi];
    d is de/dt through a first-order low-pass of time constant ``derivative_filter``
    (0: the raw backward difference). :meth:`reset` makes the next output equal
    ``output`` for an error ``error`` (bumpless start). Gains and state live in
    ``row`` (PR_*), what the compiled law steps (pid_update).
    """

    __slots__ = ("row",)

    def __init__(self, kp: float, ki: float, kd: float, lo: float, hi: float, derivative_filter: float = 0.0):
        if hi < lo:
            raise ValueError("PID output limits: hi < lo")
        self.row = np.zeros(PR_SIZE)
        pid_configure(self.row, float(kp), float(ki), float(kd), float(lo), float(hi), float(derivative_filter))

    integral = property(lambda self: float(self.row[PR_INTEGRAL]))
    output = property(lambda self: float(self.row[PR_OUTPUT]))

    def reset(self, output: float = 0.0, error: float = 0.0):
        pid_reset(self.row, float(output), float(error))

    def update(self, error: float, dt: float, feedforward: float = 0.0) -> float:
        return pid_update(self.row, float(error), float(dt), float(feedforward))


@njit
def pid_configure(row, kp, ki, kd, lo, hi, derivative_filter):
    row[PR_KP], row[PR_KI], row[PR_KD] = kp, ki, kd
    row[PR_LO], row[PR_HI], row[PR_TF] = lo, hi, derivative_filter
    pid_reset(row, 0.0, 0.0)


@njit
def pid_reset(row, output, error):
    """PID.reset: the next output is ``output`` (clamped) for the error ``error``."""
    lo, hi = row[PR_LO], row[PR_HI]
    out = min(max(output, lo), hi)
    row[PR_INTEGRAL] = min(max(out - row[PR_KP] * error, lo), hi)
    row[PR_PREV] = error
    row[PR_D] = 0.0
    row[PR_OUTPUT] = out


@njit
def pid_update(row, error, dt, feedforward):
    """PID.update: the clamped output for ``error`` over ``dt``, with conditional integration."""
    raw = (error - row[PR_PREV]) / dt
    row[PR_PREV] = error
    tf = row[PR_TF]
    if tf > 0.0:
        row[PR_D] += (raw - row[PR_D]) * (dt / (tf + dt))
    else:
        row[PR_D] = raw
    lo, hi = row[PR_LO], row[PR_HI]
    base = feedforward + row[PR_KP] * error + row[PR_KD] * row[PR_D]
    step = row[PR_KI] * error * dt
    trial = base + row[PR_INTEGRAL] + step
    if not ((trial > hi and step > 0.0) or (trial < lo and step < 0.0)):
        row[PR_INTEGRAL] = min(max(row[PR_INTEGRAL] + step, lo), hi)
    u = min(max(base + row[PR_INTEGRAL], lo), hi)
    row[PR_OUTPUT] = u
    return u


@njit
def progress_plan(tau, delay, duration):
    """Planned shift progress p_ref in [0, 1]: 0 until ``delay``, half-cosine over ``duration``."""
    x = tau - delay
    if x <= 0.0:
        return 0.0 if duration > 0.0 else 1.0
    if x >= duration:
        return 1.0
    return 0.5 - 0.5 * math.cos(math.pi * x / duration)


@njit
def plan_rate(lag, slow_error, hold_error):
    """How fast the progress plan's clock runs, in [0, 1], for an applied element ``lag`` rad/s
    behind the plan: 1 up to ``slow_error``, falling linearly to 0 at ``hold_error`` (0: always 1).
    A plan that waits keeps its smooth end (zero slip rate at sync) instead of asking a late
    element to catch up."""
    if hold_error <= 0.0 or lag <= slow_error:
        return 1.0
    return max(0.0, 1.0 - (lag - slow_error) / (hold_error - slow_error))


@njit
def fill_fraction(tau, fill_delay, fill_time):
    """How much of its torque the oncoming element has taken up in the torque phase, in [0, 1]:
    0 until ``fill_delay``, then linear over ``fill_time`` (0: at once)."""
    x = tau - fill_delay
    return (1.0 if x >= 0.0 else 0.0) if fill_time <= 0.0 else min(1.0, max(0.0, x / fill_time))


@dataclass(frozen=True)
class ChannelSpec:
    """One PID of Table 6.1: element, reference/desired speeds, role, the seed's gains in SI."""

    element: str
    role: str                 # apply | release
    reference: str            # member (MEMBERS)
    desired: str              # member, or "case" for 0
    desired_factor: float
    kp: float                 # Pa/(rad/s), Table 6.1 in SI
    ki: float                 # Pa/rad
    kd: float                 # Pa/(rad/s^2)


@dataclass(frozen=True)
class PidDesign:
    """The PID controllers of one shift, their gain scale, progress plan and feedforward."""

    from_gear: str
    to_gear: str
    channels: tuple
    gain_scale: float         # K_D's scale (the derivative loop's stability), and K_P's and K_I's with their authorities
    proportional_authority: float   # K_P's further factor (1: Table 6.1's ratio to K_D)
    integral_authority: float       # K_I's further factor (1: Table 6.1's ratio to K_D)
    plan_slow_error: float    # rad/s, an apply element's lag behind the plan where the plan starts to wait
    plan_hold_error: float    # rad/s, ... where it stops (0: the plan runs by time alone)
    delay: float              # s, plan start after the command
    duration: float           # s, plan length
    fill_time: float          # s, oncoming feedforward ramps in over this time (torque phase)
    fill_delay: float         # s, ... starting this long after the command (off-going let down first)
    handover_progress: float  # oncoming feedforward grows with measured progress from here to 1 (0: off)
    hold_margin: float        # released element's feedforward x (1 + margin (1 - p_ref))
    lockup_ramp: float        # s, oncoming element to holding pressure after lock-up


def load_pid_designs(params: ParamTree) -> dict:
    """``tcu.pid``: {(from, to): PidDesign} for the six shifts."""
    sec = tcu_section(params).sub("pid")
    designs = {}
    for key in SHIFT_KEYS:
        s = sec.sub(key)
        chans = []
        for e in ELEMENTS:
            if e not in s.node:
                continue
            c = s.sub(e)
            desired = c.choice("desired", MEMBERS)
            reference = c.choice("reference", MEMBERS)
            if desired == reference:
                raise ConfigError(c.path, c.prefix, "desired and reference speeds are the same member")
            chans.append(ChannelSpec(
                element=e, role=c.choice("role", ROLES), reference=reference, desired=desired,
                desired_factor=c.number("desired_factor"),
                kp=c.number("kp", minimum=0.0), ki=c.number("ki", minimum=0.0), kd=c.number("kd", minimum=0.0)))
        if not chans:
            raise ConfigError(s.path, s.prefix, "no controller (expected one sub-section per element)")
        if 0.0 < s.number("plan_hold_error") <= s.number("plan_slow_error"):
            raise ConfigError(s.path, s.prefix + ".plan_hold_error", "must exceed plan_slow_error (or be 0: no wait)")
        a, b = shift_pair(key)
        designs[(a, b)] = PidDesign(
            a, b, tuple(chans), gain_scale=s.number("gain_scale", positive=True),
            proportional_authority=s.number("proportional_authority", minimum=0.0),
            integral_authority=s.number("integral_authority", minimum=0.0),
            plan_slow_error=s.number("plan_slow_error", minimum=0.0),
            plan_hold_error=s.number("plan_hold_error", minimum=0.0),
            delay=s.number("delay", minimum=0.0), duration=s.number("duration", minimum=0.0),
            fill_time=s.number("fill_time", minimum=0.0), fill_delay=s.number("fill_delay", minimum=0.0),
            handover_progress=s.number("handover_progress", minimum=0.0, maximum=0.99),
            hold_margin=s.number("hold_margin", minimum=0.0),
            lockup_ramp=s.number("lockup_ramp", minimum=0.0))
    return designs


@dataclass(frozen=True)
class PidSettings:
    """``tcu.pid`` settings shared by every shift, with tcu.shift_control's (units and reasons in hm440.yaml)."""

    derivative_filter: float        # s
    sync_slip: float                # rad/s
    shaft_damping: float            # N*m*s/rad
    shaft_damping_filter: float     # s
    actuator_lag: float             # s, the fast actuator's tau (6.2), from hydraulics

    sync_progress: float            # 1
    takeover_bleed: float           # s

    @classmethod
    def from_params(cls, params: ParamTree) -> "PidSettings":
        shared = ShiftControlSettings.from_params(params)
        sec = tcu_section(params).sub("pid")
        return cls(sec.number("derivative_filter", minimum=0.0), shared.sync_slip,
                   shared.shaft_damping, shared.shaft_damping_filter,
                   params.section("hydraulics").number("fast_time_constant", positive=True), shared.sync_progress,
                   sec.number("takeover_bleed", minimum=0.0))


# the compiled law's tables, one row per shift (SHIFT_KEYS order) ...
(D_DELAY, D_DURATION, D_FILL_TIME, D_FILL_DELAY, D_HANDOVER_PROGRESS, D_HOLD_MARGIN, D_LOCKUP_RAMP, D_INERTIA,
 D_R_FROM, D_R_TO, D_CHANNELS, D_GAIN_SCALE, D_UPSHIFT, D_FIRST_APPLY, D_FIRST_RELEASE, D_KP_AUTHORITY,
 D_KI_AUTHORITY, D_PLAN_SLOW, D_PLAN_HOLD) = range(19)
D_SIZE = 19
# ... and per channel: element index, apply (1) or release (0), error sign, the error's and the
# slip's kinematics (s = alpha_s w_t + beta_s w_out; slip = alpha w_t + beta w_out), the
# measured slip's speed indices, the seed's gains
(C_ELEMENT, C_APPLY, C_SIGN, C_D_FROM, C_D_TO, C_ALPHA_S, C_BETA_S, C_ALPHA, C_BETA, C_SLIP_A, C_SLIP_B, C_KP, C_KI,
 C_KD) = range(14)
C_SIZE = 14
# settings shared by the shifts
(S_DERIVATIVE_FILTER, S_SYNC_SLIP, S_SHAFT_DAMPING, S_ACTUATOR_LAG, S_SYNC_PROGRESS, S_P_LINE, S_DT,
 S_TAKEOVER_BLEED) = range(8)
S_SIZE = 8
# a law's state besides its PIDs: per channel feed-forward and last output, the pressures a
# take-over starts from (per element), the sync latch, the damping pressure, the carried torque,
# how far the plan's clock has fallen behind the command's (it waits for a lagging element) and
# its rate now; per channel, the offset a released element taken over starts from (it bleeds off)
L_FF, L_LAST, L_TAKE_OVER_P, L_OFFSET = 0, N_ELEMENTS, 2 * N_ELEMENTS, 3 * N_ELEMENTS
(L_SYNCED, L_DAMP, L_CARRIED, L_TAKE_OVER, L_DAMP_K, L_POWER_ON, L_SHIFT, L_PLAN_LAG,
 L_PLAN_RATE) = range(4 * N_ELEMENTS, 4 * N_ELEMENTS + 9)
L_SIZE = 4 * N_ELEMENTS + 9


# the compiled law's records (interface.CompiledLaw): the family's tables, one shift's state
PidTables = namedtuple("PidTables", "design channels settings geometry mu converter shaft_settings")
PidState = namedtuple("PidState", "pids law shaft")


class PidShiftLaw(ShiftLaw):
    """The Table 6.1 controllers of one shift in progress (docs/model.md): the compiled
    pid_law_pressures on this law's state (``pids``, ``state``) and its family's tables."""

    def __init__(self, family: "PidFamily", from_gear: str, to_gear: str, power_on: bool = True):
        self.family = family
        self.design = family.designs[(from_gear, to_gear)]
        self.controlled = tuple(c.element for c in self.design.channels)
        self.lockup_ramp = self.design.lockup_ramp
        self.power_on = power_on
        self.state = new_pid_state()
        pid_kernel_start(family.tables, self.state, family.shift_index[(from_gear, to_gear)], power_on)
        self._out = np.zeros(N_ELEMENTS)

    @property
    def synced(self) -> bool:
        return bool(self.state.law[L_SYNCED])

    def pressures(self, tau: float, m: Measurements, w_out: float, progress: float) -> dict:
        """The channels' pressures ``tau`` s after the command: feed-forward, shaft damping,
        then each PID about the plan, with the sync latch."""
        pid_law_pressures(self.family.tables, self.state, float(tau), np.asarray(m.speeds, dtype=float),
                          float(w_out), float(progress), self._out)
        return {e: float(self._out[EIDX[e]]) for e in self.controlled}


@njit
def pid_law_take_over(law, current):
    """Start a law in the middle of its shift from the pressures ``current`` (ELEMENTS order)
    another law left (a fallback), bumplessly: at its next step the carried-torque filter
    starts at its input and each applied element's PID integral is set so that its output is
    the current pressure (within the integral's limits; a released element starts from its
    feed-forward, as at a normal start). The other law's shaft damping state carries over
    (the caller passes it to pid_law_pressures)."""
    law[L_TAKE_OVER] = 1.0
    for k in range(N_ELEMENTS):
        law[L_TAKE_OVER_P + k] = current[k]


@njit
def pid_law_start(design, channels, settings, shift, power_on, pids, law):
    """A new shift's law state: each channel's PID at rest on its scaled gains, the shaft
    damping on the element that slips in the inertia phase (the oncoming one in upshifts and
    power-off shifts, the off-going one in power-on downshifts)."""
    law[:] = 0.0
    d = design[shift]
    g = d[D_GAIN_SCALE]
    for k in range(int(d[D_CHANNELS])):
        c = channels[shift, k]
        pid_configure(pids[k], c[C_KP] * g * d[D_KP_AUTHORITY], c[C_KI] * g * d[D_KI_AUTHORITY], c[C_KD] * g, 0.0,
                      settings[S_P_LINE], settings[S_DERIVATIVE_FILTER])
    law[L_SHIFT] = shift
    law[L_PLAN_RATE] = 1.0
    law[L_POWER_ON] = 1.0 if power_on else 0.0
    first = d[D_FIRST_APPLY] if (d[D_UPSHIFT] != 0.0 or not power_on) else d[D_FIRST_RELEASE]
    law[L_DAMP_K] = first if (first >= 0.0 and settings[S_SHAFT_DAMPING] > 0.0) else -1.0


@njit
def _channel_error(c, w_t, w_out, p_ref):
    """A channel's error about the plan, > 0 asking more pressure."""
    o, d_from, d_to = c[C_SIGN], c[C_D_FROM], c[C_D_TO]
    s = c[C_ALPHA_S] * w_t + c[C_BETA_S] * w_out
    s_ref = w_out * (d_from + (d_to - d_from) * p_ref)
    if o * s < 0.0 and o * (d_from - d_to) > 0.0:
        return -o * s              # oncoming element slipping past sync (flare): hold it
    return o * (s - s_ref)


@njit
def pid_law_pressures(tables, state, tau, speeds, w_out, progress, out):
    """Each channel's pressure ``tau`` s after the command into ``out`` (element order; the
    others NaN): Q = T_t - J_in dw_t,ref/dt for the planned turbine acceleration
    (kinematics.ShiftModel); the feed-forward (the oncoming element takes h Q / alpha as h
    ramps in, by progress in a power-on downshift; the off-going one keeps what the oncoming
    one carries through the actuator's lag); the shaft damping (damping.py) on the
    slipping element until sync; each PID on its error about the plan, over its
    feed-forward; the sync latch (an oncoming element at sync never loses pressure).
    (tables: PidTables, state: PidState.)"""
    design, channels, settings, geometry, mu = tables.design, tables.channels, tables.settings, tables.geometry, tables.mu
    pids, law = state.pids, state.law
    shift = int(law[L_SHIFT])
    d = design[shift]
    n = int(d[D_CHANNELS])
    dt = settings[S_DT]
    sync_slip = settings[S_SYNC_SLIP]
    power_on = law[L_POWER_ON] != 0.0
    w_t = speeds[I_TURBINE]
    out[:] = math.nan
    tau_plan = tau - law[L_PLAN_LAG]          # the plan's clock: behind tau by what it has waited
    p_ref = progress_plan(tau_plan, d[D_DELAY], d[D_DURATION])
    # the required torque, for the plan's progress rate now
    x = tau_plan - d[D_DELAY]
    duration = d[D_DURATION]
    if duration > 0.0 and 0.0 < x < duration:
        p_dot = 0.5 * math.pi / duration * math.sin(math.pi * x / duration) * law[L_PLAN_RATE]
    else:
        p_dot = 0.0
    t_turbine = converter_torques(tables.converter[0], speeds[I_ENGINE], w_t)[1]
    q = t_turbine - d[D_INERTIA] * (d[D_R_TO] - d[D_R_FROM]) * p_dot * w_out
    # the feed-forward
    h = fill_fraction(tau, d[D_FILL_DELAY], d[D_FILL_TIME])
    handover = d[D_HANDOVER_PROGRESS]
    by_progress = handover > 0.0 and power_on
    if by_progress:
        h *= min(1.0, max(0.0, (progress - handover) / (1.0 - handover)))
    carried = 0.0
    for k in range(n):
        c = channels[shift, k]
        if c[C_APPLY] == 0.0:
            continue
        if abs(element_slip(speeds, int(c[C_SLIP_A]), int(c[C_SLIP_B]))) < sync_slip and \
                progress > settings[S_SYNC_PROGRESS]:
            law[L_SYNCED] = 1.0
        slip = c[C_ALPHA] * w_t + c[C_BETA] * w_out
        t_on = h * q / c[C_ALPHA]
        carried += c[C_ALPHA] * t_on
        # upshift: the element can only carry torque along its slip; a downshift's oncoming
        # element (handover by progress) is made ready to hold at sync, whatever its slip
        ready = by_progress or t_on * slip >= 0.0
        law[L_FF + k] = element_pressure_for(geometry, mu, int(c[C_ELEMENT]), t_on, slip) if ready else 0.0
    # the off-going element hands over what the oncoming one really has: its feed-forward
    # through the actuator's lag (a release ahead of the apply flares the turbine); a law
    # taking over mid-shift starts the filter at its input
    lead = settings[S_ACTUATOR_LAG]
    if law[L_TAKE_OVER] != 0.0:
        law[L_CARRIED] = carried
    elif lead > 0.0:
        law[L_CARRIED] += (carried - law[L_CARRIED]) * (dt / (lead + dt))
    else:
        law[L_CARRIED] = carried
    for k in range(n):
        c = channels[shift, k]
        if c[C_APPLY] != 0.0:
            continue
        slip = c[C_ALPHA] * w_t + c[C_BETA] * w_out
        t_off = (q - law[L_CARRIED]) / c[C_ALPHA] * (1.0 + d[D_HOLD_MARGIN] * (1.0 - 2.0 * p_ref))
        # the element only holds in the direction it held in the source gear
        law[L_FF + k] = element_pressure_for(geometry, mu, int(c[C_ELEMENT]), t_off, slip) \
            if t_off * slip >= 0.0 or abs(slip) < 1.0 else 0.0
    # the shaft damping: extra pressure on the slipping element, 0 once it has synchronised
    damp_k = int(law[L_DAMP_K])
    if damp_k >= 0:
        damping = shaft_damping_torque(tables.shaft_settings, state.shaft, speeds)
        c = channels[shift, damp_k]
        slip = c[C_ALPHA] * w_t + c[C_BETA] * w_out
        law[L_DAMP] = 0.0
        if abs(slip) > sync_slip and c[C_BETA] != 0.0 and law[L_SYNCED] == 0.0:
            dt_e = damping / c[C_BETA]
            g = element_torque_per_pressure(geometry, mu, int(c[C_ELEMENT]), 1.0 if slip > 0.0 else -1.0, slip)
            law[L_DAMP] = dt_e * (1.0 if slip > 0.0 else -1.0) / g
    damp = law[L_DAMP]
    if law[L_TAKE_OVER] != 0.0:
        # take_over's reset, with this step's feed-forward and damping known
        law[L_TAKE_OVER] = 0.0
        for k in range(n):
            c = channels[shift, k]
            p = law[L_TAKE_OVER_P + int(c[C_ELEMENT])]
            err = _channel_error(c, w_t, w_out, p_ref)
            if c[C_APPLY] == 0.0:
                # a released element goes to its feed-forward (what the oncoming one does not yet
                # carry) as at a normal start, from the pressure it had: the offset bleeds off over
                # takeover_bleed (an integral holding the pressure would tie the shift up)
                pid_reset(pids[k], 0.0, err)
                law[L_OFFSET + k] = p - law[L_FF + k] - (damp if k == damp_k else 0.0) \
                    if settings[S_TAKEOVER_BLEED] > 0.0 else 0.0
            else:
                pid_reset(pids[k], p - law[L_FF + k] - (damp if k == damp_k else 0.0), err)
            law[L_LAST + k] = p
    # the feedback
    lag = 0.0
    bleed = settings[S_TAKEOVER_BLEED]
    for k in range(n):
        c = channels[shift, k]
        err = _channel_error(c, w_t, w_out, p_ref)
        if c[C_APPLY] != 0.0:
            lag = max(lag, err)
        offset = law[L_OFFSET + k]
        if offset != 0.0:                # only set with a bleed time (take-over)
            law[L_OFFSET + k] = offset * (bleed / (bleed + dt))
        u = pid_update(pids[k], err, dt, law[L_FF + k] + offset + (damp if k == damp_k else 0.0))
        if law[L_SYNCED] != 0.0 and c[C_SIGN] * (c[C_D_FROM] - c[C_D_TO]) > 0.0 and u < law[L_LAST + k]:
            u = law[L_LAST + k]      # oncoming element has reached sync: never let go before lock-up
        law[L_LAST + k] = u
        out[int(c[C_ELEMENT])] = u
    # the plan waits for an applied element that lags it (too little capacity: low friction)
    law[L_PLAN_RATE] = plan_rate(lag, d[D_PLAN_SLOW], d[D_PLAN_HOLD])
    law[L_PLAN_LAG] += dt * (1.0 - law[L_PLAN_RATE])


@njit
def pid_kernel_start(tables, state, shift, power_on):
    """CompiledLaw.start: pid_law_start, and the shaft damping at rest."""
    pid_law_start(tables.design, tables.channels, tables.settings, shift, power_on, state.pids, state.law)
    state.shaft[:] = 0.0


@njit
def pid_kernel_pressures(tables, state, tau, speeds, torques, w_out, progress, out):
    """CompiledLaw.pressures: pid_law_pressures (no torques read, no note)."""
    pid_law_pressures(tables, state, tau, speeds, w_out, progress, out)
    return 0


def new_pid_state() -> PidState:
    """A law's PIDs (PR_* rows), its state (L_*) and its shaft damping's, at rest."""
    return PidState(np.zeros((N_ELEMENTS, PR_SIZE)), np.zeros(L_SIZE), np.zeros(SHAFT_STATE_SIZE))


class PidFamily(ShiftLawFamily):
    """The Table 6.1 PID laws of the six shifts, on the TCU's believed models; their
    tables (``design_table``, ``channel_table``, ``settings_row``) are what the compiled
    law reads."""

    name = "pid"

    def __init__(self, params: ParamTree, kinematics: Kinematics, dt: float):
        self.kinematics = kinematics
        self.designs = load_pid_designs(params)
        self.settings = PidSettings.from_params(params)
        self.models = {k: ShiftModel.build(self.kinematics, *k) for k in self.designs}
        self.element_model = ElementModel(params)
        self.torque_estimator = TurbineTorqueEstimator(params)
        self.p_line = line_pressure(params)
        self.dt = dt
        self.shift_index = {shift_pair(key): s for s, key in enumerate(SHIFT_KEYS)}
        self.design_table = np.zeros((len(SHIFT_KEYS), D_SIZE))
        self.channel_table = np.zeros((len(SHIFT_KEYS), N_ELEMENTS, C_SIZE))
        for pair, design in self.designs.items():
            self._pack(self.shift_index[pair], design, self.models[pair])
        st = self.settings
        self.settings_row = np.array([st.derivative_filter, st.sync_slip, st.shaft_damping, st.actuator_lag,
                                      st.sync_progress, self.p_line, dt, st.takeover_bleed])
        self._shaft_filter = ShiftControlSettings.from_params(params).shaft_damping_filter
        self.tables = PidTables(self.design_table, self.channel_table, self.settings_row, self.element_model.geometry,
                                self.element_model.mu, self.torque_estimator.records,
                                self.new_shaft_damping().settings)

    def _pack(self, s: int, design: PidDesign, model: ShiftModel):
        kin = self.kinematics
        roles = [c.role for c in design.channels]
        self.design_table[s] = (design.delay, design.duration, design.fill_time, design.fill_delay,
                                design.handover_progress, design.hold_margin, design.lockup_ramp, model.inertia,
                                model.r_from, model.r_to, len(design.channels), design.gain_scale,
                                1.0 if int(design.to_gear) > int(design.from_gear) else 0.0,
                                roles.index("apply") if "apply" in roles else -1,
                                roles.index("release") if "release" in roles else -1,
                                design.proportional_authority, design.integral_authority,
                                design.plan_slow_error, design.plan_hold_error)
        for k, c in enumerate(design.channels):
            d_from = kin.difference(design.from_gear, c.desired, c.reference, c.desired_factor)
            d_to = kin.difference(design.to_gear, c.desired, c.reference, c.desired_factor)
            o = 1.0 if d_from - d_to >= 0.0 else -1.0
            alpha_s = (d_from - d_to) / (model.r_from - model.r_to)
            measured = ElementSlip(kin, c.element)
            self.channel_table[s, k] = (EIDX[c.element], 1.0 if c.role == "apply" else 0.0,
                                        o if c.role == "apply" else -o, d_from, d_to, alpha_s,
                                        d_from - alpha_s * model.r_from, model.alpha[c.element],
                                        model.beta[c.element], measured.i_a, measured.i_b, c.kp, c.ki, c.kd)

    def new_shaft_damping(self) -> ShaftDamping:
        st = self.settings
        return ShaftDamping(st.shaft_damping, st.actuator_lag, self._shaft_filter, self.dt,
                            self.kinematics.final_drive_ratio)

    def covers(self, from_gear: str, to_gear: str) -> bool:
        return (from_gear, to_gear) in self.designs

    def start(self, from_gear: str, to_gear: str, power_on: bool) -> PidShiftLaw:
        return PidShiftLaw(self, from_gear, to_gear, power_on)

    def compiled_law(self) -> CompiledLaw:
        return CompiledLaw(self.tables, new_pid_state, pid_kernel_start, pid_kernel_pressures)
