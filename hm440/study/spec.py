"""A study file: what to vary, how to sample it, what to run and score (docs/robustness.md).

A study names one or more scenarios and controllers, a number of runs, a random seed
and a distribution per parameter by its dotted name in the parameter file; every
sampled parameter set runs with every (scenario, controller) pair, so controllers are
compared on the same samples. A value goes to the plant's truth (default) or the
controller's belief (``target: belief``). All samples are drawn up front from the seed
(plain Monte Carlo, the seed's way, or a Latin hypercube), so the table is the same
whatever the worker count and order.
"""
from __future__ import annotations

import hashlib
import json
import math
import os
from dataclasses import dataclass, field, replace
from typing import Any, Mapping

import numpy as np
from scipy import stats
from scipy.stats import qmc

from hm440_metrics.quality import SHIFT_QUALITY_KEYS
from hm440_sim.config import DEFAULT_PARAMS, ConfigError, load_params, load_yaml, named_files, resolve_named
from hm440_sim.scenario import load_scenario, resolve
from hm440.torques import controller_entry

STUDY_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "studies")
SAMPLINGS = ("monte_carlo", "latin_hypercube")
TARGETS = ("truth", "belief")
# distribution -> (required keys, optional keys)
DISTRIBUTIONS = {
    "normal": ({"mean", "sd"}, set()),
    "truncated_normal": ({"mean", "sd"}, {"low", "high"}),
    "uniform": ({"low", "high"}, set()),
    "lognormal": ({"median", "sigma_log"}, set()),
}
# spearman: rank correlation (scipy.stats.spearmanr) of every run; sobol: also Sobol' first
# and total indices (scipy.stats.sobol_indices) from a Saltelli design: the study's runs
# are n base samples A, n more B, and for each parameter A with that column from B, so
# n (d + 2) samples in all
SENSITIVITIES = ("spearman", "sobol")
# a normal draws beyond +-8 sd with probability 1.2e-15: never, in practice (also a
# lognormal's log, and a truncated normal on a side it is not cut)
PRACTICAL_SD = 8.0
SOBOL_MIN_RUNS = 8
TEXT_KEYS = ("from_gear", "to_gear", "oncoming", "offgoing", "status")
# every number a run's table line holds: hm440 report's shift quality, plus the oncoming
# element's peak torque (Fig. 6.47)
METRIC_KEYS = tuple(k for k in SHIFT_QUALITY_KEYS if k not in TEXT_KEYS and k != "complete") + \
    ("oncoming_torque_overshoot_pct", "oncoming_torque_oscillations", "oncoming_torque_peak")
DEFAULT_METRICS = ("duration_s", "oncoming_torque_peak", "peak_jerk", "vdv")
# what the seed reports per metric (section 6.2) and how our statistic is read off the runs
SEED_STATISTICS = ("mean", "max", "min", "mode", "p5", "p95")
STUDY_KEYS = {"name", "description", "scenarios", "controllers", "runs", "seed", "sampling", "shift",
              "parameters", "metrics", "sensitivity", "overlay_runs", "seed_results"}
MAX_RUNS = 1_000_000


@dataclass(frozen=True)
class Parameter:
    """One sampled parameter: its dotted name, distribution and where its value goes.
    ``relative``: the sample is a factor on the file's nominal value."""

    name: str
    distribution: str
    args: Mapping[str, float]
    target: str = "truth"
    relative: bool = False
    nominal: float = float("nan")

    @property
    def column(self) -> str:
        """Its column in the run table (``belief:`` in front of a belief value)."""
        return self.name if self.target == "truth" else f"belief:{self.name}"

    def frozen(self):
        """The distribution as a scipy.stats frozen distribution (of the factor if relative)."""
        a = self.args
        if self.distribution == "normal":
            return stats.norm(a["mean"], a["sd"])
        if self.distribution == "truncated_normal":
            low, high = a.get("low", -math.inf), a.get("high", math.inf)
            return stats.truncnorm((low - a["mean"]) / a["sd"], (high - a["mean"]) / a["sd"],
                                   loc=a["mean"], scale=a["sd"])
        if self.distribution == "uniform":
            return stats.uniform(a["low"], a["high"] - a["low"])
        return stats.lognorm(a["sigma_log"], scale=a["median"])

    def value(self, draw: float) -> float:
        """The parameter's value for a draw of the distribution."""
        return float(draw * self.nominal) if self.relative else float(draw)

    def support(self) -> tuple[float, float]:
        """(lowest, highest) value the parameter takes in practice: a uniform's or a
        truncation's ends, else a normal's mean (a lognormal's log median) +- PRACTICAL_SD sd."""
        a = self.args
        if self.distribution == "uniform":
            low, high = a["low"], a["high"]
        elif self.distribution == "lognormal":
            low, high = (a["median"] * math.exp(k * PRACTICAL_SD * a["sigma_log"]) for k in (-1, 1))
        else:
            low, high = a["mean"] - PRACTICAL_SD * a["sd"], a["mean"] + PRACTICAL_SD * a["sd"]
            cut_low, cut_high = a.get("low", -math.inf), a.get("high", math.inf)
            low, high = max(cut_low, min(low, cut_high)), min(cut_high, max(high, cut_low))
        return tuple(sorted((self.value(low), self.value(high))))

    def probability_outside(self, low: float | None, high: float | None) -> float:
        """The probability that a value falls below ``low`` or above ``high`` (None: no bound)."""
        ends = [(-math.inf if low is None else low), (math.inf if high is None else high)]
        if self.relative:
            ends = sorted(e / self.nominal for e in ends)
        dist = self.frozen()
        return float(dist.cdf(ends[0]) + dist.sf(ends[1]))


