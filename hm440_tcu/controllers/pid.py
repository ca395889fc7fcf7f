"""``pid``: the PID controllers of Table 6.1 (seed 6.1, (6.1)), one per element a shift
lists, each on a planned speed trajectory, over a model feed-forward, with active
damping of the drive shaft. Design and reasons: docs/model.md ("The PID shift law in detail").

u = clamp(ff + K_P e + K_I int e dt + K_D de/dt, 0, line pressure) per element, the
desired pressure for the fast actuator (6.2).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from hm440_sim.config import ConfigError, ParamTree
from hm440_sim.friction import ELEMENTS, MEMBERS
from hm440_sim.kinematics import Kinematics, ShiftModel

from ..model import ElementModel, TurbineTorqueEstimator
from ..params import I_ENGINE, I_TURBINE, SHIFT_KEYS, ElementSlip, line_pressure, shift_pair, \
    tcu_section
from ..interface import Measurements, ShiftLaw, ShiftLawFamily
from .damping import ShaftDamping, ShiftControlSettings

ROLES = ("apply", "release")


class PID:
    """Discrete PID with output clamping and conditional-integration anti-windup.

    u = clamp(ff + kp e + I + kd d, lo, hi), I += ki e dt unless the output is
    clamped and e would drive it further; I itself stays within [lo, hi];
    d is de/dt through a first-order low-pass of time constant ``derivative_filter``
    (0: the raw backward difference). :meth:`reset` makes the next output equal
    ``output`` for an error ``error`` (bumpless start).
    """

    __slots__ = ("kp", "ki", "kd", "lo", "hi", "tf", "integral", "_prev", "_d", "output")

    def __init__(self, kp: float, ki: float, kd: float, lo: float, hi: float, derivative_filter: float = 0.0):
        if hi < lo:
            raise ValueError("PID output limits: hi < lo")
        self.kp, self.ki, self.kd = float(kp), float(ki), float(kd)
        self.lo, self.hi, self.tf = float(lo), float(hi), float(derivative_filter)
        self.reset()

    def reset(self, output: float = 0.0, error: float = 0.0):
        out = min(max(output, self.lo), self.hi)
        self.integral = min(max(out - self.kp * error, self.lo), self.hi)
        self._prev = error
        self._d = 0.0
        self.output = out

    def update(self, error: float, dt: float, feedforward: float = 0.0) -> float:
        raw = (error - self._prev) / dt
        self._prev = error
        if self.tf > 0.0:
            self._d += (raw - self._d) * (dt / (self.tf + dt))
        else:
            self._d = raw
        base = feedforward + self.kp * error + self.kd * self._d
        step = self.ki * error * dt
        trial = base + self.integral + step
        if not ((trial > self.hi and step > 0.0) or (trial < self.lo and step < 0.0)):
            self.integral = min(max(self.integral + step, self.lo), self.hi)
        u = min(max(base + self.integral, self.lo), self.hi)
        self.output = u
        return u


def progress_plan(tau: float, delay: float, duration: float) -> float:
    """Planned shift progress p_ref in [0, 1]: 0 until ``delay``, half-cosine over ``duration``."""
    x = tau - delay
    if x <= 0.0:
        return 0.0 if duration > 0.0 else 1.0
    if x >= duration:
        return 1.0
    return 0.5 - 0.5 * math.cos(math.pi * x / duration)


def fill_fraction(tau: float, fill_delay: float, fill_time: float) -> float:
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
    gain_scale: float         # applied to every gain of the shift (keeps Table 6.1's ratios)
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
        a, b = shift_pair(key)
        designs[(a, b)] = PidDesign(
            a, b, tuple(chans), gain_scale=s.number("gain_scale", positive=True),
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

    @classmethod
    def from_params(cls, params: ParamTree) -> "PidSettings":
        shared = ShiftControlSettings.from_params(params)
        return cls(tcu_section(params).sub("pid").number("derivative_filter", minimum=0.0), shared.sync_slip,
                   shared.shaft_damping, shared.shaft_damping_filter,
                   params.section("hydraulics").number("fast_time_constant", positive=True), shared.sync_progress)


class _Channel:
    """One controlled element: its error's kinematics and its slip's, in the shift's
    two-degree-of-freedom model (s = alpha w_t + beta w_out)."""

    __slots__ = ("element", "sign", "d_from", "d_to", "alpha_s", "beta_s", "measured_slip", "alpha", "beta")

    def __init__(self, c: ChannelSpec, design: PidDesign, kin: Kinematics, model: ShiftModel):
        self.element = c.element
        d_from = kin.difference(design.from_gear, c.desired, c.reference, c.desired_factor)
        d_to = kin.difference(design.to_gear, c.desired, c.reference, c.desired_factor)
        o = 1.0 if d_from - d_to >= 0.0 else -1.0
        self.sign = o if c.role == "apply" else -o          # e > 0 = more pressure
        self.d_from, self.d_to = d_from, d_to
        self.alpha_s = (d_from - d_to) / (model.r_from - model.r_to)
        self.beta_s = d_from - self.alpha_s * model.r_from
        self.measured_slip = ElementSlip(kin, c.element)       # from the speed sensors
        self.alpha, self.beta = model.alpha[c.element], model.beta[c.element]

    def smooth_slip(self, w_t: float, w_out: float) -> float:
        """The element's slip from the turbine speed and the low-passed output speed."""
        return self.alpha * w_t + self.beta * w_out


