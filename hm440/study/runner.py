"""Running a study: one closed-loop run per (sample, scenario, controller), on a local
process pool or a Dask cluster, written as the runs finish (docs/robustness.md).

A run never raises: a parameter set the plant refuses, an exception, a non-finite trace,
a shift that never happens or never completes is a row with its status and reason. A
worker that dies (SIGKILL, out of memory) takes only its runs in flight: they are run
again, and a run that kills its worker twice is recorded as such. ``runs.jsonl`` gets a
line per finished run (flushed), so a killed study resumes where it stopped.
"""
from __future__ import annotations

import functools
import json
import math
import multiprocessing
import os
import signal
import sys
import time
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

import numpy as np

from hm440.closed_loop import run_closed_loop
from hm440.torques import controller_entry
from hm440.report import Scoring, run_from_result, score
from hm440_metrics.quality import json_ready
from hm440_ros.lifetime import die_with_parent
from hm440_sim.config import ConfigError, load_params
from hm440_sim.scenario import load_scenario

from .spec import METRIC_KEYS, Study

RUNS_FILE = "runs.jsonl"
STUDY_FILE = "study.json"
TRACE_DIR = "traces"
TRACE_SIGNALS = ("omega_turbine", "omega_sun1", "omega_carrier1_ring2")     # Fig. 6.45
TRACE_STEP_S = 0.005            # the overlay's sample spacing
ATTEMPTS = 2                    # a run that kills its worker this often is recorded as such
# runs handed out per worker: one queued behind the one running keeps a worker from waiting
# for this process between runs (a broken pool's suspects are then all of these, each run again alone)
IN_FLIGHT_PER_WORKER = 2
OK = "ok"


@dataclass(frozen=True)
class RunTask:
    run: int
    sample: int
    scenario: str
    controller: str
    truth: tuple                # (dotted name, value) on the plant's truth
    belief: tuple               # ... on the controller's belief
    params_file: str | None
    shift: int
    keep_trace: str | None      # folder for this run's speed trace (Fig. 6.45), or None


def tasks_of(study: Study, samples: np.ndarray, out_dir: str) -> list[RunTask]:
    """Every run of the study, numbered sample by sample, then scenario, then controller."""
    out = []
    pairs = [(s, c) for s in study.scenarios for c in study.controllers]
    for i in range(study.sample_count):
        truth = tuple((p.name, float(samples[i, j])) for j, p in enumerate(study.parameters) if p.target == "truth")
        belief = tuple((p.name, float(samples[i, j])) for j, p in enumerate(study.parameters) if p.target == "belief")
        for k, (scenario, controller) in enumerate(pairs):
            trace = os.path.join(out_dir, TRACE_DIR) if i < study.overlay_runs else None
            out.append(RunTask(i * len(pairs) + k, i, scenario, controller, truth, belief, study.params_file,
                               study.shift, trace))
    return out


@functools.lru_cache(maxsize=4)
def _base_params(path: str | None):
    return load_params(path)


@functools.lru_cache(maxsize=16)
def _scenario(name: str):
    return load_scenario(name)


def _shift_row(result, quality: dict) -> dict:
    """The chosen shift's metrics, and the oncoming element's peak torque over its window."""
    row = {k: quality.get(k) for k in METRIC_KEYS if k != "oncoming_torque_peak"}
    oncoming = quality.get("oncoming")
    t = result.column("t")
    w0, w1 = quality.get("window_start"), quality.get("window_end")
    if oncoming and w0 is not None and w1 is not None and math.isfinite(w0) and math.isfinite(w1):
        window = (t >= w0) & (t <= w1)
        torque = np.abs(result.column(f"torque_{oncoming}")[window])
        row["oncoming_torque_peak"] = float(torque.max()) if torque.size else math.nan
    else:
        row["oncoming_torque_peak"] = math.nan
    row.update({k: quality.get(k) for k in ("from_gear", "to_gear", "oncoming", "offgoing")})
    return {k: (float(v) if isinstance(v, (int, float, np.floating)) and not isinstance(v, bool) else v)
            for k, v in row.items()}


