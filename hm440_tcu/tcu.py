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

The step's logic is compiled (numba) on the flat arrays of layout.py: ``step``
validates the inputs, calls those functions around the shift law's ``pressures`` and
turns their event log into ShiftEvent and ShiftRecord objects; hm440.fast_loop runs the
same functions with the plant inside one compiled loop.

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
from collections import namedtuple
from dataclasses import dataclass

import numpy as np

from hm440_sim.config import ConfigError, ParamTree
from hm440_sim.friction import ELEMENTS
from hm440_sim.gearset import GEAR_ELEMENTS
from hm440_sim.jit import njit
from hm440_sim.kinematics import Kinematics
from hm440_sim.topics import SPEED_NAMES

from .interface import DRIVER, SPEEDS, Measurements, ShiftingController, ShiftLaw, ShiftLawFamily, ramp_fraction
from .model import EIDX
from .layout import (EV_FROM, EV_KIND, EV_NOTE, EV_PHASE, EV_T, EV_TO, EV_VALUE, EV_WIDTH, EVENT_CAPACITY,
                     FIRST_FORWARD, GEAR_INDEX, K_ENGAGE, K_EVENT, K_FINISH, K_LAW_NOTE, K_PHASE, K_RECORD, LAST_FORWARD,
                     N_ELEMENTS, N_GEARS, NOTE_ENGAGE, NOTE_FREEWHEEL, NOTE_NONE, NOTE_POWER_OFF, NOTE_POWER_OFF_FREEWHEEL,
                     NOTE_POWER_ON, NOTE_REFUSED, NOTE_SKIPPED, NOTE_TEXT, NOTE_TIMEOUT, SOURCE_COMMANDED,
                     SOURCE_SCHEDULE, SOURCES, TI_ACTIVE, TI_AUX_APPLY, TI_AUX_RELEASE, TI_CONTROLLED,
                     TI_FILTERED, TI_FROM_GEAR, TI_GEAR, TI_HOLD, TI_LAW_NOTE, TI_LOCK_SET, TI_LOST_EVENTS, TI_N_EVENTS,
                     TI_PHASE, TI_POWER_ON, TI_QUEUE_NEXT, TI_REFUSED, TI_REFUSED_FROM, TI_REFUSED_TO,
                     TI_RELEASE_ELEMS, TI_SEQ_NOTE, TI_SIZE, TI_TARGET, TP_DT, TP_FINAL_DRIVE_RATIO, TP_HOLDING,
                     TP_INERTIA_TIMEOUT, TP_MAX_TURBINE_AFTER_DOWNSHIFT, TP_OUTPUT_FILTER, TP_P_LINE,
                     TP_POWER_ON_THROTTLE, TP_RATIO, TP_RELEASE_RAMP, TP_SIZE, TP_WHEEL_RADIUS, TQ_APPLY,
                     TQ_ONCOMING, TQ_ROWS, TQ_SLIP_A, TQ_SLIP_B, TQ_SPRAG, TS_CMD, TS_LAW_END, TS_LOCK_DECAY,
                     TS_LOCK_VALUES, TS_LOCKUP_RAMP, TS_OUTPUT_SPEED, TS_PROGRESS, TS_REL_START, TS_SIZE,
                     TS_T_CMD, TS_T_LOCK, TS_TURBINE_SPEED, TS_VEHICLE_SPEED)
from .params import ALL_GEARS, GEARS, I_ENGINE, I_OUTPUT, I_TURBINE, ElementSlip, element_list, line_pressure, \
    tcu_section
from .schedule import ScheduleTracker, ShiftSchedule
from .sequencer import (INERTIA, LOCKUP, PH_COMPLETE, PH_IDLE, PH_INERTIA, PH_LOCKUP, PH_TORQUE,
                        PHASES, SequencerSettings, sequencer_begin, sequencer_enter, sequencer_update)

N_SPEEDS = len(SPEED_NAMES)
# what tcu_update leaves to its caller
STEP_FINISHED, STEP_RAMP, STEP_LAW = -1, 0, 1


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


@dataclass
class TcuArrays:
    """The compiled step's settings, tables, state, event log and commanded shifts (layout.py;
    ``queue``: one row (t, from gear, to gear) per commanded shift, in time order)."""

    tp: np.ndarray
    tq: np.ndarray
    ts: np.ndarray
    ti: np.ndarray
    ev: np.ndarray
    queue: np.ndarray


