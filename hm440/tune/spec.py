"""A tune file: which controller's gains to tune, on which shifts and samples, for which
objective (docs/tuning.md).

```yaml
name: pid-1-2
controller: pid
scenarios: shift-12                  # the shifts: each scenario's ``shift``-th commanded shift is scored
shift: 1
gains:                               # belief parameters by dotted name, each with its bounds
  tcu.pid.1-2.integral_authority: {low: 1, high: 300, log: true}
samples: {study: seed-6.2, runs: 64, seed: 1, nominal: true}   # the study's truth distributions
objective:
  terms: [{metric: map, statistic: mean, weight: 1}, {metric: peak_jerk, statistic: p95, weight: 0.002}]
  incomplete_penalty: 1.0            # added per shift that does not complete (or fails)
trials: 200
seed: 7
holdout: {runs: 1000, seed: 620}     # scored after the tune, on samples it never saw
```
"""
from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, replace
from typing import Any, Mapping

from hm440_sim.config import DEFAULT_PARAMS, ConfigError, load_params, load_yaml, named_files, resolve_named
from hm440_tcu.controllers import controller_names
from hm440.study.spec import METRIC_KEYS, Study, _names, _number, _sha256, load_study, nominal_number, range_notes

TUNE_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "tunes")
TUNE_KEYS = {"name", "description", "controller", "scenarios", "shift", "gains", "samples", "objective", "trials",
             "seed", "holdout", "seed_results"}
SAMPLE_KEYS = {"study", "runs", "seed", "nominal"}
OBJECTIVE_KEYS = {"terms", "incomplete_penalty"}
TERM_KEYS = {"metric", "statistic", "weight"}
STATISTICS = ("mean", "median", "p5", "p95", "max", "min", "sd")
GAIN_KEYS = {"low", "high", "log"}
MAX_TRIALS = 100_000


@dataclass(frozen=True)
class Gain:
    name: str                  # a belief parameter's dotted name
    low: float
    high: float
    log: bool
    nominal: float             # the hand-set value in the parameter file


@dataclass(frozen=True)
class Term:
    metric: str
    statistic: str
    weight: float


