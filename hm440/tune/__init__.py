"""``hm440 tune``: a controller's gains tuned by optimisation on shift quality (docs/tuning.md).

spec: the tune file and its objective; this module: the trials (Optuna's TPE sampler,
ask and tell, every trial's samples run by the study runner: the fused loop on the local
pool or Dask), resumable from the journal in the output folder; report: the best gains
as a belief file, the held-out scoring and the figures.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
import sys
import time

from hm440_sim.config import ConfigError
from hm440.study.runner import RunTask, dask_cluster, local_pool, read_stamp

from .spec import Tune, load_tune, objective_value, statistics_by_scenario, tune_names

__all__ = ["Tune", "load_tune", "run_tune", "tune_names", "evaluate_gains"]

JOURNAL = "optuna.journal"
STAMP = "tune.json"
HAND_SET = "hand_set.json"


def sample_tasks(tune: Tune, study, gains: dict) -> list[RunTask]:
    """Every run of one evaluation: the nominal plant (when the tune asks for it) and each
    of ``study``'s samples on the truth, on every scenario, the controller's belief set to
    ``gains`` ({dotted name: value}; empty: the hand-set file)."""
    samples = study.samples()
    truths = [()] if tune.nominal_sample else []
    truths += [tuple((p.name, float(samples[i, j])) for j, p in enumerate(study.parameters))
               for i in range(study.sample_count)]
    belief = tuple(sorted(gains.items()))
    tasks = []
    for i, truth in enumerate(truths):
        for k, scenario in enumerate(tune.scenarios):
            tasks.append(RunTask(i * len(tune.scenarios) + k, i, scenario, tune.controller, truth, belief,
                                 tune.params_file, tune.shift, None))
    return tasks


def evaluate_gains(tune: Tune, study, gains: dict, workers: int, scheduler: str | None = None) -> list[dict]:
    """The rows (by run id) of ``gains`` on ``study``'s samples."""
    tasks = sample_tasks(tune, study, gains)
    key = hashlib.sha256(json.dumps([tune.fingerprint(), sorted(gains.items()), study.seed]).encode()).hexdigest()[:16]
    rows = dask_cluster(tasks, scheduler, key) if scheduler else local_pool(tasks, workers)
    return sorted(rows, key=lambda r: r["run"])


def _distributions(tune: Tune) -> dict:
    import optuna
    return {g.name: optuna.distributions.FloatDistribution(g.low, g.high, log=g.log) for g in tune.gains}


def _storage(out_dir: str):
    import optuna
    from optuna.storages.journal import JournalFileBackend, JournalStorage
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    return JournalStorage(JournalFileBackend(os.path.join(out_dir, JOURNAL)))


def _stamp(tune: Tune, out_dir: str, resume: bool) -> None:
    """Refuse a folder that holds another tune; start over unless resuming."""
    stamp_path, journal = os.path.join(out_dir, STAMP), os.path.join(out_dir, JOURNAL)
    mine = {"fingerprint": tune.fingerprint(), "tune": tune.name, "file": tune.path}
    if os.path.isfile(stamp_path):
        theirs = read_stamp(stamp_path)
        if resume and theirs.get("fingerprint") != mine["fingerprint"]:
            raise ConfigError(out_dir, STAMP, "holds another tune (its file, samples, objective or seed differ): "
                                              "cannot resume it with this one")
        if not resume:
            raise ConfigError(out_dir, "", "already holds a tune: --resume to continue it, or another --out")
    elif os.path.isfile(journal):
        raise ConfigError(out_dir, JOURNAL, f"has trials but no {STAMP}: not a tune folder to resume")
    with open(stamp_path, "w", encoding="utf-8") as handle:
        json.dump(mine, handle, indent=2)


