"""Shift sequencer: the phase of a shift, decided from what a TCU measures.

Phases (``PHASES``; numeric codes for the /hm440/gear topic in ``PHASE_CODES``):

* ``idle``     -- no shift; the current gear's elements at holding pressure.
* ``torque``   -- the shift is commanded; torque is handed over while the speed
                  ratio still is the source gear's.
* ``inertia``  -- the speed ratio has left the source gear: the measured
                  progress p = (r - r_from) / (r_to - r_from), r = w_turbine /
                  w_output, has moved by ``inertia_start_progress`` (either way:
                  a flare also leaves the source ratio).
* ``lockup``   -- the oncoming element has synchronised: its measured slip (the
                  members it joins, from the speed sensors) has stayed within
                  ``lock_slip`` for ``lock_hold`` with p past one half; the
                  oncoming element ramps to its holding pressure, the off-going
                  one is exhausted.
* ``complete`` -- the lock-up ramp is over (one control step; then ``idle`` in
                  the new gear).

A *free-wheel* shift (a power-off downshift whose oncoming element is a sprag:
4-3 and 2-1 with the engine driven by the wheels) never locks: the sprag
over-runs until the driver opens the throttle. It completes once the released
element's command has been zero for ``release_hold``.

Timeouts: a torque phase longer than ``torque_timeout`` or an inertia phase
longer than ``inertia_timeout`` moves on to the next phase (noted in the
event), so a shift that does not progress still ends in a defined state.

Inputs are measured speeds (SPEED_NAMES order) and the TCU's own commands;
never plant ground truth. The state lives in the TCU's arrays (layout.py); these
functions are compiled (numba) and run inside the TCU's step.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from hm440_sim.config import ParamTree, settings_from_section

from hm440_sim.jit import njit

from .layout import (TI_FREEWHEEL, TI_PHASE, TI_SEQ_NOTE, TI_SLIP_A, TI_SLIP_B, TP_INERTIA_START_PROGRESS,
                     TP_INERTIA_TIMEOUT, TP_LOCK_HOLD, TP_LOCK_SLIP, TP_MIN_OUTPUT_SPEED, TP_RELEASE_HOLD,
                     TP_SYNC_PROGRESS, TP_TORQUE_TIMEOUT, TS_LOCK_SINCE, TS_LOCKUP_RAMP, TS_PROGRESS, TS_R_FROM,
                     TS_R_SPAN, TS_RELEASE_SINCE, TS_SLIP, TS_T_PHASE, NOTE_FLARE, NOTE_FREEWHEEL, NOTE_NONE,
                     NOTE_TIMEOUT)
from .params import element_slip, tcu_section

IDLE, TORQUE, INERTIA, LOCKUP, COMPLETE = "idle", "torque", "inertia", "lockup", "complete"
PHASES = (IDLE, TORQUE, INERTIA, LOCKUP, COMPLETE)
PHASE_CODES = {p: i for i, p in enumerate(PHASES)}
PH_IDLE, PH_TORQUE, PH_INERTIA, PH_LOCKUP, PH_COMPLETE = range(len(PHASES))


@dataclass(frozen=True)
class SequencerSettings:
    """``tcu.sequencer`` of the parameter file (units and reasons there)."""

    inertia_start_progress: float   # 1
    lock_slip: float                # rad/s
    lock_hold: float                # s
    min_output_speed: float         # rad/s, below it the ratio is not used
    torque_timeout: float           # s
    inertia_timeout: float          # s
    release_hold: float             # s
    sync_progress: float            # 1

    @classmethod
    def from_params(cls, params: ParamTree) -> "SequencerSettings":
        return settings_from_section(cls, tcu_section(params).sub("sequencer"))

    def fill(self, tp):
        """Into the TCU's float settings (layout.TP_*)."""
        for index, value in ((TP_INERTIA_START_PROGRESS, self.inertia_start_progress), (TP_LOCK_SLIP, self.lock_slip),
                             (TP_LOCK_HOLD, self.lock_hold), (TP_MIN_OUTPUT_SPEED, self.min_output_speed),
                             (TP_TORQUE_TIMEOUT, self.torque_timeout), (TP_INERTIA_TIMEOUT, self.inertia_timeout),
                             (TP_RELEASE_HOLD, self.release_hold), (TP_SYNC_PROGRESS, self.sync_progress)):
            tp[index] = value


