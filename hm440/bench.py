"""``hm440 bench``: the stack's benchmarks, each measured side by side in one run.

The plant's part (this module): the real-time factor of a scenario and where the
time goes; the closed loops, the DDS floor (hm440.bench_dds), the user's loop
(hm440.bench_loop) and the tune are timed beside it (``hm440 bench --help``).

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


from hm440_sim.hybrid import make_profiles
from hm440_sim.scenario import load_scenario
from hm440_sim.simulate import build_plant, run, write_outputs

TARGET_REALTIME_FACTOR = 200.0


def _timed_advance_untraced(plant, scenario, repeats: int) -> float:
    """Best wall time of the integration alone, without trace rows."""
    n_steps = int(round(scenario.duration / plant.time_step))
    profiles = make_profiles(scenario.channels())
    best = float("inf")
    for _ in range(repeats):
        state = plant.initial_state(scenario.initial)
        start = time.perf_counter()
        plant.advance(state, n_steps, profiles, None)
        best = min(best, time.perf_counter() - start)
    return best


BREAKDOWN_SAMPLES = 20          # states along the run at which a step's parts are timed
BREAKDOWN_REPEATS = 1000        # calls of each part per state
RK4_STAGES = 4                  # derivatives per RK4 step (hybrid._advance)


def step_breakdown(plant, scenario, samples: int = BREAKDOWN_SAMPLES, repeats: int = BREAKDOWN_REPEATS) -> dict:
    """Where a step's microseconds go: each compiled part timed alone (bench_parts.part_costs)
    at ``samples`` states spread over the run, averaged; then a nominal 1 ms step's
    composition (one mode decision, four RK4 derivatives, the grid hook, and for a traced
    step one more derivative and the row). Events (a cut step) add mode decisions and
    derivatives on top."""
    import numpy as np

    from hm440.bench_parts import part_costs
    n_steps = int(round(scenario.duration / plant.time_step))
    profiles = make_profiles(scenario.channels())
    state = plant.initial_state(scenario.initial)
    per_part = []
    chunk = max(n_steps // samples, 1)
    for _ in range(samples):
        plant.advance(state, chunk, profiles, None)
        per_part.append(part_costs(plant, state, profiles, repeats))
    mean = {name: float(np.mean([p[name] for p in per_part])) for name in per_part[0]}
    prologue = mean["inputs"] + mean["forces"] + mean["limits"]
    untraced = mean["mode_decision"] + RK4_STAGES * mean["derivative"] + mean["grid_hook"] + mean["inputs"]
    return {"us_per_call": mean, "samples": samples,
            "derivative_split_us": {"derivs": mean["derivs"], "inputs_forces_limits": prologue,
                                    "mechanism_solves": max(mean["derivative"] - mean["derivs"] - prologue, 0.0)},
            "nominal_step_us": {"untraced": untraced,
                                "traced": untraced + mean["derivative"] + mean["record"]}}


def bench_plant(scenario_name: str = "seed-5.3", repeats: int = 3) -> dict:
    start = time.perf_counter()
    scenario = load_scenario(scenario_name)
    plant = build_plant(scenario)
    warm = plant.initial_state(scenario.initial)
    plant.advance(warm, 10, make_profiles(scenario.channels()))
    startup = time.perf_counter() - start
    # simulate.run times exactly the integration with the trace recorded (as hm440 sim)
    results = [run(scenario, plant=plant) for _ in range(repeats)]
    with_trace = min(r.wall_integration_s for r in results)
    without_trace = _timed_advance_untraced(plant, scenario, repeats)
    result = results[-1]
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
        "us_per_step_traced": 1e6 * with_trace / steps,
        "step_breakdown": step_breakdown(plant, scenario),
        "events": result.stats["events"],
        "cpu_count": os.cpu_count(),
    }


TARGET_CONTROLLER_US = 50.0       # a 1 kHz TCU step, p99: a twentieth of its period
CLOSED_LOOP_TARGET = 150.0        # issue 11: shift-12 PID, ROS-free


def bench_closed_loop(scenario_name: str = "shift-12", controller: str = "pid", repeats: int = 5) -> dict:
    """The ROS-free closed loop (plant + controller, hm440.closed_loop) on a single shift,
    side by side: the fused loop (hm440.fast_loop: plant and compiled TCU in one compiled
    loop) and the Python loop, each a whole run_closed_loop (setup included, the best of
    ``repeats``); the plant alone replaying the run's commands (the fused loop's floor);
    and the controller's step alone, each step timed when the measurements of a run are
    replayed into a fresh controller."""
    import numpy as np

    from hm440_sim.columns import COLUMNS
    from hm440_sim.config import load_params
    from hm440_sim.hybrid import make_profiles
    from hm440_sim.powertrain import Powertrain
    from hm440_tcu.controllers import make_controller
    from hm440_tcu.interface import Measurements

    from .closed_loop import run_closed_loop
    scenario = load_scenario(scenario_name)
    seen = []
    run_closed_loop(scenario, controller=controller)             # compiled code loaded before timing
    walls = {"fused": [], "python": []}
    loop_s = []
    for k in range(repeats):
        for kind in walls:
            start = time.perf_counter()
            result = run_closed_loop(scenario, controller=controller, fused=None if kind == "fused" else False,
                                     speed_filter=(lambda t, y: seen.append((t, y.copy())) or y)
                                     if (k == 0 and kind == "python") else None)
            walls[kind].append(time.perf_counter() - start)
            if kind == "fused":
                loop_s.append(result.wall_integration_s)
                fused_used = result.stats["fused_loop"]
    steps = len(result.commands)
    # the plant alone on the run's own inputs, traced every step as the loop's trace is
    plant = Powertrain(None, scenario.variants)
    drv = np.array([scenario.driver_at(x) for x in result.control_t])
    profiles = make_profiles([(result.control_t, drv[:, i]) for i in range(drv.shape[1])]
                             + [(result.control_t, result.commands[:, i]) for i in range(result.commands.shape[1])])
    plant_s = []
    for _ in range(repeats):
        state = plant.initial_state(scenario.initial)
        out = np.zeros((steps + 1, len(COLUMNS)))
        start = time.perf_counter()
        plant.advance(state, steps * (result.data.shape[0] // steps), profiles, out, 1)
        plant_s.append(time.perf_counter() - start)
    params = load_params()
    fresh = make_controller(controller, params, scenario, float(np.diff(result.control_t[:2])[0]))
    step_s = []
    for (t, speeds), driver in zip(seen, [scenario.driver_at(t) for t, _ in seen]):
        m = Measurements(t, speeds, driver)
        start = time.perf_counter()
        fresh.step(m)
        step_s.append(time.perf_counter() - start)
    us = 1e6 * np.array(step_s)
    return {"scenario": scenario.name, "controller": controller, "simulated_s": scenario.duration,
            "closed_loop_realtime_factor": scenario.duration / min(walls["fused"]),
            "fused": fused_used,
            "python_loop_realtime_factor": scenario.duration / min(walls["python"]),
            "fused_over_python": min(walls["python"]) / min(walls["fused"]),
            "fused_loop_us_per_step": 1e6 * min(loop_s) / steps,
            "setup_ms": 1e3 * (min(walls["fused"]) - min(loop_s)),
            "plant_alone_us_per_step": 1e6 * min(plant_s) / steps,
            "plant_alone_realtime_factor": scenario.duration / min(plant_s),
            "target_closed_loop_realtime_factor": CLOSED_LOOP_TARGET,
            "controller_step_us_p50": float(np.percentile(us, 50)),
            "controller_step_us_p99": float(np.percentile(us, 99)),
            "target_controller_step_us_p99": TARGET_CONTROLLER_US}


def format_closed_loop(c: dict) -> str:
    return "\n".join([
        f"hm440 bench: ROS-free closed loop on {c['scenario']} ({c['controller']}): "
        f"{c['closed_loop_realtime_factor']:.1f}x real time fused (target >= {c['target_closed_loop_realtime_factor']:.0f}x), "
        f"{c['python_loop_realtime_factor']:.1f}x the Python loop ({c['fused_over_python']:.1f}x faster fused)",
        f"  fused loop {c['fused_loop_us_per_step']:.2f} us/step + {c['setup_ms']:.1f} ms setup; the plant alone on the "
        f"same inputs {c['plant_alone_us_per_step']:.2f} us/step ({c['plant_alone_realtime_factor']:.0f}x, the floor)",
        f"  controller step alone p50/p99 {c['controller_step_us_p50']:.1f} / {c['controller_step_us_p99']:.1f} us "
        f"(target p99 < {c['target_controller_step_us_p99']:.0f} us)"])


# the closed loops the compiled loop must carry at COMPILED_LOOP_TARGET: (label, scenario,
# controller, estimator, torque feedback, truth-tree overrides)
LOOP_CASES = (
    ("smc on the plant's torques", "shift-12", "smc", None, "truth", {}),
    ("smc on kalman, noisy speeds", "shift-12", "smc", "kalman", "estimate", {"sensors.speed_noise_sd": 0.05}),
    ("drive-wot, its schedule", "drive-wot", None, None, "truth", {}),
)
COMPILED_LOOP_TARGET = 150.0


def bench_loops(cases=LOOP_CASES, repeats: int = 3) -> list:
    """Each case's whole run_closed_loop (setup included, the best of ``repeats``) through
    the compiled loop and through the Python loop, side by side, as real-time factors."""
    from hm440_sim.config import load_params

    from .closed_loop import run_closed_loop
    out = []
    for label, name, controller, estimator, torques, overrides in cases:
        scenario = load_scenario(name)
        truth = load_params().with_overrides(overrides) if overrides else load_params()
        walls = {True: [], False: []}
        used = None
        for k in range(repeats + 1):            # the first of each: numba loads the compiled code
            for fused in (True, False):
                start = time.perf_counter()
                r = run_closed_loop(scenario, truth, controller=controller, estimator=estimator, torques=torques,
                                    fused=None if fused else False)
                if k:
                    walls[fused].append(time.perf_counter() - start)
                if fused:
                    used = r.stats["fused_loop"]
        out.append({"case": label, "scenario": name, "controller": controller or scenario.tcu.controller,
                    "estimator": estimator, "overrides": overrides, "simulated_s": scenario.duration,
                    "fused": used, "compiled_realtime_factor": scenario.duration / min(walls[True]),
                    "python_realtime_factor": scenario.duration / min(walls[False]),
                    "target_realtime_factor": COMPILED_LOOP_TARGET})
    return out


def format_loops(cases: list) -> str:
    lines = [f"hm440 bench: closed loops, compiled and Python side by side (target >= "
             f"{COMPILED_LOOP_TARGET:.0f}x compiled)"]
    for c in cases:
        compiled = f"{c['compiled_realtime_factor']:7.1f}x compiled" if c["fused"] else "  not compiled"
        lines.append(f"  {c['case']:<30} {c['scenario']:<10} {compiled}   {c['python_realtime_factor']:6.1f}x Python")
    return "\n".join(lines)


ROS_SECONDS = 3.0
REALTIME_RATES_HZ = (500.0, 1000.0)


def _short_scenario(name: str, seconds: float, folder: str) -> str:
    import yaml

    from hm440_sim.config import load_yaml
    from hm440_sim.scenario import resolve
    raw = load_yaml(resolve(name))
    raw["duration"] = min(float(raw["duration"]), seconds)
    path = os.path.join(folder, "bench_scenario.yaml")
    with open(path, "w") as handle:
        yaml.safe_dump(raw, handle)
    return path


PLANT_STREAMS = ("/clock", "/hm440/speeds", "/hm440/driver", "/hm440/truth")
STREAMS = PLANT_STREAMS + ("/hm440/pressure_command", "/hm440/gear", "/hm440/torque_estimate")


def recorder_report(bag: str, published_each: int, streams=STREAMS) -> dict:
    """Messages the recorder wrote against what was published (each of ``streams``
    publishes once per state), its rate and CPU share."""
    from hm440_metrics.bag import read_metadata
    counts = {t["topic_metadata"]["name"]: t["message_count"]
              for t in read_metadata(bag)["topics_with_message_count"]}
    with open(os.path.join(bag, "recorder_stats.json")) as handle:
        stats = json.load(handle)
    missing = {s: published_each - counts.get(s, 0) for s in streams if counts.get(s, 0) != published_each}
    return {"messages": stats["messages"], "dropped": sum(missing.values()), "missing_by_topic": missing,
            "messages_per_s": stats["messages_per_s"], "cpu_fraction": stats["cpu_fraction"]}


def bench_ros(scenario_name: str, seconds: float = ROS_SECONDS) -> dict:
    """The stack as separate processes (hm440 launch): lockstep rate, realtime timing."""
    from hm440.stack import StackOptions, launch

    def run(folder: str, tag: str, **kw) -> dict:
        out, bag = os.path.join(folder, tag), os.path.join(folder, tag + "_bag")
        cpu, times = {}, {}
        code = launch(StackOptions(scenario=scenario, out_dir=out, bag_dir=bag, **kw), cpu_out=cpu, times_out=times)
        if code != 0:
            raise RuntimeError(f"bench run {tag} failed (plant exit code {code})")
        with open(os.path.join(out, "summary.json")) as handle:
            timing = json.load(handle)["timing"]
        # each node's CPU per step while the plant stepped: what the nodes' work adds to
        # the middleware's floor (hm440.bench_dds)
        timing["cpu_ms_per_step"] = {name: 1e3 * used / max(timing["steps"], 1) for name, used in cpu.items()}
        # lockstep: every stream once per state; realtime: the TCU and observer answer
        # the newest state only, so count the plant's own streams
        streams = STREAMS if kw.get("mode") == "lockstep" else PLANT_STREAMS
        timing["recorder"] = recorder_report(bag, timing["steps"] + 1, streams)
        # the states the TCU answered; a run that went into the fail-safe (the TCU silent
        # for command_timeout_s) measured a plant without its TCU: flagged, never quoted as the stack's
        timing["tcu_answered_fraction"] = 1.0 - timing["unanswered_states"] / (timing["steps"] + 1)
        timing["launch_times"] = times
        return timing
    with tempfile.TemporaryDirectory() as tmp:
        scenario = _short_scenario(scenario_name, seconds, tmp)
        lockstep = run(tmp, "lockstep", mode="lockstep")
        realtime = []
        for rate in REALTIME_RATES_HZ:
            t = run(tmp, f"realtime_{rate:.0f}", mode="realtime", rate_hz=rate, realtime_factor=1.0)
            realtime.append({"rate_hz": rate, "achieved_rate_hz": t["achieved_rate_hz"],
                             "jitter_p50_ms": t["jitter_p50_ms"], "jitter_p99_ms": t["jitter_p99_ms"],
                             "latency_p50_ms": t["latency_p50_ms"], "latency_p99_ms": t["latency_p99_ms"],
                             "tcu_answered_fraction": t["tcu_answered_fraction"],
                             "failsafe_entries": t["failsafe_entries"], "recorder": t["recorder"],
                             "cpu_ms_per_step": t["cpu_ms_per_step"]})
    return {"scenario": scenario_name, "simulated_s": seconds,
            "lockstep_steps_per_s": lockstep["achieved_rate_hz"], "lockstep_rate_hz": 1000.0,
            "lockstep_latency_p50_ms": lockstep["latency_p50_ms"], "lockstep_recorder": lockstep["recorder"],
            "lockstep_failsafe_entries": lockstep["failsafe_entries"],
            "lockstep_cpu_ms_per_step": lockstep["cpu_ms_per_step"], "realtime": realtime,
            "startup_s": lockstep["launch_times"]["startup_s"], "launch_times": lockstep["launch_times"]}


def format_ros_report(r: dict) -> str:
    lines = [f"hm440 bench: ROS stack as separate processes on {r['scenario']} ({r['simulated_s']:.0f} s)",
             f"  lockstep plant<->TCU at 1 kHz control: {r['lockstep_steps_per_s']:8.0f} steps/s "
             f"({r['lockstep_steps_per_s'] / r['lockstep_rate_hz']:.2f}x real time; target >= 1x)",
             "  realtime (factor 1.0):  rate Hz   achieved   jitter p50/p99 ms   latency p50/p99 ms   TCU answered"]
    if r["lockstep_failsafe_entries"]:
        lines.insert(2, "    (the lockstep run went into the fail-safe: the TCU fell silent; not the stack's rate)")
    for x in r["realtime"]:
        lines.append(f"                         {x['rate_hz']:7.0f} {x['achieved_rate_hz']:10.1f}"
                     f"   {x['jitter_p50_ms']:7.3f} / {x['jitter_p99_ms']:6.3f}"
                     f"     {x['latency_p50_ms']:7.3f} / {x['latency_p99_ms']:6.3f}"
                     f"      {100 * x['tcu_answered_fraction']:6.2f} %"
                     + ("   FAIL-SAFE: the TCU fell silent, not a measurement of the stack"
                        if x["failsafe_entries"] else ""))
    t = r["launch_times"]
    lines.append("  lockstep launch: start-up per node (spawn to its first loop) "
                 + "  ".join(f"{name} {s:.2f} s" for name, s in t["startup_s"].items() if s is not None)
                 + f"; until the plant stepped {t['to_start_s']:.2f} s, run {t['run_s']:.2f} s, "
                   f"stop {t['stop_s']:.2f} s")
    cpu = r["lockstep_cpu_ms_per_step"]
    lines.append("  lockstep CPU ms per step: " + "  ".join(f"{name} {ms:.3f}" for name, ms in cpu.items())
                 + f"  (all {sum(cpu.values()):.3f}; {os.cpu_count()} cores have {os.cpu_count() or 1:.1f} ms of CPU "
                   f"per step at 1 kHz)")
    lines.append("  recorder (metrics node):  run            msgs/s   dropped   CPU")
    for tag, rec in [("lockstep 1 kHz", r["lockstep_recorder"])] + \
            [(f"realtime {x['rate_hz']:.0f} Hz", x["recorder"]) for x in r["realtime"]]:
        lines.append(f"                            {tag:<15}{rec['messages_per_s']:7.0f}   {rec['dropped']:7d}"
                     f"   {100 * rec['cpu_fraction']:3.0f} %")
    return "\n".join(lines)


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
    b = r["step_breakdown"]
    c, split, nominal = b["us_per_call"], b["derivative_split_us"], b["nominal_step_us"]
    lines += [
        f"  where a step's microseconds go (each compiled part timed alone at {b['samples']} states of the run):",
        f"    mode decision (box LCP, capture)   1 x {c['mode_decision']:5.2f} us",
        f"    RK4 derivative                     {RK4_STAGES} x {c['derivative']:5.2f} us   (derivs {split['derivs']:.2f}, "
        f"inputs + forces + torque boxes {split['inputs_forces_limits']:.2f}, mechanism solves "
        f"{split['mechanism_solves']:.2f})",
        f"    grid hook (delay lines) + inputs   1 x {c['grid_hook'] + c['inputs']:5.2f} us",
        f"    trace row: a derivative + record   1 x {c['derivative'] + c['record']:5.2f} us   (traced steps only)",
        f"    nominal step: {nominal['untraced']:.2f} us untraced, {nominal['traced']:.2f} traced; measured "
        f"{r['us_per_step']:.2f} / {r['us_per_step_traced']:.2f} (the rest: events' extra sub-steps, RK4 "
        "bookkeeping, the call)",
    ]
    return "\n".join(lines)


STUDY_TARGET_S = 10.0           # issue goal: seed-6.2's 1000 runs on 2 cores
DASK_RUNS = 100                 # runs timed on a two-worker LocalCluster


def bench_study(runs: int | None = None) -> dict:
    """seed-6.2 (1000 PID 1-2 shifts over A, B, C) on every local core, then a part of it
    on a two-worker Dask LocalCluster: wall seconds and runs/s, side by side."""
    from hm440.study import load_study
    from hm440.study.runner import execute
    study = load_study("seed-6.2", runs=runs)
    out = {"study": study.name, "runs": study.runs, "cpu_count": os.cpu_count(),
           "target_study_1000_s": STUDY_TARGET_S}
    with tempfile.TemporaryDirectory() as tmp:
        rows, timing = execute(study, os.path.join(tmp, "local"), progress=False)
        out.update(study_s=timing["wall_s"], local_runs_per_s=timing["runs_per_s"], local_workers=timing["workers"],
                   failed=sum(1 for r in rows if r["status"] != "ok"))
        out["study_1000_s"] = timing["wall_s"] * 1000.0 / study.runs
        from dask.distributed import LocalCluster
        small = load_study("seed-6.2", runs=min(DASK_RUNS, study.runs))
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
            _, dask_timing = execute(small, os.path.join(tmp, "dask"), scheduler=cluster.scheduler_address,
                                     progress=False)
        out.update(dask_runs=small.runs, dask_workers=2, dask_runs_per_s=dask_timing["runs_per_s"])
    return out


def format_study_report(r: dict) -> str:
    return "\n".join([
        f"hm440 bench: study {r['study']} ({r['runs']} runs, {r['failed']} failed) on {r['local_workers']} local "
        f"workers: {r['study_s']:.1f} s, {r['local_runs_per_s']:.1f} runs/s; 1000 runs: {r['study_1000_s']:.1f} s "
        f"(target <= {r['target_study_1000_s']:.0f} s)",
        f"  the same on a two-worker Dask LocalCluster ({r['dask_runs']} runs): {r['dask_runs_per_s']:.1f} runs/s "
        f"({r['dask_runs_per_s'] / r['local_runs_per_s']:.2f}x the local pool)",
    ])


TUNE_TARGET_S = 600.0           # issue goal: hm440 tune pid-1-2's 200 trials x 64 samples on 2 cores


def bench_tune(trials: int | None = None) -> dict:
    """hm440 tune pid-1-2 (its trials, or ``trials``) on every local core, without the
    held-out scoring and figures: wall seconds, runs/s and the 200 trials' projection, beside
    seed-6.2's runs/s through the same runner in the same sitting."""
    from hm440.study import load_study
    from hm440.study.runner import execute
    from hm440.tune import load_tune, run_tune
    tune = load_tune("pid-1-2", trials=trials)
    with tempfile.TemporaryDirectory() as tmp:
        result = run_tune(tune, os.path.join(tmp, "tune"), progress=False)
        best = result["study"].best_value           # read while its journal exists
        _, study_timing = execute(load_study("seed-6.2", runs=500), os.path.join(tmp, "study"), progress=False)
    timing = result["timing"]
    return {"tune": tune.name, "trials": tune.trials, "runs_per_trial": timing["runs"] // max(timing["trials_run"], 1),
            "tune_s": timing["wall_s"], "tune_runs_per_s": timing["runs_per_s"],
            "tune_200_trials_s": timing["wall_s"] * 200 / tune.trials, "target_tune_200_s": TUNE_TARGET_S,
            "best_objective": best, "hand_set_objective": result["hand_set"]["objective"],
            "study_runs_per_s": study_timing["runs_per_s"]}