@dataclass(frozen=True)
class Tune:
    path: str
    name: str
    description: str
    controller: str
    scenarios: tuple[str, ...]
    shift: int
    gains: tuple[Gain, ...]
    samples: Study             # the sample study: its truth distributions, runs and seed
    nominal_sample: bool       # the nominal plant is one of the samples (sample 0)
    terms: tuple[Term, ...]
    incomplete_penalty: float
    trials: int
    seed: int
    holdout: Study             # the same distributions, another seed
    seed_results: Mapping[str, Mapping[str, Any]]
    params_file: str | None = None

    def fingerprint(self) -> str:
        """What a resumed tune must share with the one that wrote the folder."""
        text = json.dumps({"name": self.name, "controller": self.controller, "scenarios": list(self.scenarios),
                           "shift": self.shift, "gains": [g.__dict__ for g in self.gains],
                           "samples": self.samples.canonical(), "nominal": self.nominal_sample,
                           "terms": [t.__dict__ for t in self.terms], "penalty": self.incomplete_penalty,
                           "seed": self.seed, "params_sha256": _sha256(self.params_file or DEFAULT_PARAMS)},
                          sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def tune_names() -> list[str]:
    return named_files(TUNE_DIR)


def tune_path(name_or_path: str) -> str:
    return resolve_named(name_or_path, TUNE_DIR, "tune", "tunes")


def _mapping(path, where, value, keys: set, required: tuple = ()) -> Mapping:
    if not isinstance(value, Mapping):
        raise ConfigError(path, where, f"expected a mapping ({', '.join(sorted(keys))}), got {value!r}")
    unknown = set(map(str, value)) - keys
    if unknown:
        raise ConfigError(path, f"{where}.{sorted(unknown)[0]}" if where else sorted(unknown)[0],
                          f"unknown key (expected {', '.join(sorted(keys))})")
    for key in required:
        if key not in value:
            raise ConfigError(path, f"{where}.{key}" if where else key, "missing")
    return value


def _gain(path, name, spec, params) -> Gain:
    where = f"gains.{name}"
    spec = _mapping(path, where, spec, GAIN_KEYS, ("low", "high"))
    low, high = _number(path, f"{where}.low", spec["low"]), _number(path, f"{where}.high", spec["high"])
    if not low < high:
        raise ConfigError(path, f"{where}.high", f"the bounds are empty: high must be above low ({low!r}), got {high!r}")
    log = spec.get("log", False)
    if not isinstance(log, bool):
        raise ConfigError(path, f"{where}.log", f"expected true or false, got {log!r}")
    if log and low <= 0:
        raise ConfigError(path, f"{where}.low", f"must be > 0 on a log scale, got {low!r}")
    nominal = nominal_number(path, where, name, params)
    if not name.startswith("tcu."):
        raise ConfigError(path, where, f"{name} is not the controller's (a belief gain lives under tcu.)")
    rng = params.range_of(name)
    low_ok, high_ok = rng.bounds[0] if rng is not None else (None, None)
    for bound, value in (("low", low), ("high", high)):
        if (low_ok is not None and value < low_ok) or (high_ok is not None and value > high_ok):
            raise ConfigError(path, f"{where}.{bound}", f"{value!r} is outside {name}'s range {rng.text()}")
    return Gain(name, low, high, log, nominal)


def _term(path, i, spec) -> Term:
    where = f"objective.terms[{i}]"
    spec = _mapping(path, where, spec, TERM_KEYS, ("metric", "statistic"))
    metric, statistic = spec["metric"], spec["statistic"]
    if metric not in METRIC_KEYS:
        raise ConfigError(path, f"{where}.metric", f"{metric!r} is not a shift-quality metric ({', '.join(METRIC_KEYS)})")
    if statistic not in STATISTICS:
        raise ConfigError(path, f"{where}.statistic", f"{statistic!r} is not one of {', '.join(STATISTICS)}")
    weight = _number(path, f"{where}.weight", spec.get("weight", 1.0), minimum=0.0)
    return Term(metric, statistic, weight)


def load_tune(name_or_path: str, params_file: str | None = None, trials: int | None = None,
              runs: int | None = None) -> Tune:
    """Read and check a tune file (a path or a packaged name); ``trials`` and ``runs`` (the
    samples per trial) override the file's. Errors are ConfigError naming the file and field."""
    path = tune_path(name_or_path)
    raw = _mapping(path, "", load_yaml(path), TUNE_KEYS, ("controller", "scenarios", "gains", "samples",
                                                          "objective", "trials"))
    controller = raw["controller"]
    if controller not in controller_names():
        raise ConfigError(path, "controller", f"{controller!r} is not a registered controller "
                                              f"({', '.join(controller_names())})")
    scenarios = _names(path, "scenarios", raw["scenarios"])
    shift = _number(path, "shift", raw.get("shift", 1), positive=True, integer=True)
    params = load_params(params_file)
    gains_raw = raw["gains"]
    if not isinstance(gains_raw, Mapping) or not gains_raw:
        raise ConfigError(path, "gains", "expected a non-empty mapping of belief parameters to bounds")
    gains = tuple(_gain(path, str(name), spec, params) for name, spec in gains_raw.items())
    samples_raw = _mapping(path, "samples", raw["samples"], SAMPLE_KEYS, ("study", "runs"))
    try:
        study = load_study(samples_raw["study"], params_file)
    except ConfigError as exc:
        raise ConfigError(path, "samples.study", str(exc)) from None
    believed = [p.name for p in study.parameters if p.target == "belief"]
    if believed:
        raise ConfigError(path, "samples.study", f"{study.name} samples {believed[0]} on the belief, which the tune sets")
    count = _number(*(("--runs", "") if runs is not None else (path, "samples.runs")),
                    samples_raw["runs"] if runs is None else runs, positive=True, integer=True)
    sample_seed = _number(path, "samples.seed", samples_raw.get("seed", study.seed), minimum=0, integer=True)
    nominal = samples_raw.get("nominal", True)
    if not isinstance(nominal, bool):
        raise ConfigError(path, "samples.nominal", f"expected true or false, got {nominal!r}")
    samples = replace(study, scenarios=scenarios, controllers=(controller,), runs=count, seed=sample_seed,
                      shift=shift, overlay_runs=0, sensitivity="spearman", params_file=params_file)
    samples = replace(samples, notes=range_notes(study.path, study.parameters, params, count))
    objective = _mapping(path, "objective", raw["objective"], OBJECTIVE_KEYS, ("terms",))
    terms_raw = objective["terms"]
    if not isinstance(terms_raw, list) or not terms_raw:
        raise ConfigError(path, "objective.terms", "expected a non-empty list of {metric, statistic, weight}")
    terms = tuple(_term(path, i, t) for i, t in enumerate(terms_raw))
    penalty = _number(path, "objective.incomplete_penalty", objective.get("incomplete_penalty", 1.0), minimum=0.0)
    trials_field = ("--trials", "") if trials is not None else (path, "trials")
    trial_count = _number(*trials_field, raw["trials"] if trials is None else trials, positive=True, integer=True)
    if trial_count > MAX_TRIALS:
        raise ConfigError(*trials_field, f"at most {MAX_TRIALS}, got {trial_count}")
    seed = _number(path, "seed", raw.get("seed", 0), minimum=0, integer=True)
    holdout_raw = _mapping(path, "holdout", raw.get("holdout", {}) or {}, {"runs", "seed"})
    holdout_seed = _number(path, "holdout.seed", holdout_raw.get("seed", sample_seed + 1), minimum=0, integer=True)
    if holdout_seed == sample_seed:
        raise ConfigError(path, "holdout.seed", f"the tuning samples' seed ({sample_seed}): held-out samples "
                                                "must be others")
    holdout = replace(samples, runs=_number(path, "holdout.runs", holdout_raw.get("runs", 1000), positive=True,
                                            integer=True), seed=holdout_seed)
    # the sample study's reported numbers are the seed's for its own scenarios only
    seed_results = raw.get("seed_results", study.seed_results if scenarios == study.scenarios else {}) or {}
    return Tune(path, str(raw.get("name", os.path.basename(path)[:-5])), str(raw.get("description", "")), controller,
                scenarios, shift, gains, samples, nominal, terms, penalty, trial_count, seed, holdout, seed_results,
                params_file)


def statistics_by_scenario(tune: Tune, rows: list[dict]) -> dict:
    """Per scenario: runs, completed, the failures by status, and each objective metric's
    statistics (hm440.study.results.statistics) over the completed runs' finite values."""
    import numpy as np

    from hm440.study.results import statistics
    out = {}
    for scenario in tune.scenarios:
        mine = [r for r in rows if r["scenario"] == scenario]
        ok = [r for r in mine if r["status"] == "ok"]
        metrics = {}
        for metric in dict.fromkeys(t.metric for t in tune.terms):
            x = np.array([r[metric] for r in ok if isinstance(r.get(metric), float) and math.isfinite(r[metric])])
            metrics[metric] = statistics(x)
        out[scenario] = {"runs": len(mine), "ok": len(ok), "metrics": metrics,
                         "failed": {s: sum(1 for r in mine if r["status"] == s)
                                    for s in sorted({r["status"] for r in mine}) if s != "ok"}}
    return out


def objective_value(tune: Tune, rows: list[dict]) -> tuple[float, dict]:
    """The tune's objective over one trial's rows (every sample x scenario): per scenario
    the weighted statistics of its completed shifts, averaged over the scenarios, plus the
    penalty for every run that is not ``ok``. Returns (value, the parts)."""
    parts: dict[str, float] = {}
    value = 0.0
    failed = 0
    for scenario, stats in statistics_by_scenario(tune, rows).items():
        failed += stats["runs"] - stats["ok"]
        for term in tune.terms:
            stat = stats["metrics"][term.metric]
            key = "p50" if term.statistic == "median" else term.statistic
            number = stat.get(key, math.nan) if stat["n"] else math.nan
            parts[f"{scenario}.{term.statistic}_{term.metric}"] = number
            # no completed shift in a scenario: its terms are as bad as the penalty says
            value += term.weight * (number if math.isfinite(number) else 0.0) / len(tune.scenarios)
    parts["failed_runs"] = failed
    return value + tune.incomplete_penalty * failed, parts