# The phase state machine, one shift at a time, on the TCU's state arrays (layout.py):
# phase, the time it was entered, its note; progress and the oncoming element's slip.

@njit
def sequencer_enter(ts, ti, phase, t, note):
    ti[TI_PHASE] = phase
    ts[TS_T_PHASE] = t
    ti[TI_SEQ_NOTE] = note


@njit
def sequencer_begin(ts, ti, t, r_from, r_to, slip_a, slip_b, freewheel, lockup_ramp):
    """A shift from the gear of ratio ``r_from`` to ``r_to``; the oncoming element joins the
    speeds ``slip_a`` and ``slip_b`` (SPEED_NAMES indices, -1: the case)."""
    ts[TS_R_FROM] = r_from
    ts[TS_R_SPAN] = r_to - r_from
    ti[TI_SLIP_A], ti[TI_SLIP_B] = slip_a, slip_b
    ti[TI_FREEWHEEL] = freewheel
    ts[TS_LOCKUP_RAMP] = lockup_ramp
    ts[TS_LOCK_SINCE] = math.nan
    ts[TS_RELEASE_SINCE] = math.nan
    ts[TS_PROGRESS] = 0.0
    sequencer_enter(ts, ti, PH_TORQUE, t, NOTE_NONE)


@njit
def _held(ts, since, condition, t, hold):
    """Whether ``condition`` has held for ``hold`` s at ``t``; ts[since] is when it began (NaN: not)."""
    if not condition:
        ts[since] = math.nan
        return False
    if math.isnan(ts[since]):
        ts[since] = t
    return t - ts[since] >= hold - 1e-9


@njit
def sequencer_update(tp, ts, ti, t, speeds, w_turbine, w_out, released):
    """Advance the phase; True when it changed.

    ``w_turbine``, ``w_out``: turbine and output speeds, both through the same
    low-pass (below the drive-shaft mode, so the ratio stays the gear's when the
    shaft rings); ``released``: every off-going command is 0.
    """
    if abs(w_out) > tp[TP_MIN_OUTPUT_SPEED]:
        ts[TS_PROGRESS] = (w_turbine / w_out - ts[TS_R_FROM]) / ts[TS_R_SPAN]
    progress = ts[TS_PROGRESS]
    slip = element_slip(speeds, ti[TI_SLIP_A], ti[TI_SLIP_B])
    ts[TS_SLIP] = slip
    phase = ti[TI_PHASE]
    if phase == PH_LOCKUP:
        if t - ts[TS_T_PHASE] >= ts[TS_LOCKUP_RAMP] - 1e-9:
            sequencer_enter(ts, ti, PH_COMPLETE, t, NOTE_NONE)
            return True
        return False
    if phase != PH_TORQUE and phase != PH_INERTIA:
        return False
    # lock of the oncoming element
    if _held(ts, TS_LOCK_SINCE, abs(slip) <= tp[TP_LOCK_SLIP] and progress > tp[TP_SYNC_PROGRESS], t,
             tp[TP_LOCK_HOLD]):
        sequencer_enter(ts, ti, PH_LOCKUP, t, NOTE_NONE)
        return True
    if ti[TI_FREEWHEEL] and _held(ts, TS_RELEASE_SINCE, released, t, tp[TP_RELEASE_HOLD]):
        sequencer_enter(ts, ti, PH_COMPLETE, t, NOTE_FREEWHEEL)
        return True
    if phase == PH_TORQUE:
        if abs(progress) >= tp[TP_INERTIA_START_PROGRESS]:
            sequencer_enter(ts, ti, PH_INERTIA, t,
                            NOTE_FLARE if progress < 0.0 and not ti[TI_FREEWHEEL] else NOTE_NONE)
            return True
        if t - ts[TS_T_PHASE] > tp[TP_TORQUE_TIMEOUT]:
            sequencer_enter(ts, ti, PH_INERTIA, t, NOTE_TIMEOUT)
            return True
    elif phase == PH_INERTIA:
        if t - ts[TS_T_PHASE] > tp[TP_INERTIA_TIMEOUT]:
            sequencer_enter(ts, ti, PH_LOCKUP, t, NOTE_TIMEOUT)
            return True
    return False
