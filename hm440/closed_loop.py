"""ROS-free closed loop: the plant and the TCU in one process, in lockstep.

``run_closed_loop(scenario)`` builds the Powertrain for the scenario's model
variants (chapter 6: Woods friction, compliant shaft, fast actuator), and for
every control period (one plant step, 1 ms) hands the TCU the measured speeds
at time t (SPEED_NAMES order) and the driver's throttle, then advances the plant
one step with the TCU's pressure commands held -- the same exchange as the ROS
stack's lockstep mode. The result has the columns of
:class:`hm440_sim.simulate.SimResult` (trace.csv) plus, per row, the TCU's
commands, gear, target gear and phase, and the TCU's event and shift lists.

A scenario whose ``tcu.controller`` is ``profile`` (or ``controller="profile"``)
bypasses the TCU and replays the scenario's actuator profiles step by step,
which is what ``hm440 sim`` does in one call.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import numpy as np

from hm440_sim.config import ParamTree, load_params
from hm440_sim.friction import ELEMENTS
from hm440_sim.hybrid import eval_inputs, make_profiles
from hm440_sim.powertrain import COLUMNS, Powertrain
from hm440_sim.scenario import DRIVER_CHANNELS, Scenario, TcuSettings
from hm440_sim.simulate import SimResult, make_result
from hm440_sim.topics import GEAR_CODES, SPEED_COLUMNS

from hm440_tcu.tcu import TransmissionControlUnit

_SPEED_COLS = [COLUMNS.index(c) for c in SPEED_COLUMNS]
N_DRIVER = len(DRIVER_CHANNELS)


@dataclass
class ClosedLoopResult(SimResult):
    """SimResult plus the TCU's side: per-row commands, gear codes, phases; events and shifts."""

    commands: np.ndarray = None          # rows x 6, Pa, command applied over the step ending at the row
    gear: np.ndarray = None              # rows, GEAR_CODES of the TCU's gear at the row's start
    target_gear: np.ndarray = None
    phase: list = field(default_factory=list)
    events: list = field(default_factory=list)
    shifts: list = field(default_factory=list)
    tcu: object = None


def run_closed_loop(scenario: Scenario, params: ParamTree | None = None, controller: str | None = None,
                    plant: Powertrain | None = None, tcu: TransmissionControlUnit | None = None,
                    speed_filter=None) -> ClosedLoopResult:
    """Run ``scenario`` with the TCU in the loop (``controller`` overrides ``scenario.tcu.controller``).

    ``speed_filter(t, speeds) -> speeds`` (optional) alters what the TCU measures
    (noise, dropped samples) without touching the plant.
    """
    params = params or load_params()
    settings = scenario.tcu or TcuSettings()
    if controller is not None:
        settings = replace(settings, controller=controller)
    plant = plant or Powertrain(params, scenario.variants)
    state = plant.initial_state(scenario.initial)
    dt = plant.time_step
    n = int(round(scenario.duration / dt))
    use_tcu = settings.controller != "profile"
    if use_tcu and tcu is None:
        tcu = TransmissionControlUnit(params, settings, scenario.shifts, scenario.initial.gear, dt)
    profiles = make_profiles(scenario.channels())     # driver channels, then the elements'
    inputs = np.zeros(len(DRIVER_CHANNELS) + len(ELEMENTS))
    raw = np.zeros((n, len(COLUMNS)))
    commands = np.zeros((n, len(ELEMENTS)))
    gear = np.zeros(n, dtype=np.int64)
    target = np.zeros(n, dtype=np.int64)
    phase = [""] * n
    row = np.zeros((1, len(COLUMNS)))
    eval_inputs(*profiles, state.t, inputs)
    speeds = plant.observe(state, inputs[:N_DRIVER].tolist(), scenario.initial.actuator_states)[_SPEED_COLS]
    wall_plant = wall_tcu = 0.0
    for k in range(n):
        t = state.t
        eval_inputs(*profiles, t, inputs)      # the plant's own interpolation
        drv = inputs[:N_DRIVER].tolist()
        if use_tcu:
            measured = speeds if speed_filter is None else speed_filter(t, speeds.copy())
            c0 = time.perf_counter()
            cmd = tcu.step(t, measured, drv[0])
            wall_tcu += time.perf_counter() - c0
            gear[k] = GEAR_CODES[tcu.gear]
            target[k] = GEAR_CODES[tcu.target_gear]
            phase[k] = tcu.phase
        else:
            cmd = inputs[N_DRIVER:].copy()
        commands[k] = cmd
        c0 = time.perf_counter()
        plant.step(state, 1, drv, cmd, row)
        wall_plant += time.perf_counter() - c0
        raw[k] = row[0]
        speeds = row[0, _SPEED_COLS]
    base = make_result(scenario, plant, state, raw, wall_plant)
    stats = dict(base.stats, controller=settings.controller, tcu_us_per_step=1e6 * wall_tcu / max(n, 1))
    return ClosedLoopResult(base.scenario, base.columns, base.data, stats, base.wall_integration_s, base.params_file,
                            commands=commands, gear=gear, target_gear=target, phase=phase,
                            events=list(tcu.events) if use_tcu else [],
                            shifts=list(tcu.shifts) if use_tcu else [], tcu=tcu)