def _save_trace(folder: str, task: RunTask, result) -> None:
    t = result.column("t")
    every = max(1, int(round(TRACE_STEP_S / max(t[1] - t[0], 1e-12)))) if t.size > 1 else 1
    os.makedirs(folder, exist_ok=True)
    path = os.path.join(folder, f"run{task.run:06d}.npz")
    np.savez_compressed(path + ".part.npz", t=t[::every], **{s: result.column(s)[::every] for s in TRACE_SIGNALS})
    os.replace(path + ".part.npz", path)


def simulate(task: RunTask, stop_after: int | None = None):
    """The run's closed loop: the plant on the sampled truth, the controller on its belief
    (the file's nominal values unless the study samples a belief). Returns (result, truth)."""
    base = _base_params(task.params_file)
    truth = base.with_overrides(task.truth, source="study (truth)")
    belief = base.with_overrides(task.belief, source="study (belief)")
    controller, feedback, estimator = controller_entry(task.controller)
    return run_closed_loop(_scenario(task.scenario), truth, controller, belief=belief, estimator=estimator,
                           torques=feedback, stop_after=stop_after), truth


def warm_up(tasks: list[RunTask]) -> None:
    """Load the compiled plant and each controller's compiled loop in this process before
    workers fork from it (else every worker loads them again): one step of the first run
    of each scenario and controller."""
    seen = set()
    for task in tasks:
        if (task.scenario, task.controller) in seen:
            continue
        seen.add((task.scenario, task.controller))
        try:
            simulate(task, stop_after=1)
        except Exception:               # noqa: BLE001 -- the run itself will say what is wrong
            pass


def evaluate(task: RunTask) -> dict:
    """One run: the closed loop on the sampled truth and belief, scored. Never raises."""
    started = time.perf_counter()
    row = {"run": task.run, "sample": task.sample, "scenario": task.scenario, "controller": task.controller,
           "status": OK, "reason": ""}
    try:
        result, truth = simulate(task)
        if not np.all(np.isfinite(result.data)):
            row.update(status="nan", reason="the trace holds a non-finite value")
            return _finish(row, started)
        qualities = score(run_from_result(result, task.scenario), Scoring.from_params(truth))
        if len(qualities) < task.shift:
            row.update(status="no_shift", reason=f"{len(qualities)} shift(s) detected; shift {task.shift} scored")
            return _finish(row, started)
        quality = qualities[task.shift - 1]
        row.update(_shift_row(result, quality))
        if not quality.get("complete"):
            row.update(status="incomplete", reason=str(quality.get("status") or "the shift did not complete"))
        if task.keep_trace:
            try:
                _save_trace(task.keep_trace, task, result)
            except OSError as exc:      # the overlay lacks a run; the run itself stands
                row["reason"] = (row["reason"] + "; " if row["reason"] else "") + f"speed trace not written: {exc}"
    except ConfigError as exc:          # the sample is not a valid parameter set
        row.update(status="invalid", reason=str(exc))
    except Exception as exc:            # noqa: BLE001 -- a failed run is a row, the study goes on
        row.update(status="error", reason=f"{type(exc).__name__}: {exc}"[:500])
    return _finish(row, started)


def _finish(row: dict, started: float) -> dict:
    row["wall_s"] = time.perf_counter() - started
    return row


def died(task: RunTask, why: str) -> dict:
    return {"run": task.run, "sample": task.sample, "scenario": task.scenario, "controller": task.controller,
            "status": "worker_died", "reason": why, "wall_s": math.nan}


# --------------------------------------------------------------------------- execution

