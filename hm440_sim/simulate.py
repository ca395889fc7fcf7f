"""Run a scenario through the plant library and write trace.csv and summary.json."""
from __future__ import annotations

import csv
import json
import math
import os
import time
from dataclasses import dataclass

import numpy as np

from .config import ParamTree, params_reference
from .friction import ELEMENTS, MODE_NAMES
from .hybrid import STAT_EVENTS, STAT_LCP_FALLBACKS, STAT_RESET_ENERGY, STAT_STEPS, make_profiles
from .columns import COLUMNS, TRACE_COLUMNS, with_jerk
from .powertrain import Powertrain
from .scenario import Scenario



@dataclass
class SimResult:
    scenario: Scenario
    columns: list
    data: np.ndarray           # rows x columns (TRACE_COLUMNS)
    stats: dict
    wall_integration_s: float
    params_file: str = ""      # the plant's parameter YAML (config.params_reference: '' = packaged)
    params_overrides: str = "{}"   # ... and the overrides over it (ParamTree.overrides_json)

    def column(self, name: str) -> np.ndarray:
        return self.data[:, self.columns.index(name)]


def build_plant(scenario: Scenario, params: ParamTree | None = None) -> Powertrain:
    return Powertrain(params, scenario.variants)


def run(scenario: Scenario, params: ParamTree | None = None, plant: Powertrain | None = None) -> SimResult:
    plant = plant or build_plant(scenario, params)
    state = plant.initial_state(scenario.initial)
    n_steps = int(round(scenario.duration / plant.time_step))
    profiles = make_profiles(scenario.channels())
    out = np.zeros((n_steps // plant.output_every + 1, len(COLUMNS)))
    start = time.perf_counter()
    rows = plant.advance(state, n_steps, profiles, out)
    wall = time.perf_counter() - start
    return make_result(scenario, plant, state, out[:rows], wall)


class NonFiniteRun(FloatingPointError):
    """A run whose trace went non-finite; ``partial`` is the SimResult of its rows before
    the first non-finite one (what a command still writes), ``t`` the time of that row."""

    def __init__(self, message: str, partial: "SimResult", t: float):
        super().__init__(message)
        self.partial, self.t = partial, t


def finite_rows(raw: np.ndarray) -> int:
    """How many leading rows of a trace are finite throughout."""
    finite = np.all(np.isfinite(raw), axis=1)
    return len(raw) if finite.all() else int(np.argmin(finite))


def make_result(scenario: Scenario, plant: Powertrain, state, raw: np.ndarray, wall: float) -> SimResult:
    """Trace rows from Powertrain.advance/step (COLUMNS) -> a SimResult with jerk added;
    NonFiniteRun (with the rows before) if a row is not finite."""
    good = finite_rows(raw)
    if good < len(raw):
        bad = sorted({COLUMNS[j] for j in np.where(~np.isfinite(raw[good]))[0]})
        partial = make_result(scenario, plant, state, raw[:good], wall)
        t_bad = float(raw[good, 0]) if np.isfinite(raw[good, 0]) else float("nan")
        raise NonFiniteRun(f"scenario {scenario.name}: the plant's state went non-finite at t = {t_bad:.4f} s "
                           f"({', '.join(bad)})", partial, t_bad)
    rows = raw.shape[0]
    t = raw[:, 0]
    accel = raw[:, COLUMNS.index("vehicle_accel")]
    jerk = np.gradient(accel, t) if rows > 2 else np.zeros(rows)
    data = with_jerk(raw, jerk)
    stats = {
        "steps": int(state.stats[STAT_STEPS]),
        "events": int(state.stats[STAT_EVENTS]),
        "lcp_fallbacks": int(state.stats[STAT_LCP_FALLBACKS]),
        "energy_reset_J": float(state.stats[STAT_RESET_ENERGY]),
        "time_step_s": plant.time_step,
    }
    return SimResult(scenario, list(TRACE_COLUMNS), data, stats, wall, params_reference(plant.params.path),
                     plant.params.overrides_json)


def summary(result: SimResult) -> dict:
    d = result.data
    cols = result.columns
    final = {c: float(d[-1, cols.index(c)]) for c in cols if not c.startswith("work_")}
    for e in ELEMENTS:
        final[f"mode_{e}"] = MODE_NAMES[int(final[f"mode_{e}"])]
    t = result.column("t")
    v = result.column("vehicle_speed")
    seconds = {}
    for s in range(0, int(math.floor(t[-1] + 1e-9)) + 1):
        seconds[str(s)] = float(np.interp(s, t, v)) if s >= t[0] else 0.0
    return {
        "scenario": result.scenario.name,
        "params_file": result.params_file,
        "params_overrides": json.loads(result.params_overrides),
        "model": vars(result.scenario.variants),
        "duration_s": result.scenario.duration,
        "final": final,
        "vehicle_speed_at_second_m_s": seconds,
        "vehicle_speed_at_second_km_h": {k: val * 3.6 for k, val in seconds.items()},
        "solver": result.stats,
        "wall_integration_s": result.wall_integration_s,
        "realtime_factor": result.scenario.duration / max(result.wall_integration_s, 1e-12),
    }


def write_outputs(result: SimResult, out_dir: str, extra: dict | None = None) -> dict:
    """trace.csv and summary.json (with ``extra`` keys added); returns the summary."""
    os.makedirs(out_dir, exist_ok=True)
    with open(os.path.join(out_dir, "trace.csv"), "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(result.columns)
        for row in result.data:
            writer.writerow([f"{v:.9g}" for v in row])
    summ = {**summary(result), **(extra or {})}
    with open(os.path.join(out_dir, "summary.json"), "w") as handle:
        json.dump(summ, handle, indent=2)
    return summ
