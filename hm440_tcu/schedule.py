"""Shift schedule: which gear the driver's throttle and the vehicle speed call for.

In the spirit of MathWorks' "Modeling an Automatic Transmission Controller"
(``sf_car``): every gear pair has an upshift line (1-2, 2-3, 3-4) and a
downshift line (2-1, 3-2, 4-3), each a piecewise-linear table of vehicle speed
(m/s) over throttle angle (deg) on one set of throttle breakpoints. In gear g
the schedule asks for g+1 when the speed is above the g-(g+1) upshift line and
for g-1 when it is below the g-(g-1) downshift line; between the two lines
(the hysteresis band, at least ``min_hysteresis`` wide at every breakpoint) it
keeps g. A request becomes a shift only when it has held continuously for
``debounce`` seconds (:class:`ScheduleTracker`), so a speed or throttle that
wanders across a line does not make the transmission hunt.

The schedule moves one gear at a time; neutral and reverse are the driver's
selection and are never left by the schedule.

The values (``tcu.schedule`` in ``hm440.yaml``) are set so that a wide-open
throttle launch from the chapter-5 start shifts near the seed's 2.5, 6 and 14 s
(Fig. 5.3), and closed-throttle downshifts keep the engine above idle.
"""
from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass

import numpy as np

from hm440_sim.config import ConfigError, ParamTree
from hm440_sim.jit import float_record_dtype, make_records, njit, record_rows

from .layout import FIRST_FORWARD, GEAR_INDEX, LAST_FORWARD
from .params import ALL_GEARS, GEARS, number_list, tcu_section

UP_LINES = (("1", "2"), ("2", "3"), ("3", "4"))
DOWN_LINES = (("2", "1"), ("3", "2"), ("4", "3"))
# a request has held its debounce time when it has held it to within this (s): control
# times are sums of float steps, so 0.2 s of 1 ms steps may come out a few ulp short
DEBOUNCE_TOLERANCE = 1e-12

# the compiled schedule's records: the throttle breakpoints (deg), the up lines' and the
# down lines' speeds at them (m/s; UP_LINES, DOWN_LINES order) and the debounce (s) ...
ScheduleTables = namedtuple("ScheduleTables", "throttle up down settings")
# ... and a tracker's state: the gear requested (GEAR_INDEX; -1: none) and since when (s)
SCHEDULE_STATE_FIELDS = ("pending", "since")


def _key(pair: tuple[str, str], kind: str) -> str:
    return f"{kind}_{pair[0]}{pair[1]}"


@dataclass(frozen=True)
class ShiftSchedule:
    """Up/down shift lines over throttle (deg), speeds in m/s."""

    throttle: tuple                 # breakpoints, deg, increasing
    up: dict                        # (from, to) -> speeds at the breakpoints
    down: dict                      # (from, to) -> speeds at the breakpoints
    debounce: float                 # s
    min_hysteresis: float = 0.0     # m/s

    def __post_init__(self):
        th = np.asarray(self.throttle, dtype=float)
        if th.ndim != 1 or len(th) < 1 or np.any(np.diff(th) <= 0.0):
            raise ValueError("throttle breakpoints must increase")
        for table in (self.up, self.down):
            for pair, speeds in table.items():
                if len(speeds) != len(th):
                    raise ValueError(f"{pair}: {len(speeds)} speeds for {len(th)} throttle breakpoints")
        for lo, hi in UP_LINES:
            up = np.asarray(self.up[(lo, hi)])
            down = np.asarray(self.down[(hi, lo)])
            if np.any(up - down < self.min_hysteresis - 1e-12):
                raise ValueError(f"{hi}-{lo} downshift line must lie at least {self.min_hysteresis} m/s "
                                 f"below the {lo}-{hi} upshift line at every throttle")
        if self.debounce < 0.0:
            raise ValueError("debounce must be >= 0")
        # what the compiled schedule reads (schedule_desired, schedule_update)
        object.__setattr__(self, "tables", ScheduleTables(
            th, np.array([self.up[p] for p in UP_LINES], dtype=float),
            np.array([self.down[p] for p in DOWN_LINES], dtype=float),
            make_records(("debounce",), [(self.debounce,)])))

    # ---------------------------------------------------------------- lines
    def upshift_speed(self, gear: str, throttle: float) -> float:
        """Speed above which ``gear`` asks for the next gear up (inf in top gear)."""
        n = GEAR_INDEX[gear] - FIRST_FORWARD
        if not 0 <= n < len(UP_LINES):
            return float("inf")
        return float(line_speed(self.tables.throttle, self.tables.up[n], float(throttle)))

    def downshift_speed(self, gear: str, throttle: float) -> float:
        """Speed below which ``gear`` asks for the next gear down (-inf in 1st)."""
        n = GEAR_INDEX[gear] - FIRST_FORWARD - 1
        if not 0 <= n < len(DOWN_LINES):
            return float("-inf")
        return float(line_speed(self.tables.throttle, self.tables.down[n], float(throttle)))

    def desired(self, gear: str, throttle: float, speed: float) -> str:
        """The gear the lines call for right now (no debounce), one step from ``gear``."""
        if gear not in GEARS:
            return gear
        return ALL_GEARS[schedule_desired(self.tables, GEAR_INDEX[gear], float(throttle), float(speed))]

    @classmethod
    def from_params(cls, params: ParamTree) -> "ShiftSchedule":
        sec = tcu_section(params).sub("schedule")
        throttle = number_list(sec, "throttle", minimum=0.0, maximum=90.0)
        n = len(throttle)
        up = {p: number_list(sec, _key(p, "up"), minimum=0.0, length=n) for p in UP_LINES}
        down = {p: number_list(sec, _key(p, "down"), minimum=0.0, length=n) for p in DOWN_LINES}
        try:
            return cls(throttle, up, down, sec.number("debounce", minimum=0.0),
                       sec.number("min_hysteresis", minimum=0.0))
        except ValueError as exc:
            raise ConfigError(sec.path, sec.prefix, str(exc)) from None


