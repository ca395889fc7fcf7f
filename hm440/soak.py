"""Many launches in a row, counting what goes wrong: ``python -m hm440.soak --runs 200``.

Each run is ``hm440 launch shift-12`` as a user starts it (a process, warm kernels),
alternating the PID and the sliding-mode TCU on the kalman estimator; a run that has
not ended after RUN_TIMEOUT_S is a wedge (killed, and its process tree with it). Every
run's outcome -- exit code, last line, wall time, the plant's steps/s and its longest
step, what the nodes compiled in the run, the shift's peak jerk -- is appended to a JSON
lines file, so a long soak can be watched and its counts read afterwards.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import tempfile
import time

RUN_TIMEOUT_S = 180.0               # a shift-12 launch takes ~8 s: this long is a wedge
CONFIGS = (("pid", ["--controller", "pid"]), ("smc-kalman", ["--controller", "smc", "--torques", "kalman"]))


def one_run(config: str, extra: list[str], folder: str) -> dict:
    bag, out = os.path.join(folder, "bag"), os.path.join(folder, "out")
    cmd = [sys.executable, "-m", "hm440.cli", "launch", "shift-12", "--bag", bag, "--out", out, "--no-plots", *extra]
    start = time.perf_counter()
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        stdout, stderr = proc.communicate(timeout=RUN_TIMEOUT_S)
        wedged = False
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)         # the launcher; the kernel ends its nodes
        stdout, stderr = proc.communicate()
        wedged = True
    row = {"config": config, "code": proc.returncode, "wedged": wedged, "wall_s": time.perf_counter() - start,
           "last_line": (stderr.strip().splitlines() or [""])[-1][:300]}
    try:
        with open(os.path.join(out, "summary.json")) as handle:
            timing = json.load(handle)["timing"]
        row.update(steps_per_s=timing["achieved_rate_hz"], step_wall_max_s=timing.get("step_wall_max_s"),
                   step_wall_max_at_s=timing.get("step_wall_max_at_s"),
                   failsafe_entries=timing["failsafe_entries"], plant_compiled_in_run=timing.get("compiled_in_run"))
        with open(os.path.join(bag, "shift_quality.json")) as handle:
            shifts = json.load(handle)
        row["peak_jerk"] = [s["peak_jerk"] for s in shifts]
    except (OSError, ValueError, KeyError):
        pass
    return row


def soak(runs: int, log_path: str, stream=sys.stdout) -> dict:
    counts = {"runs": 0, "ok": 0, "failed": 0, "wedged": 0}
    with open(log_path, "a") as log:
        for k in range(runs):
            config, extra = CONFIGS[k % len(CONFIGS)]
            with tempfile.TemporaryDirectory(prefix="hm440-soak-") as folder:
                row = one_run(config, extra, folder)
            row["run"] = k
            log.write(json.dumps(row) + "\n")
            log.flush()
            counts["runs"] += 1
            key = "wedged" if row["wedged"] else "ok" if row["code"] == 0 else "failed"
            counts[key] += 1
            counts.setdefault(f"{key}_{config}", 0)
            counts[f"{key}_{config}"] += 1
            print(f"{k + 1:4d}/{runs} {config:11} {key:6} {row['wall_s']:6.1f} s "
                  f"{row.get('steps_per_s', float('nan')):6.0f} steps/s  longest step "
                  f"{row.get('step_wall_max_s') or float('nan'):.3f} s  {row['last_line'][:80] if key != 'ok' else ''}",
                  file=stream, flush=True)
    return counts


def main(argv=None) -> int:
    import argparse
    parser = argparse.ArgumentParser(prog="python -m hm440.soak")
    parser.add_argument("--runs", type=int, default=200)
    parser.add_argument("--log", default="soak.jsonl", help="JSON lines, one per run (appended)")
    args = parser.parse_args(argv)
    from hm440.warmup import ensure_warm
    ensure_warm()
    counts = soak(args.runs, args.log)
    print(json.dumps(counts))
    return 0 if counts["ok"] == counts["runs"] else 1


if __name__ == "__main__":
    sys.exit(main())
