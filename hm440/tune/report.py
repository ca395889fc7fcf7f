"""What a tune writes: the best gains as a belief file, every trial, the held-out scoring
beside the hand-set gains and the seed, and the figures (docs/tuning.md)."""
from __future__ import annotations

import csv
import json
import math
import os

import numpy as np
import yaml

from hm440_sim.config import DEFAULT_PARAMS, load_params, load_yaml
from hm440_metrics.quality import json_ready
from hm440.figures import save_figure

from . import best_gains, evaluate_gains
from .spec import Tune, objective_value, statistics_by_scenario

BELIEF_FILE = "best_belief.yaml"


def write_belief(tune: Tune, gains: dict, value: float, trial: int, path: str) -> str:
    """The parameter file with the tuned gains, each leaf's source naming the tune: what
    ``--belief`` takes. The file is checked by loading it before it is kept."""
    source_file = tune.params_file or DEFAULT_PARAMS
    raw = load_yaml(source_file)
    provenance = (f"tuned: hm440 tune {os.path.basename(tune.path)} (seed {tune.seed}, trial {trial}, "
                  f"objective {value:.6g} on {tune.samples.runs} samples of {tune.samples.name}, seed "
                  f"{tune.samples.seed}{' + the nominal plant' if tune.nominal_sample else ''})")
    for name, number in gains.items():
        leaf = raw
        for part in name.split("."):
            leaf = leaf[part]
        leaf["value"] = float(number)
        leaf["source"] = f"{provenance}; hand-set {leaf.get('source', '')}".strip()[:600]
    header = (f"# hm440 belief tuned by `hm440 tune {tune.name}` from {source_file}\n"
              f"# tune file: {tune.path}\n# seed: {tune.seed}; best trial {trial}; objective {value:.6g}\n"
              f"# use: hm440 sim SCENARIO --belief {os.path.basename(path)}\n")
    tmp = path + ".part"
    with open(tmp, "w", encoding="utf-8") as handle:
        handle.write(header)
        yaml.safe_dump(raw, handle, sort_keys=False, allow_unicode=True, width=120)
    load_params(tmp)                    # a file that does not load is never written
    os.replace(tmp, path)
    return path


def write_trials(study, tune: Tune, path: str) -> None:
    """One line per trial: its number, state, objective, gains and the objective's parts."""
    trials = study.get_trials(deepcopy=False)
    attrs = sorted({k for t in trials for k in t.user_attrs})
    with open(path, "w", newline="", encoding="utf-8") as handle:
        out = csv.writer(handle)
        out.writerow(["trial", "state", "objective", *(g.name for g in tune.gains), *attrs])
        for t in trials:
            out.writerow([t.number, t.state.name, "" if t.value is None else repr(t.value),
                          *(repr(t.params.get(g.name, "")) for g in tune.gains),
                          *("" if t.user_attrs.get(k) is None else t.user_attrs[k] for k in attrs)])


def holdout(tune: Tune, gains: dict, workers: int, scheduler: str | None = None) -> dict:
    """The hand-set and the tuned gains on the held-out samples: objective, statistics, rows."""
    out = {}
    for label, chosen in (("hand-set", {}), ("tuned", gains)):
        rows = evaluate_gains(tune, tune.holdout, chosen, workers, scheduler)
        value, parts = objective_value(tune, rows)
        out[label] = {"objective": value, "parts": parts, "scenarios": statistics_by_scenario(tune, rows),
                      "rows": rows}
    return out


def _f(x, digits=4) -> str:
    return "–" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}g}"


def holdout_table(tune: Tune, scored: dict) -> str:
    """Markdown: per scenario, completion and each objective statistic, hand-set against
    tuned (and the seed's where it reports the metric), then the objective."""
    lines = [f"Held-out: {tune.holdout.runs} samples of {tune.holdout.name} (seed {tune.holdout.seed})"
             f"{' + the nominal plant' if tune.nominal_sample else ''}, never seen by the tune.", "",
             "| scenario | metric | hand-set | tuned | seed |", "|---|---|---|---|---|"]
    for scenario in tune.scenarios:
        a, b = scored["hand-set"]["scenarios"][scenario], scored["tuned"]["scenarios"][scenario]
        lines.append(f"| {scenario} | completed | {a['ok']}/{a['runs']} | {b['ok']}/{b['runs']} | |")
        for metric, sa in a["metrics"].items():
            sb = b["metrics"][metric]
            seed = tune.seed_results.get(metric, {})
            seed_text = ", ".join(f"{k} {v}" for k, v in seed.items() if k != "source")
            for stat in ("mean", "p5", "p95", "max"):
                lines.append(f"| {scenario} | {metric} {stat} | {_f(sa.get(stat))} | {_f(sb.get(stat))} | "
                             f"{seed_text if stat == 'mean' else ''} |")
    lines.append(f"| all | **objective** | {_f(scored['hand-set']['objective'], 6)} | "
                 f"{_f(scored['tuned']['objective'], 6)} | |")
    return "\n".join(lines) + "\n"


