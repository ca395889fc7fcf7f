"""Shift controllers: the PID controllers of Table 6.1 and calibrated open-loop profiles.

PID (seed 6.1, (6.1)): u = K_P e + K_I int e dt + K_D de/dt, one controller per
element Table 6.1 lists for a shift, output = desired pressure of that element
for the fast actuator (6.2), clamped to [0, line pressure] (PID class:
conditional-integration anti-windup, integral kept inside the clamp, filtered
derivative, bumpless reset).

The error: Table 6.1's pair, about a plan, with a consistent sign
-----------------------------------------------------------------
Each controller has a *reference* speed w_ref and a *desired* speed w_des (a
member, a factor times one, or 0). Their difference s = w_des - w_ref (the
seed's e, (6.3)-(6.10)) vanishes in the target gear for every row. Taken
literally the seed's errors cannot work:

* the signs are not consistent: e_12 = w_t - w_C1R2 is positive in 1st (more C2
  pressure while C2 slips: right), but e_23,C3 = w_t - w_S1, e_34 = -w_S1 and
  e_32,B12 = -w_S2 are negative in the source gear and would hold C3, C4, B12 at
  zero for ever;
* released elements (B12 in 2-3, C4 in 4-3, C3 in 3-2, C2 in 2-1) must lose
  pressure as the shift goes on, oncoming ones gain it; with one sign for both,
  one always works against the shift (e_43 = w_t - w_S1 > 0 in 4th would hold C4
  at line pressure: 3rd would never come);
* s -> 0 as a regulator set point asks for the whole speed change at once: the
  controllers saturate at the first sample (50-130 rad/s of slip).

So every controller regulates s about a planned trajectory, with the sign set
by its role:

    s_ref(t) = w_out_f (d_from + (d_to - d_from) p_ref(t - t_cmd))
    o        = sign(d_from - d_to)                 (o s > 0 before the shift)
    e        =  o (s - s_ref)   apply role (oncoming): e > 0 = shift lags = more pressure
    e        = -o (s - s_ref)   release role (off-going): e > 0 = shift runs ahead = hold back

d_g = s / w_out in gear g (gear-set kinematics, d_to = 0 for all rows), p_ref a
half-cosine 0 -> 1 over ``duration`` after ``delay`` (zero slope at both ends,
so the oncoming element arrives at sync without a torque step), w_out_f the
output speed low-passed below the drive-shaft mode. s is evaluated in the
shift's two-degree-of-freedom kinematics (model.ShiftModel: s = a w_t + b w_out)
with w_out_f, which keeps the ~12 Hz shaft ringing out of the loop. An oncoming
element that slips past sync (a flare) gets e = |s|.

The gains: Table 6.1 in SI, times one scale per shift
-----------------------------------------------------
With the table's gains as printed (1 kPa = 1000 Pa) the derivative loop gain
K_D (dT/dP) / I_eff (I_eff: the inertia the element's slip sees at once, from
J M^-1 J^T of the plant's design data) is 375-761, and 3.75e5 for 2-1; a 1 kHz
loop through the 20 ms actuator is stable only below 2 tau / T - 1 = 39, and
the literal gains give a 0 <-> line-pressure limit cycle at ~25 Hz. Each shift
therefore has a ``gain_scale`` that keeps the table's ratios K_P : K_I : K_D and
puts K_D (dT/dP) / I_eff near 2 (3-2's gains are in range already: scale 1;
2-1 is scaled on K_P instead, see hm440.yaml).

Feedforward: what the shift needs, from the turbine torque
----------------------------------------------------------
A loop of ~20 rad/s bandwidth cannot build the 400-500 kPa of a torque phase
within it, so the PID adds to a model feedforward (model.py): the turbine
torque T_t estimated from the converter map and the measured engine and
turbine speeds, and the planned turbine acceleration, give the torque
Q = T_t - J_in dw_t,ref/dt the shifting elements must provide on the turbine
coordinate. The oncoming element takes h Q / a_on (h ramps 0 -> 1 over
``fill_time`` from ``fill_delay`` after the command: the torque phase; in a power-on downshift h grows with the
measured progress from ``handover_progress``, so it is ready at sync); the
off-going one keeps (Q - a_on T_on) / a_off x (1 + m (1 - 2 p_ref)), from
(1 + m) of what holds the source gear to (1 - m) at the plan's end
(``hold_margin``). Torques become pressures through the element's capacity
(4.79) at its slip with the nominal mu (6.11).

Active damping of the drive shaft
---------------------------------
The seed's mu(dw) falls with slip, so a slipping element damps the drive-shaft
mode negatively: in open loop (seed-5.3 too) an oscillation grows through the
inertia phase up to lock-up. The element that slips in the inertia phase gets
-D (w_out - R_FD w_wheel) / b_e of extra torque (the shaft's twist rate, both
speeds measured; b_e its slip's output coefficient), led by (1 + tau s) to undo
the actuator lag, until it synchronises (``shaft_damping``).

After sync the oncoming element's command never falls (``sync_slip``); the
sequencer then ramps it to holding pressure and the off-going one to zero.

Open loop: piecewise-linear pressure profiles per shift, relative to the command
(``tcu.open_loop``), calibrated on the shift-xy scenarios.
"""
from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

