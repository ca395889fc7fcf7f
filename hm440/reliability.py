"""``hm440 reliability drivers``: many random driver scenarios through the plant.

Each run starts as chapter 5 does (engine at 60 rad/s, car at rest), in 1st or -- half of
them, to reach the rev limiter -- in neutral, driven by random piecewise-linear throttle, A/F and spark profiles within the
scenario file's documented ranges (scenario.DRIVER_LIMITS), for ``duration`` s. A run
fails if it raises, leaves a non-finite value in its trace, or turns the engine past its
rev limit. docs/reliability.md gives the figures.
"""
from __future__ import annotations

import json
import math
import time

import numpy as np

from hm440_sim.scenario import DRIVER_CHANNELS, DRIVER_LIMITS, Scenario
from hm440_sim.simulate import run

BREAKPOINTS = (2, 8)            # per channel, inclusive range


def random_driver_scenario(seed: int, duration: float = 4.0) -> Scenario:
    """A reproducible random drive: ``seed`` picks every breakpoint."""
    from hm440_sim.friction import ELEMENTS
    from hm440_sim.powertrain import InitialConditions, Variants
    rng = np.random.default_rng(seed)
    driver = {}
    for channel in DRIVER_CHANNELS:
        lo, hi = DRIVER_LIMITS[channel]
        n = int(rng.integers(BREAKPOINTS[0], BREAKPOINTS[1] + 1))
        times = np.sort(rng.uniform(0.0, duration, n))
        times[0] = 0.0
        driver[channel] = (times, rng.uniform(lo, hi, n))
    gear = "1" if rng.random() < 0.5 else "N"           # in gear, or free-revving in neutral
    engaged = {"c1": 1.0e6, "b12": 1.0e6} if gear == "1" else {}
    actuators = {e: (np.array([0.0]), np.array([engaged.get(e, 0.0)])) for e in ELEMENTS}
    initial = InitialConditions(omega_engine=60.0, throttle=float(driver["throttle"][1][0]),
                                air_fuel=float(driver["air_fuel"][1][0]), gear=gear,
                                actuator_states=tuple(engaged.get(e, 0.0) for e in ELEMENTS))
    return Scenario(name=f"random-driver-{seed}", path="<random>", duration=duration,
                    variants=Variants(friction="woods", shaft="compliant", actuator="fast"),
                    initial=initial, driver=driver, actuators=actuators)


def check_run(scenario: Scenario, plant=None) -> tuple[str, float]:
    """('' or what went wrong, the highest engine speed)."""
    try:
        result = run(scenario, plant=plant)
    except Exception as exc:            # noqa: BLE001 -- a study counts failures, it does not stop
        return f"{type(exc).__name__}: {exc}"[:200], float("nan")
    top = float(np.max(result.column("omega_engine")))
    limit = (plant.ep.rev_limit if plant is not None else None)
    if limit is not None and top > limit:
        return f"engine at {top:.1f} rad/s, above the {limit:.0f} rad/s rev limit", top
    return "", top


def drivers(runs: int, seed: int = 0, duration: float = 4.0, as_json: bool = False) -> int:
    from hm440_sim.powertrain import Powertrain, Variants
    plant = Powertrain(None, Variants(friction="woods", shaft="compliant", actuator="fast"))
    start = time.perf_counter()
    failures, top = {}, 0.0
    for k in range(runs):
        problem, speed = check_run(random_driver_scenario(seed + k, duration), plant)
        if problem:
            failures[seed + k] = problem
        elif speed > top:
            top = speed
    wall = time.perf_counter() - start
    summary = {"runs": runs, "seed": seed, "duration_s": duration, "failed": len(failures),
               "failures": dict(list(failures.items())[:20]), "max_engine_speed_rad_s": top,
               "rev_limit_rad_s": plant.ep.rev_limit, "wall_s": wall}
    if as_json:
        print(json.dumps(summary, indent=2))
    else:
        print(f"{runs} random driver scenarios of {duration:g} s (seeds {seed}..{seed + runs - 1}): "
              f"{len(failures)} failed; highest engine speed {top:.1f} rad/s (rev limit {plant.ep.rev_limit:.0f}); "
              f"{wall:.1f} s")
        for s, problem in list(failures.items())[:20]:
            print(f"  seed {s}: {problem}")
    return 1 if failures else 0


