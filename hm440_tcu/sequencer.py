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
never plant ground truth.
"""
from __future__ import annotations

from dataclasses import dataclass

from hm440_sim.config import ParamTree, settings_from_section

from .params import ElementSlip, tcu_section

IDLE, TORQUE, INERTIA, LOCKUP, COMPLETE = "idle", "torque", "inertia", "lockup", "complete"
PHASES = (IDLE, TORQUE, INERTIA, LOCKUP, COMPLETE)
PHASE_CODES = {p: i for i, p in enumerate(PHASES)}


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


class ShiftSequencer:
    """Phase state machine for one shift at a time."""

    __slots__ = ("settings", "kin", "phase", "t_phase", "from_gear", "to_gear", "freewheel",
                 "_r_from", "_r_span", "_slip_of", "_lock_since", "_release_since", "lockup_ramp",
                 "progress", "slip", "note")

    def __init__(self, settings: SequencerSettings, kinematics):
        self.settings, self.kin = settings, kinematics
        self.phase = IDLE
        self.t_phase = 0.0
        self.from_gear = self.to_gear = None
        self.freewheel = False
        self.progress = 0.0
        self.slip = 0.0
        self.note = ""

    def begin(self, t: float, from_gear: str, to_gear: str, oncoming: str, freewheel: bool,
              lockup_ramp: float):
        self.from_gear, self.to_gear = from_gear, to_gear
        self._r_from = self.kin.ratio(from_gear)
        self._r_span = self.kin.ratio(to_gear) - self._r_from
        self._slip_of = ElementSlip(self.kin, oncoming)
        self.freewheel = freewheel
        self.lockup_ramp = lockup_ramp
        self._lock_since = None
        self._release_since = None
        self.progress = 0.0
        self.note = ""
        self._enter(TORQUE, t)

    def _enter(self, phase: str, t: float, note: str = ""):
        self.phase, self.t_phase, self.note = phase, t, note

    def complete(self, t: float, note: str = ""):
        """End the shift from outside the speed logic (an open-loop profile has run out)."""
        self._enter(COMPLETE, t, note)

    def finish(self):
        self.phase = IDLE

    def update(self, t: float, speeds, w_turbine: float, w_out: float, released: bool) -> bool:
        """Advance the phase; True when it changed.

        ``w_turbine``, ``w_out``: turbine and output speeds, both through the same
        low-pass (below the drive-shaft mode, so the ratio stays the gear's when the
        shaft rings); ``released``: every off-going command is 0.
        """
        st = self.settings
        if abs(w_out) > st.min_output_speed:
            self.progress = (w_turbine / w_out - self._r_from) / self._r_span
        self.slip = self._slip_of(speeds)
        phase = self.phase
        if phase == LOCKUP:
            if t - self.t_phase >= self.lockup_ramp - 1e-9:
                self._enter(COMPLETE, t)
                return True
            return False
        if phase not in (TORQUE, INERTIA):
            return False
        # lock of the oncoming element
        if abs(self.slip) <= st.lock_slip and self.progress > st.sync_progress:
            if self._lock_since is None:
                self._lock_since = t
            if t - self._lock_since >= st.lock_hold - 1e-9:
                self._enter(LOCKUP, t)
                return True
        else:
            self._lock_since = None
        if self.freewheel:
            if released:
                if self._release_since is None:
                    self._release_since = t
                if t - self._release_since >= st.release_hold - 1e-9:
                    self._enter(COMPLETE, t, "free-wheel")
                    return True
            else:
                self._release_since = None
        if phase == TORQUE:
            if abs(self.progress) >= st.inertia_start_progress:
                self._enter(INERTIA, t, "flare" if self.progress < 0.0 and not self.freewheel else "")
                return True
            if t - self.t_phase > st.torque_timeout:
                self._enter(INERTIA, t, "timeout")
                return True
        elif phase == INERTIA:
            if t - self.t_phase > st.inertia_timeout:
                self._enter(LOCKUP, t, "timeout")
                return True
        return False
