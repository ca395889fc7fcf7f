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

from dataclasses import dataclass

import numpy as np

from hm440_sim.config import ConfigError, ParamTree

from .params import GEARS, number_list, tcu_section

UP_LINES = (("1", "2"), ("2", "3"), ("3", "4"))
DOWN_LINES = (("2", "1"), ("3", "2"), ("4", "3"))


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
        # plain tuples for speed in the 1 kHz loop
        object.__setattr__(self, "_th", tuple(float(x) for x in th))

    # ---------------------------------------------------------------- lines
    def _interp(self, speeds, throttle: float) -> float:
        th = self._th
        if throttle <= th[0]:
            return float(speeds[0])
        if throttle >= th[-1]:
            return float(speeds[-1])
        for i in range(1, len(th)):
            if throttle < th[i]:
                a = (throttle - th[i - 1]) / (th[i] - th[i - 1])
                return float(speeds[i - 1] + a * (speeds[i] - speeds[i - 1]))
        return float(speeds[-1])

    def upshift_speed(self, gear: str, throttle: float) -> float:
        """Speed above which ``gear`` asks for the next gear up (inf in top gear)."""
        nxt = str(int(gear) + 1)
        if (gear, nxt) not in self.up:
            return float("inf")
        return self._interp(self.up[(gear, nxt)], throttle)

    def downshift_speed(self, gear: str, throttle: float) -> float:
        """Speed below which ``gear`` asks for the next gear down (-inf in 1st)."""
        prv = str(int(gear) - 1)
        if (gear, prv) not in self.down:
            return float("-inf")
        return self._interp(self.down[(gear, prv)], throttle)

    def desired(self, gear: str, throttle: float, speed: float) -> str:
        """The gear the lines call for right now (no debounce), one step from ``gear``."""
        if gear not in GEARS:
            return gear
        if speed > self.upshift_speed(gear, throttle):
            return str(int(gear) + 1)
        if speed < self.downshift_speed(gear, throttle):
            return str(int(gear) - 1)
        return gear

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

    __slots__ = ("schedule", "_pending", "_since")

    def __init__(self, schedule: ShiftSchedule):
        self.schedule = schedule
        self._pending = None
        self._since = 0.0

    def reset(self):
        self._pending = None

    @property
    def pending(self):
        """(gear requested, time since) or None."""
        return self._pending

    def update(self, t: float, gear: str, throttle: float, speed: float):
        want = self.schedule.desired(gear, throttle, speed)
        if want == gear:
            self._pending = None
            return None
        if self._pending != want:
            self._pending = want
            self._since = t
        if t - self._since >= self.schedule.debounce - 1e-12:
            return want
        return None