from hm440_sim.config import ConfigError, ParamTree
from hm440_sim.friction import ELEMENTS, MEMBERS

from .params import I_ENGINE, I_OUTPUT, I_TURBINE, I_WHEEL, SPEED_INDEX, line_pressure, profile, tcu_section

ROLES = ("apply", "release")
SHIFT_KEYS = ("1-2", "2-3", "3-4", "4-3", "3-2", "2-1")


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


@dataclass(frozen=True)
class OpenLoopProfile:
    """Calibrated pressure profiles of one shift, times relative to the command."""

    from_gear: str
    to_gear: str
    profiles: dict            # element -> (times s, pressures Pa)

    @functools.cached_property
    def end(self) -> float:
        """When the last profile ends (s after the command); read every step."""
        return max(float(t[-1]) for t, _ in self.profiles.values())

    def pressures(self, tau: float) -> dict:
        return {e: float(np.interp(tau, t, v)) for e, (t, v) in self.profiles.items()}


def _shift_pair(key: str) -> tuple[str, str]:
    a, b = key.split("-")
    return a, b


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
        a, b = _shift_pair(key)
        designs[(a, b)] = PidDesign(
            a, b, tuple(chans), gain_scale=s.number("gain_scale", positive=True),
            delay=s.number("delay", minimum=0.0), duration=s.number("duration", minimum=0.0),
            fill_time=s.number("fill_time", minimum=0.0), fill_delay=s.number("fill_delay", minimum=0.0),
            handover_progress=s.number("handover_progress", minimum=0.0, maximum=0.99),
            hold_margin=s.number("hold_margin", minimum=0.0),
            lockup_ramp=s.number("lockup_ramp", minimum=0.0))
    return designs


def load_open_loop(params: ParamTree) -> dict:
    """``tcu.open_loop``: {(from, to): OpenLoopProfile} for the six shifts."""
    sec = tcu_section(params).sub("open_loop")
    p_line = line_pressure(params)
    out = {}
    for key in SHIFT_KEYS:
        s = sec.sub(key)
        profs = {e: profile(s, e, p_line) for e in ELEMENTS if e in s.node}
        if not profs:
            raise ConfigError(s.path, s.prefix, "no profile")
        a, b = _shift_pair(key)
        out[(a, b)] = OpenLoopProfile(a, b, profs)
    return out


