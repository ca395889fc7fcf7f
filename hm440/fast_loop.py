"""The compiled loop: the plant and a compiled TCU in one numba loop (docs/performance.md).

hm440.closed_loop's lockstep exchange, step for step, with no Python between the
steps: the plant's compiled step (hm440_sim.powertrain), the TCU's compiled step
(hm440_tcu.tcu: filter, commanded shifts, sequencer, lock-up ramp) and the shift
law's compiled kernels -- the very functions the Python TCU calls one step at a
time, so there is one copy of the logic and the two loops give bit-identical
results (tests/test_fast_loop.py).

The loop names no controller: a shift-law family that gives
:class:`~hm440_tcu.interface.CompiledLaw` kernels (``family.compiled_law()``) runs
here, the loop compiled once per family's kernels with them as its globals (as
hm440_sim.hybrid compiles the stepper once per system), and cached on disk.

Besides the law it runs the TCU's shift schedule (hm440_tcu.schedule), the speed
sensors (hm440_sim.sensors: lag, noise, resolution) and an estimator that gives a
:class:`~hm440_observer.estimator.CompiledEstimator` (``estimator.compiled()``), all
through the kernels their Python objects call. It runs when nothing in the run needs
Python per step (:func:`fusable` says why not): no estimator without kernels, no
scenario faults, no speed filter, the scenario's own driver inputs and the TCU's own
step. Anything else runs the Python loop.

The loop returns to Python only to empty the TCU's event log (when it fills), to draw
the next chunk of sensor noise, and at the end; the events and shift records come out
as the Python TCU makes them.
"""
from __future__ import annotations

import math
import time
from collections import namedtuple

import numpy as np

from hm440_sim.hybrid import eval_inputs, in_scope
from hm440_sim.identity_cache import IdentityCache
from hm440_sim.jit import COMPILED_PACKAGES, njit
from hm440_observer.estimator import NO_ESTIMATOR, CompiledEstimator
from hm440_sim.columns import C_TORQUE
from hm440_sim.powertrain import advance_arrays_with
from hm440_sim.scenario import N_DRIVER
from hm440_sim.sensors import SpeedSensors, sensor_read
from hm440_sim.topics import GEAR_CODES, SPEED_IN_ROW, SPEED_LIMIT, stamp_seconds
from hm440_tcu.interface import TORQUE_ESTIMATE, CompiledLaw
from hm440_tcu.layout import FIRST_FORWARD, LAST_FORWARD, SOURCE_COMMANDED, SOURCE_SCHEDULE, TI_ACTIVE, \
    TI_GEAR, TI_N_EVENTS, TI_PHASE, TI_TARGET, TS_CMD, TS_OUTPUT_SPEED, TS_PROGRESS, TS_T_CMD, TS_VEHICLE_SPEED, \
    N_ELEMENTS, N_GEARS, GEAR_INDEX
from hm440_tcu.params import ALL_GEARS, GEARS
from hm440_tcu.schedule import ScheduleTracker, schedule_reset, schedule_update
from hm440_tcu.sequencer import PHASES
from hm440_tcu.tcu import STEP_FINISHED, STEP_LAW, ShiftStart, TransmissionControlUnit, shift_start, tcu_commands, \
    tcu_filter, tcu_law_note, tcu_power_on, tcu_queue, tcu_refused, tcu_start, tcu_update

# the loop hands back to Python before a step could overflow the TCU's event log
EVENT_HEADROOM = 16
GEAR_CODE_OF_INDEX = np.array([GEAR_CODES[g] for g in ALL_GEARS], dtype=np.int64)

