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
shift in progress goes on under the PID law (``fallback``). After lock-up the TCU takes the
elements to holding / zero over ``lockup_ramp``; a power-on downshift's off-going element
along f = (1 - exp(-sigma x)) / (1 - exp(-sigma lockup_ramp)), sigma = ``release_decay``
(``lockup_fraction``), so the shaft ringing of its release cancels that of lock-up.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from hm440_sim.config import ConfigError, ParamTree
from hm440_sim.friction import ELEMENTS
from hm440_sim.gearset import GEAR_ELEMENTS
from hm440_sim.kinematics import Kinematics, ShiftModel

from ..interface import TORQUE_FEEDBACK, TORQUE_TRUTH, Measurements, ShiftLaw, ShiftLawFamily
from ..model import EIDX, ElementModel, TurbineTorqueEstimator
from ..params import I_ENGINE, I_TURBINE, SHIFT_KEYS, ElementSlip, element_list, line_pressure, shift_pair, \
    tcu_section
from .damping import ShaftDamping, ShiftControlSettings
from .pid import PidFamily, fill_fraction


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


def slip_plan(tau: float, delay: float, duration: float, edge: float) -> tuple[float, float]:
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

    def blend(y):           # progress and rate y s into the blend-in
        return rate * (0.5 * y - edge / (2.0 * math.pi) * math.sin(math.pi * y / edge)), \
            rate * 0.5 * (1.0 - math.cos(math.pi * y / edge))

    if x < edge:
        return blend(x)
    if x > duration - edge:
        p, dp = blend(duration - x)
        return 1.0 - p, dp
    return rate * (x - 0.5 * edge), rate


class _Surface:
    """One element's sliding surface (6.12) on its slip, about the shift's plan."""

    __slots__ = ("element", "alpha", "beta", "d_from", "d_to", "measured_slip", "integral", "r")

    def __init__(self, element: str, kin: Kinematics, model: ShiftModel):
        self.element = element
        self.alpha, self.beta = model.alpha[element], model.beta[element]
        self.d_from, self.d_to = kin.slip(model.from_gear, element), kin.slip(model.to_gear, element)
        self.measured_slip = ElementSlip(kin, element)          # from the speed sensors
        self.integral = 0.0
        self.r = 0.0

    def turbine_acceleration(self, w_t: float, w_out: float, dw_out: float, p_ref: float, dp_ref: float,
                             lam: float, kappa: float, st: SmcSettings, dt: float, blocked: float) -> float:
        """dw_t/dt that makes dr/dt = -kappa r - eta sat(r/phi) (6.21)-(6.24). ``blocked``: the
        sign of a change of the integral that would push the element's pressure further into
        the limit it met at the last step (0: none); such a change is not made (anti-windup)."""
        span = self.d_to - self.d_from
        s = self.alpha * w_t + self.beta * w_out             # the slip below the drive-shaft mode
        s_ref = w_out * (self.d_from + span * p_ref)
        ds_ref = dw_out * (self.d_from + span * p_ref) + w_out * span * dp_ref
        err = s - s_ref
        if not (blocked != 0.0 and err * blocked > 0.0):
            self.integral += err * dt
        self.r = r = err + lam * self.integral
        sat = max(-1.0, min(1.0, r / st.boundary_layer))
        ds_des = ds_ref - lam * err - kappa * r - st.switching_gain * sat
        return (ds_des - self.beta * dw_out) / self.alpha


