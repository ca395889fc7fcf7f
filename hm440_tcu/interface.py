"""The shift-controller interface: what a TCU strategy measures and what it returns.

Two levels, as ros2_control separates a controller from the manager that wires it:

* :class:`Controller` -- a whole TCU strategy: once per control step it gets the
  step's :class:`Measurements` (every input stamped with the same state time) and
  returns one command per element (ELEMENTS order). It declares the inputs it
  needs in ``measures`` (a subset of :data:`INPUTS`); the ROS node subscribes to
  exactly those topics and pairs them by stamp, the ROS-free closed loop fills
  the same fields. ``profile`` (the scenario's actuator profiles) is one; every
  shift-by-shift strategy is a :class:`~hm440_tcu.tcu.TransmissionControlUnit`
  (schedule, sequencer, holding pressures) running a :class:`ShiftLaw`.
* :class:`ShiftLaw` -- how one shift's controlled elements are commanded, from
  the command to lock-up; :class:`ShiftLawFamily` makes one per shift. ``open``,
  ``pid`` and ``smc`` are families; a new controller is a new family in a module of
  its own plus a line in the registry (``hm440_tcu.controllers``).
"""
from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import Callable, ClassVar, NamedTuple

import numpy as np

from hm440_sim.jit import njit

# what a controller may measure, each a field of Measurements:
SPEEDS, DRIVER, TORQUE_ESTIMATE, TORQUE_TRUTH = "speeds", "driver", "torque_estimate", "torque_truth"
INPUTS = (SPEEDS, DRIVER, TORQUE_ESTIMATE, TORQUE_TRUTH)
# where a controller with torque feedback reads its element torques: the plant's (an
# oracle) or an estimator's
TORQUE_FEEDBACK = {"truth": TORQUE_TRUTH, "estimate": TORQUE_ESTIMATE}


@dataclass(frozen=True)
class Measurements:
    """One control step's inputs, all of the state at time ``t`` (s).

    speeds: topics.SPEED_NAMES order, rad/s (always present: the state's own message);
    driver: topics.DRIVER_NAMES order (throttle deg, A/F, spark deg);
    torque_estimate: an estimator's element torques, ELEMENTS order, N*m;
    torque_truth: the plant's element torques, ELEMENTS order, N*m (oracle studies only).
    A field a controller did not declare may be None.
    """

    t: float
    speeds: np.ndarray
    driver: np.ndarray | None = None
    torque_estimate: np.ndarray | None = None
    torque_truth: np.ndarray | None = None

    @property
    def throttle(self) -> float:
        return float(self.driver[0])


class Controller(ABC):
    """A TCU strategy: one command per element per control step (module docstring)."""

    measures: frozenset = frozenset({SPEEDS})

    def __init__(self):
        self.warnings: list = []        # what the adapter should report (/diagnostics), oldest first

    @abstractmethod
    def step(self, m: Measurements) -> np.ndarray:
        """Commands for the state ``m`` describes: ELEMENTS order, in the actuator's unit."""


class ShiftingController(Controller):
    """A controller that decides the gear: the gear it is in, the one it shifts to and the
    shift's phase after each step (the /hm440/gear topic), and its shifts' events and
    records. A controller that only answers with pressures (a recorded command) is a
    plain :class:`Controller`; its runs have no gear of their own."""

    gear: str
    target_gear: str
    phase: str

    def __init__(self):
        super().__init__()
        self.events: list = []          # ShiftEvent, in order
        self.shifts: list = []          # ShiftRecord, in order


class ShiftLaw(ABC):
    """How the controlled elements of one shift in progress are commanded."""

    controlled: tuple = ()      # elements it commands from the command to lock-up
    # after lock-up the TCU ramps them to holding pressure (oncoming) or zero (off-going)
    # over this time; math.inf: the law itself keeps commanding them (a profile)
    lockup_ramp: float = 0.0
    # s after the command when the law has done its part (a profile's end); None: at lock-up
    end: float | None = None
    # what the law reports of itself once something changed it (e.g. a fallback); '' = nothing
    note: str = ""

    @abstractmethod
    def pressures(self, tau: float, m: Measurements, w_out: float, progress: float) -> dict:
        """{element: command} at ``tau`` s after the command; ``w_out`` the TCU's output speed
        low-passed below the drive-shaft mode, ``progress`` the measured shift progress."""

    def lockup_decay(self, element: str) -> float:
        """The decay rate sigma (1/s) of ``element``'s lock-up ramp (lockup_fraction); 0: linear."""
        return 0.0

    def lockup_fraction(self, element: str, x: float) -> float:
        """How far, 0..1, ``element`` has gone from its command at lock-up to its target
        (holding or zero) ``x`` s into the lock-up ramp (ramp_fraction with lockup_decay)."""
        return ramp_fraction(self.lockup_decay(element), self.lockup_ramp, x)


@njit
def ramp_fraction(decay, ramp, x):
    """How far, 0..1, a lock-up ramp of ``ramp`` s has gone ``x`` s in: linear, f = x / ramp,
    for ``decay`` <= 0; else at a rate decaying as exp(-decay x),
    f = (1 - exp(-decay x)) / (1 - exp(-decay ramp)) (docs/smc.md)."""
    if ramp <= 0.0:
        return 1.0
    if decay <= 0.0:
        return min(1.0, x / ramp)
    return min(1.0, (1.0 - math.exp(-decay * x)) / (1.0 - math.exp(-decay * ramp)))


class ShiftLawFamily(ABC):
    """Makes the :class:`ShiftLaw` of each shift it covers; built as
    ``Family(params, kinematics, control_period)`` on the TCU's belief."""

    name: ClassVar[str]
    measures: frozenset = frozenset()       # beyond the speeds and driver inputs every TCU reads
    # the notes its laws make of themselves (ShiftLaw.note), the code CompiledLaw.pressures
    # returns indexing them; the first is "" (nothing said)
    law_notes: tuple = ("",)

    @abstractmethod
    def covers(self, from_gear: str, to_gear: str) -> bool:
        """Whether it has a law for this shift (others are engaged at once)."""

    @abstractmethod
    def start(self, from_gear: str, to_gear: str, power_on: bool) -> ShiftLaw:
        """The law of a shift commanded now."""

    def compiled_law(self) -> "CompiledLaw | None":
        """The family's compiled kernels (:class:`CompiledLaw`), which let its runs go
        through the compiled loop (hm440.fast_loop); None: its laws run in Python only."""
        return None


class CompiledLaw(NamedTuple):
    """What a shift-law family gives the compiled loop: its laws' arithmetic as two
    @njit kernels on its own records, the same arithmetic its Python laws run.

    tables: a namedtuple of arrays, read-only, of a class of the family's own (the
    compiled loop is compiled once per pair of kernels; on disk it is keyed by these
    records' classes, hm440.fast_loop.compiled_loop);
    new_state(): a namedtuple of arrays, one shift's state, changed in place;
    start(tables, state, shift, power_on): a shift commanded now (``shift``: its index
    in the family's ``shift_index``, {(from gear, to gear): index}, which a compiled
    family keeps; ``power_on``: a bool);
    pressures(tables, state, tau, speeds, torques, w_out, progress, out): the controlled
    elements' pressures ``tau`` s after the command into ``out`` (ELEMENTS order, Pa;
    the others NaN), as :meth:`ShiftLaw.pressures` (speeds: SPEED_NAMES order;
    torques: the element torques the family measures, ELEMENTS order, N*m, whatever
    else); returns the law's note now, as a code into the family's ``law_notes`` (0:
    none)."""

    tables: tuple
    new_state: Callable
    start: Callable
    pressures: Callable