# the loop's records: what it steps, what it reads, what it writes, its scratch
LoopPlant = namedtuple("LoopPlant", "sa mech x modes flags ws stats dt substeps work")
LoopTcu = namedtuple("LoopTcu", "tp tq ts ti ev queue")
# the shift schedule's tables and tracker state (hm440_tcu.schedule), and whether it runs (1) or not (0)
LoopSchedule = namedtuple("LoopSchedule", "tables state on")
LoopInputs = namedtuple("LoopInputs", "scen_t scen_v scen_n held_t held_v held_n")
LoopOutputs = namedtuple("LoopOutputs", "raw commands control_t control_speeds gear target phase")
LoopWork = namedtuple("LoopWork", "law_out inputs speeds true_speeds torques row previous no_elements no_decay")
# each shift's start as tcu_start takes it, per power-on (0/1) and shift index
LawStarts = namedtuple("LawStarts", "shift_of controlled ramp end decay")
# the law's starts, tables and state, and where its torques come from (TORQUES_*)
LoopLaw = namedtuple("LoopLaw", "starts tables state torque_source")
TORQUES_TRUTH, TORQUES_ESTIMATE = 0, 1
# the speed sensors (hm440_sim.sensors: settings, state)
LoopSensors = namedtuple("LoopSensors", "settings state")
# the estimator's tables and state (CompiledEstimator), whether it runs (1) or not (0), its
# estimate of each step (steps x 6; 1 x 6 when none runs) and the last one
LoopEstimator = namedtuple("LoopEstimator", "tables state on estimates last")
# control steps between two returns to Python that draw the sensor noise ahead
NOISE_CHUNK = 4096


def fusable(tcu, observer, sensors, faults, speed_filter, driver_at) -> str:
    """'' if the run can go through the compiled loop, else why not."""
    if not isinstance(tcu, TransmissionControlUnit):
        return "the controller is not a shift-by-shift TCU"
    if type(tcu).step is not TransmissionControlUnit.step or "step" in vars(tcu):
        return "the TCU's step is replaced (its Python runs)"
    if tcu.family.compiled_law() is None:
        return f"the {tcu.family.name!r} shift laws are not compiled (no ShiftLawFamily.compiled_law kernels)"
    if observer is not None and observer.compiled() is None:
        return f"the estimator {type(observer).__name__} is not compiled (no TorqueEstimator.compiled kernel)"
    if TORQUE_ESTIMATE in tcu.measures and observer is None:
        return "the controller measures torque estimates and no estimator runs"
    if faults.faults:
        return "the scenario's faults run in Python"
    if speed_filter is not None or driver_at is not None:
        return "a speed filter or driver inputs from outside"
    if tcu.events or tcu.shifts or tcu.arrays.ti[TI_N_EVENTS]:
        return "the TCU has already run"
    return ""


class FusedFamily:
    """What the compiled loop needs of the TCU's family: its compiled law (kernels and
    tables) and each law's start (controlled elements, lock-up ramp, end, lock-up decay:
    read off the family's own laws, power-off and power-on)."""

    def __init__(self, family):
        self.law: CompiledLaw = family.compiled_law()
        n_shifts = len(family.shift_index)
        shift_of = np.full((N_GEARS, N_GEARS), -1, dtype=np.int64)
        controlled = np.zeros((2, n_shifts, N_ELEMENTS), dtype=np.int64)
        ramp, end = np.zeros((2, n_shifts)), np.full((2, n_shifts), math.nan)
        decay = np.zeros((2, n_shifts, N_ELEMENTS))
        for (a, b), s in family.shift_index.items():
            if not (a in GEARS and b in GEARS and family.covers(a, b)):
                continue
            shift_of[GEAR_INDEX[a], GEAR_INDEX[b]] = s
            for power_on in (0, 1):
                start = shift_start(family.start(a, b, bool(power_on)))
                controlled[power_on, s], decay[power_on, s] = start.controlled, start.lock_decay
                ramp[power_on, s], end[power_on, s] = start.lockup_ramp, start.law_end
        self.starts = LawStarts(shift_of, controlled, ramp, end, decay)


_FAMILIES = IdentityCache(8)        # a family's starts and loop are made once


