"""The fused closed loop: the plant and a compiled TCU in one numba loop (docs/performance.md).

hm440.closed_loop's lockstep exchange, step for step, with no Python between the
steps: the plant's compiled step (hm440_sim.powertrain), the TCU's compiled step
(hm440_tcu.tcu: filter, commanded shifts, sequencer, lock-up ramp) and the compiled
shift laws (hm440_tcu.controllers: ``open``, ``pid``) -- the very functions the
Python TCU calls one step at a time, so there is one copy of the logic and the two
loops give bit-identical results (tests/test_fast_loop.py).

It runs when nothing in the run needs Python per step (:func:`fusable` says why
not): a TCU whose family is compiled (``family.compiled``) without the shift
schedule, ideal speed sensors, no scenario faults, no estimator, no speed filter
and the scenario's own driver inputs. Anything else runs the Python loop.

The loop returns to Python only to empty the TCU's event log (when it fills) and at
the end; the events and shift records come out as the Python TCU makes them.
"""
from __future__ import annotations

import math
import time

import numpy as np

from hm440_sim.hybrid import eval_inputs
from hm440_sim.identity_cache import IdentityCache
from hm440_sim.jit import njit
from hm440_sim.powertrain import advance_arrays_with
from hm440_sim.scenario import N_DRIVER
from hm440_sim.topics import GEAR_CODES, SPEED_IN_ROW, SPEED_LIMIT, stamp_seconds
from hm440_tcu.controllers.open_loop import open_loop_pressures
from hm440_tcu.controllers.pid import L_SIZE, PR_SIZE, pid_law_pressures, pid_law_start
from hm440_tcu.layout import TI_ACTIVE, TI_GEAR, TI_N_EVENTS, TI_PHASE, TI_TARGET, TS_CMD, \
    TS_OUTPUT_SPEED, TS_PROGRESS, TS_T_CMD, N_ELEMENTS, N_GEARS, GEAR_INDEX
from hm440_tcu.model import TurbineTorqueEstimator
from hm440_tcu.params import ALL_GEARS, GEARS
from hm440_tcu.sequencer import PHASES
from hm440_tcu.tcu import STEP_FINISHED, STEP_LAW, TransmissionControlUnit, law_start, tcu_commands, \
    tcu_filter, tcu_power_on, tcu_queue, tcu_start, tcu_update

FAMILY_OPEN, FAMILY_PID = 0, 1
FAMILY_CODES = {"open": FAMILY_OPEN, "pid": FAMILY_PID}
# the loop hands back to Python before a step could overflow the TCU's event log
EVENT_HEADROOM = 16


def fusable(tcu, observer, sensors, faults, speed_filter, driver_at) -> str:
    """'' if the run can go through the fused loop, else why not."""
    if not isinstance(tcu, TransmissionControlUnit) or not getattr(tcu.family, "compiled", False):
        return "the controller is not compiled"
    if tcu.family.name not in FAMILY_CODES:
        return f"no fused law for {tcu.family.name!r}"
    if tcu.tracker is not None:
        return "the shift schedule runs in Python"
    if observer is not None:
        return "an estimator runs"
    if not sensors.ideal or faults.faults:
        return "the speed sensors or the scenario's faults are not ideal"
    if speed_filter is not None or driver_at is not None:
        return "a speed filter or driver inputs from outside"
    if tcu.events or tcu.shifts or tcu.arrays.ti[TI_N_EVENTS]:
        return "the TCU has already run"
    return ""