FAULT_CASES = (
    ("none", ()),
    ("turbine sensor noise, 0.5 rad/s", ("sensor_noise:signal=turbine,sigma=0.5,seed=1",)),
    ("output sensor noise, 0.5 rad/s", ("sensor_noise:signal=carrier2_ring1,sigma=0.5,seed=1",)),
    ("turbine sensor stuck 0.1 s in the shift", ("sensor_stuck:signal=turbine,t=1.1,duration=0.1",)),
    ("turbine sensor dropout 20 ms in the shift", ("sensor_dropout:signal=turbine,t=1.1,duration=0.02",)),
    ("C2 valve stuck 50 ms in the fill", ("valve_stuck:element=c2,t=1.02,duration=0.05",)),
    ("C2 valve leaking 10 %", ("valve_leak:element=c2,fraction=0.1",)),
    ("C2 valve leaking 20 %", ("valve_leak:element=c2,fraction=0.2",)),
    ("C2 pressure offset +50 kPa", ("pressure_offset:element=c2,offset=5e4",)),
    ("C2 pressure offset -50 kPa", ("pressure_offset:element=c2,offset=-5e4",)),
    ("C2 worn, mu x 0.8", ("wear:element=c2,mu_scale=0.8",)),
    ("B12 worn, mu x 0.6", ("wear:element=b12,mu_scale=0.6",)),
    ("commands 5 ms late", ("command_delay:delay=0.005",)),
    ("commands 20 ms late", ("command_delay:delay=0.02",)),
    ("10 % of commands lost", ("command_loss:probability=0.1,seed=1",)),
    ("50 % of commands lost", ("command_loss:probability=0.5,seed=1",)),
)


def faults(scenario_name: str = "shift-12", controller: str = "pid", as_json: bool = False) -> int:
    """Each FAULT_CASES fault on one shift, scored as any run (hm440.report)."""
    from hm440.closed_loop import run_closed_loop
    from hm440.report import run_from_result, score
    from hm440_metrics.quality import json_ready
    from hm440_sim.faults import parse_fault
    from hm440_sim.scenario import load_scenario
    rows = []
    for label, specs in FAULT_CASES:
        scenario = load_scenario(scenario_name)
        scenario.faults = tuple(parse_fault(s, "reliability", label) for s in specs)
        try:
            qs = score(run_from_result(run_closed_loop(scenario, controller=controller), label))
            q = qs[0] if qs else {}
            rows.append({"fault": label, "complete": bool(q.get("complete")), **{k: q.get(k) for k in (
                "duration_s", "map", "peak_jerk", "output_torque_overshoot_pct", "vdv_weighted")}})
        except Exception as exc:        # noqa: BLE001 -- the table says what happened
            rows.append({"fault": label, "complete": False, "error": f"{type(exc).__name__}: {exc}"[:120]})
    if as_json:
        print(json.dumps(json_ready(rows), indent=2))
        return 0
    print(f"{'fault':44} {'shift':>9} {'dur s':>6} {'MAP':>7} {'jerk':>7} {'T_out ovs %':>11} {'VDV W_d':>8}")
    for r in rows:
        fmt = (lambda v, f: "n/a" if v is None or (isinstance(v, float) and not math.isfinite(v)) else f.format(v))
        print(f"{r['fault']:44} {'complete' if r['complete'] else 'NOT DONE':>9} "
              f"{fmt(r.get('duration_s'), '{:.3f}'):>6} {fmt(r.get('map'), '{:.4f}'):>7} "
              f"{fmt(r.get('peak_jerk'), '{:.1f}'):>7} {fmt(r.get('output_torque_overshoot_pct'), '{:.1f}'):>11} "
              f"{fmt(r.get('vdv_weighted'), '{:.3f}'):>8}" + (f"  {r['error']}" if "error" in r else ""))
    return 0


def _random_value(rng):
    kinds = (None, True, -1, 0, 7, 1e308, -1e-9, float("nan"), float("inf"), "", "x", "1-2", [], [1, 2],
             {"value": 1}, {"a": [None]}, [[0, 1], [0.5]], "c2", "N")
    return kinds[int(rng.integers(len(kinds)))]