class SmcShiftLaw(ShiftLaw):
    """The sliding-mode law of one shift in progress (module docstring)."""

    def __init__(self, design: SmcDesign, settings: SmcSettings, kin: Kinematics, model: ShiftModel,
                 elements: ElementModel, turbine_torque: TurbineTorqueEstimator, p_line: float, dt: float,
                 actuator_lag: float, feedback: str, oncoming: str | None, offgoing: str | None, power_on: bool,
                 fallback: ShiftLaw):
        self.design, self.settings, self.model = design, settings, model
        self.elements, self.turbine_torque = elements, turbine_torque
        self.p_line, self.dt, self.feedback = p_line, dt, feedback
        self.fallback = fallback        # the law that finishes the shift without torques (pressures())
        self.shaft = ShaftDamping(settings.shared.shaft_damping, actuator_lag, settings.shared.shaft_damping_filter, dt,
                                  kin.final_drive_ratio)
        self.power_on = power_on
        self.duration = design.duration if power_on else design.power_off_duration
        upshift = int(model.to_gear) > int(model.from_gear)
        self.upshift = upshift
        # the element that carries the ratio through the inertia phase (module docstring)
        ratio_on = upshift or not power_on
        self.ratio = oncoming if (ratio_on and oncoming) else offgoing
        if self.ratio is None:
            self.ratio = oncoming
        self.handover = offgoing if self.ratio == oncoming else oncoming
        self.oncoming, self.offgoing = oncoming, offgoing
        self.controlled = tuple(e for e in (oncoming, offgoing) if e is not None)
        self.lockup_ramp = design.lockup_ramp
        self.surfaces = {e: _Surface(e, kin, model) for e in self.controlled}
        self._others = [(EIDX[e], model.alpha[e]) for e in ELEMENTS
                        if e not in self.controlled and model.alpha[e] != 0.0]
        self._w_out_prev = None
        self._dw_out = 0.0
        self._saturated = {e: 0.0 for e in self.controlled}   # the integral's direction that is blocked (0: none)
        self._last = {e: 0.0 for e in self.controlled}
        self.synced = False
        self._commanded = False
        # when the plan's time starts: at the command, except in a power-off downshift with a
        # controlled off-going element (pressures())
        self._plan_start = None if (not power_on and not upshift and offgoing and self.ratio == oncoming) else 0.0
        self.torque_demand = {e: 0.0 for e in self.controlled}  # N*m, what each element was asked for

    # ------------------------------------------------------------------ pieces
    def _output_acceleration(self, w_out: float) -> float:
        """dw_out/dt of the low-passed output speed, through ``acceleration_filter``."""
        if self._w_out_prev is None:
            self._w_out_prev = w_out
        raw = (w_out - self._w_out_prev) / self.dt
        self._w_out_prev = w_out
        tf = self.settings.acceleration_filter
        self._dw_out += (raw - self._dw_out) * (self.dt / (tf + self.dt))
        return self._dw_out

    def _share(self, tau: float, progress: float) -> float:
        """The handover element's share of its demand: an upshift's off-going element lets
        go over the torque phase; a power-on downshift's oncoming element takes over as
        sync approaches (by measured progress). (A power-off downshift's off-going element
        gets 0 at once: the TCU ramps it out over tcu.release_ramp whatever the law says.)"""
        d = self.design
        if self.handover == self.offgoing:
            return 1.0 - fill_fraction(tau, d.fill_delay, d.fill_time)
        return min(1.0, max(0.0, (progress - d.handover_progress) / (1.0 - d.handover_progress)))

    def _pressure(self, element: str, torque: float, slip: float) -> tuple[float, bool]:
        """(6.26), (6.57)-(6.58): the pressure at which the element carries ``torque`` at its
        slip with the believed mu, clamped to [0, line pressure] -- 0 for a torque against its
        slip (it cannot make one), except for a power-on downshift's oncoming element, made
        ready to hold at sync -- and whether it met a limit (more torque in its own sign
        would only push it further in: to line pressure, or deeper against the slip)."""
        ready = element == self.oncoming and element == self.handover and self.power_on
        if torque * slip < 0.0 and abs(slip) > self.settings.shared.sync_slip and not ready:
            return 0.0, True
        p = self.elements.pressure_for(element, torque, slip)
        return (self.p_line, True) if p >= self.p_line else (p, False)

    # ------------------------------------------------------------------ the law
    def usable(self, torques) -> bool:
        """Element torques the law can act on: six finite values."""
        if torques is None or len(torques) != len(ELEMENTS):
            return False
        return all(math.isfinite(x) for x in torques)

    def pressures(self, tau: float, m: Measurements, w_out: float, progress: float) -> dict:
        torques = m.torque_truth if self.feedback == TORQUE_TRUTH else m.torque_estimate
        if self.note or not self.usable(torques):
            if not self.note:
                # no element torques to act on: the PID law finishes the shift, from where this one left it
                self.note = f"fallback to pid: {self.feedback} {'missing' if torques is None else 'not finite'}"
                if self._commanded:         # else the PID starts the shift as it always does
                    self.fallback.take_over(self._last, self.shaft)
            return self.fallback.pressures(tau, m, w_out, progress)
        d, st, model = self.design, self.settings, self.model
        speeds = m.speeds
        w_t = speeds[I_TURBINE]
        dw_out = self._output_acceleration(w_out)
        if self._plan_start is None:
            # a power-off downshift: the plan waits until the off-going element, ramped out by
            # the TCU, has let go (its slip leaves zero), so no surface error builds against it
            if abs(self.surfaces[self.offgoing].measured_slip(speeds)) > st.shared.sync_slip:
                self._plan_start = tau
        p_ref, dp_ref = slip_plan(tau - (self._plan_start if self._plan_start is not None else tau), d.delay,
                                  self.duration, d.plan_edge * self.duration)
        t_turbine = self.turbine_torque(speeds[I_ENGINE], w_t) - model.coupling * dw_out
        carried = 0.0           # what the uncontrolled elements carry (sprags, drag), alpha-weighted
        for k, alpha in self._others:
            carried += alpha * torques[k]
        demand = {}             # Q_k of each surface
        for e, srf in self.surfaces.items():
            dw_des = srf.turbine_acceleration(w_t, w_out, dw_out, p_ref, dp_ref, d.surface_slope, d.reaching_rate,
                                              st, self.dt, self._saturated[e])
            demand[e] = t_turbine - model.inertia * dw_des
        c, h = self.ratio, self.handover
        q_c = demand[c] - carried
        if h is not None:
            q_c -= model.alpha[h] * torques[EIDX[h]]
            self.torque_demand[h] = self._share(tau, progress) * (demand[h] - carried) / model.alpha[h]
        if c == self.oncoming and self.upshift:
            # an upshift's torque phase: the oncoming element takes up its planned share whatever
            # the others still carry (a holding sprag's reaction would otherwise cancel it); in a
            # downshift it takes only what the torque feedback leaves it
            q_c = self._at_least(q_c, fill_fraction(tau, d.fill_delay, d.fill_time) * demand[c])
        self.torque_demand[c] = q_c / model.alpha[c]
        damping = self.shaft.output_torque(speeds)
        src = self.surfaces[c]
        if src.beta != 0.0 and not self.synced and abs(src.alpha * w_t + src.beta * w_out) > st.shared.sync_slip:
            self.torque_demand[c] += damping / src.beta      # the slipping element damps the shaft (damping.py)
        out = {}
        for e in self.controlled:
            srf = self.surfaces[e]
            slip = srf.alpha * w_t + srf.beta * w_out
            if e == self.oncoming and abs(srf.measured_slip(speeds)) < st.shared.sync_slip and \
                    progress > st.shared.sync_progress:
                self.synced = True
            torque = self.torque_demand[e]
            u, limited = self._pressure(e, torque, slip)
            if self.synced and e == self.oncoming and u < self._last[e]:
                u = self._last[e]        # the oncoming element has reached sync: never let go before lock-up
            # the integral's direction that pushes a limited pressure further in: the demand
            # grows with the integral (dT/de_int = J_in kappa lambda / alpha^2 > 0), so T's sign
            self._saturated[e] = (1.0 if torque >= 0.0 else -1.0) if limited else 0.0
            self._last[e] = u
            out[e] = u
        self._commanded = True
        return out

    def lockup_decay(self, element: str) -> float:
        """sigma = release_decay for the off-going element of a power-on downshift: it lets go at
        a rate decaying as exp(-sigma x), so the drive-shaft ringing its release makes cancels
        what lock-up left (docs/smc.md); else 0 (linear)."""
        sigma = self.design.release_decay
        return sigma if (element == self.offgoing and self.power_on and sigma > 0.0) else 0.0

    @staticmethod
    def _at_least(q: float, floor: float) -> float:
        """q, or ``floor`` where ``floor`` asks more in its own direction (the torque phase's planned take-up)."""
        if floor >= 0.0:
            return max(q, floor)
        return min(q, floor)


