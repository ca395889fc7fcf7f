"""The ROS-free lockstep loop: the plant, an estimator and a controller in one process.

One control step k (period: the plant's time step times ``substeps``), exactly the
stack's lockstep exchange (docs/architecture.md, "One control step"):

1. the plant's state at t_k gives the measured speeds: the trace row's speeds through
   the plant's speed sensors (hm440_sim.sensors: exact unless the truth tree says
   otherwise) and the scenario's sensor faults;
2. the estimator, if any, updates with them and the command applied over the step
   into t_k (u_(k-1); before the first, the scenario's initial actuator states);
3. the controller gets the Measurements of t_k -- the time as a stamp carries it
   (topics.stamp_time), the speeds, the driver inputs, the estimate, the plant's
   element torques for an oracle -- and returns u_k;
4. the plant advances one period with u_k (through the scenario's valve and link faults,
   hm440_sim.faults) and the driver inputs held.

The plant is built on the truth tree, the controller and the estimator on the
belief tree (by default the same file without the truth's overrides). The result
has the columns of :class:`hm440_sim.simulate.SimResult` (trace.csv) plus, per
control step, the stamp times, commands, estimates, gear, target gear and phase,
and the controller's event and shift lists. ``hm440 bag resim`` runs the same loop
with the recorded commands as the controller (:class:`RecordedCommands`).
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from hm440.fast_loop import fusable, run_fused
from hm440_observer.estimator import TorqueEstimator, make_estimator
from hm440_sim.columns import COLUMNS, ELEMENT_TORQUES
from hm440_sim.config import ParamTree, load_params
from hm440_sim.faults import Faults, wear_scale
from hm440_sim.friction import ELEMENTS
from hm440_sim.powertrain import Powertrain
from hm440_sim.scenario import ACTUATOR_RELEASED, Scenario
from hm440_sim.sensors import SpeedSensors
from hm440_sim.simulate import SimResult, make_result
from hm440_sim.topics import GEAR_CODES, SPEED_IN_ROW, stamp_ns_of, stamp_time, valid_speeds
from hm440_tcu.controllers import DEFAULT_TORQUE_FEEDBACK, Controller, Measurements, ShiftingController, \
    make_controller
from hm440_tcu.interface import TORQUE_ESTIMATE, TORQUE_TRUTH



@dataclass
class ClosedLoopResult(SimResult):
    """SimResult plus the controller's side, per control step: stamp times, commands,
    estimates, gear codes, phases; and its events and shifts."""

    control_t: np.ndarray = None         # steps, s: the time each controller step ran on
    control_speeds: np.ndarray = None    # steps x 7: the speeds it measured (SPEED_NAMES)
    commands: np.ndarray = None          # steps x 6, the command answering the state at control_t
    estimates: np.ndarray | None = None  # steps x 6, N*m (None: no estimator)
    # steps: GEAR_CODES of the controller's gear and target after its step, its phase; all
    # three None for a controller that decides no gear (not a ShiftingController)
    gear: np.ndarray | None = None
    target_gear: np.ndarray | None = None
    phase: list | None = field(default_factory=list)
    events: list = field(default_factory=list)
    shifts: list = field(default_factory=list)
    tcu: object = None                   # the controller
    observer: object = None              # the estimator (None: none)

    @property
    def step_end_t(self) -> np.ndarray:
        """The trace time at the end of each control step (the row its command led to)."""
        substeps = self.data.shape[0] // max(len(self.commands), 1)
        return self.column("t")[substeps - 1::substeps]

    @property
    def row_commands(self) -> np.ndarray:
        """The command applied over the step ending at each trace row (rows x 6)."""
        return np.repeat(self.commands, self.data.shape[0] // max(len(self.commands), 1), axis=0)


class RecordedCommands(Controller):
    """A controller that answers each state with a recorded command (``commands[stamp_ns]``);
    it decides no gear (the run's gear, target and phase are None)."""

    def __init__(self, commands: dict):
        super().__init__()
        self.commands = commands

    def step(self, m: Measurements) -> np.ndarray:
        return np.asarray(self.commands[stamp_ns_of(m.t)], dtype=float)


def belief_of(truth: ParamTree) -> ParamTree:
    """The controller's default belief: the truth's file without the truth's overrides."""
    return load_params(truth.path) if truth.overrides else truth


def run_closed_loop(scenario: Scenario, params: ParamTree | None = None, controller: str | None = None,
                    belief: ParamTree | None = None, estimator: str | None = None, rate_hz: float | None = None,
                    plant: Powertrain | None = None, tcu: Controller | None = None,
                    speed_filter: Callable | None = None, driver_at: Callable | None = None,
                    stop_after: int | None = None, torques: str = DEFAULT_TORQUE_FEEDBACK,
                    fused: bool | None = None) -> ClosedLoopResult:
    """Run ``scenario`` in lockstep (module docstring).

    params: the plant's truth (default: the packaged file); belief: the controller's and
    the estimator's (default belief_of(params)); controller: a registered name (default
    the scenario's) unless ``tcu`` gives the controller itself; estimator: a registered
    name or None (a controller that measures torque estimates needs one); rate_hz: the
    control rate (default one step per plant time step); ``speed_filter(t, speeds)``
    alters what the controller and the estimator measure (noise, dropped samples), not
    the plant; ``driver_at(t)`` replaces the scenario's driver inputs; ``stop_after``
    ends after that many control steps; ``torques``: where a controller with torque feedback
    reads them (hm440_tcu.interface.TORQUE_FEEDBACK: the plant's, or the estimator's);
    ``fused``: run the plant and the compiled TCU in one compiled loop (hm440.fast_loop, the
    same results): None when the run allows it (fast_loop.fusable), True requires it
    (ValueError saying why not), False never.
    """
    params = params or load_params()
    belief = belief or belief_of(params)
    plant = plant or Powertrain(params, scenario.variants, wear=wear_scale(scenario.faults))
    dt = plant.time_step
    substeps = plant.substeps_for(rate_hz)
    period = substeps * dt
    faults = Faults(scenario.faults, period, scenario.initial.actuator_states,
                    params.section("link").number("command_timeout", positive=True),
                    ACTUATOR_RELEASED[scenario.variants.actuator])
    sensors = SpeedSensors.from_params(plant.params, period, faults)      # the plant's own (truth)
    if tcu is None:
        tcu = make_controller(controller or scenario.tcu.controller, belief, scenario, period, torques)
    if TORQUE_ESTIMATE in tcu.measures and estimator is None:
        raise ValueError(f"controller {controller!r} measures torque estimates: name an estimator")
    observer: TorqueEstimator | None = make_estimator(estimator, belief, scenario.variants) if estimator else None
    why_not = fusable(tcu, observer, sensors, faults, speed_filter, driver_at) if fused is not False else "off"
    if fused and why_not:
        raise ValueError(f"the fused loop cannot run this: {why_not}")
    driver_at = driver_at or scenario.driver_at
    state = plant.initial_state(scenario.initial)
    steps = int(round(scenario.duration / period)) if stop_after is None else int(stop_after)
    raw = np.zeros((steps * substeps, len(COLUMNS)))
    commands = np.zeros((steps, len(ELEMENTS)))
    estimates = np.zeros((steps, len(ELEMENTS))) if observer else None
    control_t = np.zeros(steps)
    control_speeds = np.zeros((steps, len(SPEED_IN_ROW)))
    gear = np.zeros(steps, dtype=np.int64)
    target = np.zeros(steps, dtype=np.int64)
    phase = [""] * steps
    previous = np.array(scenario.initial.actuator_states, dtype=float)
    last_estimate = np.zeros(len(ELEMENTS))
    row = plant.observe(state, driver_at(state.t).tolist(), previous)
    oracle = TORQUE_TRUTH in tcu.measures
    shifting = isinstance(tcu, ShiftingController)
    wall_plant = wall_tcu = 0.0
    if not why_not:
        phase, wall_plant = run_fused(plant, state, tcu, observer, sensors, scenario, substeps, steps, row, previous,
                                      dict(raw=raw, commands=commands, control_t=control_t,
                                           control_speeds=control_speeds, gear=gear, target=target,
                                           estimates=estimates))
    for k in range(steps if why_not else 0):
        t = stamp_time(state.t)
        drv = driver_at(state.t)
        speeds = sensors.measure(state.t, row[SPEED_IN_ROW])
        if speed_filter is not None:
            speeds = speed_filter(t, speeds.copy())
        c0 = time.perf_counter()
        estimate = None
        good = valid_speeds(speeds)     # bad speeds: the last estimate and command again, as the nodes do
        if observer is not None:
            if good:
                last_estimate = observer.update(t, speeds, previous)
            estimate = estimates[k] = last_estimate
        if good:
            m = Measurements(t, speeds, drv, estimate, row[ELEMENT_TORQUES].copy() if oracle else None)
            cmd = np.asarray(tcu.step(m), dtype=float)
        else:
            cmd = previous.copy()
        wall_tcu += time.perf_counter() - c0
        control_t[k] = t
        control_speeds[k] = speeds
        commands[k] = cmd
        if shifting:
            gear[k], target[k], phase[k] = GEAR_CODES[tcu.gear], GEAR_CODES[tcu.target_gear], tcu.phase
        c0 = time.perf_counter()
        out = raw[k * substeps:(k + 1) * substeps]
        plant.step(state, substeps, drv.tolist(), faults.applied(state.t, cmd), out)
        wall_plant += time.perf_counter() - c0
        row = out[-1]
        previous = cmd
    base = make_result(scenario, plant, state, raw, wall_plant)
    stats = dict(base.stats, controller=controller or scenario.tcu.controller,
                 # fused: the TCU runs inside the plant's loop, not timed apart
                 controller_us_per_step=1e6 * wall_tcu / max(steps, 1) if why_not else None,
                 commands_lost=faults.lost,
                 fused_loop=not why_not)
    return ClosedLoopResult(base.scenario, base.columns, base.data, stats, base.wall_integration_s, base.params_file,
                            base.params_overrides, control_t=control_t, control_speeds=control_speeds, commands=commands, estimates=estimates,
                            gear=gear if shifting else None, target_gear=target if shifting else None,
                            phase=phase if shifting else None, events=list(tcu.events) if shifting else [],
                            shifts=list(tcu.shifts) if shifting else [], tcu=tcu, observer=observer)