class _Bar:
    """Trials done / total with the best objective so far, on stderr (tqdm)."""

    def __init__(self, total: int, done: int, enabled: bool):
        from tqdm import tqdm
        tqdm.monitor_interval = 0
        self.bar = tqdm(total=total, initial=done, unit="trial", file=sys.stderr, disable=not enabled,
                        dynamic_ncols=True)

    def update(self, best: float | None):
        if best is not None:
            self.bar.set_postfix_str(f"best {best:.5g}", refresh=False)
        self.bar.update(1)

    def close(self):
        self.bar.close()


def run_tune(tune: Tune, out_dir: str, workers: int | None = None, scheduler: str | None = None,
             resume: bool = False, progress: bool = True) -> dict:
    """Run (or finish) the tune's trials into ``out_dir``; returns the optuna study, the
    hand-set gains' score on the same samples and this session's timing. When the hand-set
    gains lie within the bounds they are trial 0, so the best is never worse than them."""
    import optuna
    from optuna.trial import TrialState
    started = time.perf_counter()
    out_dir = os.path.abspath(out_dir)
    os.makedirs(out_dir, exist_ok=True)
    _stamp(tune, out_dir, resume)
    storage = _storage(out_dir)
    sampler = optuna.samplers.TPESampler(seed=tune.seed, multivariate=True)
    study = optuna.create_study(study_name=tune.name, storage=storage, sampler=sampler, direction="minimize",
                                load_if_exists=True)
    for trial in study.get_trials(deepcopy=False, states=(TrialState.RUNNING,)):
        storage.set_trial_state_values(trial._trial_id, TrialState.FAIL)    # killed mid-trial: run again
    distributions = _distributions(tune)

    def complete():
        return study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    workers = workers or os.cpu_count() or 1
    hand_set = _hand_set(tune, out_dir, workers, scheduler)
    inside = all(g.low <= g.nominal <= g.high for g in tune.gains)
    if inside and not study.get_trials(deepcopy=False):
        study.enqueue_trial({g.name: g.nominal for g in tune.gains})     # the search starts from the hand-set gains
    done = len(complete())
    bar = _Bar(tune.trials, min(done, tune.trials), progress)
    ran = runs = 0
    try:
        while len(complete()) < tune.trials:
            trial = study.ask(distributions)
            gains = {name: float(trial.params[name]) for name in distributions}
            rows = evaluate_gains(tune, tune.samples, gains, workers, scheduler)
            runs += len(rows)
            value, parts = objective_value(tune, rows)
            for key, number in parts.items():
                trial.set_user_attr(key, number if math.isfinite(number) else None)
            study.tell(trial, value)
            ran += 1
            bar.update(study.best_value)
    finally:
        bar.close()
    wall = time.perf_counter() - started
    return {"study": study, "hand_set": hand_set, "timing": {"trials_run": ran, "trials_resumed": done, "wall_s": wall, "runs": runs,
                                       "runs_per_s": runs / wall if wall > 0 else 0.0,
                                       "workers": "dask " + scheduler if scheduler else workers}}


def _hand_set(tune: Tune, out_dir: str, workers: int, scheduler: str | None) -> dict:
    """The parameter file's own gains on the tuning samples (once per folder): what every
    trial is measured against."""
    path = os.path.join(out_dir, HAND_SET)
    if os.path.isfile(path):
        try:
            with open(path, encoding="utf-8") as handle:
                return json.load(handle)
        except ValueError:
            pass                                # torn by a kill: evaluate again
    value, parts = objective_value(tune, evaluate_gains(tune, tune.samples, {}, workers, scheduler))
    out = {"objective": value, "gains": {g.name: g.nominal for g in tune.gains},
           "parts": {k: (v if math.isfinite(v) else None) for k, v in parts.items()}}
    with open(path + ".part", "w", encoding="utf-8") as handle:
        json.dump(out, handle, indent=2)
    os.replace(path + ".part", path)
    return out


def best_gains(study) -> dict:
    """The best trial's gains; ties go to the earlier trial (optuna's rule)."""
    return {k: float(v) for k, v in study.best_trial.params.items()}