class SmcFamily(ShiftLawFamily):
    """The sliding-mode laws of the six shifts on the TCU's believed models, reading
    element torques from ``feedback`` (TORQUE_FEEDBACK: the plant's truth, an oracle, or
    an estimator's)."""

    name = "smc"

    def __init__(self, params: ParamTree, kinematics: Kinematics, dt: float, feedback: str = "truth"):
        self.feedback = TORQUE_FEEDBACK[feedback]
        self.measures = frozenset({self.feedback})
        self.kinematics = kinematics
        self.designs = load_smc_designs(params)
        self.settings = SmcSettings.from_params(params)
        self.models = {k: ShiftModel.build(kinematics, *k) for k in self.designs}
        self.element_model = ElementModel(params)
        self.turbine_torque = TurbineTorqueEstimator(params)
        self.p_line = line_pressure(params)
        self.lag = params.section("hydraulics").number("fast_time_constant", positive=True)
        gsec = tcu_section(params).sub("gear_elements")
        self.apply_sets = {g: element_list(gsec, g) for g in ("1", "2", "3", "4")}
        self.dt = dt
        self.pid = PidFamily(params, kinematics, dt)      # the fallback without torques

    def covers(self, from_gear: str, to_gear: str) -> bool:
        return (from_gear, to_gear) in self.designs

    def start(self, from_gear: str, to_gear: str, power_on: bool) -> SmcShiftLaw:
        key = (from_gear, to_gear)
        on, off = controlled_elements(self.apply_sets, from_gear, to_gear)
        return SmcShiftLaw(self.designs[key], self.settings, self.kinematics, self.models[key], self.element_model,
                           self.turbine_torque, self.p_line, self.dt, self.lag, self.feedback, on, off, power_on,
                           self.pid.start(from_gear, to_gear, power_on))
