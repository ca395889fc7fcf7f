"""The ROS topic contract, without importing ROS (names, element and joint order, units).

Every message that carries a list of values is a ``sensor_msgs/JointState``
whose ``name`` says what each entry is; the header stamp is simulated time.

| topic | type | from | content |
|---|---|---|---|
| /clock | rosgraph_msgs/Clock | plant | simulated time, every control step |
| /hm440/speeds | sensor_msgs/JointState | plant | velocity[i] of SPEED_NAMES[i], rad/s |
| /hm440/driver | sensor_msgs/JointState | plant | position[i] of DRIVER_NAMES[i] (deg, -, deg) |
| /hm440/truth | sensor_msgs/JointState | plant | position[i] = value of TRUTH_NAMES[i] (columns.COLUMNS after t, SI units as trace.csv) |
| /hm440/pressure_command | sensor_msgs/JointState | TCU | position[i] = command for ELEMENTS[i] (Pa for the fast actuator); header.stamp = stamp of the speeds it answers |
| /hm440/gear | sensor_msgs/JointState | TCU | position of GEAR_NAMES: gear, target gear (R = -1, N = 0), shift phase code |
| /hm440/shift_event | std_msgs/String | TCU | JSON {t, gear, target_gear, phase} whenever one of them changes |
| /hm440/torque_estimate | sensor_msgs/JointState | observer | effort[i] = estimated torque of ELEMENTS[i], N*m |
| /hm440/shift_quality | diagnostic_msgs/DiagnosticArray | metrics | one status per finished shift, metrics as KeyValue |
| /hm440/recorded | std_msgs/Header | recorders | stamp = latest state up to which the recorder has taken every LOCKSTEP_STREAMS stream it hears (and whose publisher is still there); frame_id = the recorder's node and process id |
| /diagnostics | diagnostic_msgs/DiagnosticArray | all | node health, ~1 Hz |
"""
from __future__ import annotations

import math

import numpy as np

from .columns import COLUMNS, ELEMENT_TORQUES
from .jit import njit

CLOCK = "/clock"
SPEEDS = "/hm440/speeds"
DRIVER = "/hm440/driver"
TRUTH = "/hm440/truth"
PRESSURE_COMMAND = "/hm440/pressure_command"
GEAR = "/hm440/gear"
SHIFT_EVENT = "/hm440/shift_event"
TORQUE_ESTIMATE = "/hm440/torque_estimate"
SHIFT_QUALITY = "/hm440/shift_quality"
RECORDED = "/hm440/recorded"
DIAGNOSTICS = "/diagnostics"
# one message per control step, each stamped with the state's simulated time: a
# recorder acknowledges a state (RECORDED) once it has taken those of these it hears
# up to it, and a lockstep plant publishes no more than a window of states beyond that
LOCKSTEP_STREAMS = (CLOCK, SPEEDS, DRIVER, TRUTH, PRESSURE_COMMAND, GEAR, TORQUE_ESTIMATE)

SPEED_NAMES = ("engine", "turbine", "sun1", "carrier1_ring2", "sun2", "carrier2_ring1", "wheel")
SPEED_LIMIT = 5000.0        # rad/s: a measured speed beyond this is a broken sensor, not a shaft
SPEED_COLUMNS = tuple(f"omega_{n}" for n in SPEED_NAMES)
# where the speeds sit in a plant row (an index array: a list index is converted every step)
SPEED_IN_ROW = np.array([COLUMNS.index(c) for c in SPEED_COLUMNS], dtype=np.intp)
DRIVER_NAMES = ("throttle", "air_fuel", "spark")
GEAR_NAMES = ("gear", "target_gear", "phase")
TRUTH_NAMES = tuple(COLUMNS[1:])            # the plant's row (columns.py) without its time
TRUTH_INDEX = {name: i for i, name in enumerate(TRUTH_NAMES)}
TRUTH_ELEMENT_TORQUES = slice(ELEMENT_TORQUES.start - 1, ELEMENT_TORQUES.stop - 1)    # in a truth message
TRUTH_LIMIT = 1.0e12        # any truth value beyond this (SI units) is a broken plant, not a car
RATE_HZ_RANGE = (1.0, 5000.0)          # the control (publish) rate a run may ask for, Hz
REALTIME_FACTOR_RANGE = (0.0, 1000.0)  # realtime: simulated s per wall s (0: as fast as possible)
GEAR_CODES = {"R": -1, "N": 0, "1": 1, "2": 2, "3": 3, "4": 4}
GEAR_BY_CODE = {code: gear for gear, code in GEAR_CODES.items()}
TORQUE_LIMIT = 1.0e5        # N*m: an element torque beyond this is a broken estimate, not a clutch

NS_PER_S = 1_000_000_000


def valid_speeds(values) -> bool:
    """A speeds vector a node acts on: SPEED_NAMES' length, finite, within SPEED_LIMIT."""
    values = values.tolist() if isinstance(values, np.ndarray) else values
    if len(values) != len(SPEED_NAMES):
        return False
    # NaN fails the comparison and an infinity exceeds the (finite) limit: finite and within it
    return all(abs(v) <= SPEED_LIMIT for v in values)


def stamp_ns_of(t: float) -> int:
    """The stamp (integer nanoseconds) of a state at simulated time ``t`` (s)."""
    return int(round(t * NS_PER_S))


def ns_of_stamp(stamp) -> int:
    """A header stamp (anything with ``sec`` and ``nanosec``) as integer nanoseconds."""
    return int(stamp.sec) * NS_PER_S + int(stamp.nanosec)


def seconds_of(stamp_ns: int) -> float:
    """A stamp's time in seconds, as every node reads it (sec + 1e-9 nanosec)."""
    sec, nanosec = divmod(int(stamp_ns), NS_PER_S)
    return sec + 1e-9 * nanosec


def stamp_time(t: float) -> float:
    """What a node sees of the time ``t`` after the trip through a stamp: the time a
    controller or an estimator runs on, in the stack and in the ROS-free loop alike."""
    if not math.isfinite(t):
        raise ValueError(f"time {t} has no stamp")
    return float(stamp_seconds(t))


@njit
def stamp_seconds(t):
    """stamp_time for a finite ``t``, compiled: seconds_of(stamp_ns_of(t)) (round half to even)."""
    ns = np.int64(np.rint(t * 1e9))
    sec = ns // NS_PER_S
    return sec + 1e-9 * (ns - sec * NS_PER_S)