class TransmissionControlUnit(ShiftingController):
    """Shift schedule, sequencer and holding pressures of the HM440 around a family of
    shift laws (no ROS; the step's logic compiled on ``arrays``)."""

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
        self.kin = kin = kinematics or Kinematics.from_params(params)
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
        for s in commanded_shifts:
            for g in (s.from_gear, s.to_gear):
                if g not in ALL_GEARS:
                    raise ValueError(f"commanded shift {s}: unknown gear {g!r}")
            if s.from_gear in GEARS and s.to_gear in GEARS and abs(int(s.to_gear) - int(s.from_gear)) != 1:
                raise ValueError(f"commanded shift {s.from_gear}-{s.to_gear}: the TCU shifts one gear "
                                 f"at a time (command each step)")
        queue = sorted(commanded_shifts, key=lambda s: s.t)
        self.arrays = TcuArrays(self._settings(SequencerSettings.from_params(params)), self._tables(kin),
                                np.zeros(TS_SIZE), np.zeros(TI_SIZE, dtype=np.int64),
                                np.zeros((EVENT_CAPACITY, EV_WIDTH)),
                                np.array([(s.t, GEAR_INDEX[s.from_gear], GEAR_INDEX[s.to_gear]) for s in queue],
                                         dtype=float).reshape(len(queue), 3))
        a = self.arrays
        a.ti[TI_GEAR] = a.ti[TI_TARGET] = GEAR_INDEX[initial_gear]
        a.ti[TI_REFUSED_FROM] = a.ti[TI_REFUSED_TO] = -1
        tcu_apply_holding(a.tp, a.tq, a.ts, a.ti)
        self._law = None
        # what the laws say of themselves, by the code the event log keeps (the family's first)
        self.law_notes = list(family.law_notes)
        self._speeds = np.zeros(N_SPEEDS)
        self._law_out = np.zeros(N_ELEMENTS)
        self.bad_inputs = 0

    def _settings(self, sequencer: SequencerSettings) -> np.ndarray:
        tp = np.zeros(TP_SIZE)
        kin = self.kin
        tp[TP_DT], tp[TP_P_LINE], tp[TP_POWER_ON_THROTTLE] = self.dt, self.p_line, self.power_on_throttle
        tp[TP_MAX_TURBINE_AFTER_DOWNSHIFT], tp[TP_RELEASE_RAMP] = self.max_turbine_after_downshift, self.release_ramp
        tp[TP_OUTPUT_FILTER], tp[TP_FINAL_DRIVE_RATIO], tp[TP_WHEEL_RADIUS] = \
            self.output_filter, kin.final_drive_ratio, kin.wheel_radius
        sequencer.fill(tp)
        tp[TP_HOLDING:TP_HOLDING + N_ELEMENTS] = [self.holding[e] for e in ELEMENTS]
        tp[TP_RATIO:TP_RATIO + N_GEARS] = [kin.ratio(g) if g in GEARS else math.nan for g in ALL_GEARS]
        return tp

    def _tables(self, kin: Kinematics) -> np.ndarray:
        tq = np.zeros((TQ_ROWS, N_ELEMENTS), dtype=np.int64)
        for g in ALL_GEARS:
            tq[TQ_APPLY + GEAR_INDEX[g]] = [1 if e in self.gear_elements[g] else 0 for e in ELEMENTS]
            for b in ALL_GEARS:
                oncoming = [e for e in GEAR_ELEMENTS.get(b, ()) if e not in GEAR_ELEMENTS.get(g, ())]
                tq[TQ_ONCOMING + GEAR_INDEX[g], GEAR_INDEX[b]] = EIDX[oncoming[0]] if oncoming else -1
        for e in ELEMENTS:
            slip = ElementSlip(kin, e)
            tq[TQ_SPRAG, EIDX[e]] = 1 if kin.is_sprag(e) else 0
            tq[TQ_SLIP_A, EIDX[e]], tq[TQ_SLIP_B, EIDX[e]] = slip.i_a, slip.i_b
        return tq

    # ---------------------------------------------------------------- read-only state
    @property
    def gear(self) -> str:
        return ALL_GEARS[self.arrays.ti[TI_GEAR]]

    @property
    def target_gear(self) -> str:
        return ALL_GEARS[self.arrays.ti[TI_TARGET]]

    @property
    def phase(self) -> str:
        return PHASES[self.arrays.ti[TI_PHASE]]

    @property
    def refused_shifts(self) -> int:
        return int(self.arrays.ti[TI_REFUSED])

    @property
    def vehicle_speed(self) -> float:
        return float(self.arrays.ts[TS_VEHICLE_SPEED])

    @property
    def output_speed(self) -> float | None:
        """The low-passed output speed, rad/s (None before the first step)."""
        return float(self.arrays.ts[TS_OUTPUT_SPEED]) if self.arrays.ti[TI_FILTERED] else None

    @property
    def turbine_speed(self) -> float | None:
        """The low-passed turbine speed, rad/s (None before the first step)."""
        return float(self.arrays.ts[TS_TURBINE_SPEED]) if self.arrays.ti[TI_FILTERED] else None

    @property
    def command(self) -> np.ndarray:
        """The present command, Pa (ELEMENTS order)."""
        return self.arrays.ts[TS_CMD:TS_CMD + N_ELEMENTS].copy()

    # ---------------------------------------------------------------- the event log
    def drain(self):
        """The compiled step's event log into ``events`` and ``shifts`` (and empty it)."""
        a = self.arrays
        for row in a.ev[:a.ti[TI_N_EVENTS]]:
            kind, t = int(row[EV_KIND]), float(row[EV_T])
            a_gear, b_gear = ALL_GEARS[int(row[EV_FROM])], ALL_GEARS[int(row[EV_TO])]
            phase, note = PHASES[int(row[EV_PHASE])], int(row[EV_NOTE])
            if kind == K_RECORD:
                self.shifts.append(ShiftRecord(a_gear, b_gear, t, bool(note), SOURCES[int(row[EV_VALUE])]))
                continue
            rec = self.shifts[-1] if self.shifts else None
            if kind == K_LAW_NOTE:
                text = self.law_notes[note]
                rec.add_note(text)
                self.events.append(ShiftEvent(t, rec.from_gear, rec.to_gear, phase, text))
                self.warnings.append(f"{rec.from_gear}-{rec.to_gear} shift at t = {t:.3f} s: {text}")
                continue
            text = self._note_text(note, float(row[EV_VALUE]), b_gear)
            if kind in (K_EVENT, K_PHASE):
                self.events.append(ShiftEvent(t, a_gear, b_gear, phase, text))
            if kind == K_PHASE:
                if phase == INERTIA:
                    rec.t_inertia = t
                elif phase == LOCKUP:
                    rec.t_lockup = t
                    if math.isnan(rec.t_inertia):
                        rec.t_inertia = t
                if text:
                    rec.add_note(f"{phase}: {text}")
            elif kind == K_FINISH:
                if note == NOTE_FREEWHEEL and math.isnan(rec.t_lockup):
                    rec.t_lockup = t
                rec.t_complete = t
                if text:
                    rec.add_note(text)
            elif kind == K_ENGAGE:
                rec.t_inertia = rec.t_lockup = rec.t_complete = t
        a.ti[TI_N_EVENTS] = 0
        if a.ti[TI_LOST_EVENTS]:            # never expected: the log is emptied before it fills
            self.warnings.append(f"{int(a.ti[TI_LOST_EVENTS])} shift event(s) lost: the TCU's event log was full")
            a.ti[TI_LOST_EVENTS] = 0

    def _note_text(self, note: int, value: float, to_gear: str) -> str:
        if note == NOTE_REFUSED:
            return (f"refused: in {to_gear} the turbine would turn {value:.0f} rad/s, above the "
                    f"{self.max_turbine_after_downshift:.0f} rad/s the engine allows")
        if note == NOTE_SKIPPED:
            return f"skipped: in gear {ALL_GEARS[int(value)]}"
        return NOTE_TEXT[note]

    # ---------------------------------------------------------------- shifts
    def _start(self, t: float, to_gear: int, speeds: np.ndarray, throttle: float, source: int):
        a = self.arrays
        power_on = bool(tcu_power_on(a.tp, speeds, throttle))
        if self.tracker is not None:
            self.tracker.reset()
        a_gear, b_gear = self.gear, ALL_GEARS[to_gear]
        self._law = law = None
        if a_gear in GEARS and b_gear in GEARS and self.family.covers(a_gear, b_gear):
            self._law = law = self.family.start(a_gear, b_gear, power_on)
        tcu_start(a.tp, a.tq, a.ts, a.ti, a.ev, t, to_gear, power_on, source, shift_start(law))
        if law is not None:
            a.ti[TI_LAW_NOTE] = self._law_note_code(law.note)

    def _law_note_code(self, note: str) -> int:
        """The event log's code of a law's note (law_notes: the family's, then any other a law made)."""
        if note not in self.law_notes:
            self.law_notes.append(note)
        return self.law_notes.index(note)

    def _update_shift(self, t: float, m: Measurements, speeds: np.ndarray):
        a = self.arrays
        todo = tcu_update(a.tp, a.tq, a.ts, a.ti, a.ev, t, speeds)
        if todo == STEP_FINISHED:
            self._law = None
            if self.tracker is not None:
                self.tracker.reset()
            return
        out = self._law_out
        out[:] = math.nan
        if todo == STEP_LAW:
            law = self._law
            tau = t - float(a.ts[TS_T_CMD])
            pressures = law.pressures(tau, m, float(a.ts[TS_OUTPUT_SPEED]), float(a.ts[TS_PROGRESS]))
            tcu_law_note(a.ti, a.ev, t, self._law_note_code(law.note))
            for e, p in pressures.items():
                out[EIDX[e]] = p
        tcu_commands(a.tp, a.ts, a.ti, t, out)

    # ---------------------------------------------------------------- the control step
    def step(self, m: Measurements) -> np.ndarray:
        """Pressure commands (Pa, ELEMENTS order) for the state ``m`` measures."""
        try:
            sp = [float(x) for x in m.speeds]
            t = float(m.t)
            throttle = float(m.driver[0])
        except (TypeError, ValueError, IndexError):
            self.bad_inputs += 1
            return self.command
        if len(sp) != N_SPEEDS or not all(map(math.isfinite, sp)) or not math.isfinite(throttle) \
                or not math.isfinite(t):
            self.bad_inputs += 1
            return self.command
        a = self.arrays
        speeds = self._speeds
        speeds[:] = sp
        tcu_filter(a.tp, a.ts, a.ti, speeds)
        if not a.ti[TI_ACTIVE]:
            want = tcu_queue(a.tp, a.ts, a.ti, a.ev, a.queue, t)
            if want >= 0:
                self._start(t, want, speeds, throttle, SOURCE_COMMANDED)
            if not a.ti[TI_ACTIVE] and self.tracker is not None and self.gear in GEARS:
                wanted = self.tracker.update(t, self.gear, throttle, self.vehicle_speed)
                if wanted is not None:
                    if tcu_refused(a.tp, a.ts, a.ti, a.ev, t, GEAR_INDEX[wanted]):
                        self.tracker.reset()
                    else:
                        self._start(t, GEAR_INDEX[wanted], speeds, throttle, SOURCE_SCHEDULE)
        if a.ti[TI_ACTIVE]:
            # the law reads plain floats, as checked above
            self._update_shift(t, Measurements(t, sp, m.driver, m.torque_estimate, m.torque_truth), speeds)
        self.drain()
        return self.command


