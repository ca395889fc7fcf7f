"""Shift controllers behind one interface (hm440_tcu.interface), and their registry.

``make_controller(name, params, scenario, control_period)`` builds a registered
controller on the TCU's parameter tree (its belief). Adding one: a module of its
own with a ``build`` function, and a line in ``REGISTRY`` (docs/architecture.md).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from hm440_sim.config import ConfigError, ParamTree
from hm440_sim.identity_cache import IdentityCache
from hm440_sim.kinematics import Kinematics
from hm440_sim.scenario import Scenario

from ..tcu import TransmissionControlUnit
from . import open_loop, pid, smc
from ..interface import INPUTS, TORQUE_FEEDBACK, Controller, Measurements, ShiftingController, ShiftLaw, ShiftLawFamily
from .profile import ProfileReplay

__all__ = ["REGISTRY", "make_controller", "controller_names", "check_controller", "controller_measures", "Controller", "ShiftingController", "Measurements",
           "ShiftLaw", "ShiftLawFamily", "INPUTS", "TORQUE_FEEDBACK",
           "check_torque_feedback", "uses_torques", "DEFAULT_TORQUE_FEEDBACK"]


FAMILY_CACHE = 8             # shift-law families kept per registered controller (a study's belief is one tree)


@dataclass(frozen=True)
class Registered:
    """A registry entry: ``build(params, scenario, control_period, torques) -> Controller`` and
    what the controller measures (known before it is built: the launcher wires the graph by
    it); ``torque_feedback``: it also reads element torques, from the source ``torques``
    names (TORQUE_FEEDBACK)."""

    build: Callable
    measures: frozenset
    torque_feedback: bool = False


def shift_by_shift(family_class, torque_feedback: bool = False) -> Registered:
    """The TCU (schedule, sequencer, holding pressures) running the shift laws of
    ``family_class`` for the scenario's commanded shifts."""
    families = IdentityCache(FAMILY_CACHE)    # made once per tree: a family holds no state of a shift (its laws do)

    def build(params: ParamTree, scenario: Scenario, control_period: float, torques: str) -> Controller:
        kinematics = Kinematics.from_params(params)
        family = families.get((params,), lambda: family_class(params, kinematics, control_period, torques)
                              if torque_feedback else family_class(params, kinematics, control_period),
                              extra=(float(control_period), torques))
        return TransmissionControlUnit(params, family, scenario.shifts, scenario.initial.gear, control_period,
                                       schedule=scenario.tcu.schedule, kinematics=kinematics)
    return Registered(build, TransmissionControlUnit.base_measures | family_class.measures, torque_feedback)


REGISTRY = {
    "profile": Registered(lambda params, scenario, control_period, torques: ProfileReplay(scenario),
                          ProfileReplay.measures),
    "open": shift_by_shift(open_loop.OpenLoopFamily),
    "pid": shift_by_shift(pid.PidFamily),
    "smc": shift_by_shift(smc.SmcFamily, torque_feedback=True),
}
DEFAULT_TORQUE_FEEDBACK = "truth"


def controller_names() -> tuple:
    return tuple(REGISTRY)


def check_controller(name: str, where: str = "controller", field: str = "") -> str:
    """``name`` if registered, else a ConfigError naming ``where`` (a file) and ``field``."""
    if name not in REGISTRY:
        raise ConfigError(where, field, f"unknown controller {name!r} (registered: {', '.join(REGISTRY)})")
    return name


def check_torque_feedback(torques: str, where: str = "controller", field: str = "torques") -> str:
    """``torques`` if it names a torque feedback (TORQUE_FEEDBACK), else a ConfigError."""
    if torques not in TORQUE_FEEDBACK:
        raise ConfigError(where, field, f"unknown torque feedback {torques!r} (one of {', '.join(TORQUE_FEEDBACK)})")
    return torques


def controller_measures(name: str, torques: str = DEFAULT_TORQUE_FEEDBACK) -> frozenset:
    """What the registered controller ``name`` measures (interface.INPUTS), its element
    torques from ``torques`` if it reads any."""
    entry = REGISTRY[check_controller(name)]
    if entry.torque_feedback:
        return entry.measures | {TORQUE_FEEDBACK[check_torque_feedback(torques)]}
    return entry.measures


def uses_torques(name: str) -> bool:
    """Whether the registered controller ``name`` reads element torques."""
    return REGISTRY[check_controller(name)].torque_feedback


def make_controller(name: str, params: ParamTree, scenario: Scenario, control_period: float,
                    torques: str = DEFAULT_TORQUE_FEEDBACK) -> Controller:
    """The registered controller ``name`` for ``scenario``, built on ``params`` (the TCU's
    belief); a controller with torque feedback reads them from ``torques`` (TORQUE_FEEDBACK)."""
    return REGISTRY[check_controller(name)].build(params, scenario, control_period, check_torque_feedback(torques))
