"""Shift controllers behind one interface (hm440_tcu.interface), and their registry.

``make_controller(name, params, scenario, control_period)`` builds a registered
controller on the TCU's parameter tree (its belief). Adding one: a module of its
own with a ``build`` function, and a line in ``REGISTRY`` (docs/architecture.md).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

from hm440_sim.config import ConfigError, ParamTree
from hm440_sim.kinematics import Kinematics
from hm440_sim.scenario import Scenario

from ..tcu import TransmissionControlUnit
from . import open_loop, pid
from ..interface import INPUTS, Controller, Measurements, ShiftLaw, ShiftLawFamily
from .profile import ProfileReplay

__all__ = ["REGISTRY", "make_controller", "controller_names", "check_controller", "controller_measures", "Controller", "Measurements",
           "ShiftLaw", "ShiftLawFamily", "INPUTS"]


@dataclass(frozen=True)
class Registered:
    """A registry entry: ``build(params, scenario, control_period) -> Controller`` and what
    the controller measures (known before it is built: the launcher wires the graph by it)."""

    build: Callable
    measures: frozenset


def shift_by_shift(family_class) -> Registered:
    """The TCU (schedule, sequencer, holding pressures) running the shift laws of
    ``family_class`` for the scenario's commanded shifts."""
    def build(params: ParamTree, scenario: Scenario, control_period: float) -> Controller:
        kinematics = Kinematics.from_params(params)
        family = family_class(params, kinematics, control_period)
        return TransmissionControlUnit(params, family, scenario.shifts, scenario.initial.gear, control_period,
                                       schedule=scenario.tcu.schedule, kinematics=kinematics)
    return Registered(build, TransmissionControlUnit.base_measures | family_class.measures)


REGISTRY = {
    "profile": Registered(lambda params, scenario, control_period: ProfileReplay(scenario), ProfileReplay.measures),
    "open": shift_by_shift(open_loop.OpenLoopFamily),
    "pid": shift_by_shift(pid.PidFamily),
}


def controller_names() -> tuple:
    return tuple(REGISTRY)


def check_controller(name: str, where: str = "controller", field: str = "") -> str:
    """``name`` if registered, else a ConfigError naming ``where`` (a file) and ``field``."""
    if name not in REGISTRY:
        raise ConfigError(where, field, f"unknown controller {name!r} (registered: {', '.join(REGISTRY)})")
    return name


def controller_measures(name: str) -> frozenset:
    """What the registered controller ``name`` measures (interface.INPUTS)."""
    return REGISTRY[check_controller(name)].measures


def make_controller(name: str, params: ParamTree, scenario: Scenario, control_period: float) -> Controller:
    """The registered controller ``name`` for ``scenario``, built on ``params`` (the TCU's belief)."""
    return REGISTRY[check_controller(name)].build(params, scenario, control_period)