# what tcu_start takes of a shift's law: whether a law covers the shift (else a garage
# shift, engaged at once), each element's controlled flag (0/1), the lock-up ramp (s; inf:
# the law commands through lock-up), the law's end (s after the command; NaN: at lock-up)
# and each element's lock-up decay (ShiftLaw.lockup_decay)
ShiftStart = namedtuple("ShiftStart", "covered controlled lockup_ramp law_end lock_decay")


def shift_start(law: ShiftLaw | None) -> ShiftStart:
    """The ShiftStart of a shift's law (None: a garage shift)."""
    controlled = np.zeros(N_ELEMENTS, dtype=np.int64)
    decay = np.zeros(N_ELEMENTS)
    if law is None:
        return ShiftStart(False, controlled, 0.0, math.nan, decay)
    for e in law.controlled:
        controlled[EIDX[e]] = 1
        decay[EIDX[e]] = law.lockup_decay(e)
    return ShiftStart(True, controlled, law.lockup_ramp, math.nan if law.end is None else law.end, decay)


# --------------------------------------------------------------------------- the compiled step
# (layout.py: tp settings, tq tables, ts/ti state, ev the event log)

@njit
def tcu_log(ti, ev, kind, t, from_gear, to_gear, phase, note, value):
    """One row of the event log (counted in TI_LOST_EVENTS when it is full)."""
    n = ti[TI_N_EVENTS]
    if n >= ev.shape[0]:
        ti[TI_LOST_EVENTS] += 1
        return
    ev[n, EV_KIND], ev[n, EV_T], ev[n, EV_FROM], ev[n, EV_TO] = kind, t, from_gear, to_gear
    ev[n, EV_PHASE], ev[n, EV_NOTE], ev[n, EV_VALUE] = phase, note, value
    ti[TI_N_EVENTS] = n + 1
    if kind == K_EVENT or kind == K_PHASE:
        # the last event is a refusal only until another event follows (tcu_refused)
        ti[TI_REFUSED_FROM] = from_gear if note == NOTE_REFUSED else -1
        ti[TI_REFUSED_TO] = to_gear if note == NOTE_REFUSED else -1


