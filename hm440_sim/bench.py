"""Benchmark of the plant library: real-time factor of a scenario and where the time goes.

All numbers come from one process and one run of each configuration, measured
side by side, so their ratios are meaningful on this machine:

* start-up: building the plant and the first call (numba loads or compiles);
* integration with the trace recorded in memory at the output rate (the figure
  the real-time factor is quoted on: ``hm440 sim`` does exactly this);
* integration alone (no trace rows), so the recording share shows;
* writing trace.csv and summary.json (excluded from the real-time factor).
"""
from __future__ import annotations

import json
import os
import tempfile
import time

import numpy as np

from .hybrid import make_profiles
from .powertrain import COLUMNS
from .scenario import load_scenario
from .simulate import build_plant, run, write_outputs

TARGET_REALTIME_FACTOR = 200.0


def _timed_advance(plant, scenario, record: bool, repeats: int) -> float:
    n_steps = int(round(scenario.duration / plant.time_step))
    profiles = make_profiles(scenario.channels())
    best = float("inf")
    for _ in range(repeats):
        state = plant.initial_state(scenario.initial)
        out = np.zeros((n_steps // plant.output_every + 1, len(COLUMNS))) if record else None
        start = time.perf_counter()
        plant.advance(state, n_steps, profiles, out)
        best = min(best, time.perf_counter() - start)
    return best


def bench_plant(scenario_name: str = "seed-5.3", repeats: int = 3) -> dict:
    start = time.perf_counter()
    scenario = load_scenario(scenario_name)
    plant = build_plant(scenario)
    warm = plant.initial_state(scenario.initial)
    plant.advance(warm, 10, make_profiles(scenario.channels()))
    startup = time.perf_counter() - start
    with_trace = _timed_advance(plant, scenario, True, repeats)
    without_trace = _timed_advance(plant, scenario, False, repeats)
    result = run(scenario, plant=plant)
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        write_outputs(result, tmp)
        file_output = time.perf_counter() - start
    steps = int(round(scenario.duration / plant.time_step))
    return {
        "scenario": scenario.name,
        "simulated_s": scenario.duration,
        "time_step_s": plant.time_step,
        "steps": steps,
        "realtime_factor": scenario.duration / with_trace,
        "target_realtime_factor": TARGET_REALTIME_FACTOR,
        "seconds": {
            "startup_and_jit_load": startup,
            "integration_with_trace": with_trace,
            "integration_without_trace": without_trace,
            "trace_recording": max(with_trace - without_trace, 0.0),
            "file_output": file_output,
        },
        "us_per_step": 1e6 * without_trace / steps,
        "events": result.stats["events"],
        "cpu_count": os.cpu_count(),
    }


def format_report(r: dict) -> str:
    s = r["seconds"]
    lines = [
        f"hm440 bench: plant library on {r['scenario']} ({r['simulated_s']:.0f} s simulated, "
        f"{r['steps']} steps of {r['time_step_s'] * 1e3:.2f} ms)",
        f"  real-time factor      {r['realtime_factor']:8.1f} x   (target >= {r['target_realtime_factor']:.0f} x)",
        "  where the time goes (wall seconds):",
        f"    start-up + JIT load   {s['startup_and_jit_load']:8.3f}   (excluded)",
        f"    integration + trace   {s['integration_with_trace']:8.3f}   (= real-time factor)",
        f"      integration only    {s['integration_without_trace']:8.3f}   ({r['us_per_step']:.2f} us/step)",
        f"      trace recording     {s['trace_recording']:8.3f}",
        f"    trace.csv + summary   {s['file_output']:8.3f}   (excluded)",
    ]
    return "\n".join(lines)


def main(as_json: bool = False, scenario: str = "seed-5.3") -> int:
    report = {"plant": bench_plant(scenario)}
    report["realtime_factor"] = report["plant"]["realtime_factor"]
    if as_json:
        print(json.dumps(report, indent=2))
    else:
        print(format_report(report["plant"]))
    return 0
