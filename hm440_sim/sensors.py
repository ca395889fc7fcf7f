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
from collections import namedtuple
from dataclasses import dataclass

import numpy as np

from .config import ParamTree
from .jit import float_record_dtype, make_records, njit, record_rows
from .topics import SPEED_NAMES

NOISE_STREAM = 0x5E750              # the noise's own stream beside the seed (faults use theirs)
N_SPEEDS = len(SPEED_NAMES)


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


# the compiled read's records: the settings (the lag's gain per control step, sigma, q; ideal
# 1: m_k = x_k) and the state: the lagged readings, whether they started, the noise drawn
# ahead (rows of n_k) and the next row to use
SENSOR_SETTINGS_FIELDS = ("ideal", "gain", "noise_sd", "resolution")
SENSOR_CLOCK_FIELDS = ("started", "noise_row")
SensorState = namedtuple("SensorState", "clock lagged noise")


@njit
def sensor_read(settings, state, speeds, out):
    """m_k of the true speeds x_k into ``out`` (module docstring), the noise from the next
    row of ``state.noise``."""
    st, clock = settings[0], state.clock[0]
    if st.ideal != 0.0:
        out[:] = speeds
        return
    lagged = state.lagged
    if clock.started == 0.0:
        lagged[:] = speeds
        clock.started = 1.0
    else:
        for i in range(lagged.shape[0]):
            lagged[i] = lagged[i] + st.gain * (speeds[i] - lagged[i])
    out[:] = lagged
    if st.noise_sd > 0.0:
        row = int(clock.noise_row)
        for i in range(out.shape[0]):
            out[i] += state.noise[row, i]
        clock.noise_row = row + 1
    if st.resolution > 0.0:
        for i in range(out.shape[0]):
            out[i] = st.resolution * np.rint(out[i] / st.resolution)


class SpeedSensors:
    """The seven speed sensors of one run, sampled once per control step of ``period`` s
    (the compiled sensor_read on ``settings_record`` and ``state``)."""

    def __init__(self, settings: SensorSettings, period: float, faults=None):
        self.settings = settings
        self.faults = faults            # faults.Faults of the run, or None
        self.ideal = settings.ideal
        self.gain = 1.0 - math.exp(-period / settings.speed_lag) if settings.speed_lag > 0 else 1.0
        self.rng = np.random.default_rng([settings.seed, NOISE_STREAM])
        self.settings_record = make_records(SENSOR_SETTINGS_FIELDS, [(
            1.0 if self.ideal else 0.0, self.gain, settings.speed_noise_sd, settings.speed_resolution)])
        self.state = SensorState(record_rows(np.zeros(1, dtype=float_record_dtype(SENSOR_CLOCK_FIELDS))),
                                 np.zeros(N_SPEEDS), np.zeros((1, N_SPEEDS)))

    @classmethod
    def from_params(cls, params: ParamTree, period: float, faults=None) -> "SpeedSensors":
        return cls(SensorSettings.from_params(params), period, faults)

    @property
    def lagged(self) -> np.ndarray | None:
        """The lagged readings y_k (None before the first read)."""
        return self.state.lagged if self.state.clock["started"][0] else None

    def draw_noise(self, rows: int):
        """The noise of the next ``rows`` reads, drawn now (the same numbers, in the same
        order, as one draw per read): the compiled loop reads them."""
        if self.settings.speed_noise_sd > 0:
            noise = self.rng.normal(0.0, self.settings.speed_noise_sd, (rows, N_SPEEDS))
        else:
            noise = np.zeros((1, N_SPEEDS))
        self.state = self.state._replace(noise=noise)
        self.state.clock["noise_row"] = 0.0

    def measure(self, t: float, speeds) -> np.ndarray:
        """What is read at ``t`` of the true speeds x_k: m_k (module docstring), then the
        sensor faults; call once per control step."""
        read = self._read(speeds)
        return self.faults.measured(t, read) if self.faults is not None else read

    def _read(self, speeds) -> np.ndarray:
        if self.ideal:
            return speeds
        if self.settings.speed_noise_sd > 0:
            self.draw_noise(1)
        out = np.zeros(N_SPEEDS)
        sensor_read(self.settings_record, self.state, np.asarray(speeds, dtype=float), out)
        return out