@njit
def tcu_law_note(ti, ev, t, note):
    """After a law's step: a change of its note (a fallback; ``note``: its code in the family's
    law_notes) is logged in the torque and inertia phases (K_LAW_NOTE), after what the step
    logged; elsewhere it waits for them."""
    phase = ti[TI_PHASE]
    if note == ti[TI_LAW_NOTE] or not (phase == PH_TORQUE or phase == PH_INERTIA):
        return
    ti[TI_LAW_NOTE] = note
    tcu_log(ti, ev, K_LAW_NOTE, t, ti[TI_FROM_GEAR], ti[TI_TARGET], phase, note, 0.0)
    ti[TI_REFUSED_FROM] = ti[TI_REFUSED_TO] = -1


@njit
def tcu_apply_holding(tp, tq, ts, ti):
    """The present gear's apply set at holding pressure, every other element at 0."""
    g = ti[TI_GEAR]
    for e in range(N_ELEMENTS):
        ts[TS_CMD + e] = tp[TP_HOLDING + e] if tq[TQ_APPLY + g, e] else 0.0


@njit
def tcu_filter(tp, ts, ti, speeds):
    """The output and turbine speeds through the first-order low-pass; the vehicle speed."""
    w_out = speeds[I_OUTPUT]
    if ti[TI_FILTERED] == 0 or tp[TP_OUTPUT_FILTER] <= 0.0:
        ts[TS_OUTPUT_SPEED], ts[TS_TURBINE_SPEED] = w_out, speeds[I_TURBINE]
        ti[TI_FILTERED] = 1
    else:
        dt = tp[TP_DT]
        a = dt / (tp[TP_OUTPUT_FILTER] + dt)
        ts[TS_OUTPUT_SPEED] += (w_out - ts[TS_OUTPUT_SPEED]) * a
        ts[TS_TURBINE_SPEED] += (speeds[I_TURBINE] - ts[TS_TURBINE_SPEED]) * a
    ts[TS_VEHICLE_SPEED] = ts[TS_OUTPUT_SPEED] / tp[TP_FINAL_DRIVE_RATIO] * tp[TP_WHEEL_RADIUS]


