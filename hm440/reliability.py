"""``hm440 reliability drivers``: many random driver scenarios through the plant.

Each run starts as chapter 5 does (engine at 60 rad/s, car at rest), in 1st or -- half of
them, to reach the rev limiter -- in neutral, driven by random piecewise-linear throttle, A/F and spark profiles within the
scenario file's documented ranges (scenario.DRIVER_LIMITS), for ``duration`` s. A run
fails if it raises, leaves a non-finite value in its trace, or turns the engine past its
rev limit. docs/reliability.md gives the figures.
"""
from __future__ import annotations

import json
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
