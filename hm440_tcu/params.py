"""Reading the ``tcu:`` section of the parameter file; speed and gear names.

Every leaf is ``{value, unit, source}`` as in the rest of ``hm440.yaml``; lists
(schedule tables, profiles, element sets) are leaves whose value is a list.
Errors are :class:`hm440_sim.config.ConfigError` naming the file and the field.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from hm440_sim.config import ConfigError, ParamSection, ParamTree
from hm440_sim.friction import ELEMENTS
from hm440_sim.jit import njit
from hm440_sim.topics import SPEED_NAMES

GEARS = ("1", "2", "3", "4")            # forward gears the schedule moves between
ALL_GEARS = ("N", "1", "2", "3", "4", "R")
SHIFT_KEYS = ("1-2", "2-3", "3-4", "4-3", "3-2", "2-1")   # the shifts a shift law is calibrated for
SPEED_INDEX = {name: i for i, name in enumerate(SPEED_NAMES)}
I_ENGINE, I_TURBINE, I_OUTPUT, I_WHEEL = (SPEED_INDEX[n] for n in ("engine", "turbine", "carrier2_ring1", "wheel"))


def leaf(sec: ParamSection, name: str) -> Any:
    """The value of a ``{value, unit, source}`` leaf (any type)."""
    return sec._leaf(name)["value"]          # validates unit and source


def number_list(sec: ParamSection, name: str, minimum: float | None = None,
                maximum: float | None = None, length: int | None = None) -> tuple:
    value = leaf(sec, name)
    field = f"{sec.prefix}.{name}"
    if not isinstance(value, list) or not value:
        raise ConfigError(sec.path, field, "expected a non-empty list of numbers")
    out = []
    for i, v in enumerate(value):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
            raise ConfigError(sec.path, f"{field}[{i}]", f"expected a finite number, got {v!r}")
        if minimum is not None and v < minimum or maximum is not None and v > maximum:
            raise ConfigError(sec.path, f"{field}[{i}]", f"{v} is outside [{minimum}, {maximum}]")
        out.append(float(v))
    if length is not None and len(out) != length:
        raise ConfigError(sec.path, field, f"expected {length} values, got {len(out)}")
    return tuple(out)


def element_list(sec: ParamSection, name: str) -> tuple:
    value = leaf(sec, name)
    field = f"{sec.prefix}.{name}"
    if not isinstance(value, list) or any(e not in ELEMENTS for e in value):
        raise ConfigError(sec.path, field, f"expected a list of elements from {', '.join(ELEMENTS)}")
    return tuple(value)


def profile(sec: ParamSection, name: str, upper: float) -> tuple[np.ndarray, np.ndarray]:
    """A ``[[t, value], ...]`` leaf: times non-decreasing from 0, values in [0, upper]."""
    value = leaf(sec, name)
    field = f"{sec.prefix}.{name}"
    if not isinstance(value, list) or not value:
        raise ConfigError(sec.path, field, "expected a list of [t, value] pairs")
    times, values = [], []
    for i, pair in enumerate(value):
        where = f"{field}[{i}]"
        if not isinstance(pair, (list, tuple)) or len(pair) != 2 or any(
                isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) for x in pair):
            raise ConfigError(sec.path, where, f"expected [t, value] numbers, got {pair!r}")
        t, v = float(pair[0]), float(pair[1])
        if t < 0.0 or (times and t < times[-1]):
            raise ConfigError(sec.path, where, f"time {t} is negative or goes backwards")
        if not 0.0 <= v <= upper:
            raise ConfigError(sec.path, where, f"{v} is outside [0, {upper}]")
        times.append(t)
        values.append(v)
    return np.array(times), np.array(values)


def shift_pair(key: str) -> tuple[str, str]:
    """'1-2' -> ('1', '2')."""
    a, b = key.split("-")
    return a, b


class ElementSlip:
    """An element's slip from the measured speeds: side a - side b (the case at rest)."""

    __slots__ = ("i_a", "i_b")

    def __init__(self, kinematics, element: str):
        a, b = kinematics.connects[element]
        self.i_a, self.i_b = SPEED_INDEX.get(a, -1), SPEED_INDEX.get(b, -1)

    def __call__(self, speeds) -> float:
        return element_slip(speeds, self.i_a, self.i_b)


@njit
def element_slip(speeds, i_a, i_b):
    """speeds[i_a] - speeds[i_b], a side at -1 being the case (at rest)."""
    return (speeds[i_a] if i_a >= 0 else 0.0) - (speeds[i_b] if i_b >= 0 else 0.0)


def tcu_section(params: ParamTree) -> ParamSection:
    return params.section("tcu")


def line_pressure(params: ParamTree) -> float:
    return params.section("hydraulics").number("line_pressure", positive=True)