@njit
def _forward(g):
    return FIRST_FORWARD <= g <= LAST_FORWARD


@njit
def tcu_refused(tp, ts, ti, ev, t, to_gear):
    """A downshift that would turn the turbine past the engine's limit is not made (an IDLE
    event says why, once per request)."""
    gear = ti[TI_GEAR]
    if not _forward(to_gear) or not _forward(gear) or to_gear >= gear:
        return False
    turbine = tp[TP_RATIO + to_gear] * ts[TS_OUTPUT_SPEED]
    if turbine <= tp[TP_MAX_TURBINE_AFTER_DOWNSHIFT]:
        return False
    if not (ti[TI_REFUSED_FROM] == gear and ti[TI_REFUSED_TO] == to_gear):
        tcu_log(ti, ev, K_EVENT, t, gear, to_gear, PH_IDLE, NOTE_REFUSED, turbine)
    ti[TI_REFUSED] += 1
    return True


@njit
def tcu_queue(tp, ts, ti, ev, queue, t):
    """The commanded shift due at ``t`` in the present gear (its to-gear; -1: none). One
    that finds another gear is skipped with an event."""
    while ti[TI_QUEUE_NEXT] < queue.shape[0] and t >= queue[ti[TI_QUEUE_NEXT], 0] - 1e-12:
        j = ti[TI_QUEUE_NEXT]
        ti[TI_QUEUE_NEXT] = j + 1
        a, b = int(queue[j, 1]), int(queue[j, 2])
        if a == ti[TI_GEAR] and b != ti[TI_GEAR]:
            return -1 if tcu_refused(tp, ts, ti, ev, t, b) else b
        tcu_log(ti, ev, K_EVENT, t, a, b, PH_IDLE, NOTE_SKIPPED, ti[TI_GEAR])
    return -1