def format_tune_report(r: dict) -> str:
    return (f"hm440 bench: tune {r['tune']} ({r['trials']} trials x {r['runs_per_trial']} runs): {r['tune_s']:.0f} s, "
            f"{r['tune_runs_per_s']:.1f} runs/s ({r['tune_runs_per_s'] / r['study_runs_per_s']:.2f}x a study's "
            f"{r['study_runs_per_s']:.1f}); 200 trials: {r['tune_200_trials_s']:.0f} s (target <= "
            f"{r['target_tune_200_s']:.0f} s); best objective {r['best_objective']:.4g} (hand-set "
            f"{r['hand_set_objective']:.4g})")


def bench_executors(steps: int = 3000) -> dict:
    """The stack's no-op floor (bench_dds 'stack') on each executor the nodes can spin on
    (hm440_ros.executor: ours, rclpy's EventsExecutor, its SingleThreadedExecutor): steps/s
    and CPU per step, side by side."""
    from hm440_ros.executor import EXECUTOR_ENV, EXECUTORS

    from .bench_dds import measure
    from .stack import ros_environment
    out = {}
    for kind in EXECUTORS:
        r = measure("stack", steps=steps, env=dict(ros_environment(), **{EXECUTOR_ENV: kind}))
        cpu = r.get("cpu_ms_per_step") or {}
        out[kind] = {"steps_per_s": r["steps_per_s"], "cpu_ms_per_step": cpu, "cpu_ms_per_step_all": sum(cpu.values())}
    return out