def fused_family(family) -> FusedFamily:
    """FusedFamily of a TCU's family (cached: a family and its laws' starts never change)."""
    return _FAMILIES.get((family,), lambda: FusedFamily(family))


_LOOPS: dict = {}


def compiled_loop(law: CompiledLaw, estimator: CompiledEstimator = NO_ESTIMATOR):
    """_fused compiled with ``law``'s kernels as its globals ``law_start`` and
    ``law_pressures`` and ``estimator``'s as ``estimator_update``, once per set of kernels
    in a process.

    On disk numba keys a cached loop by its argument types only (the tables' and state's
    record classes, the family's own), not by the kernels it was compiled with: so a
    loop is cached only for kernels of the packages whose sources name the cache
    (hm440_sim.jit.COMPILED_PACKAGES: an edit there starts a new cache). Kernels of any
    other module (a controller of your own) compile the loop in each process instead,
    and are never run from a stale copy."""
    key = (law.start, law.pressures, estimator.update)
    if key not in _LOOPS:
        scope = dict(globals(), law_start=law.start, law_pressures=law.pressures, estimator_update=estimator.update)
        cached = all(kernel.__module__.split(".")[0] in COMPILED_PACKAGES for kernel in key)
        _LOOPS[key] = njit(cache=cached)(in_scope(_fused, scope))
    return _LOOPS[key]