def figures(study, tune: Tune, hand_set: dict, scored: dict | None, out_dir: str) -> list[str]:
    """history.png (every trial's objective and the best so far), importances.png (optuna's
    PED-ANOVA importance of each gain), metrics_<scenario>.png (each objective metric's
    distribution over the held-out samples, hand-set against tuned)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.trial import TrialState
    folder = os.path.join(out_dir, "figures")
    os.makedirs(folder, exist_ok=True)
    written = []
    trials = study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,))
    values = np.array([t.value for t in trials], dtype=float)
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.plot([t.number for t in trials], values, ".", color="0.5", label="trial")
    ax.plot([t.number for t in trials], np.minimum.accumulate(values), "-", color="C3", label="best so far")
    ax.axhline(hand_set["objective"], color="C0", ls="--", lw=1, label="hand-set gains")
    ax.set_yscale("log" if np.all(values > 0) and values.max() > 20 * values.min() else "linear")
    ax.set(xlabel="trial", ylabel="objective", title=f"hm440 tune {tune.name}: optimisation history")
    ax.legend()
    fig.tight_layout()
    written.append(_save(fig, folder, "history.png"))
    if len(trials) >= 2 and len(tune.gains) >= 1:
        import optuna
        try:
            importance = optuna.importance.get_param_importances(
                study, evaluator=optuna.importance.PedAnovaImportanceEvaluator())
        except (ValueError, RuntimeError):       # too few distinct trials
            importance = {}
        if importance:
            fig, ax = plt.subplots(figsize=(8, 0.5 + 0.45 * len(importance)))
            names = list(importance)[::-1]
            ax.barh(names, [importance[n] for n in names], color="C0")
            ax.set(xlabel="importance (PED-ANOVA: how much the best trials narrow each gain)",
                   title=f"hm440 tune {tune.name}: what the objective depends on")
            fig.tight_layout()
            written.append(_save(fig, folder, "importances.png"))
    if scored:
        metrics = list(dict.fromkeys(t.metric for t in tune.terms))
        for scenario in tune.scenarios:
            fig, axes = plt.subplots(1, len(metrics), figsize=(4 * len(metrics), 3.6), squeeze=False)
            for ax, metric in zip(axes[0], metrics):
                series = {label: np.array([r[metric] for r in scored[label]["rows"] if r["scenario"] == scenario
                                           and r["status"] == "ok" and isinstance(r.get(metric), float)
                                           and math.isfinite(r[metric])]) for label in ("hand-set", "tuned")}
                both = np.concatenate(list(series.values()))
                if not both.size:
                    continue
                # the bulk, not the few outliers: the bins span to the 99th percentile of both
                edges = np.linspace(both.min(), max(np.percentile(both, 99), both.min() + 1e-12), 41)
                for (label, x), color in zip(series.items(), ("C0", "C3")):
                    beyond = int(np.sum(x > edges[-1]))
                    if x.size:
                        ax.hist(x[x <= edges[-1]], bins=edges, alpha=0.55, color=color,
                                label=f"{label} ({x.size} ok{f', {beyond} beyond the axis' if beyond else ''})")
                ax.set(xlabel=metric, ylabel="runs")
                ax.legend(fontsize=8)
            fig.suptitle(f"{scenario}: held-out samples, hand-set against tuned gains")
            fig.tight_layout()
            written.append(_save(fig, folder, f"metrics_{scenario}.png"))
    return written


def _save(fig, folder: str, name: str) -> str:
    return save_figure(fig, folder, name, dpi=90)


def write_outputs(tune: Tune, result: dict, out_dir: str, workers: int, scheduler: str | None, held_out: bool,
                  plots: bool) -> dict:
    """best_belief.yaml, trials.csv, summary.json, holdout.md and the figures; returns the summary."""
    study = result["study"]
    best = study.best_trial
    gains = best_gains(study)
    belief = write_belief(tune, gains, best.value, best.number, os.path.join(out_dir, BELIEF_FILE))
    write_trials(study, tune, os.path.join(out_dir, "trials.csv"))
    hand = result["hand_set"]
    summary = {"tune": tune.name, "file": tune.path, "seed": tune.seed, "trials": tune.trials,
               "best": {"trial": best.number, "objective": best.value, "gains": gains,
                        "parts": dict(best.user_attrs)},
               "hand_set": hand,
               "belief_file": belief, "timing": result["timing"]}
    scored = None
    if held_out:
        scored = holdout(tune, gains, workers, scheduler)
        with open(os.path.join(out_dir, "holdout.md"), "w", encoding="utf-8") as handle:
            handle.write(holdout_table(tune, scored))
        summary["holdout"] = {label: {k: v for k, v in s.items() if k != "rows"} for label, s in scored.items()}
    if plots:
        summary["figures"] = figures(study, tune, hand, scored, out_dir)
    with open(os.path.join(out_dir, "summary.json"), "w", encoding="utf-8") as handle:
        json.dump(json_ready(summary), handle, indent=2, allow_nan=False)
    return summary