def format_executors(r: dict) -> str:
    lines = ["hm440 bench: the stack's no-op floor per executor  steps/s   CPU ms per step (all roles)"]
    for kind, x in r.items():
        lines.append(f"  {kind:46} {x['steps_per_s']:8.0f}   {x['cpu_ms_per_step_all']:.3f}")
    return "\n".join(lines)


def main(as_json: bool = False, scenario: str = "seed-5.3", ros_scenario: str = "shift-12",
         ros: bool = True, study: bool = False, study_runs: int | None = None, loop_of: tuple = (),
         loop: bool = True, tune: bool = False, tune_trials: int | None = None, loops: bool = True) -> int:
    report = {"plant": bench_plant(scenario), "closed_loop": bench_closed_loop()}
    if loops:
        report["loops"] = bench_loops()
    report["realtime_factor"] = report["plant"]["realtime_factor"]
    report["closed_loop_realtime_factor"] = report["closed_loop"]["closed_loop_realtime_factor"]
    if ros:
        from hm440_sim.scenario import scenario_names
        name = ros_scenario if ros_scenario in scenario_names() else "seed-5.3"
        ros_report = bench_ros(name)
        report["ros"] = ros_report
        report["lockstep_steps_per_s"] = ros_report["lockstep_steps_per_s"]
        report["realtime"] = ros_report["realtime"]
        from .bench_dds import bench_dds_floor, bench_dds_realtime_floor
        try:
            report["dds_floor"] = bench_dds_floor()
            report["lockstep_floor_steps_per_s"] = report["dds_floor"]["stack"]["steps_per_s"]
        except RuntimeError as exc:         # the stack's numbers stand; the floor says why it is missing
            report["dds_floor"] = {"error": str(exc)}
        try:
            report["dds_floor_realtime"] = bench_dds_realtime_floor()
        except RuntimeError as exc:
            report["dds_floor_realtime"] = {"error": str(exc)}
        try:
            report["executors"] = bench_executors()
        except RuntimeError as exc:
            report["executors"] = {"error": str(exc)}
    if ros and loop:
        from .bench_loop import bench_user_loop
        report["user_loop"] = [bench_user_loop()] + [bench_user_loop(root) for root in loop_of]
        mine = report["user_loop"][0]
        for key in ("setup_s", "figures_s", "sim_plant_only_s", "launch_s", "main_job_s"):
            report[key] = mine[key]
    if study:
        report["study"] = bench_study(study_runs)
        report["study_1000_s"] = report["study"]["study_1000_s"]
    if tune:
        report["tune"] = bench_tune(tune_trials)
        report["tune_200_trials_s"] = report["tune"]["tune_200_trials_s"]
    if as_json:
        print(json.dumps(report, indent=2))
    else:
        print(format_report(report["plant"]))
        print(format_closed_loop(report["closed_loop"]))
        if loops:
            print(format_loops(report["loops"]))
        if ros:
            from .bench_dds import format_floor, format_realtime_floor
            print(format_ros_report(report["ros"]))
            floor = report["dds_floor"]
            print(f"hm440 bench: the middleware's floor failed: {floor['error']}" if "error" in floor
                  else format_floor(floor, report["lockstep_steps_per_s"]))
            floor = report["dds_floor_realtime"]
            print(f"hm440 bench: the middleware's realtime floor failed: {floor['error']}" if "error" in floor
                  else format_realtime_floor(floor))
            ex = report["executors"]
            print(f"hm440 bench: the executors' floor failed: {ex['error']}" if "error" in ex else format_executors(ex))
        if "user_loop" in report:
            from .bench_loop import format_user_loop
            print(format_user_loop(report["user_loop"]))
        if study:
            print(format_study_report(report["study"]))
        if tune:
            print(format_tune_report(report["tune"]))
    return 0
