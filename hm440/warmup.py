"""Compile every numba kernel before a run, once per version of the sources.

numba's cache is empty on a fresh clone and after a source change (hm440_sim keys its
folder by the hash of the compiled sources). A kernel compiled inside a run costs
seconds to a minute at its first call; lockstep then only waits, but a realtime run
misses its deadlines and every user waits in the middle of a run. So the kernels are
compiled before: by ``scripts/setup.sh`` (``hm440 warmup``), and by every command that
runs the plant (``hm440 launch``, ``sim``, ``study``, ``bench``, ``compare``, ...) when
the cache lacks them -- once, before anything starts, saying so.

The work comes in groups, each a set of short runs through the code the nodes, the
closed loop and the studies use (the same calls with the same types, so the same
signatures), compiled in parallel processes (numba compiles on one core). numba updates
a function's cache index by read, change and write, unlocked, so two processes adding
signatures of one function at once can lose one: a last process runs every group's work
again, alone (loads only, a few seconds, unless something was lost, which it compiles
then), and leaves a marker per group in the cache folder naming the platform it compiled
for (jit.arithmetic_platform); ``is_warm`` reads the markers. Each node then loads its
kernels from the cache before it reports ready (hm440_sim.jit.preload), and counts any
compilation after that (CompileWatch): a count above zero means a group here misses a
kernel.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import time

from hm440_ros.lifetime import PARENT_ENV

# the plant's first seconds (every variant of the named scenarios; the shift scenarios shift
# at 1 s, drive-wot at 2.5 s): long enough for every phase of a shift, short enough to be quick
SHIFT_RUN_S = 2.0
DRIVE_RUN_S = 3.2
PROFILE_RUN_S = 3.0
SHIFTS = ("shift-12", "shift-23", "shift-34", "shift-43", "shift-32", "shift-21")
GROUPS = ("stack", "fused")             # what `hm440 warmup` and every run compile first
ALL_GROUPS = GROUPS + ("tools",)       # with what the bench and the validation compile (the tests)
TOOLS_RUN_S = 0.5                      # the validation examples' first half second
STACK = ("stack",)                     # what the nodes need (hm440 launch, hm440 sim)
SKIP_ENV = "HM440_WARMUP"              # "0": do not compile before a run (the nodes then compile in it)
MARKER = "hm440-warm-{group}.json"
LOCK = "hm440-warm.lock"


def _stack():
    """What the nodes run, one step at a time (the TCU node's Python step, the observer's
    estimators, the plant's step): the ROS-free Python loop, which makes the same calls."""
    from hm440.closed_loop import run_closed_loop
    from hm440_sim.scenario import load_scenario, scenario_names
    from hm440_sim.simulate import run
    for name in scenario_names():                # every plant variant, on its own controller
        scenario = load_scenario(name)
        cut = min(scenario.duration, DRIVE_RUN_S if scenario.tcu.schedule else PROFILE_RUN_S)
        steps = int(round(cut * 1000))
        run_closed_loop(scenario, fused=False, stop_after=steps)
        if scenario.tcu.controller == "profile":
            scenario.duration = cut
            run(scenario)                        # the plant alone on the profiles (sim --plant-only)
    steps = int(round(SHIFT_RUN_S * 1000))
    for name in SHIFTS:
        scenario = load_scenario(name)
        for controller, estimator, torques in (("pid", None, "truth"), ("open", None, "truth"),
                                               ("smc", None, "truth"), ("smc", "kalman", "estimate"),
                                               ("pid", "thau", "truth"), ("pid", "kalman", "truth")):
            run_closed_loop(scenario, controller=controller, estimator=estimator, torques=torques, fused=False,
                            stop_after=steps)


# the compiled loop is compiled once per law and estimator kernel (~20 s each on a cold
# cache): the laws alone and the SMC on the Kalman filter's estimates, the pairs the
# studies, the tests and the main job run; another pair compiles at its first run
FUSED_LOOPS = tuple((law, None, "truth") for law in ("pid", "open", "smc")) + (("smc", "kalman", "estimate"),)


def _fused():
    """The studies' and ``sim --plant-only``'s compiled loop (hm440.fast_loop)."""
    from hm440.closed_loop import run_closed_loop
    from hm440_sim.scenario import load_scenario
    for name in SHIFTS:
        for controller, estimator, torques in FUSED_LOOPS:
            run_closed_loop(load_scenario(name), controller=controller, estimator=estimator, torques=torques,
                            fused=True, stop_after=int(round(SHIFT_RUN_S * 1000)))


def _tools():
    """What ``hm440 bench`` and the physics validation compile on their own: the bench's
    part timers (hm440.bench_parts) and the seed's two- and three-shaft examples
    (hm440_sim.woods_validation, a system of their own). Not warmed by default (a user's
    runs never need them); the test command warms them beside the other groups."""
    from hm440.bench import step_breakdown
    from hm440_sim.scenario import load_scenario
    from hm440_sim.simulate import build_plant
    from hm440_sim.woods_validation import run_three_shaft, run_two_shaft
    scenario = load_scenario(SHIFTS[0])
    step_breakdown(build_plant(scenario), scenario, samples=1, repeats=1)
    run_two_shaft(duration=TOOLS_RUN_S)
    run_three_shaft(duration=TOOLS_RUN_S)


WORK = {"stack": _stack, "fused": _fused, "tools": _tools}


def cache_dir() -> str:
    from hm440_sim.jit import cache_dir
    return cache_dir()


def _stamp() -> dict:
    from hm440_sim.jit import arithmetic_platform
    return {"platform": arithmetic_platform(), "python": sys.version.split()[0]}


def is_warm(group: str) -> bool:
    """The group's kernels are in the cache, compiled for this platform."""
    from hm440_sim.jit import NO_JIT
    if NO_JIT:
        return True
    try:
        with open(os.path.join(cache_dir(), MARKER.format(group=group))) as handle:
            return json.load(handle).get("stamp") == _stamp()
    except (OSError, ValueError):
        return False


def compile_group(group: str) -> float:
    """Run the group's work in this process (compiling what the cache lacks); the seconds."""
    start = time.perf_counter()
    WORK[group]()
    return time.perf_counter() - start


def verify_groups(groups) -> int:
    """Run each group's work again, alone in this process, and leave its marker: what two
    processes' index writes lost is compiled here. Returns how many kernels were."""
    from hm440_sim.jit import CompileWatch
    watch = CompileWatch().start()
    os.makedirs(cache_dir(), exist_ok=True)
    for group in groups:
        took = compile_group(group)
        path = os.path.join(cache_dir(), MARKER.format(group=group))
        with open(path + ".tmp", "w") as handle:
            json.dump({"stamp": _stamp(), "verified_s": round(took, 1), "compiled": watch.count}, handle)
        os.replace(path + ".tmp", path)
    return watch.count


class WarmupError(RuntimeError):
    pass


def _finished(name: str, proc) -> str:
    """Wait for a warm-up process; '' or why it failed."""
    _, err = proc.communicate()
    return "" if proc.returncode == 0 else f"{name} (exit {proc.returncode}): " \
        f"{(err.strip().splitlines() or ['?'])[-1]}"


def ensure_warm(groups=GROUPS, stream=sys.stderr, force: bool = False) -> float:
    """Compile the groups the cache lacks (all with ``force``), each in a process of its
    own, all at once; returns the wall seconds spent (0.0 when all were warm: a few file
    reads). One process at a time compiles (a lock in the cache folder): a second command
    started meanwhile waits for it, then finds the cache warm."""
    if os.environ.get(SKIP_ENV) == "0" and not force:
        return 0.0
    missing = [g for g in groups if force or not is_warm(g)]
    if not missing:
        return 0.0
    import fcntl
    os.makedirs(cache_dir(), exist_ok=True)
    start = time.perf_counter()
    with open(os.path.join(cache_dir(), LOCK), "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        missing = [g for g in groups if force or not is_warm(g)]
        if missing:
            print(f"hm440: compiling the numba kernels once for this version of the sources "
                  f"({', '.join(missing)}; about 2-3 minutes on 2 cores) into {cache_dir()}", file=stream, flush=True)
            env = dict(os.environ, **{PARENT_ENV: str(os.getpid())})     # they die with us
            procs = {g: subprocess.Popen([sys.executable, "-m", "hm440.warmup", "--group", g], env=env,
                                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
                     for g in missing}
            failed = [why for why in [_finished(g, p) for g, p in procs.items()] if why]
            if not failed:              # then, alone: what the parallel index writes lost, and the markers
                failed = [why for why in [_finished("verify", subprocess.Popen(
                    [sys.executable, "-m", "hm440.warmup", "--verify", *missing], env=env,
                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True))] if why]
            if failed:
                raise WarmupError("compiling the kernels failed: " + "; ".join(failed))
            print(f"hm440: kernels compiled in {time.perf_counter() - start:.0f} s", file=stream, flush=True)
    return time.perf_counter() - start


def main(argv=None) -> int:
    import argparse
    from hm440_ros.lifetime import die_with_parent
    die_with_parent()
    parser = argparse.ArgumentParser(prog="python -m hm440.warmup")
    parser.add_argument("--group", choices=ALL_GROUPS)
    parser.add_argument("--verify", nargs="+", choices=ALL_GROUPS)
    args = parser.parse_args(argv)
    if args.group:
        compile_group(args.group)
    if args.verify:
        lost = verify_groups(args.verify)
        if lost:
            print(f"hm440 warmup: {lost} kernel(s) lost to concurrent cache writes compiled again", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
