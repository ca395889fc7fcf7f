"""Speed sensors: what the TCU and the observer measure of the member speeds.

The seed measures every speed exactly. Real sensors lag, are noisy and resolve a
finite step (a toothed wheel counted over a window). Every control step (period T):

    y_k = y_(k-1) + (1 - exp(-T / tau)) (x_k - y_(k-1))     first-order lag (exact if x was x_k over the step into t_k)
    m_k = q round((y_k + n_k) / q),  n_k ~ N(0, sigma)       noise, then the resolution q

with y_0 = x_0. ``sensors`` in the parameter file (the plant's truth: they are the car's
sensors) gives sigma, q and tau; all zero by default (and for a parameter file without
the section), and then m_k = x_k bit for bit. The lag runs at the control period.
The truth (/hm440/truth, trace.csv) stays exact. The run's sensor faults (faults.py)
act on m_k: SpeedSensors.measure is the one reading the plant node and the ROS-free
loop both take, so the stack publishes what the loop measured.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .config import ParamTree

NOISE_STREAM = 0x5E750              # the noise's own stream beside the seed (faults use theirs)


@dataclass(frozen=True)
class SensorSettings:
    speed_noise_sd: float           # rad/s
    speed_resolution: float         # rad/s
    speed_lag: float                # s
    seed: int

    @classmethod
    def from_params(cls, params: ParamTree) -> "SensorSettings":
        if "sensors" not in params.raw:         # a file from before the section: exact sensors
            return cls(0.0, 0.0, 0.0, 0)
        sec = params.section("sensors")
        return cls(sec.number("speed_noise_sd", minimum=0.0), sec.number("speed_resolution", minimum=0.0),
                   sec.number("speed_lag", minimum=0.0), sec.integer("seed", minimum=0))

    @property
    def ideal(self) -> bool:
        return self.speed_noise_sd == 0.0 and self.speed_resolution == 0.0 and self.speed_lag == 0.0


class SpeedSensors:
    """The seven speed sensors of one run, sampled once per control step of ``period`` s."""

    def __init__(self, settings: SensorSettings, period: float, faults=None):
        self.settings = settings
        self.faults = faults            # faults.Faults of the run, or None
        self.ideal = settings.ideal
        self.gain = 1.0 - math.exp(-period / settings.speed_lag) if settings.speed_lag > 0 else 1.0
        self.rng = np.random.default_rng([settings.seed, NOISE_STREAM])
        self.lagged: np.ndarray | None = None

    @classmethod
    def from_params(cls, params: ParamTree, period: float, faults=None) -> "SpeedSensors":
        return cls(SensorSettings.from_params(params), period, faults)

    def measure(self, t: float, speeds) -> np.ndarray:
        """What is read at ``t`` of the true speeds x_k: m_k (module docstring), then the
        sensor faults; call once per control step."""
        read = self._read(speeds)
        return self.faults.measured(t, read) if self.faults is not None else read

    def _read(self, speeds) -> np.ndarray:
        if self.ideal:
            return speeds
        x = np.array(speeds, dtype=float)
        if self.lagged is None:
            self.lagged = x
        else:
            self.lagged = self.lagged + self.gain * (x - self.lagged)
        y = self.lagged.copy()
        s = self.settings
        if s.speed_noise_sd > 0:
            y += self.rng.normal(0.0, s.speed_noise_sd, y.shape)
        if s.speed_resolution > 0:
            y = s.speed_resolution * np.round(y / s.speed_resolution)
        return y
