"""The transmission control unit: schedule + sequencer + shift controllers, one call per control step.

::

    tcu = TransmissionControlUnit(params, PidFamily(params, 1e-3), commanded_shifts,
                                  initial_gear="1", control_period=1e-3, schedule=False)
    command = tcu.step(Measurements(t, speeds, driver))   # speeds: SPEED_NAMES order, rad/s
    # command: 6 desired pressures, Pa, ELEMENTS order (c1 c2 c3 c4 b12 br)
    tcu.gear, tcu.target_gear, tcu.phase, tcu.events, tcu.shifts

(``hm440_tcu.controllers.make_controller`` builds it by name.) The shift laws
(``family``: open-loop profiles, PID, ...) command a shift's controlled elements
from the command to lock-up; this class does the rest, the same for all.

``step`` is deterministic (same inputs, same outputs), keeps all its state in
the object, uses only what it measures (the speeds, the throttle; the shift
law may declare more) and its own commands (``hm440 bench`` times it). A step
whose inputs are not finite or not 7 speeds (a NaN speed, a dropped sample)
changes nothing and returns the previous command (``bad_inputs`` counts them).

The output (carrier-2/ring-1) and turbine speeds also pass a first-order
low-pass (``tcu.output_speed_filter``) below the ~12 Hz drive-shaft mode: the
filtered output speed gives the vehicle speed for the schedule, both give the
speed ratio for the sequencer's progress, and the PID plans use it.

Commanded shifts (the scenario's ``shifts``) start at their time when the TCU
is in their from-gear and not shifting (else they wait; one that finds another
gear is skipped with an event); with ``schedule`` the schedule shifts
too. Forward shifts go one gear at a time.

What the elements get
---------------------
Outside a shift each element of the current gear's *apply set*
(``tcu.gear_elements``; Table 4.1 plus the sprags that may stay applied
because they free-wheel in that gear: C1 in 2nd, C3 in 4th) is at its holding
pressure (``tcu.holding_pressure``), every other element at 0.

In a shift from gear a to gear b:

* elements in both apply sets hold;
* the shift's controlled elements (the Table 6.1 PIDs, or the open-loop
  profiles) follow their controller until lock-up; then an element of b ramps
  to its holding pressure and an element not in b to zero over ``lockup_ramp``,
  linearly unless the law shapes it (``ShiftLaw.lockup_fraction``);
* other elements of a (C1 in 2-3) are exhausted at the command, other
  elements of b (C1 in 3-2) are applied at lock-up.

Power-on / power-off is decided at the command: power-on when the throttle is
at least ``tcu.power_on_throttle`` and the engine turns at least as fast as the
turbine (the converter drives). Power-off, a released element cannot hold the
shift back (the turbine would fall, not rise), so its command ramps to zero
over ``tcu.release_ramp``; a power-off downshift onto a sprag (4-3, 2-1) then
free-wheels (see sequencer.py).

A commanded shift from N applies the target gear's elements at once (the
chapter-5 "immediate engagement of 1st").
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hm440_sim.config import ConfigError, ParamTree
from hm440_sim.friction import ELEMENTS
from hm440_sim.gearset import GEAR_ELEMENTS
from hm440_sim.kinematics import Kinematics
from hm440_sim.topics import SPEED_NAMES

from .interface import DRIVER, SPEEDS, Controller, Measurements, ShiftLawFamily
from .params import ALL_GEARS, GEARS, I_ENGINE, I_OUTPUT, I_TURBINE, element_list, line_pressure, tcu_section
from .schedule import ScheduleTracker, ShiftSchedule
from .sequencer import (COMPLETE, IDLE, INERTIA, LOCKUP, TORQUE, SequencerSettings,
                        ShiftSequencer)

N_ELEMENTS = len(ELEMENTS)
N_SPEEDS = len(SPEED_NAMES)
EIDX = {e: k for k, e in enumerate(ELEMENTS)}


@dataclass(frozen=True)
class ShiftEvent:
    """A phase change of a shift: ``phase`` is the phase entered at time ``t``."""

    t: float
    from_gear: str
    to_gear: str
    phase: str
    note: str = ""


@dataclass
class ShiftRecord:
    """One shift, from command to completion (times in s; nan while not reached)."""

    from_gear: str
    to_gear: str
    t_command: float
    power_on: bool
    source: str                       # "commanded" | "schedule"
    t_inertia: float = math.nan
    t_lockup: float = math.nan
    t_complete: float = math.nan
    note: str = ""

    def add_note(self, note: str):
        """Append ``note`` to the record's notes ("; "-separated)."""
        self.note = (self.note + "; " + note).strip("; ")

    @property
    def duration(self) -> float:
        """Command to lock-up (oncoming element held), s."""
        return self.t_lockup - self.t_command