class ScheduleTracker:
    """Debounce: a request from :meth:`ShiftSchedule.desired` must hold ``debounce`` s.

    ``update`` returns the gear to shift to once the same request has held
    continuously for the debounce time, else None. Any change of the request
    (back to the current gear, or another gear) restarts the timer; so does
    :meth:`reset` (called when a shift starts or ends).
    """

    __slots__ = ("schedule", "state")

    def __init__(self, schedule: ShiftSchedule):
        self.schedule = schedule
        self.state = new_schedule_state()

    def reset(self):
        schedule_reset(self.state)

    @property
    def pending(self):
        """The gear requested, or None."""
        g = int(self.state["pending"][0])
        return None if g < 0 else ALL_GEARS[g]

    def update(self, t: float, gear: str, throttle: float, speed: float):
        want = schedule_update(self.schedule.tables, self.state, float(t), GEAR_INDEX[gear], float(throttle),
                               float(speed))
        return None if want < 0 else ALL_GEARS[want]


def new_schedule_state() -> np.ndarray:
    """A tracker's state (SCHEDULE_STATE_FIELDS), nothing requested."""
    state = record_rows(np.zeros(1, dtype=float_record_dtype(SCHEDULE_STATE_FIELDS)))
    schedule_reset(state)
    return state


@njit
def line_speed(throttle_breakpoints, speeds, throttle):
    """A shift line's speed (m/s) at ``throttle``: linear between breakpoints, held outside."""
    n = throttle_breakpoints.shape[0]
    if throttle <= throttle_breakpoints[0]:
        return speeds[0]
    if throttle >= throttle_breakpoints[n - 1]:
        return speeds[n - 1]
    for i in range(1, n):
        if throttle < throttle_breakpoints[i]:
            a = (throttle - throttle_breakpoints[i - 1]) / (throttle_breakpoints[i] - throttle_breakpoints[i - 1])
            return speeds[i - 1] + a * (speeds[i] - speeds[i - 1])
    return speeds[n - 1]


@njit
def schedule_desired(tables, gear, throttle, speed):
    """ShiftSchedule.desired on GEAR_INDEX gears: above the gear's upshift line the next gear
    up, below its downshift line the next one down, else the gear (and any gear not forward)."""
    if not FIRST_FORWARD <= gear <= LAST_FORWARD:
        return gear
    n = gear - FIRST_FORWARD
    if n < tables.up.shape[0] and speed > line_speed(tables.throttle, tables.up[n], throttle):
        return gear + 1
    if n >= 1 and speed < line_speed(tables.throttle, tables.down[n - 1], throttle):
        return gear - 1
    return gear


@njit
def schedule_reset(state):
    """ScheduleTracker.reset: nothing requested."""
    state[0].pending = -1.0


@njit
def schedule_update(tables, state, t, gear, throttle, speed):
    """ScheduleTracker.update: the gear to shift to (GEAR_INDEX) once the same request has
    held ``debounce`` s, else -1."""
    st = state[0]
    want = schedule_desired(tables, gear, throttle, speed)
    if want == gear:
        st.pending = -1.0
        return -1
    if st.pending != want:
        st.pending = want
        st.since = t
    if t - st.since >= tables.settings[0].debounce - DEBOUNCE_TOLERANCE:
        return want
    return -1
