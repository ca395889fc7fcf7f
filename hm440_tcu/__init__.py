"""hm440_tcu -- the transmission control unit's logic (pure Python and numpy, no ROS).

* :mod:`.params`      -- reading the ``tcu:`` section of hm440.yaml
* :mod:`.model`       -- what the TCU knows: kinematics, element capacities, converter torque
* :mod:`.schedule`    -- shift schedule (throttle/speed lines, hysteresis, debounce)
* :mod:`.sequencer`   -- shift phases from measured speed ratios and the TCU's own commands
* :mod:`.controllers` -- the PID controllers of Table 6.1 and calibrated open-loop profiles
* :mod:`.tcu`         -- :class:`TransmissionControlUnit`, one ``step`` per control period

The ROS node wraps :class:`TransmissionControlUnit` only.
"""
from .schedule import ScheduleTracker, ShiftSchedule
from .sequencer import PHASE_CODES, PHASES
from .tcu import ShiftEvent, ShiftRecord, TransmissionControlUnit

__all__ = ["TransmissionControlUnit", "ShiftEvent", "ShiftRecord", "ShiftSchedule", "ScheduleTracker",
           "PHASES", "PHASE_CODES"]