def local_pool(tasks: list[RunTask], workers: int):
    """Yield a row per task from a process pool of ``workers``, with at most
    IN_FLIGHT_PER_WORKER x ``workers`` runs handed out at a time, so the runs a dead worker
    may have held are known.

    When the pool breaks (a worker SIGKILLed, out of memory), the runs that had finished
    are kept, and the others run again in a new pool, one at a time if several were in
    flight, so a run that breaks the pool alone is the one charged (ATTEMPTS): the runs
    beside it are never recorded as having killed their worker."""
    queue = list(reversed(tasks))       # popped from the end
    alone: list[RunTask] = []           # suspects: each runs with nothing else in flight
    attempts = {t.run: 0 for t in tasks}
    context = multiprocessing.get_context("fork")      # the parent's compiled numba code is reused
    warm_up(tasks)
    while queue or alone:
        pool = ProcessPoolExecutor(max_workers=workers, mp_context=context, initializer=die_with_parent,
                                   initargs=(signal.SIGKILL, os.getpid()))
        in_flight: dict = {}
        broken = False
        try:
            while (queue or alone or in_flight) and not broken:
                while not broken and (alone and not in_flight or
                                      not alone and queue and len(in_flight) < IN_FLIGHT_PER_WORKER * workers):
                    source = alone if alone else queue
                    task = source.pop()
                    try:
                        in_flight[pool.submit(evaluate, task)] = task
                    except BrokenProcessPool:       # a worker died since the last wait
                        source.append(task)
                        broken = True
                if not in_flight:
                    break
                done, _ = wait(in_flight, return_when=FIRST_COMPLETED)
                for future in done:
                    error = future.exception()
                    if isinstance(error, BrokenProcessPool):
                        broken = True
                        continue
                    task = in_flight.pop(future)
                    # evaluate never raises: an error here is the pool's (e.g. a result it cannot pickle)
                    yield future.result() if error is None else \
                        {**died(task, f"{type(error).__name__}: {error}"[:300]), "status": "error"}
            finished = [f for f in in_flight if f.done() and f.exception() is None]
            for future in finished:                 # done before the pool noticed the death
                yield future.result()
                del in_flight[future]
            victims = list(in_flight.values())
            if len(victims) == 1:                   # it broke the pool alone: charged
                task = victims[0]
                attempts[task.run] += 1
                if attempts[task.run] >= ATTEMPTS:
                    yield died(task, f"its worker process died {ATTEMPTS} times, each time with no other "
                                     "run in flight (killed, or out of memory)")
                else:
                    alone.append(task)
            else:                                   # not known which: each again, alone
                alone.extend(reversed(victims))
        finally:
            end_pool(pool)


def end_pool(pool: ProcessPoolExecutor) -> None:
    """Shut ``pool`` down without waiting on its workers, and end them: when it is called every
    run they held is accounted for (yielded, or queued again). CPython's own shutdown sends
    each live worker a sentinel on the call queue and joins it, also in the exit handler
    even after shutdown(wait=False); a worker SIGKILLed then, holding the queue's lock, leaves
    the other blocked on that lock, never reading its sentinel, and the study's process
    never exits (3.11; 3.14 has ProcessPoolExecutor.terminate_workers for this)."""
    processes = list((getattr(pool, "_processes", None) or {}).values())     # shutdown forgets them
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.terminate()


def dask_cluster(tasks: list[RunTask], scheduler: str, fingerprint: str):
    """Yield a row per task from the Dask cluster at ``scheduler``. Dask reschedules the
    tasks of a worker that dies; a task that kills too many (KilledWorker) is a row. Any
    other failure (hm440 not importable on a worker, a lost scheduler) stops the study:
    its finished runs are kept and --resume continues."""
    from dask.distributed import Client, as_completed
    from distributed.scheduler import KilledWorker
    try:
        client = Client(scheduler, timeout="30s")
    except (OSError, TimeoutError, ValueError) as exc:
        raise ConfigError("--scheduler", "", f"cannot reach the Dask scheduler at {scheduler}: {exc}") from None
    with client:
        keys = [f"hm440-study-{fingerprint}-run{t.run}" for t in tasks]
        futures = client.map(evaluate, tasks, key=keys, pure=False)
        by_key = dict(zip(keys, tasks))
        for future in as_completed(futures):
            try:
                row = future.result()
            except KilledWorker as exc:
                row = died(by_key[future.key], f"KilledWorker: {exc}"[:300])
            except Exception as exc:    # noqa: BLE001 -- not the run's doing: stop, keep what finished
                raise StudyStopped(f"the Dask cluster failed a run ({type(exc).__name__}: {str(exc)[:200]}); "
                                   "the finished runs are kept: fix the cluster and --resume") from None
            yield row
            future.release()


class StudyStopped(RuntimeError):
    """The study could not go on (not a run's failure); what finished is on disk."""