class _ActiveShift:
    __slots__ = ("record", "t_cmd", "controlled", "hold", "aux_release", "aux_apply", "release_elems",
                 "law", "lock_values", "t_lock", "power_on", "ramp", "rel_start", "law_note")


class TransmissionControlUnit(Controller):
    """Shift schedule, sequencer and holding pressures of the HM440 around a family of
    shift laws (pure Python, no ROS)."""

    base_measures = frozenset({SPEEDS, DRIVER})      # the schedule and the power-on test need the throttle

    def __init__(self, params: ParamTree, family: ShiftLawFamily, commanded_shifts: list | tuple = (),
                 initial_gear: str = "1", control_period: float = 1.0e-3, schedule: bool = False,
                 kinematics: Kinematics | None = None):
        super().__init__()
        if initial_gear not in ALL_GEARS:
            raise ValueError(f"initial gear must be one of {', '.join(ALL_GEARS)}")
        if not control_period > 0.0:
            raise ValueError("control period must be > 0")
        self.params, self.family = params, family
        self.measures = self.base_measures | family.measures
        self.dt = float(control_period)
        self.kin = kinematics or Kinematics.from_params(params)
        self.p_line = line_pressure(params)
        sec = tcu_section(params)
        hold = sec.sub("holding_pressure")
        self.holding = {e: hold.number(e, minimum=0.0, maximum=self.p_line) for e in ELEMENTS}
        gsec = sec.sub("gear_elements")
        self.gear_elements = {"N": ()}
        for g in ("1", "2", "3", "4", "R"):
            elems = element_list(gsec, g)
            missing = set(GEAR_ELEMENTS[g]) - set(elems)
            if missing:
                raise ConfigError(gsec.path, f"{gsec.prefix}.{g}",
                                  f"must include the gear's elements {', '.join(GEAR_ELEMENTS[g])} (Table 4.1)")
            self.gear_elements[g] = elems
        self.power_on_throttle = sec.number("power_on_throttle", minimum=0.0, maximum=90.0)
        # the engine's rev limit as the TCU believes it, and how close to it a downshift may go
        self.max_turbine_after_downshift = sec.number("downshift_speed_limit", positive=True, maximum=1.0) * \
            params.section("engine").number("rev_limit_start", positive=True)
        self.release_ramp = sec.number("release_ramp", minimum=0.0)
        self.output_filter = sec.number("output_speed_filter", minimum=0.0)
        self.schedule = ShiftSchedule.from_params(params)
        self.tracker = ScheduleTracker(self.schedule) if schedule else None
        self.sequencer = ShiftSequencer(SequencerSettings.from_params(params), self.kin)
        for s in commanded_shifts:
            for g in (s.from_gear, s.to_gear):
                if g not in ALL_GEARS:
                    raise ValueError(f"commanded shift {s}: unknown gear {g!r}")
            if s.from_gear in GEARS and s.to_gear in GEARS and abs(int(s.to_gear) - int(s.from_gear)) != 1:
                raise ValueError(f"commanded shift {s.from_gear}-{s.to_gear}: the TCU shifts one gear "
                                 f"at a time (command each step)")
        self._queue = sorted(commanded_shifts, key=lambda s: s.t)
        self._gear = initial_gear
        self._target = initial_gear
        self._active: _ActiveShift | None = None
        self._cmd = [0.0] * N_ELEMENTS
        self._apply_holding()
        self.bad_inputs = 0
        self.refused_shifts = 0
        self.vehicle_speed = 0.0
        self.output_speed = None         # low-passed output speed, rad/s
        self.turbine_speed = None        # low-passed turbine speed, rad/s

    # ---------------------------------------------------------------- read-only state
    @property
    def gear(self) -> str:
        return self._gear

    @property
    def target_gear(self) -> str:
        return self._target

    @property
    def phase(self) -> str:
        return self.sequencer.phase

    # ---------------------------------------------------------------- helpers
    def _apply_holding(self):
        elems = self.gear_elements[self._gear]
        for k, e in enumerate(ELEMENTS):
            self._cmd[k] = self.holding[e] if e in elems else 0.0

    def _event(self, t: float, phase: str, note: str = ""):
        a = self._active
        self.events.append(ShiftEvent(t, a.record.from_gear, a.record.to_gear, phase, note))

    # ---------------------------------------------------------------- shifts
    def _refused(self, t: float, to_gear: str) -> bool:
        """A downshift that would turn the turbine past the engine's limit is not made (an
        IDLE event says why, once per request)."""
        if to_gear not in GEARS or self._gear not in GEARS or int(to_gear) >= int(self._gear):
            return False
        turbine = self.kin.ratio(to_gear) * self.output_speed
        if turbine <= self.max_turbine_after_downshift:
            return False
        note = (f"refused: in {to_gear} the turbine would turn {turbine:.0f} rad/s, above the "
                f"{self.max_turbine_after_downshift:.0f} rad/s the engine allows")
        last = self.events[-1] if self.events else None
        if last is None or (last.from_gear, last.to_gear) != (self._gear, to_gear) or not last.note.startswith("refused"):
            self.events.append(ShiftEvent(t, self._gear, to_gear, IDLE, note))
        self.refused_shifts += 1
        return True

    def _start(self, t: float, to_gear: str, speeds, throttle: float, source: str):
        a_gear, b_gear = self._gear, to_gear
        power_on = throttle >= self.power_on_throttle and speeds[I_ENGINE] >= speeds[I_TURBINE]
        rec = ShiftRecord(a_gear, b_gear, t, power_on, source)
        self.shifts.append(rec)
        if self.tracker is not None:
            self.tracker.reset()
        act = _ActiveShift()
        act.record = rec
        act.t_cmd = t
        self._active = act
        self._target = b_gear
        if a_gear not in GEARS or b_gear not in GEARS or not self.family.covers(a_gear, b_gear):
            # garage shift (N -> 1 etc.): the target gear's elements at once
            self.events.append(ShiftEvent(t, a_gear, b_gear, COMPLETE, "engage"))
            rec.t_inertia = rec.t_lockup = rec.t_complete = t
            self._gear = b_gear
            self._active = None
            self._apply_holding()
            return
        src, dst = self.gear_elements[a_gear], self.gear_elements[b_gear]
        act.power_on = power_on
        act.law = law = self.family.start(a_gear, b_gear, power_on)
        act.law_note = law.note
        act.controlled = tuple(law.controlled)
        act.ramp = ramp = law.lockup_ramp      # inf: the law commands through lock-up
        act.hold = tuple(e for e in src if e in dst and e not in act.controlled)
        act.aux_release = tuple(e for e in src if e not in dst and e not in act.controlled)
        act.aux_apply = tuple(e for e in dst if e not in src and e not in act.controlled)
        act.release_elems = tuple(e for e in act.controlled if e not in dst)
        act.lock_values = {}
        act.t_lock = math.nan
        act.rel_start = {e: self._cmd[EIDX[e]] for e in act.release_elems}
        oncoming = [e for e in GEAR_ELEMENTS[b_gear] if e not in GEAR_ELEMENTS[a_gear]][0]
        downshift = int(b_gear) < int(a_gear)
        freewheel = (not power_on) and downshift and self.kin.is_sprag(oncoming)
        self.sequencer.begin(t, a_gear, b_gear, oncoming, freewheel, ramp)
        self._event(t, TORQUE, ("power-on" if power_on else "power-off") + (", free-wheel" if freewheel else ""))
        for e in act.aux_release:
            self._cmd[EIDX[e]] = 0.0
        for e in ELEMENTS:
            if e not in src and e not in dst:
                self._cmd[EIDX[e]] = 0.0

    def _finish(self, t: float, note: str):
        act = self._active
        act.record.t_complete = t
        if note:
            act.record.add_note(note)
        self._gear = act.record.to_gear
        self._active = None
        self.sequencer.finish()
        self._apply_holding()
        if self.tracker is not None:
            self.tracker.reset()

    def _shift_commands(self, t: float, m: Measurements):
        act = self._active
        seq = self.sequencer
        tau = t - act.t_cmd
        phase = seq.phase
        cmd = self._cmd
        law = act.law
        if phase in (TORQUE, INERTIA):
            out = law.pressures(tau, m, self.output_speed, seq.progress)
            if law.note != act.law_note:         # the law changed itself (a fallback): say so
                act.law_note = law.note
                rec = act.record
                rec.add_note(law.note)
                self._event(t, phase, law.note)
                self.warnings.append(f"{rec.from_gear}-{rec.to_gear} shift at t = {t:.3f} s: {law.note}")
            if not act.power_on:
                # power-off: released elements ramp to zero, nothing to hold back
                for e in act.release_elems:
                    p0 = act.rel_start[e]
                    out[e] = p0 * max(0.0, 1.0 - tau / self.release_ramp) if self.release_ramp > 0 else 0.0
            for e, p in out.items():
                cmd[EIDX[e]] = p
        elif phase == LOCKUP:
            if not act.lock_values:
                act.lock_values = {e: cmd[EIDX[e]] for e in act.controlled}
                act.t_lock = t
            if math.isinf(act.ramp):
                for e, p in law.pressures(tau, m, self.output_speed, seq.progress).items():
                    cmd[EIDX[e]] = p
            else:
                for e, p0 in act.lock_values.items():
                    # oncoming up to holding, off-going down to zero, both over the ramp (the
                    # law's shape: linear unless it says otherwise)
                    target = 0.0 if e in act.release_elems else self.holding[e]
                    cmd[EIDX[e]] = p0 + (target - p0) * law.lockup_fraction(e, t - act.t_lock)
            for e in act.aux_apply:
                cmd[EIDX[e]] = self.holding[e]
        for e in act.hold:
            cmd[EIDX[e]] = self.holding[e]

    def _update_shift(self, t: float, m: Measurements):
        act = self._active
        speeds = m.speeds
        seq = self.sequencer
        released = all(self._cmd[EIDX[e]] <= 0.0 for e in act.release_elems)
        if seq.update(t, speeds, self.turbine_speed, self.output_speed, released):
            self._event(t, seq.phase, seq.note)
            rec = act.record
            if seq.phase == INERTIA:
                rec.t_inertia = t
            elif seq.phase == LOCKUP:
                rec.t_lockup = t
                if math.isnan(rec.t_inertia):
                    rec.t_inertia = t
            if seq.note:
                rec.add_note(f"{seq.phase}: {seq.note}")
        end = act.law.end
        if end is not None and seq.phase in (TORQUE, INERTIA, LOCKUP):
            # a law with an end (a profile): complete when it has ended and the oncoming element holds
            tau = t - act.t_cmd
            if tau >= end and (seq.phase == LOCKUP or tau >= end + seq.settings.inertia_timeout):
                seq.complete(t, "" if seq.phase == LOCKUP else "timeout")
                self._event(t, COMPLETE, seq.note)
        if seq.phase == COMPLETE:
            if seq.note == "free-wheel":
                if math.isnan(act.record.t_lockup):
                    act.record.t_lockup = t
            self._finish(t, seq.note)
            return
        self._shift_commands(t, m)

    # ---------------------------------------------------------------- the control step
    def step(self, m: Measurements) -> np.ndarray:
        """Pressure commands (Pa, ELEMENTS order) for the state ``m`` measures."""
        try:
            sp = [float(x) for x in m.speeds]
            t = float(m.t)
            throttle = float(m.driver[0])
        except (TypeError, ValueError, IndexError):
            self.bad_inputs += 1
            return np.array(self._cmd)
        if len(sp) != N_SPEEDS or not all(map(math.isfinite, sp)) or not math.isfinite(throttle) \
                or not math.isfinite(t):
            self.bad_inputs += 1
            return np.array(self._cmd)
        kin = self.kin
        w_out = sp[I_OUTPUT]
        if self.output_speed is None or self.output_filter <= 0.0:
            self.output_speed, self.turbine_speed = w_out, sp[I_TURBINE]
        else:
            a = self.dt / (self.output_filter + self.dt)
            self.output_speed += (w_out - self.output_speed) * a
            self.turbine_speed += (sp[I_TURBINE] - self.turbine_speed) * a
        self.vehicle_speed = self.output_speed / kin.final_drive_ratio * kin.wheel_radius
        if self._active is None:
            queue = self._queue
            while queue and t >= queue[0].t - 1e-12:
                s = queue.pop(0)
                if s.from_gear == self._gear and s.to_gear != self._gear:
                    if not self._refused(t, s.to_gear):
                        self._start(t, s.to_gear, sp, throttle, "commanded")
                    break
                self.events.append(ShiftEvent(t, s.from_gear, s.to_gear, IDLE,
                                              f"skipped: in gear {self._gear}"))
            if self._active is None and self.tracker is not None and self._gear in GEARS:
                want = self.tracker.update(t, self._gear, throttle, self.vehicle_speed)
                if want is not None:
                    if self._refused(t, want):
                        self.tracker.reset()
                    else:
                        self._start(t, want, sp, throttle, "schedule")
        if self._active is not None:
            # the law reads plain floats, as checked above
            self._update_shift(t, Measurements(t, sp, m.driver, m.torque_estimate, m.torque_truth))
        return np.array(self._cmd)