@dataclass(frozen=True)
class Study:
    path: str
    name: str
    description: str
    scenarios: tuple[str, ...]
    controllers: tuple[str, ...]
    runs: int
    seed: int
    sampling: str
    shift: int                          # which commanded shift of a scenario is scored (1 = first)
    parameters: tuple[Parameter, ...]
    metrics: tuple[str, ...]
    sensitivity: str
    overlay_runs: int
    seed_results: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    params_file: str | None = None
    notes: tuple[str, ...] = ()         # what the user should know before it runs (range_notes)

    @property
    def sample_count(self) -> int:
        """Parameter sets run: ``runs``, or the Saltelli design's n (d + 2) for Sobol'."""
        return self.runs * (len(self.parameters) + 2) if self.sensitivity == "sobol" else self.runs

    def samples(self) -> np.ndarray:
        """(sample_count, parameters) values: row i is sample i, the same for any worker
        count. For Sobol': the blocks A, B, then A with column j from B for each j."""
        d = len(self.parameters)
        if d == 0:
            return np.zeros((self.sample_count, 0))
        rng = np.random.default_rng(self.seed)

        def unit(n):
            if self.sampling == "latin_hypercube":
                return qmc.LatinHypercube(d=d, seed=rng).random(n)
            return rng.random((n, d))
        u = unit(self.runs)
        if self.sensitivity == "sobol":
            b = unit(self.runs)
            blocks = [u, b]
            for j in range(d):
                ab = u.copy()
                ab[:, j] = b[:, j]
                blocks.append(ab)
            u = np.vstack(blocks)
        out = np.empty_like(u)
        for j, p in enumerate(self.parameters):
            out[:, j] = [p.value(x) for x in p.frozen().ppf(u[:, j])]
        return out

    def fingerprint(self) -> str:
        """What a resumed study must share with the one that wrote the folder."""
        text = json.dumps(self.canonical(), sort_keys=True)
        return hashlib.sha256(text.encode()).hexdigest()[:16]

    def canonical(self) -> dict:
        """What decides the runs: the study's settings and the contents (not the paths) of
        the parameter file and the scenario files it runs on."""
        return {"name": self.name, "scenarios": list(self.scenarios), "controllers": list(self.controllers),
                "runs": self.runs, "seed": self.seed, "sampling": self.sampling, "shift": self.shift,
                "sensitivity": self.sensitivity,
                "params_sha256": _sha256(self.params_file or DEFAULT_PARAMS),
                "scenarios_sha256": [_sha256(resolve(s)) for s in self.scenarios],
                "parameters": [{"name": p.name, "distribution": p.distribution, "args": dict(p.args),
                                "target": p.target, "relative": p.relative, "nominal": p.nominal}
                               for p in self.parameters]}


def _sha256(path: str) -> str:
    with open(path, "rb") as handle:
        return hashlib.sha256(handle.read()).hexdigest()


def study_names() -> list[str]:
    return named_files(STUDY_DIR)


def study_path(name_or_path: str) -> str:
    return resolve_named(name_or_path, STUDY_DIR, "study", "studies")