class PidShiftController:
    """The Table 6.1 controllers of one shift in progress (see the module docstring)."""

    __slots__ = ("design", "model", "elements", "torque", "channels", "pids", "dt", "errors", "ff",
                 "sync_slip", "synced", "_chan", "_apply", "_release", "_last", "damping", "_damp_k",
                 "_lead", "_dfilt", "_osc_prev", "_osc_rate", "_fd", "damp", "power_on", "_carried")

    def __init__(self, design: PidDesign, kinematics, shift_model, element_model, torque_estimator,
                 p_line: float, dt: float, derivative_filter: float, sync_slip: float = 0.0,
                 damping: float = 0.0, actuator_lag: float = 0.0, damping_filter: float = 0.0,
                 power_on: bool = True):
        self.design, self.model = design, shift_model
        self.elements, self.torque = element_model, torque_estimator
        self.dt = dt
        g = design.gain_scale
        self.pids, self._chan = [], []
        for c in design.channels:
            d_from = kinematics.difference(design.from_gear, c.desired, c.reference, c.desired_factor)
            d_to = kinematics.difference(design.to_gear, c.desired, c.reference, c.desired_factor)
            o = 1.0 if d_from - d_to >= 0.0 else -1.0
            # s = alpha_s w_t + beta_s w_out in the shift's two-degree-of-freedom kinematics
            alpha_s = (d_from - d_to) / (shift_model.r_from - shift_model.r_to)
            beta_s = d_from - alpha_s * shift_model.r_from
            a, b = kinematics.connects[c.element]
            alpha_e = shift_model.alpha[c.element]
            beta_e = kinematics.slip(design.from_gear, c.element) - alpha_e * shift_model.r_from
            self._chan.append((c.element, o if c.role == "apply" else -o, d_from, d_to, alpha_s, beta_s,
                               SPEED_INDEX.get(a, -1), SPEED_INDEX.get(b, -1), alpha_e, beta_e))
            pid = PID(c.kp * g, c.ki * g, c.kd * g, 0.0, p_line, derivative_filter)
            pid.reset(0.0, 0.0)
            self.pids.append(pid)
        self._apply = [k for k, c in enumerate(design.channels) if c.role == "apply"]
        self._release = [k for k, c in enumerate(design.channels) if c.role == "release"]
        self.ff = [0.0] * len(self.pids)
        self._last = [0.0] * len(self.pids)
        self.sync_slip = sync_slip
        self.synced = False
        # active damping of the drive-shaft mode through the element that slips in the
        # inertia phase: the oncoming one in upshifts and power-off shifts, the off-going one
        # in power-on downshifts
        upshift = int(design.to_gear) > int(design.from_gear)
        group = self._apply if (upshift or not power_on) else self._release
        self._damp_k = group[0] if (group and damping > 0.0) else -1
        self.damping, self._lead, self._dfilt = damping, actuator_lag, damping_filter
        self._fd = kinematics.final_drive_ratio
        self._osc_prev = None
        self._osc_rate = 0.0
        self.damp = 0.0
        self.power_on = power_on
        self._carried = 0.0      # what the oncoming element takes, through the actuator's lag

    def update(self, tau: float, speeds, w_out: float, progress: float, out: dict):
        """Write the channels' pressures for time ``tau`` after the command into ``out``.

        ``speeds``: measured, SPEED_NAMES order; ``w_out``: the output speed, low-passed
        below the drive-shaft mode; ``progress``: measured shift progress.
        """
        d = self.design
        m = self.model
        p_ref = progress_plan(tau, d.delay, d.duration)
        x = tau - d.delay
        if d.duration > 0.0 and 0.0 < x < d.duration:
            p_dot = 0.5 * math.pi / d.duration * math.sin(math.pi * x / d.duration)
        else:
            p_dot = 0.0
        # turbine-coordinate torque the shifting elements must provide for the plan
        q = self.torque(speeds[I_ENGINE], speeds[I_TURBINE]) - m.inertia * (m.r_to - m.r_from) * p_dot * w_out
        x_fill = tau - d.fill_delay
        h = (1.0 if x_fill >= 0.0 else 0.0) if d.fill_time <= 0.0 else min(1.0, max(0.0, x_fill / d.fill_time))
        by_progress = d.handover_progress > 0.0 and self.power_on
        if by_progress:
            # power-on downshift: the oncoming element takes over only as sync approaches
            h *= min(1.0, max(0.0, (progress - d.handover_progress) / (1.0 - d.handover_progress)))
        carried = 0.0
        chan = self._chan
        w_t = speeds[I_TURBINE]
        for k in self._apply:
            e, _, _, _, _, _, ia, ib, alpha, beta = chan[k]
            raw = (speeds[ia] if ia >= 0 else 0.0) - (speeds[ib] if ib >= 0 else 0.0)
            if abs(raw) < self.sync_slip and progress > 0.5:
                self.synced = True
            slip = alpha * w_t + beta * w_out     # smooth: output speed low-passed
            t_on = h * q / alpha
            carried += alpha * t_on
            # upshift: the element can only carry torque along its slip; a downshift's oncoming
            # element (handover by progress) is made ready to hold at sync, whatever its slip
            ready = by_progress or t_on * slip >= 0.0
            self.ff[k] = self.elements.pressure_for(e, t_on, slip) if ready else 0.0
        # the off-going element hands over what the oncoming one really has: its feedforward
        # through the actuator's lag (a release ahead of the apply flares the turbine)
        if self._lead > 0.0:
            self._carried += (carried - self._carried) * (self.dt / (self._lead + self.dt))
        else:
            self._carried = carried
        for k in self._release:
            e, _, _, _, _, _, ia, ib, alpha, beta = chan[k]
            slip = alpha * w_t + beta * w_out
            t_off = (q - self._carried) / alpha * (1.0 + d.hold_margin * (1.0 - 2.0 * p_ref))
            # the element only holds in the direction it held in the source gear
            self.ff[k] = self.elements.pressure_for(e, t_off, slip) if t_off * slip >= 0.0 or abs(slip) < 1.0 else 0.0
        if self._damp_k >= 0:
            # twist rate of the drive shaft, seen at the output: w_out - R_FD w_wheel (both measured)
            osc = speeds[I_OUTPUT] - self._fd * speeds[I_WHEEL]
            if self._osc_prev is None:
                self._osc_prev = osc
            raw_rate = (osc - self._osc_prev) / self.dt
            self._osc_prev = osc
            self._osc_rate += (raw_rate - self._osc_rate) * (self.dt / (self._dfilt + self.dt))
            e, _, _, _, _, _, ia, ib, alpha, beta = chan[self._damp_k]
            slip = alpha * w_t + beta * w_out
            if abs(slip) > self.sync_slip and beta != 0.0 and not self.synced:
                # torque change giving a generalized force -D osc on the output coordinate,
                # led by the actuator's lag (1 + tau s) so it arrives in phase
                dt_e = self.damping * (osc + self._lead * self._osc_rate) / beta
                g = self.elements.torque_per_pressure(e, 1.0 if slip > 0.0 else -1.0, slip)
                self.damp = dt_e * (1.0 if slip > 0.0 else -1.0) / g
            else:
                self.damp = 0.0
        for k, pid in enumerate(self.pids):
            e, o, d_from, d_to, alpha_s, beta_s = chan[k][:6]
            s = alpha_s * w_t + beta_s * w_out
            s_ref = w_out * (d_from + (d_to - d_from) * p_ref)
            err = o * (s - s_ref)
            if o * s < 0.0 and o * (d_from - d_to) > 0.0:
                err = -o * s           # oncoming element slipping past sync (flare): hold it
            u = pid.update(err, self.dt, self.ff[k] + (self.damp if k == self._damp_k else 0.0))
            if self.synced and chan[k][1] * (d_from - d_to) > 0.0 and u < self._last[k]:
                u = self._last[k]      # oncoming element has reached sync: never let go before lock-up
            self._last[k] = u
            out[e] = u
        return out