def _fused(plant, tcu, schedule, sensors, estimator, law, inputs, outputs, work, k, steps, t_state):
    """Steps ``k`` .. ``steps`` - 1 of hm440.closed_loop's loop from the trace row
    ``work.row`` of the present state; returns (next step, plant time) when done or when
    the TCU's event log must be emptied or the sensor noise drawn. (Compiled by
    compiled_loop, per law and estimator: ``law_start``, ``law_pressures`` and
    ``estimator_update`` are the globals it gives.) Every
    record's arrays are taken out once, here: read inside the loop, each read would count
    a reference up and down at every step (~10 % of the loop's time)."""
    tp, tq, ts, ti, ev, queue = tcu.tp, tcu.tq, tcu.ts, tcu.ti, tcu.ev, tcu.queue
    schedule_tables, schedule_state, schedule_on = schedule.tables, schedule.state, schedule.on[0] != 0
    speeds, row, previous, law_out, driver = work.speeds, work.row, work.previous, work.law_out, work.inputs
    torques, true_speeds = work.torques, work.true_speeds
    starts, law_tables, law_state, estimate_torques = law.starts, law.tables, law.state, law.torque_source[0] != 0
    sensor_settings, sensor_state = sensors.settings, sensors.state
    noise_left = sensor_settings[0].noise_sd > 0.0
    estimator_tables, estimator_state = estimator.tables, estimator.state
    estimator_on, estimates, last_estimate = estimator.on[0] != 0, estimator.estimates, estimator.last
    no_elements, no_decay = work.no_elements, work.no_decay
    scen_t, scen_v, scen_n = inputs.scen_t, inputs.scen_v, inputs.scen_n
    held_t, held_v, held_n = inputs.held_t, inputs.held_v, inputs.held_n
    raw, commands, control_t, control_speeds = outputs.raw, outputs.commands, outputs.control_t, outputs.control_speeds
    gear, target, phase = outputs.gear, outputs.target, outputs.phase
    shift_of, start_controlled, start_ramp, start_end, start_decay = \
        starts.shift_of, starts.controlled, starts.ramp, starts.end, starts.decay
    sa, mech, x, modes, flags, ws, stats = plant.sa, plant.mech, plant.x, plant.modes, plant.flags, plant.ws, plant.stats
    dt, substeps, plant_work = plant.dt, plant.substeps, plant.work
    n_inputs = driver.shape[0]
    while k < steps:
        if ti[TI_N_EVENTS] > ev.shape[0] - EVENT_HEADROOM:
            break
        if noise_left and sensor_state.clock[0].noise_row >= sensor_state.noise.shape[0]:
            break
        t = stamp_seconds(t_state)
        eval_inputs(scen_t, scen_v, scen_n, t_state, driver)
        throttle = driver[0]
        for i in range(speeds.shape[0]):
            true_speeds[i] = row[SPEED_IN_ROW[i]]
        sensor_read(sensor_settings, sensor_state, true_speeds, speeds)
        good = True
        for i in range(speeds.shape[0]):
            if not abs(speeds[i]) <= SPEED_LIMIT:
                good = False
        if estimator_on:
            if good:
                estimator_update(estimator_tables, estimator_state, t, speeds, previous, last_estimate)
            for e in range(last_estimate.shape[0]):
                estimates[k, e] = last_estimate[e]
        if good:
            tcu_filter(tp, ts, ti, speeds)
            # a commanded shift due now; then, not shifting in a forward gear, the schedule's
            for source in (SOURCE_COMMANDED, SOURCE_SCHEDULE):
                if ti[TI_ACTIVE] != 0:
                    break
                want = -1
                if source == SOURCE_COMMANDED:
                    want = tcu_queue(tp, ts, ti, ev, queue, t)
                elif schedule_on and FIRST_FORWARD <= ti[TI_GEAR] <= LAST_FORWARD:
                    want = schedule_update(schedule_tables, schedule_state, t, ti[TI_GEAR], throttle,
                                           ts[TS_VEHICLE_SPEED])
                    if want >= 0 and tcu_refused(tp, ts, ti, ev, t, want):
                        schedule_reset(schedule_state)
                        want = -1
                if want >= 0:
                    power_on = tcu_power_on(tp, speeds, throttle)
                    schedule_reset(schedule_state)
                    p = 1 if power_on else 0
                    s = shift_of[ti[TI_GEAR], want]
                    if s >= 0:
                        law_start(law_tables, law_state, s, power_on)
                        tcu_start(tp, tq, ts, ti, ev, t, want, power_on, source,
                                  ShiftStart(True, start_controlled[p, s], start_ramp[p, s], start_end[p, s],
                                             start_decay[p, s]))
                    else:
                        tcu_start(tp, tq, ts, ti, ev, t, want, power_on, source,
                                  ShiftStart(False, no_elements, 0.0, math.nan, no_decay))
            if ti[TI_ACTIVE] != 0:
                todo = tcu_update(tp, tq, ts, ti, ev, t, speeds)
                if todo == STEP_FINISHED:
                    schedule_reset(schedule_state)
                else:
                    law_out[:] = math.nan
                    if todo == STEP_LAW:
                        for e in range(torques.shape[0]):      # the estimate, or the plant's (an oracle)
                            torques[e] = last_estimate[e] if estimate_torques else row[C_TORQUE + e]
                        note = law_pressures(law_tables, law_state, t - ts[TS_T_CMD], speeds, torques,
                                             ts[TS_OUTPUT_SPEED], ts[TS_PROGRESS], law_out)
                        tcu_law_note(ti, ev, t, note)
                    tcu_commands(tp, ts, ti, t, law_out)
            for e in range(previous.shape[0]):
                previous[e] = ts[TS_CMD + e]
        control_t[k] = t
        for i in range(speeds.shape[0]):
            control_speeds[k, i] = speeds[i]
        for e in range(previous.shape[0]):
            commands[k, e] = previous[e]
        gear[k], target[k], phase[k] = GEAR_CODE_OF_INDEX[ti[TI_GEAR]], GEAR_CODE_OF_INDEX[ti[TI_TARGET]], ti[TI_PHASE]
        # the plant over the step, the driver inputs and the command held
        for c in range(held_t.shape[0]):
            held_t[c, 0] = t_state
        for c in range(N_DRIVER):
            held_v[c, 0] = driver[c]
        for c in range(N_DRIVER, n_inputs):
            held_v[c, 0] = previous[c - N_DRIVER]
        advance_arrays_with(sa, mech, x, modes, flags, ws, stats, t_state, dt, substeps, held_t, held_v, held_n,
                            raw[k * substeps:(k + 1) * substeps], 1, 0, plant_work)
        t_state = t_state + substeps * dt
        last = (k + 1) * substeps - 1
        for i in range(row.shape[0]):
            row[i] = raw[last, i]
        k += 1
    return k, t_state


