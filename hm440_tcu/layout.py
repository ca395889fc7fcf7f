"""The TCU's state and settings as flat arrays: the one layout the compiled step reads.

The TCU's step (tcu.py), its sequencer (sequencer.py) and the compiled shift laws
(controllers/pid.py, controllers/open_loop.py) are numba functions on these arrays,
so the same compiled code runs one step at a time behind the Python classes (the
ROS node, the ROS-free loop) and inside a fused plant-and-TCU loop
(hm440.fast_loop), with no second copy of the logic. Codes:

* gears: index into ``params.ALL_GEARS`` (N 1 2 3 4 R -> 0..5);
* phases: ``sequencer.PHASE_CODES`` (idle torque inertia lockup complete -> 0..4);
* elements: ``hm440_sim.friction.ELEMENTS`` order; an element set is a 0/1 row of 6.

``float`` settings (``TP_*``, filled once from the belief), ``int`` settings
(``TQ_*`` tables), float state (``TS_*``), int state (``TI_*``), and the event log
(``EV_*`` columns, one row per event the Python side turns into ShiftEvent and
ShiftRecord objects: tcu.py ``_drain``).
"""
from __future__ import annotations

from hm440_sim.friction import ELEMENTS

from .params import ALL_GEARS

N_ELEMENTS = len(ELEMENTS)
N_GEARS = len(ALL_GEARS)
GEAR_INDEX = {g: i for i, g in enumerate(ALL_GEARS)}
FIRST_FORWARD, LAST_FORWARD = GEAR_INDEX["1"], GEAR_INDEX["4"]   # forward gears are FIRST..LAST


def _block(names_and_sizes, start=0):
    out, k = {}, start
    for name, size in names_and_sizes:
        out[name] = k
        k += size
    return out, k


# ---------------------------------------------------------------- float settings
_TP, TP_SIZE = _block([
    ("dt", 1), ("p_line", 1), ("power_on_throttle", 1), ("max_turbine_after_downshift", 1), ("release_ramp", 1),
    ("output_filter", 1), ("final_drive_ratio", 1), ("wheel_radius", 1),
    ("inertia_start_progress", 1), ("lock_slip", 1), ("lock_hold", 1), ("min_output_speed", 1),
    ("torque_timeout", 1), ("inertia_timeout", 1), ("release_hold", 1), ("sync_progress", 1),
    ("holding", N_ELEMENTS), ("ratio", N_GEARS)])
(TP_DT, TP_P_LINE, TP_POWER_ON_THROTTLE, TP_MAX_TURBINE_AFTER_DOWNSHIFT, TP_RELEASE_RAMP, TP_OUTPUT_FILTER,
 TP_FINAL_DRIVE_RATIO, TP_WHEEL_RADIUS, TP_INERTIA_START_PROGRESS, TP_LOCK_SLIP, TP_LOCK_HOLD, TP_MIN_OUTPUT_SPEED,
 TP_TORQUE_TIMEOUT, TP_INERTIA_TIMEOUT, TP_RELEASE_HOLD, TP_SYNC_PROGRESS, TP_HOLDING, TP_RATIO) = _TP.values()

# ---------------------------------------------------------------- int tables, rows of N_ELEMENTS columns
# the apply set of each gear (tcu.gear_elements; a row per gear); the oncoming element of a
# shift a -> b (row a, column b; -1: none); per element: sprag (1) or not, the speeds its slip
# joins (SPEED_NAMES indices, -1: the case)
TQ_APPLY, TQ_ONCOMING = 0, N_GEARS
TQ_SPRAG, TQ_SLIP_A, TQ_SLIP_B = 2 * N_GEARS, 2 * N_GEARS + 1, 2 * N_GEARS + 2
TQ_ROWS = 2 * N_GEARS + 3
assert N_GEARS == N_ELEMENTS     # a gear's row of shifts and an element's row share the width