@njit
def tcu_power_on(tp, speeds, throttle):
    """Power-on: the throttle at least power_on_throttle and the converter driving."""
    return throttle >= tp[TP_POWER_ON_THROTTLE] and speeds[I_ENGINE] >= speeds[I_TURBINE]


@njit
def tcu_start(tp, tq, ts, ti, ev, t, to_gear, power_on, source, start):
    """Start the shift to ``to_gear``: a garage shift (not ``start.covered`` by a law) engages
    at once; else the element sets (module docstring) from the law's controlled elements,
    and the sequencer (``start``: ShiftStart; its lock_decay as ramp_fraction takes it)."""
    controlled, lockup_ramp, law_end, lock_decay = start.controlled, start.lockup_ramp, start.law_end, \
        start.lock_decay
    a, b = ti[TI_GEAR], to_gear
    tcu_log(ti, ev, K_RECORD, t, a, b, PH_IDLE, 1 if power_on else 0, source)
    ts[TS_T_CMD] = t
    ti[TI_LAW_NOTE] = 0
    ti[TI_ACTIVE], ti[TI_FROM_GEAR], ti[TI_TARGET] = 1, a, b
    if not start.covered:
        # garage shift (N -> 1 etc.): the target gear's elements at once
        tcu_log(ti, ev, K_EVENT, t, a, b, PH_COMPLETE, NOTE_ENGAGE, 0.0)
        tcu_log(ti, ev, K_ENGAGE, t, a, b, PH_COMPLETE, NOTE_NONE, 0.0)
        ti[TI_GEAR], ti[TI_ACTIVE] = b, 0
        tcu_apply_holding(tp, tq, ts, ti)
        return
    ti[TI_POWER_ON] = 1 if power_on else 0
    for e in range(N_ELEMENTS):
        c, src, dst = controlled[e] != 0, tq[TQ_APPLY + a, e] != 0, tq[TQ_APPLY + b, e] != 0
        ti[TI_CONTROLLED + e] = c
        ti[TI_HOLD + e] = src and dst and not c
        ti[TI_AUX_RELEASE + e] = src and not dst and not c
        ti[TI_AUX_APPLY + e] = dst and not src and not c
        ti[TI_RELEASE_ELEMS + e] = c and not dst
        ts[TS_LOCK_DECAY + e] = lock_decay[e]
        if c and not dst:
            ts[TS_REL_START + e] = ts[TS_CMD + e]
    ti[TI_LOCK_SET] = 0
    ts[TS_T_LOCK] = math.nan
    ts[TS_LAW_END] = law_end
    oncoming = tq[TQ_ONCOMING + a, b]
    freewheel = (not power_on) and b < a and tq[TQ_SPRAG, oncoming] != 0
    sequencer_begin(ts, ti, t, tp[TP_RATIO + a], tp[TP_RATIO + b], tq[TQ_SLIP_A, oncoming], tq[TQ_SLIP_B, oncoming],
                    1 if freewheel else 0, lockup_ramp)
    tcu_log(ti, ev, K_EVENT, t, a, b, PH_TORQUE,
            NOTE_POWER_ON if power_on else (NOTE_POWER_OFF_FREEWHEEL if freewheel else NOTE_POWER_OFF), 0.0)
    for e in range(N_ELEMENTS):
        if ti[TI_AUX_RELEASE + e] or (tq[TQ_APPLY + a, e] == 0 and tq[TQ_APPLY + b, e] == 0):
            ts[TS_CMD + e] = 0.0