def run_fused(plant, state, tcu: TransmissionControlUnit, observer, sensors: SpeedSensors, scenario, substeps: int,
              steps: int, row: np.ndarray, previous: np.ndarray, out: dict) -> tuple[list, float]:
    """hm440.closed_loop's loop through the compiled loop, filling its arrays ``out`` (raw,
    commands, control_t, control_speeds, gear, target, estimates: None without an
    estimator) and ``state``, ``previous``, the TCU, the estimator and the sensors in place;
    returns the phase of every step and the loop's wall time (s; the loading of the
    compiled loop, a call of no step first, not counted)."""
    fused = fused_family(tcu.family)
    compiled_estimator = observer.compiled() if observer is not None else NO_ESTIMATOR
    loop = compiled_loop(fused.law, compiled_estimator)
    a = tcu.arrays
    scen_t, scen_v, scen_n = scenario.input_profiles()
    n_channels = scen_n.shape[0]
    phase = np.zeros(steps, dtype=np.int64)
    loop_plant = LoopPlant(plant.system_arrays, plant.mech, state.x, state.modes, state.flags, state.ws, state.stats,
                           plant.time_step, substeps, plant.advance_work(n_channels))
    loop_tcu = LoopTcu(a.tp, a.tq, a.ts, a.ti, a.ev, a.queue)
    inputs = LoopInputs(scen_t, scen_v, scen_n, np.empty((n_channels, 1)), np.empty((n_channels, 1)),
                        np.ones(n_channels, dtype=np.int64))
    outputs = LoopOutputs(out["raw"], out["commands"], out["control_t"], out["control_speeds"], out["gear"],
                          out["target"], phase)
    work = LoopWork(np.zeros(N_ELEMENTS), np.zeros(n_channels), np.zeros(len(SPEED_IN_ROW)),
                    np.zeros(len(SPEED_IN_ROW)), np.zeros(N_ELEMENTS), row.copy(), previous,
                    np.zeros(N_ELEMENTS, dtype=np.int64), np.zeros(N_ELEMENTS))
    law = LoopLaw(fused.starts, fused.law.tables, fused.law.new_state(),
                  np.array([TORQUES_ESTIMATE if TORQUE_ESTIMATE in tcu.measures else TORQUES_TRUTH], dtype=np.int64))
    tracker = tcu.tracker or ScheduleTracker(tcu.schedule)
    schedule = LoopSchedule(tcu.schedule.tables, tracker.state, np.array([tcu.tracker is not None], dtype=np.int64))
    estimates = out["estimates"]
    estimator = LoopEstimator(compiled_estimator.tables, compiled_estimator.state,
                              np.array([observer is not None], dtype=np.int64),
                              estimates if estimates is not None else np.zeros((1, N_ELEMENTS)), np.zeros(N_ELEMENTS))

    def call(k: int, t_state: float):
        return loop(loop_plant, loop_tcu, schedule, LoopSensors(sensors.settings_record, sensors.state), estimator,
                    law, inputs, outputs, work, k, steps, t_state)

    sensors.draw_noise(0)
    call(steps, state.t)            # no step: numba loads the compiled loop here, not in the timing
    k, t_state, wall = 0, state.t, 0.0
    while k < steps:
        if sensors.state.clock["noise_row"][0] >= sensors.state.noise.shape[0]:
            sensors.draw_noise(min(NOISE_CHUNK, steps - k))
        start = time.perf_counter()
        k, t_state = call(k, t_state)
        wall += time.perf_counter() - start
        tcu.drain()
    state.t = t_state
    return [PHASES[code] for code in phase], wall