# ---------------------------------------------------------------- float state
_TS, TS_SIZE = _block([
    ("cmd", N_ELEMENTS), ("output_speed", 1), ("turbine_speed", 1), ("vehicle_speed", 1), ("t_cmd", 1),
    ("t_lock", 1), ("rel_start", N_ELEMENTS), ("lock_values", N_ELEMENTS), ("law_end", 1), ("lock_decay", N_ELEMENTS),
    # the sequencer's
    ("t_phase", 1), ("progress", 1), ("slip", 1), ("lock_since", 1), ("release_since", 1), ("r_from", 1),
    ("r_span", 1), ("lockup_ramp", 1)])
(TS_CMD, TS_OUTPUT_SPEED, TS_TURBINE_SPEED, TS_VEHICLE_SPEED, TS_T_CMD, TS_T_LOCK, TS_REL_START, TS_LOCK_VALUES,
 TS_LAW_END, TS_LOCK_DECAY, TS_T_PHASE, TS_PROGRESS, TS_SLIP, TS_LOCK_SINCE, TS_RELEASE_SINCE, TS_R_FROM, TS_R_SPAN,
 TS_LOCKUP_RAMP) = _TS.values()

# ---------------------------------------------------------------- int state
_TI, TI_SIZE = _block([
    ("gear", 1), ("target", 1), ("active", 1), ("from_gear", 1), ("queue_next", 1), ("power_on", 1),
    ("filtered", 1), ("lock_set", 1), ("bad_inputs", 1), ("refused", 1), ("n_events", 1), ("lost_events", 1),
    ("refused_from", 1), ("refused_to", 1), ("law_note", 1),
    ("controlled", N_ELEMENTS), ("hold", N_ELEMENTS), ("aux_release", N_ELEMENTS), ("aux_apply", N_ELEMENTS),
    ("release_elems", N_ELEMENTS),
    # the sequencer's
    ("phase", 1), ("freewheel", 1), ("seq_note", 1), ("slip_a", 1), ("slip_b", 1)])
(TI_GEAR, TI_TARGET, TI_ACTIVE, TI_FROM_GEAR, TI_QUEUE_NEXT, TI_POWER_ON, TI_FILTERED, TI_LOCK_SET, TI_BAD_INPUTS,
 TI_REFUSED, TI_N_EVENTS, TI_LOST_EVENTS, TI_REFUSED_FROM, TI_REFUSED_TO, TI_LAW_NOTE, TI_CONTROLLED, TI_HOLD,
 TI_AUX_RELEASE,
 TI_AUX_APPLY, TI_RELEASE_ELEMS, TI_PHASE, TI_FREEWHEEL, TI_SEQ_NOTE, TI_SLIP_A, TI_SLIP_B) = _TI.values()

# ---------------------------------------------------------------- the event log
EV_KIND, EV_T, EV_FROM, EV_TO, EV_PHASE, EV_NOTE, EV_VALUE = range(7)
EV_WIDTH = 7
EVENT_CAPACITY = 64           # rows; the Python side drains after every step (the fused loop when full)
# kinds: a ShiftEvent; a new ShiftRecord (value: source, note: power-on flag); a sequencer phase
# change (event + record times and note); the end of a shift (record); a garage engagement (record);
# a note the shift's law made of itself (event + record note + warning; note: the family's
# ShiftLawFamily.law_notes code)
K_EVENT, K_RECORD, K_PHASE, K_FINISH, K_ENGAGE, K_LAW_NOTE = range(6)
# notes
(NOTE_NONE, NOTE_POWER_ON, NOTE_POWER_OFF, NOTE_POWER_OFF_FREEWHEEL, NOTE_ENGAGE, NOTE_REFUSED, NOTE_SKIPPED,
 NOTE_FLARE, NOTE_TIMEOUT, NOTE_FREEWHEEL) = range(10)
NOTE_TEXT = {NOTE_NONE: "", NOTE_POWER_ON: "power-on", NOTE_POWER_OFF: "power-off",
             NOTE_POWER_OFF_FREEWHEEL: "power-off, free-wheel", NOTE_ENGAGE: "engage", NOTE_FLARE: "flare",
             NOTE_TIMEOUT: "timeout", NOTE_FREEWHEEL: "free-wheel"}
SOURCE_COMMANDED, SOURCE_SCHEDULE = 0, 1
SOURCES = ("commanded", "schedule")