def read_rows(path: str) -> list[dict]:
    """The finished runs of a runs.jsonl (a torn last line, from a kill, is ignored)."""
    rows = []
    if not os.path.isfile(path):
        return rows
    with open(path, encoding="utf-8") as handle:
        for line in handle:
            try:
                row = json.loads(line)
            except ValueError:
                continue
            if isinstance(row, dict) and isinstance(row.get("run"), int):
                rows.append(row)
    return rows


def _end_with_newline(path: str) -> None:
    """Cut a torn last line (a kill, a full disk) so the next row starts a line of its own."""
    if not os.path.isfile(path):
        return
    with open(path, "rb+") as handle:
        data = handle.read()
        if data and not data.endswith(b"\n"):
            handle.truncate(data.rfind(b"\n") + 1)


def read_stamp(path: str) -> dict:
    """A folder's stamp (what wrote it); {} for one torn or not a mapping."""
    try:
        with open(path, encoding="utf-8") as handle:
            theirs = json.load(handle)
    except ValueError:
        return {}
    return theirs if isinstance(theirs, dict) else {}


def execute(study: Study, out_dir: str, workers: int | None = None, scheduler: str | None = None,
            resume: bool = False, progress: bool = True) -> tuple[list[dict], dict]:
    """Run every run of ``study`` not yet in ``out_dir``; returns all rows (by run id) and
    the timing of this session (runs run, wall time, runs/s, workers)."""
    started = time.perf_counter()
    out_dir = os.path.abspath(out_dir)         # traces are written by workers anywhere
    os.makedirs(out_dir, exist_ok=True)
    stamp_path = os.path.join(out_dir, STUDY_FILE)
    runs_path = os.path.join(out_dir, RUNS_FILE)
    mine = {"fingerprint": study.fingerprint(), "study": study.canonical()}
    if os.path.isfile(stamp_path):
        theirs = read_stamp(stamp_path)
        if not resume:
            raise ConfigError(out_dir, "", "already holds a study: --resume to continue it, or another --out")
        if theirs.get("fingerprint") != mine["fingerprint"]:
            raise ConfigError(out_dir, STUDY_FILE, "holds another study (its file, runs or seed differ): "
                                                   "cannot resume it with this one")
    elif os.path.isfile(runs_path):
        raise ConfigError(out_dir, RUNS_FILE, f"has runs but no {STUDY_FILE}: not a study folder to resume")
    else:
        with open(stamp_path, "w", encoding="utf-8") as handle:
            json.dump(mine, handle, indent=2)
    samples = study.samples()
    tasks = tasks_of(study, samples, out_dir)
    finished = {row["run"]: row for row in read_rows(runs_path)}
    _end_with_newline(runs_path)
    todo = [t for t in tasks if t.run not in finished]
    values = {t.run: dict(t.truth) | {f"belief:{k}": v for k, v in t.belief} for t in tasks}
    bar = _progress(len(tasks), len(tasks) - len(todo), progress)
    workers = workers or os.cpu_count() or 1
    if todo:
        rows = dask_cluster(todo, scheduler, mine["fingerprint"]) if scheduler else local_pool(todo, workers)
        with open(runs_path, "a", encoding="utf-8") as out:
            for row in rows:
                row = {**row, **values[row["run"]]}
                out.write(json.dumps(json_ready(row), allow_nan=False) + "\n")
                out.flush()
                finished[row["run"]] = row
                bar.update(1)
    bar.close()
    wall = time.perf_counter() - started
    timing = {"runs_run": len(todo), "runs_resumed": len(tasks) - len(todo), "wall_s": wall,
              "runs_per_s": len(todo) / wall if wall > 0 else 0.0,
              "workers": "dask " + scheduler if scheduler else workers}
    return [finished[t.run] for t in tasks if t.run in finished], timing


class _progress:
    """runs done / total, runs/s and the time left, on stderr (tqdm)."""

    def __init__(self, total: int, done: int, enabled: bool):
        from tqdm import tqdm
        tqdm.monitor_interval = 0        # no monitor thread in a process that forks workers
        self.bar = tqdm(total=total, initial=done, unit="run", file=sys.stderr, disable=not enabled,
                        smoothing=0.1, dynamic_ncols=True)

    def update(self, n: int):
        self.bar.update(n)

    def close(self):
        self.bar.close()