class LawTables:
    """What the fused loop needs of the TCU's family: each law's start (controlled elements,
    lock-up ramp, end, lock-up decay: read off the family's own laws, power-off and
    power-on), and the compiled law's tables (the other family's left empty)."""

    def __init__(self, tcu: TransmissionControlUnit):
        family = tcu.family
        self.family = FAMILY_CODES[family.name]
        n_shifts = len(family.shift_index)
        self.shift_of = np.full((N_GEARS, N_GEARS), -1, dtype=np.int64)
        self.controlled = np.zeros((2, n_shifts, N_ELEMENTS), dtype=np.int64)
        self.ramp = np.zeros((2, n_shifts))
        self.end = np.full((2, n_shifts), math.nan)
        self.decay = np.zeros((2, n_shifts, N_ELEMENTS))
        for (a, b), s in family.shift_index.items():
            if not (a in GEARS and b in GEARS and family.covers(a, b)):
                continue
            self.shift_of[GEAR_INDEX[a], GEAR_INDEX[b]] = s
            for power_on in (0, 1):
                self.controlled[power_on, s], self.decay[power_on, s], self.ramp[power_on, s], \
                    self.end[power_on, s] = law_start(family.start(a, b, bool(power_on)))
        empty2, empty3 = np.zeros((0, 0)), np.zeros((0, 0, 0))
        if self.family == FAMILY_PID:
            self.pid = (family.design_table, family.channel_table, family.settings_row, family.element_model.geometry,
                        family.element_model.mu, family.torque_estimator.records)
            shaft = family.new_shaft_damping()
            self.shaft_settings = shaft.settings
            self.open = (empty3, empty3, np.zeros((0, 0), dtype=np.int64))
        else:
            records = TurbineTorqueEstimator(tcu.params).records       # a converter record of the right type
            self.pid = (empty2, np.zeros((0, 0, 0)), np.zeros(0), empty2, np.zeros(0), records)
            self.shaft_settings = np.zeros(5)
            self.open = (family.profile_t, family.profile_v, family.profile_n)


_TABLES = IdentityCache(8)        # a family's tables are made once


def law_tables(tcu: TransmissionControlUnit) -> LawTables:
    """LawTables of the TCU's family (cached: a family and its laws' starts never change)."""
    return _TABLES.get((tcu.family,), lambda: LawTables(tcu))


GEAR_CODE_OF_INDEX = np.array([GEAR_CODES[g] for g in ALL_GEARS], dtype=np.int64)


@njit
def _fused(sa, mech, x, modes, flags, ws, stats, t_state, dt, substeps, k, steps,
           scen_t, scen_v, scen_n, held_t, held_v, held_n, speed_index, raw, commands, control_t, control_speeds,
           gear, target, phase, previous,
           tp, tq, ts, ti, ev, queue, gear_code,
           family, shift_of, start_controlled, start_ramp, start_end, start_decay,
           design, channels, settings, geometry, mu, converter_records, pids, law, shaft_settings, shaft_state,
           profile_t, profile_v, profile_n, law_out, inputs, speeds, row, active_shift, no_elements, no_decay,
           plant_work):
    """Steps ``k`` .. ``steps`` - 1 of hm440.closed_loop's loop from the trace row ``row`` of
    the present state; returns (next step, plant time) when done or when the TCU's event
    log must be emptied."""
    n_inputs = inputs.shape[0]
    while k < steps:
        if ti[TI_N_EVENTS] > ev.shape[0] - EVENT_HEADROOM:
            break
        t = stamp_seconds(t_state)
        eval_inputs(scen_t, scen_v, scen_n, t_state, inputs)
        throttle = inputs[0]
        good = True
        for i in range(speeds.shape[0]):
            speeds[i] = row[speed_index[i]]
            if not abs(speeds[i]) <= SPEED_LIMIT:
                good = False
        if good:
            tcu_filter(tp, ts, ti, speeds)
            if ti[TI_ACTIVE] == 0:
                want = tcu_queue(tp, ts, ti, ev, queue, t)
                if want >= 0:
                    power_on = tcu_power_on(tp, speeds, throttle)
                    p = 1 if power_on else 0
                    s = shift_of[ti[TI_GEAR], want]
                    active_shift[0] = s
                    if s >= 0:
                        if family == FAMILY_PID:
                            pid_law_start(design, channels, settings, s, power_on, pids, law)
                            shaft_state[:] = 0.0
                        tcu_start(tp, tq, ts, ti, ev, t, want, power_on, 0, True, start_controlled[p, s],
                                  start_ramp[p, s], start_end[p, s], start_decay[p, s])
                    else:
                        tcu_start(tp, tq, ts, ti, ev, t, want, power_on, 0, False, no_elements, 0.0, math.nan,
                                  no_decay)
            if ti[TI_ACTIVE] != 0:
                todo = tcu_update(tp, tq, ts, ti, ev, t, speeds)
                if todo != STEP_FINISHED:
                    law_out[:] = math.nan
                    if todo == STEP_LAW:
                        tau = t - ts[TS_T_CMD]
                        if family == FAMILY_PID:
                            pid_law_pressures(design, channels, settings, geometry, mu, converter_records, pids, law,
                                              shaft_settings, shaft_state, tau, speeds, ts[TS_OUTPUT_SPEED],
                                              ts[TS_PROGRESS], law_out)
                        else:
                            open_loop_pressures(profile_t, profile_v, profile_n, active_shift[0], tau, law_out)
                    tcu_commands(tp, ts, ti, t, law_out)
            for e in range(previous.shape[0]):
                previous[e] = ts[TS_CMD + e]
        control_t[k] = t
        for i in range(speeds.shape[0]):
            control_speeds[k, i] = speeds[i]
        for e in range(previous.shape[0]):
            commands[k, e] = previous[e]
        gear[k], target[k], phase[k] = gear_code[ti[TI_GEAR]], gear_code[ti[TI_TARGET]], ti[TI_PHASE]
        # the plant over the step, the driver inputs and the command held
        for c in range(held_t.shape[0]):
            held_t[c, 0] = t_state
        for c in range(N_DRIVER):
            held_v[c, 0] = inputs[c]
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