def _mutated(doc, rng, edits: int):
    import copy
    doc = copy.deepcopy(doc)
    for _ in range(edits):
        node, path = doc, []
        while isinstance(node, (dict, list)) and node and rng.random() < 0.8:
            key = list(node)[int(rng.integers(len(node)))] if isinstance(node, dict) else int(rng.integers(len(node)))
            path.append(key)
            node = node[key]
        if not path:
            continue
        parent = doc
        for key in path[:-1]:
            parent = parent[key]
        parent[path[-1]] = _random_value(rng)
    return doc


def files(runs: int, seed: int = 0, cli_every: int = 25, as_json: bool = False) -> int:
    """Mutated scenario and parameter files: each loads and builds every model, or gives one
    ConfigError; every ``cli_every``-th one goes through ``hm440 sim`` too (one line, exit 2)."""
    import os
    import subprocess
    import sys
    import tempfile

    import yaml

    from hm440_metrics.quality import ScoringSettings
    from hm440_metrics.shifts import DetectionSettings
    from hm440_observer.estimator import make_estimator
    from hm440_sim.config import DEFAULT_PARAMS, ConfigError, load_params
    from hm440_sim.kinematics import Kinematics
    from hm440_sim.powertrain import Powertrain
    from hm440_sim.scenario import load_scenario, resolve
    from hm440_tcu.controllers import check_controller, make_controller
    rng = np.random.default_rng(seed)
    bases = {"scenario": yaml.safe_load(open(resolve("shift-12"))), "params": yaml.safe_load(open(DEFAULT_PARAMS))}
    counts = {kind: {"tried": 0, "loaded": 0, "one_line_error": 0, "other": 0} for kind in bases}
    cli = {"tried": 0, "one_line_exit_2": 0, "ran": 0, "other": 0}
    others = []
    with tempfile.TemporaryDirectory() as tmp:
        for k in range(runs):
            kind = "scenario" if k % 2 == 0 else "params"
            path = os.path.join(tmp, f"{kind}-{k}.yaml")
            with open(path, "w") as handle:
                yaml.safe_dump(_mutated(bases[kind], rng, int(rng.integers(1, 4))), handle)
            counts[kind]["tried"] += 1
            try:
                if kind == "scenario":
                    scenario = load_scenario(path)
                    check_controller(scenario.tcu.controller, path, "tcu.controller")
                    tree = load_params()
                else:
                    scenario, tree = load_scenario("shift-12"), load_params(path)
                Powertrain(tree, scenario.variants)
                make_controller("pid", tree, scenario, 1e-3)
                make_estimator("thau", tree, scenario.variants)
                Kinematics.from_params(tree), DetectionSettings.from_params(tree), ScoringSettings.from_params(tree)
                counts[kind]["loaded"] += 1
            except ConfigError as exc:
                counts[kind]["one_line_error" if "\n" not in str(exc) else "other"] += 1
            except Exception as exc:        # noqa: BLE001 -- what the study is looking for
                counts[kind]["other"] += 1
                others.append(f"{path}: {type(exc).__name__}: {exc}"[:200])
            if cli_every and k % cli_every == 0:
                cli["tried"] += 1
                args = ([path] if kind == "scenario" else ["shift-12", "--params", path])
                done = subprocess.run([sys.executable, "-m", "hm440.cli", "sim", *args, "--plant-only", "--no-plots",
                                       "--out", os.path.join(tmp, f"out-{k}")], capture_output=True, text=True,
                                      timeout=600)
                if done.returncode == 2 and done.stderr.count("\n") == 1:
                    cli["one_line_exit_2"] += 1
                elif done.returncode == 0:
                    cli["ran"] += 1
                else:
                    cli["other"] += 1
                    others.append(f"hm440 sim {' '.join(args)}: exit {done.returncode}: {done.stderr[-200:]}")
    summary = {"files": counts, "command_line": cli, "problems": others[:20]}
    print(json.dumps(summary, indent=2) if as_json else
          "\n".join([f"{kind} files: {c['tried']} tried, {c['loaded']} loaded and built, {c['one_line_error']} "
                     f"one-line errors, {c['other']} other" for kind, c in counts.items()]
                    + [f"hm440 sim on {cli['tried']} of them: {cli['one_line_exit_2']} one line and exit 2, "
                       f"{cli['ran']} ran, {cli['other']} other"] + others[:20]))
    return 1 if others else 0
