"""hm440_tcu -- the transmission control unit's logic (Python, numpy and numba kernels; no ROS).

* :mod:`.params`      -- reading the ``tcu:`` section of hm440.yaml
* :mod:`.model`       -- what the TCU knows: kinematics, element capacities, converter torque
* :mod:`.schedule`    -- shift schedule (throttle/speed lines, hysteresis, debounce)
* :mod:`.sequencer`   -- shift phases from measured speed ratios and the TCU's own commands
* :mod:`.controllers` -- the registry and the controllers: ``profile`` (the scenario's
  actuator profiles), ``open`` (calibrated open-loop profiles), ``pid`` (Table 6.1)
  and ``smc`` (the sliding-mode controller of chapter 6, on truth or estimated torques)
* :mod:`.tcu`         -- :class:`TransmissionControlUnit`, one ``step`` per control period

The ROS node (``ros/node.py``) wraps any registered controller.
"""
from .schedule import ScheduleTracker, ShiftSchedule
from .sequencer import PHASE_CODES, PHASES
from .tcu import ShiftEvent, ShiftRecord, TransmissionControlUnit

__all__ = ["TransmissionControlUnit", "ShiftEvent", "ShiftRecord", "ShiftSchedule", "ScheduleTracker",
           "PHASES", "PHASE_CODES"]