def _number(path, field_name, value, minimum=None, positive=False, integer=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise ConfigError(path, field_name, f"expected a finite number, got {value!r}")
    if integer and value != int(value):
        raise ConfigError(path, field_name, f"expected a whole number, got {value!r}")
    if positive and value <= 0:
        raise ConfigError(path, field_name, f"must be > 0, got {value!r}")
    if minimum is not None and value < minimum:
        raise ConfigError(path, field_name, f"must be >= {minimum}, got {value!r}")
    return int(value) if integer else float(value)


def _names(path, field_name, value) -> tuple[str, ...]:
    items = [value] if isinstance(value, str) else value
    if not isinstance(items, list) or not items or not all(isinstance(v, str) and v for v in items):
        raise ConfigError(path, field_name, f"expected a name or a non-empty list of names, got {value!r}")
    repeated = sorted({v for v in items if items.count(v) > 1})
    if repeated:
        raise ConfigError(path, field_name, f"{repeated[0]!r} is given twice")
    return tuple(items)


def _parameter(path, name, spec, params) -> Parameter:
    where = f"parameters.{name}"
    if not isinstance(spec, Mapping):
        raise ConfigError(path, where, f"expected a mapping with a distribution, got {spec!r}")
    kind = spec.get("distribution")
    if not isinstance(kind, str) or kind not in DISTRIBUTIONS:
        raise ConfigError(path, f"{where}.distribution", f"{kind!r} is not one of {', '.join(DISTRIBUTIONS)}")
    required, optional = DISTRIBUTIONS[kind]
    extra = set(map(str, spec)) - required - optional - {"distribution", "target", "relative", "source"}
    if extra:
        raise ConfigError(path, f"{where}.{sorted(extra)[0]}", f"unknown key for a {kind} distribution "
                                                               f"(it takes {', '.join(sorted(required | optional))})")
    missing = required - set(spec)
    if missing:
        raise ConfigError(path, where, f"a {kind} distribution needs {', '.join(sorted(missing))}")
    args = {k: _number(path, f"{where}.{k}", spec[k]) for k in required | (optional & set(spec))}
    for key in ("sd", "sigma_log", "median"):
        if key in args and args[key] <= 0:
            raise ConfigError(path, f"{where}.{key}", f"must be > 0, got {args[key]!r}")
    if "low" in args and "high" in args and not args["low"] < args["high"]:
        raise ConfigError(path, f"{where}.high", f"must be above low ({args['low']!r}), got {args['high']!r}")
    if kind == "truncated_normal" and not ({"low", "high"} & set(args)):
        raise ConfigError(path, where, "a truncated_normal distribution needs low, high or both")
    target = spec.get("target", "truth")
    if target not in TARGETS:
        raise ConfigError(path, f"{where}.target", f"{target!r} is not one of {', '.join(TARGETS)}")
    relative = spec.get("relative", False)
    if not isinstance(relative, bool):
        raise ConfigError(path, f"{where}.relative", f"expected true or false, got {relative!r}")
    nominal = nominal_number(path, where, name, params)
    if relative and nominal == 0:
        raise ConfigError(path, f"{where}.relative", f"{name} is 0 in {params.path}: a factor on it is always 0")
    return Parameter(name, kind, args, target, relative, nominal)


def nominal_number(path: str, where: str, name: str, params) -> float:
    """The parameter file's value of ``name``, a number, or a ConfigError naming ``path`` and ``where``."""
    try:
        nominal = params.value(name)
    except ConfigError:
        raise ConfigError(path, where, f"no parameter {name!r} in {params.path}") from None
    if isinstance(nominal, bool) or not isinstance(nominal, (int, float)):
        raise ConfigError(path, where, f"{name} is not a number in {params.path} ({nominal!r})")
    return float(nominal)


def range_notes(path: str, parameters: tuple[Parameter, ...], params, samples: int) -> tuple[str, ...]:
    """A line for each parameter whose distribution can draw outside the parameter's range
    (hm440.yaml's ``range``), with the probability: the runs drawn outside are recorded
    invalid (the plant is never given them). A distribution that draws only outside is a
    ConfigError: not one run would be valid."""
    notes = []
    for p in parameters:
        rng = params.range_of(p.name)            # a sampled parameter is a number (_parameter): it has one
        (low, high), where = rng.bounds[0], f"parameters.{p.name}"
        lowest, highest = p.support()
        if (low is not None and highest < low) or (high is not None and lowest > high):
            raise ConfigError(path, where, f"the {p.distribution} distribution draws {p.name} only outside its "
                                           f"range {rng.text()}: no run would be valid")
        if (low is not None and lowest < low) or (high is not None and highest > high):
            chance = p.probability_outside(low, high)
            notes.append(f"{path}: {where}: a {p.distribution} distribution can draw {p.name} outside its range "
                         f"{rng.text()} (probability {chance:.2g} a sample, about {chance * samples:.2g} of the "
                         f"{samples}): such runs are recorded invalid")
    return tuple(notes)


def load_study(name_or_path: str, params_file: str | None = None, runs: int | None = None) -> Study:
    """Read and check a study file (a path or a packaged name); ``runs`` overrides its count.
    Errors are ConfigError naming the file and the field."""
    path = study_path(name_or_path)
    raw = load_yaml(path)
    if not isinstance(raw, Mapping):
        raise ConfigError(path, "", "expected a mapping (name, scenarios, controllers, runs, parameters, ...)")
    unknown = set(map(str, raw)) - STUDY_KEYS
    if unknown:
        raise ConfigError(path, sorted(unknown)[0], f"unknown key (a study has {', '.join(sorted(STUDY_KEYS))})")
    for key in ("scenarios", "controllers", "runs", "parameters"):
        if key not in raw:
            raise ConfigError(path, key, "missing")
    scenarios = _names(path, "scenarios", raw["scenarios"])
    loaded = []
    for i, scenario in enumerate(scenarios):
        try:
            loaded.append(load_scenario(scenario))
        except ConfigError as exc:
            raise ConfigError(path, f"scenarios[{i}]", str(exc)) from None
    controllers = _names(path, "controllers", raw["controllers"])
    for i, controller in enumerate(controllers):       # pid, smc, smc@kalman (hm440.torques.controller_entry)
        controller_entry(controller, path, f"controllers[{i}]")
    runs_field = ("--runs", "") if runs is not None else (path, "runs")
    count = _number(*runs_field, raw["runs"] if runs is None else runs, positive=True, integer=True)
    if count > MAX_RUNS:
        raise ConfigError(*runs_field, f"at most {MAX_RUNS}, got {count}")
    seed = _number(path, "seed", raw.get("seed", 0), minimum=0, integer=True)
    sampling = raw.get("sampling", "monte_carlo")
    if sampling not in SAMPLINGS:
        raise ConfigError(path, "sampling", f"{sampling!r} is not one of {', '.join(SAMPLINGS)}")
    shift = _number(path, "shift", raw.get("shift", 1), positive=True, integer=True)
    for i, scenario in enumerate(loaded):
        if not scenario.tcu.schedule and shift > len(scenario.shifts):
            raise ConfigError(path, "shift", f"scenario {scenarios[i]} commands {len(scenario.shifts)} shift(s), "
                                             f"so shift {shift} is never scored")
    specs = raw["parameters"]
    if not isinstance(specs, Mapping):
        raise ConfigError(path, "parameters", "expected a mapping of dotted parameter names to distributions")
    params = load_params(params_file)
    parameters = tuple(_parameter(path, str(name), spec, params) for name, spec in specs.items())
    metrics = _names(path, "metrics", raw.get("metrics", list(DEFAULT_METRICS)))
    for i, metric in enumerate(metrics):
        if metric not in METRIC_KEYS:
            raise ConfigError(path, f"metrics[{i}]", f"{metric!r} is not a shift-quality metric "
                                                     f"({', '.join(METRIC_KEYS)})")
    sensitivity = raw.get("sensitivity", "spearman")
    if sensitivity not in SENSITIVITIES:
        raise ConfigError(path, "sensitivity", f"{sensitivity!r} is not one of {', '.join(SENSITIVITIES)}")
    if sensitivity == "sobol" and (count < SOBOL_MIN_RUNS or not parameters):
        raise ConfigError(*runs_field if count < SOBOL_MIN_RUNS else (path, "parameters"),
                          f"Sobol' indices need at least {SOBOL_MIN_RUNS} base runs and a sampled parameter")
    if sensitivity == "sobol" and count * (len(parameters) + 2) > MAX_RUNS:
        raise ConfigError(*runs_field, f"the Sobol' design would run {count * (len(parameters) + 2)} samples; "
                                       f"at most {MAX_RUNS}")
    overlay = _number(path, "overlay_runs", raw.get("overlay_runs", 50), minimum=0, integer=True)
    seed_results = raw.get("seed_results", {}) or {}
    if not isinstance(seed_results, Mapping):
        raise ConfigError(path, "seed_results", "expected a mapping of metric -> {statistic: value, source}")
    for metric, reported in seed_results.items():
        if metric not in METRIC_KEYS:
            raise ConfigError(path, f"seed_results.{metric}", "not a shift-quality metric")
        if not isinstance(reported, Mapping) or not set(reported) - {"source"} <= set(SEED_STATISTICS):
            raise ConfigError(path, f"seed_results.{metric}",
                              f"expected statistics among {', '.join(SEED_STATISTICS)} and a source")
        for key, value in reported.items():
            if key != "source":
                _number(path, f"seed_results.{metric}.{key}", value)
    study = Study(path, str(raw.get("name", os.path.basename(path)[:-5])), str(raw.get("description", "")),
                  scenarios, controllers, count, seed, sampling, shift, parameters, metrics, sensitivity, overlay,
                  seed_results, params_file)
    return replace(study, notes=range_notes(path, parameters, params, study.sample_count))