class PidShiftLaw(ShiftLaw):
    """The Table 6.1 controllers of one shift in progress (docs/model.md)."""

    def __init__(self, design: PidDesign, kinematics: Kinematics, shift_model: ShiftModel,
                 element_model: ElementModel, torque_estimator: TurbineTorqueEstimator, p_line: float, dt: float,
                 settings: PidSettings, power_on: bool = True):
        self.design, self.model = design, shift_model
        self.elements, self.torque = element_model, torque_estimator
        self.dt = dt
        self.controlled = tuple(c.element for c in design.channels)
        self.lockup_ramp = design.lockup_ramp
        g = design.gain_scale
        self.channels = [_Channel(c, design, kinematics, shift_model) for c in design.channels]
        self.pids = []
        for c in design.channels:
            pid = PID(c.kp * g, c.ki * g, c.kd * g, 0.0, p_line, settings.derivative_filter)
            pid.reset(0.0, 0.0)
            self.pids.append(pid)
        self._apply = [k for k, c in enumerate(design.channels) if c.role == "apply"]
        self._release = [k for k, c in enumerate(design.channels) if c.role == "release"]
        self.ff = [0.0] * len(self.pids)
        self._last = [0.0] * len(self.pids)
        self.sync_slip, self.sync_progress = settings.sync_slip, settings.sync_progress
        self.synced = False
        # active damping of the drive-shaft mode through the element that slips in the
        # inertia phase: the oncoming one in upshifts and power-off shifts, the off-going one
        # in power-on downshifts
        upshift = int(design.to_gear) > int(design.from_gear)
        group = self._apply if (upshift or not power_on) else self._release
        self._damp_k = group[0] if (group and settings.shaft_damping > 0.0) else -1
        self._lead = settings.actuator_lag
        self.shaft = ShaftDamping(settings.shaft_damping, settings.actuator_lag, settings.shaft_damping_filter, dt,
                                  kinematics.final_drive_ratio)
        self.damp = 0.0
        self.power_on = power_on
        self._carried = 0.0      # what the oncoming element takes, through the actuator's lag
        self._take_over = None   # pressures to start from at the next step (take_over)

    def pressures(self, tau: float, m: Measurements, w_out: float, progress: float) -> dict:
        """The channels' pressures ``tau`` s after the command: feed-forward, shaft damping,
        then each PID about the plan, with the sync latch."""
        speeds = m.speeds
        p_ref = progress_plan(tau, self.design.delay, self.design.duration)
        q = self.required_torque(tau, speeds, w_out)
        self.feedforward(tau, speeds, w_out, progress, p_ref, q)
        self.damp = self.shaft_damping(speeds, w_out) if self._damp_k >= 0 else self.damp
        if self._take_over is not None:
            self._start_from(self._take_over, speeds[I_TURBINE], w_out, p_ref)
        return self.feedback(speeds, w_out, p_ref)

    def _start_from(self, current: dict, w_t: float, w_out: float, p_ref: float):
        """take_over's reset, with this step's feed-forward and damping known."""
        self._take_over = None
        for k, pid in enumerate(self.pids):
            ch = self.channels[k]
            p = current.get(ch.element, 0.0)
            err = self._error(ch, w_t, w_out, p_ref)
            if k in self._release:
                # a released element follows its feed-forward (what the oncoming one does not yet
                # carry) as at a normal start; an integral holding its pressure would tie the shift up
                pid.reset(0.0, err)
            else:
                pid.reset(p - self.ff[k] - (self.damp if k == self._damp_k else 0.0), err)
            self._last[k] = p

    def required_torque(self, tau: float, speeds, w_out: float) -> float:
        """Q = T_t - J_in dw_t,ref/dt: the turbine-coordinate torque the shifting elements
        must provide for the planned turbine acceleration (kinematics.ShiftModel)."""
        d, m = self.design, self.model
        x = tau - d.delay
        if d.duration > 0.0 and 0.0 < x < d.duration:
            p_dot = 0.5 * math.pi / d.duration * math.sin(math.pi * x / d.duration)
        else:
            p_dot = 0.0
        return self.torque(speeds[I_ENGINE], speeds[I_TURBINE]) - m.inertia * (m.r_to - m.r_from) * p_dot * w_out

    def feedforward(self, tau: float, speeds, w_out: float, progress: float, p_ref: float, q: float):
        """Each channel's feed-forward pressure (self.ff): the oncoming element takes h Q /
        alpha as h ramps in (torque phase; by progress in a power-on downshift), the
        off-going one keeps what the oncoming one does not yet carry."""
        d = self.design
        h = fill_fraction(tau, d.fill_delay, d.fill_time)
        by_progress = d.handover_progress > 0.0 and self.power_on
        if by_progress:
            # power-on downshift: the oncoming element takes over only as sync approaches
            h *= min(1.0, max(0.0, (progress - d.handover_progress) / (1.0 - d.handover_progress)))
        carried = 0.0
        w_t = speeds[I_TURBINE]
        for k in self._apply:
            ch = self.channels[k]
            if abs(ch.measured_slip(speeds)) < self.sync_slip and progress > self.sync_progress:
                self.synced = True
            slip = ch.smooth_slip(w_t, w_out)
            t_on = h * q / ch.alpha
            carried += ch.alpha * t_on
            # upshift: the element can only carry torque along its slip; a downshift's oncoming
            # element (handover by progress) is made ready to hold at sync, whatever its slip
            ready = by_progress or t_on * slip >= 0.0
            self.ff[k] = self.elements.pressure_for(ch.element, t_on, slip) if ready else 0.0
        # the off-going element hands over what the oncoming one really has: its feedforward
        # through the actuator's lag (a release ahead of the apply flares the turbine); a law
        # taking over mid-shift starts the filter at its input
        if self._take_over is not None:
            self._carried = carried
        elif self._lead > 0.0:
            self._carried += (carried - self._carried) * (self.dt / (self._lead + self.dt))
        else:
            self._carried = carried
        for k in self._release:
            ch = self.channels[k]
            slip = ch.smooth_slip(w_t, w_out)
            t_off = (q - self._carried) / ch.alpha * (1.0 + d.hold_margin * (1.0 - 2.0 * p_ref))
            # the element only holds in the direction it held in the source gear
            self.ff[k] = self.elements.pressure_for(ch.element, t_off, slip) \
                if t_off * slip >= 0.0 or abs(slip) < 1.0 else 0.0

    def shaft_damping(self, speeds, w_out: float) -> float:
        """Extra pressure on the slipping element for the shaft damping (damping.py); 0
        once the element has synchronised."""
        damping = self.shaft.output_torque(speeds)
        ch = self.channels[self._damp_k]
        slip = ch.smooth_slip(speeds[I_TURBINE], w_out)
        if abs(slip) > self.sync_slip and ch.beta != 0.0 and not self.synced:
            dt_e = damping / ch.beta
            g = self.elements.torque_per_pressure(ch.element, 1.0 if slip > 0.0 else -1.0, slip)
            return dt_e * (1.0 if slip > 0.0 else -1.0) / g
        return 0.0

    @staticmethod
    def _error(ch: _Channel, w_t: float, w_out: float, p_ref: float) -> float:
        """A channel's error about the plan, > 0 asking more pressure."""
        o, d_from, d_to = ch.sign, ch.d_from, ch.d_to
        s = ch.alpha_s * w_t + ch.beta_s * w_out
        s_ref = w_out * (d_from + (d_to - d_from) * p_ref)
        if o * s < 0.0 and o * (d_from - d_to) > 0.0:
            return -o * s              # oncoming element slipping past sync (flare): hold it
        return o * (s - s_ref)

    def take_over(self, current: dict, shaft: ShaftDamping | None = None):
        """Start this law in the middle of its shift from the pressures ``current`` another law
        left (a fallback), bumplessly: at its next step the carried-torque filter starts at
        its input and each applied element's PID integral is set so that its output is the
        current pressure (within the integral's limits; a released element starts from its
        feed-forward, as at a normal start); ``shaft``, the other law's shaft damping, carries
        its state over."""
        self._take_over = dict(current)
        if shaft is not None:
            self.shaft = shaft

    def feedback(self, speeds, w_out: float, p_ref: float) -> dict:
        """Each PID on its error about the plan, over its feed-forward; the sync latch: an
        oncoming element that has reached sync never loses pressure before lock-up."""
        out = {}
        w_t = speeds[I_TURBINE]
        for k, pid in enumerate(self.pids):
            ch = self.channels[k]
            o, d_from, d_to = ch.sign, ch.d_from, ch.d_to
            err = self._error(ch, w_t, w_out, p_ref)
            u = pid.update(err, self.dt, self.ff[k] + (self.damp if k == self._damp_k else 0.0))
            if self.synced and o * (d_from - d_to) > 0.0 and u < self._last[k]:
                u = self._last[k]      # oncoming element has reached sync: never let go before lock-up
            self._last[k] = u
            out[ch.element] = u
        return out


class PidFamily(ShiftLawFamily):
    """The Table 6.1 PID laws of the six shifts, on the TCU's believed models."""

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

    def covers(self, from_gear: str, to_gear: str) -> bool:
        return (from_gear, to_gear) in self.designs

    def start(self, from_gear: str, to_gear: str, power_on: bool) -> PidShiftLaw:
        key = (from_gear, to_gear)
        return PidShiftLaw(self.designs[key], self.kinematics, self.models[key], self.element_model,
                           self.torque_estimator, self.p_line, self.dt, self.settings, power_on)
