"""The torque-estimator interface and its registry (the pattern the shift controllers follow).

An estimator is built on the observer's parameter tree (its belief) and updated once
per state: ``update(t, speeds, command)`` with the measured speeds of the state at
``t`` (topics.SPEED_NAMES order, rad/s) and the command in force over the step into
that state (the answer to the previous state, ELEMENTS order) -- so an estimate never
depends on the command it may feed. It returns the element torques, ELEMENTS order,
N*m. Adding one: a module with a TorqueEstimator subclass, and a line in REGISTRY.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from collections import namedtuple
from typing import Callable, NamedTuple

import numpy as np

from hm440_sim.config import ConfigError, ParamTree
from hm440_sim.jit import njit
from hm440_sim.powertrain import Variants


class CompiledEstimator(NamedTuple):
    """What an estimator gives the compiled loop (hm440.fast_loop): its update as an @njit
    kernel on records of its own, the arithmetic its Python ``update`` runs.

    tables: a namedtuple of arrays, read-only (the loop is compiled once per kernel);
    state: the estimator's own state records (a namedtuple of arrays), stepped in place,
    so the estimator object holds the run's final state afterwards;
    update(tables, state, t, speeds, command, torques): TorqueEstimator.update of the
    state at ``t`` into ``torques`` (ELEMENTS order, N*m)."""

    tables: tuple
    state: tuple
    update: Callable


class TorqueEstimator(ABC):
    """Element torques from what a TCU measures (module docstring)."""

    @abstractmethod
    def update(self, t: float, speeds: np.ndarray, command: np.ndarray) -> np.ndarray:
        """Estimated torques of the state at ``t`` (ELEMENTS order, N*m)."""

    def compiled(self) -> CompiledEstimator | None:
        """The estimator's compiled kernel, which lets its runs go through the compiled
        loop; None: it runs in Python only."""
        return None


NoEstimate = namedtuple("NoEstimate", "none")


@njit
def no_estimate(tables, state, t, speeds, command, torques):
    """The compiled loop's estimator when none runs: nothing."""


NO_ESTIMATOR = CompiledEstimator(NoEstimate(np.zeros(1)), NoEstimate(np.zeros(1)), no_estimate)


def _thau(params: ParamTree, variants: Variants) -> TorqueEstimator:
    from .thau import ThauObserver
    return ThauObserver(params, variants)


def _kalman(params: ParamTree, variants: Variants) -> TorqueEstimator:
    from .kalman import KalmanEstimator
    return KalmanEstimator(params, variants)


REGISTRY = {"thau": _thau, "kalman": _kalman}
DEFAULT_ESTIMATOR = "thau"      # what the stack's observer runs unless told otherwise


def estimator_names() -> tuple:
    return tuple(REGISTRY)


def make_estimator(name: str, params: ParamTree, variants: Variants = Variants()) -> TorqueEstimator:
    """The registered estimator ``name`` on ``params`` (the observer's belief)."""
    if name not in REGISTRY:
        raise ConfigError("estimator", name, f"unknown estimator (registered: {', '.join(REGISTRY)})")
    return REGISTRY[name](params, variants)