def run_fused(plant, state, tcu: TransmissionControlUnit, scenario, substeps: int, steps: int, row: np.ndarray,
              previous: np.ndarray, raw: np.ndarray, commands: np.ndarray, control_t: np.ndarray,
              control_speeds: np.ndarray, gear: np.ndarray, target: np.ndarray) -> tuple[list, float]:
    """hm440.closed_loop's loop through _fused, filling its arrays (and ``state``, ``previous``,
    the TCU) in place; returns the phase of every step and the loop's wall time (s; the
    loading of the compiled loop, a call of no step first, not counted)."""
    tables = law_tables(tcu)
    a = tcu.arrays
    scen_t, scen_v, scen_n = scenario.input_profiles()
    held_t, held_v, held_n = np.empty((scen_n.shape[0], 1)), np.empty((scen_n.shape[0], 1)), \
        np.ones(scen_n.shape[0], dtype=np.int64)
    phase = np.zeros(steps, dtype=np.int64)
    pids, law, shaft_state = np.zeros((N_ELEMENTS, PR_SIZE)), np.zeros(L_SIZE), np.zeros(3)
    work = (np.zeros(N_ELEMENTS), np.zeros(scen_n.shape[0]), np.zeros(len(SPEED_IN_ROW)), row.copy(),
            np.zeros(1, dtype=np.int64), np.zeros(N_ELEMENTS, dtype=np.int64), np.zeros(N_ELEMENTS))
    plant_work = plant.advance_work(scen_n.shape[0])

    def call(k: int, t_state: float):
        return _fused(plant.system_arrays, plant.mech, state.x, state.modes, state.flags, state.ws, state.stats,
                      t_state, plant.time_step, substeps, k, steps, scen_t, scen_v, scen_n, held_t, held_v,
                      held_n, SPEED_IN_ROW, raw, commands, control_t, control_speeds, gear, target, phase,
                      previous, a.tp, a.tq, a.ts, a.ti, a.ev, a.queue, GEAR_CODE_OF_INDEX, tables.family,
                      tables.shift_of, tables.controlled, tables.ramp, tables.end, tables.decay, *tables.pid,
                      pids, law, tables.shaft_settings, shaft_state, *tables.open, *work, plant_work)

    call(steps, state.t)            # no step: numba loads the compiled loop here, not in the timing
    k, t_state, wall = 0, state.t, 0.0
    while k < steps:
        start = time.perf_counter()
        k, t_state = call(k, t_state)
        wall += time.perf_counter() - start
        tcu.drain()
    state.t = t_state
    return [PHASES[code] for code in phase], wall

