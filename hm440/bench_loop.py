"""The user's loop, timed as a user meets it: every command run as a process from a
checkout (its own ``.venv``), warm (the kernels compiled, the packages installed), on this
machine; each measured ``repeats`` times, the median kept. ``hm440 bench`` runs it on this
checkout and, with ``--loop-of DIR``, on another (an older commit) in the same sitting, so
the two can be set side by side (docs/performance.md, "The user's loop").

* ``setup_s`` -- ``bash scripts/setup.sh`` with everything installed;
* ``sim_plant_only_s`` / ``sim_plant_only_no_plots_s`` -- ``hm440 sim shift-12 --plant-only``
  with and without its figures; ``figures_s`` their difference;
* ``launch_s`` -- ``hm440 launch shift-12`` (four processes, bag, table, figures);
* ``main_job_s`` -- ``bash scripts/main.sh`` (drive-wot), with the bag and outputs in a
  temporary folder;
* ``import_s`` -- per node, ``python -c 'import <the node's module>'``.
"""
from __future__ import annotations

import os
import statistics
import subprocess
import sys
import tempfile
import time

NODE_MODULES = {"plant": "hm440_sim.ros.plant_node", "tcu": "hm440_tcu.ros.node",
                "observer": "hm440_observer.ros.node", "metrics": "hm440_metrics.ros.node"}
LOOP_TIMEOUT_S = 900
GOALS_S = {"setup_s": 2.0, "figures_s": 2.0, "sim_plant_only_s": 4.0, "launch_s": 12.0, "main_job_s": 45.0}


def _timed(cmd: list[str], cwd: str, env: dict) -> float:
    start = time.perf_counter()
    done = subprocess.run(cmd, cwd=cwd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                          timeout=LOOP_TIMEOUT_S)
    took = time.perf_counter() - start
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} in {cwd} exited with {done.returncode}: "
                           f"{(done.stderr.strip().splitlines() or ['?'])[-1]}")
    return took


def bench_user_loop(root: str | None = None, repeats: int = 3, main_job: bool = True) -> dict:
    """The loop's timings (module docstring) of the checkout at ``root`` (default: this one)."""
    root = os.path.abspath(root or os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    python = os.path.join(root, ".venv", "bin", "python")
    if not os.path.exists(python):
        raise RuntimeError(f"{root} has no .venv (run its scripts/setup.sh first)")
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "NUMBA_CACHE_DIR")}
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    cli = [python, "-m", "hm440.cli"]
    times: dict[str, list] = {}
    with tempfile.TemporaryDirectory(prefix="hm440-loop-") as tmp:
        def run(key: str, cmd: list[str]):
            times.setdefault(key, []).append(_timed(cmd, root, env))
        run("setup_s", ["bash", "scripts/setup.sh"])        # the first: a cold cache is compiled here
        for i in range(repeats):
            run("setup_s", ["bash", "scripts/setup.sh"])
            run("sim_plant_only_s", cli + ["sim", "shift-12", "--plant-only", "--out", os.path.join(tmp, f"p{i}")])
            run("sim_plant_only_no_plots_s", cli + ["sim", "shift-12", "--plant-only", "--no-plots",
                                                     "--out", os.path.join(tmp, f"q{i}")])
            run("launch_s", cli + ["launch", "shift-12", "--bag", os.path.join(tmp, f"b{i}"),
                                   "--out", os.path.join(tmp, f"o{i}")])
            for name, module in NODE_MODULES.items():
                run(f"import_{name}_s", [python, "-c", f"import {module}"])
        times["setup_s"] = times["setup_s"][1:]
        if main_job:
            for i in range(max(1, repeats // 2)):
                run("main_job_s", ["bash", "scripts/main.sh", "--bag", os.path.join(tmp, f"m{i}"),
                                   "--out", os.path.join(tmp, f"mo{i}")])
    out = {key: statistics.median(values) for key, values in times.items() if not key.startswith("import_")}
    out["figures_s"] = out["sim_plant_only_s"] - out["sim_plant_only_no_plots_s"]
    out["import_s"] = {name: statistics.median(times[f"import_{name}_s"]) for name in NODE_MODULES}
    out["root"], out["repeats"] = root, repeats
    try:
        out["commit"] = subprocess.run(["git", "-C", root, "rev-parse", "--short", "HEAD"], capture_output=True,
                                       text=True, timeout=30).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        out["commit"] = ""
    return out


def format_user_loop(loops: list[dict]) -> str:
    """One column per checkout, one row per timing, the goal beside."""
    keys = ["setup_s", "figures_s", "sim_plant_only_s", "sim_plant_only_no_plots_s", "launch_s", "main_job_s"]
    head = f"hm440 bench: the user's loop (warm, median of {loops[0]['repeats']})"
    lines = [head, f"  {'':28}" + "".join(f"{loop['commit'] or '?':>12}" for loop in loops) + "        goal"]
    for key in keys:
        cells = "".join(f"{loop[key]:11.2f}s" if key in loop else f"{'-':>12}" for loop in loops)
        goal = f"  <= {GOALS_S[key]:g} s" if key in GOALS_S else ""
        lines.append(f"  {key:28}{cells}{goal}")
    for name in NODE_MODULES:
        lines.append(f"  {'import ' + name + ' s':28}" + "".join(f"{loop['import_s'][name]:11.2f}s" for loop in loops))
    return "\n".join(lines)


def main(argv=None) -> int:
    import argparse
    import json
    parser = argparse.ArgumentParser(prog="python -m hm440.bench_loop")
    parser.add_argument("roots", nargs="*", help="checkouts to time side by side (default: this one)")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-main-job", action="store_true")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    loops = [bench_user_loop(root, args.repeats, not args.no_main_job) for root in (args.roots or [None])]
    print(json.dumps(loops, indent=2) if args.json else format_user_loop(loops))
    return 0


if __name__ == "__main__":
    sys.exit(main())