@njit
def tcu_update(tp, tq, ts, ti, ev, t, speeds):
    """The sequencer's step and a law's end; the shift's end (then STEP_FINISHED). Else
    STEP_LAW: the law's pressures are wanted (tcu_commands), or STEP_RAMP: the lock-up ramp."""
    released = True
    for e in range(N_ELEMENTS):
        if ti[TI_RELEASE_ELEMS + e] and ts[TS_CMD + e] > 0.0:
            released = False
    a, b = ti[TI_FROM_GEAR], ti[TI_TARGET]
    if sequencer_update(tp, ts, ti, t, speeds, ts[TS_TURBINE_SPEED], ts[TS_OUTPUT_SPEED], released):
        tcu_log(ti, ev, K_PHASE, t, a, b, ti[TI_PHASE], ti[TI_SEQ_NOTE], 0.0)
    end = ts[TS_LAW_END]
    phase = ti[TI_PHASE]
    if not math.isnan(end) and (phase == PH_TORQUE or phase == PH_INERTIA or phase == PH_LOCKUP):
        # a law with an end (a profile): complete when it has ended and the oncoming element holds
        tau = t - ts[TS_T_CMD]
        if tau >= end and (phase == PH_LOCKUP or tau >= end + tp[TP_INERTIA_TIMEOUT]):
            sequencer_enter(ts, ti, PH_COMPLETE, t, NOTE_NONE if phase == PH_LOCKUP else NOTE_TIMEOUT)
            tcu_log(ti, ev, K_EVENT, t, a, b, PH_COMPLETE, ti[TI_SEQ_NOTE], 0.0)
    if ti[TI_PHASE] == PH_COMPLETE:
        tcu_log(ti, ev, K_FINISH, t, a, b, PH_COMPLETE, ti[TI_SEQ_NOTE], 0.0)
        ti[TI_GEAR], ti[TI_ACTIVE], ti[TI_PHASE] = b, 0, PH_IDLE
        tcu_apply_holding(tp, tq, ts, ti)
        return STEP_FINISHED
    phase = ti[TI_PHASE]
    if phase == PH_TORQUE or phase == PH_INERTIA or (phase == PH_LOCKUP and math.isinf(ts[TS_LOCKUP_RAMP])):
        return STEP_LAW
    return STEP_RAMP


@njit
def tcu_commands(tp, ts, ti, t, law_out):
    """The shift's commands from the law's ``law_out`` (element order, NaN: not commanded):
    a power-off shift ramps its released elements to zero; after lock-up the controlled
    elements ramp to holding (oncoming) or zero (off-going) unless the law commands through
    lock-up; the elements both gears apply hold."""
    tau = t - ts[TS_T_CMD]
    phase = ti[TI_PHASE]
    if phase == PH_TORQUE or phase == PH_INERTIA:
        if not ti[TI_POWER_ON]:
            # power-off: released elements ramp to zero, nothing to hold back
            ramp = tp[TP_RELEASE_RAMP]
            for e in range(N_ELEMENTS):
                if ti[TI_RELEASE_ELEMS + e]:
                    law_out[e] = ts[TS_REL_START + e] * max(0.0, 1.0 - tau / ramp) if ramp > 0 else 0.0
        for e in range(N_ELEMENTS):
            if not math.isnan(law_out[e]):
                ts[TS_CMD + e] = law_out[e]
    elif phase == PH_LOCKUP:
        if not ti[TI_LOCK_SET]:
            for e in range(N_ELEMENTS):
                if ti[TI_CONTROLLED + e]:
                    ts[TS_LOCK_VALUES + e] = ts[TS_CMD + e]
            ts[TS_T_LOCK] = t
            ti[TI_LOCK_SET] = 1
        ramp = ts[TS_LOCKUP_RAMP]
        if math.isinf(ramp):
            for e in range(N_ELEMENTS):
                if not math.isnan(law_out[e]):
                    ts[TS_CMD + e] = law_out[e]
        else:
            for e in range(N_ELEMENTS):
                if ti[TI_CONTROLLED + e]:
                    # oncoming up to holding, off-going down to zero, both over the ramp
                    p0 = ts[TS_LOCK_VALUES + e]
                    target = 0.0 if ti[TI_RELEASE_ELEMS + e] else tp[TP_HOLDING + e]
                    ts[TS_CMD + e] = p0 + (target - p0) * ramp_fraction(ts[TS_LOCK_DECAY + e], ramp, t - ts[TS_T_LOCK])
        for e in range(N_ELEMENTS):
            if ti[TI_AUX_APPLY + e]:
                ts[TS_CMD + e] = tp[TP_HOLDING + e]
    for e in range(N_ELEMENTS):
        if ti[TI_HOLD + e]:
            ts[TS_CMD + e] = tp[TP_HOLDING + e]
