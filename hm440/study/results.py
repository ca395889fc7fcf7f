"""A study's outputs: the run table, the summary, sensitivity, the seed's numbers beside
ours, the controllers side by side, and figures like the seed's Figs. 6.41-6.49."""
from __future__ import annotations

import csv
import json
import math
import os
from collections import Counter

import numpy as np

from hm440_metrics.quality import json_ready

from .runner import OK, TRACE_DIR, TRACE_SIGNALS
from .spec import METRIC_KEYS, Study

FIRST_COLUMNS = ("run", "sample", "scenario", "controller", "status", "reason")
TEXT_COLUMNS = ("from_gear", "to_gear", "oncoming", "offgoing")
PERCENTILES = (5, 50, 95)
METRIC_LABELS = {
    "duration_s": "shift duration (s)", "oncoming_torque_peak": "oncoming element peak torque (N m)",
    "peak_jerk": "peak jerk (m/s^3)", "vdv": "VDV (m/s^1.75)", "vdv_weighted": "VDV, W_d weighted (m/s^1.75)",
    "map": "MAP (m^2/s^4)", "output_torque_overshoot_pct": "output torque overshoot (%)",
    "oncoming_torque_overshoot_pct": "oncoming torque overshoot (%)",
}
MU_SLIP_MAX = 100.0             # rad/s: the slip range of Fig. 6.44
MU_CURVES_MAX = 300             # curves drawn in Fig. 6.44
PANELS_PER_ROW = 4
FIGURE_DPI = 110                # the study figures' resolution (dots per inch)


def slug(text: str) -> str:
    """A file-name part for a scenario or controller (a scenario may be a path)."""
    base = os.path.splitext(os.path.basename(text))[0] or text
    return "".join(c if c.isalnum() or c in "-_." else "_" for c in base)


def columns_of(study: Study) -> list[str]:
    """The table's columns (no wall time: the table is the same on any machine)."""
    return list(FIRST_COLUMNS) + [p.column for p in study.parameters] + list(TEXT_COLUMNS) + list(METRIC_KEYS)


def _cell(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(value) if math.isfinite(value) else ""
    return str(value)


def write_table(study: Study, rows: list[dict], path: str) -> None:
    """runs.csv: one line per run, by run id (the same whatever the worker count)."""
    columns = columns_of(study)
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.writer(handle)
        writer.writerow(columns)
        for row in sorted(rows, key=lambda r: r["run"]):
            writer.writerow([_cell(row.get(c)) for c in columns])


def groups(study: Study, rows: list[dict]) -> dict:
    """(scenario, controller) -> its rows."""
    out = {(s, c): [] for s in study.scenarios for c in study.controllers}
    for row in rows:
        out.setdefault((row["scenario"], row["controller"]), []).append(row)
    return out


def values(rows: list[dict], key: str) -> np.ndarray:
    """The finite values of ``key`` over the rows that completed (status ok)."""
    v = [row.get(key) for row in rows if row.get("status") == OK]
    return np.array([x for x in v if isinstance(x, (int, float)) and math.isfinite(x)], dtype=float)


def statistics(x: np.ndarray) -> dict:
    if x.size == 0:
        return {"n": 0}
    out = {"n": int(x.size), "mean": float(np.mean(x)), "sd": float(np.std(x, ddof=1)) if x.size > 1 else 0.0,
           "min": float(np.min(x)), "max": float(np.max(x)), "mode": mode(x)}
    out.update({f"p{q}": float(np.percentile(x, q)) for q in PERCENTILES})
    return out


def mode(x: np.ndarray) -> float:
    """The centre of the fullest histogram bin (numpy's 'auto' bins): "most likely around"."""
    counts, edges = np.histogram(x, bins="auto")
    i = int(np.argmax(counts))
    return float(0.5 * (edges[i] + edges[i + 1]))


def summary(study: Study, rows: list[dict]) -> dict:
    """Per (scenario, controller): every metric's statistics, the failed runs by status."""
    out = {"study": study.name, "runs": study.runs, "samples": study.sample_count, "seed": study.seed,
           "sampling": study.sampling, "sensitivity": study.sensitivity,
           "parameters": {p.column: {"distribution": p.distribution, **p.args, "relative": p.relative,
                                     "nominal": p.nominal} for p in study.parameters},
           "groups": []}
    for (scenario, controller), members in groups(study, rows).items():
        failed = Counter(r["status"] for r in members if r["status"] != OK)
        out["groups"].append({
            "scenario": scenario, "controller": controller, "runs": len(members),
            "ok": sum(1 for r in members if r["status"] == OK), "failed": dict(sorted(failed.items())),
            "metrics": {k: statistics(values(members, k)) for k in METRIC_KEYS},
        })
    return out


def sensitivity(study: Study, rows: list[dict]) -> list[dict]:
    """Spearman rank correlation of every sampled parameter with every metric, per group."""
    from scipy.stats import spearmanr
    out = []
    for (scenario, controller), members in groups(study, rows).items():
        ok = [r for r in members if r["status"] == OK]
        for p in study.parameters:
            x = np.array([r.get(p.column, math.nan) for r in ok], dtype=float)
            for metric in study.metrics:
                y = np.array([r.get(metric) if r.get(metric) is not None else math.nan for r in ok], dtype=float)
                keep = np.isfinite(x) & np.isfinite(y)
                if keep.sum() < 3 or np.ptp(x[keep]) == 0 or np.ptp(y[keep]) == 0:
                    rho, p_value = math.nan, math.nan
                else:
                    result = spearmanr(x[keep], y[keep])
                    rho, p_value = float(result.statistic), float(result.pvalue)
                out.append({"scenario": scenario, "controller": controller, "parameter": p.column,
                            "metric": metric, "spearman_rho": rho, "p_value": p_value, "n": int(keep.sum())})
    return out


SOBOL_MIN_COMPLETE = 8          # complete Saltelli rows below which no index is given
SOBOL_BOOTSTRAP = 999           # resamples for the indices' 95 % percentile intervals


def saltelli_indices(f_a: np.ndarray, f_b: np.ndarray, f_ab: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First-order (Saltelli et al. 2010, Table 2 b) and total (Jansen, Table 2 f) Sobol'
    indices from the runs at A, B (n,) and each AB page (d, n): scipy.stats.sobol_indices'
    default estimator, which itself refuses an n that is not a power of 2 (the balance of
    its Sobol' points; our blocks are random, and failed runs leave any n)."""
    mean = np.mean([f_a, f_b])
    f_a, f_b, f_ab = f_a - mean, f_b - mean, f_ab - mean
    var = np.var([f_a, f_b])
    if var == 0:
        return np.zeros(len(f_ab)), np.zeros(len(f_ab))
    return np.mean(f_b * (f_ab - f_a), axis=-1) / var, 0.5 * np.mean((f_a - f_ab) ** 2, axis=-1) / var


def sobol(study: Study, rows: list[dict]) -> list[dict]:
    """Sobol' first-order and total indices of every sampled parameter for every metric,
    per group, from the Saltelli design's blocks (Study.samples), with 95 % bootstrap
    intervals over the base positions (seeded by the study). A base position j counts only
    if its A, B and every AB run completed with a finite value; with fewer than
    SOBOL_MIN_COMPLETE, nan."""
    if study.sensitivity != "sobol":
        return []
    n, d = study.runs, len(study.parameters)
    nan = np.full(d, np.nan)
    out = []
    for (scenario, controller), members in groups(study, rows).items():
        by_sample = {r["sample"]: r for r in members}
        for metric in study.metrics:
            f = np.full((d + 2, n), np.nan)
            for s, r in by_sample.items():
                v = r.get(metric)
                if r.get("status") == OK and isinstance(v, (int, float)) and math.isfinite(v):
                    f[s // n, s % n] = v
            keep = np.all(np.isfinite(f), axis=0)
            first = total = low_first = high_first = low_total = high_total = nan
            if keep.sum() >= SOBOL_MIN_COMPLETE:
                f = f[:, keep]
                first, total = saltelli_indices(f[0], f[1], f[2:])
                rng = np.random.default_rng(study.seed)
                boot = [saltelli_indices(f[0, i], f[1, i], f[2:, i])
                        for i in rng.integers(0, f.shape[1], (SOBOL_BOOTSTRAP, f.shape[1]))]
                firsts, totals = np.array([b[0] for b in boot]), np.array([b[1] for b in boot])
                low_first, high_first = np.percentile(firsts, [2.5, 97.5], axis=0)
                low_total, high_total = np.percentile(totals, [2.5, 97.5], axis=0)
            for j, p in enumerate(study.parameters):
                out.append({"scenario": scenario, "controller": controller, "parameter": p.column, "metric": metric,
                            "first_order": float(first[j]), "first_order_low": float(low_first[j]),
                            "first_order_high": float(high_first[j]), "total_order": float(total[j]),
                            "total_order_low": float(low_total[j]), "total_order_high": float(high_total[j]),
                            "n": int(keep.sum())})
    return out


def _fmt(value, digits: int = 4) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "n/a"
    return f"{value:.{digits}g}"


def seed_table(study: Study, summ: dict) -> str:
    """Markdown: the seed's reported statistics beside ours (first scenario, each controller)."""
    if not study.seed_results:
        return ""
    lines = ["| metric | statistic | seed | " + " | ".join(f"ours ({g['controller']})" for g in summ["groups"]) +
             " | seed's source |", "|---|---|---|" + "---|" * len(summ["groups"]) + "---|"]
    for metric, reported in study.seed_results.items():
        for stat, seed_value in reported.items():
            if stat == "source":
                continue
            ours = [g["metrics"].get(metric, {}).get(stat) for g in summ["groups"]]
            lines.append(f"| {metric} | {stat} | {_fmt(seed_value)} | " + " | ".join(_fmt(v) for v in ours) +
                         f" | {reported.get('source', '')} |")
    return "\n".join(lines) + "\n"


def comparison_table(study: Study, summ: dict) -> str:
    """Markdown: each metric's mean, sd, p5-p95 per controller, and the failures."""
    head = "| scenario | controller | runs ok | failed | " + " | ".join(study.metrics) + " |"
    lines = [head, "|" + "---|" * (4 + len(study.metrics))]
    for g in summ["groups"]:
        cells = []
        for metric in study.metrics:
            s = g["metrics"].get(metric, {})
            cells.append("n/a" if not s.get("n") else
                         f"{_fmt(s['mean'])} ± {_fmt(s['sd'], 2)} [{_fmt(s['p5'], 3)}, {_fmt(s['p95'], 3)}]")
        failed = ", ".join(f"{k} {v}" for k, v in g["failed"].items()) or "0"
        lines.append(f"| {g['scenario']} | {g['controller']} | {g['ok']}/{g['runs']} | {failed} | " +
                     " | ".join(cells) + " |")
    return "\n".join(lines) + "\n\n(mean ± sd [p5, p95] over the runs whose shift completed)\n"


# --------------------------------------------------------------------------- figures

def figures(study: Study, rows: list[dict], samples: np.ndarray, out_dir: str) -> list[str]:
    """PNG figures like the seed's: parameter histograms (6.41-6.43), mu curves (6.44), the
    speed overlay (6.45), metric histograms (6.46-6.49), a controller comparison per metric."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from hm440.figures import FigureWriter
    fig_dir = os.path.join(out_dir, "figures")
    os.makedirs(fig_dir, exist_ok=True)
    written = []
    with FigureWriter() as writer:      # each PNG encoded on the writer's thread while the next is drawn
        def save(fig, name):
            path = os.path.join(fig_dir, name)
            fig.set_dpi(FIGURE_DPI)
            fig.tight_layout()
            writer.write(fig, path)
            plt.close(fig)
            written.append(path)
        _draw_figures(study, rows, samples, out_dir, plt, save)
    return written


def _draw_figures(study: Study, rows: list[dict], samples: np.ndarray, out_dir: str, plt, save) -> None:
    """figures' drawing: each figure given to ``save(fig, file name)``."""

    def grid(n):
        cols = min(n, PANELS_PER_ROW)
        rows_ = -(-n // cols)
        fig, axes = plt.subplots(rows_, cols, figsize=(4 * cols, 3.2 * rows_), squeeze=False)
        for ax in axes.flat[n:]:
            ax.set_visible(False)
        return fig, axes.flat

    if study.parameters:
        n = len(study.parameters)
        fig, axes = grid(n)
        for ax, j, p in zip(axes, range(n), study.parameters):
            ax.hist(samples[:, j], bins="auto", color="tab:blue", edgecolor="white")
            ax.set_xlabel(p.column)
            ax.set_ylabel("runs")
        fig.suptitle(f"{study.name}: sampled parameters (cf. Figs. 6.41-6.43)")
        save(fig, "parameters.png")
    # the plant's mu law of each sample (a belief-target mu is the TCU's, not the plant's)
    names = [p.name if p.target == "truth" else "" for p in study.parameters]
    if any(n.startswith("friction.mu_") for n in names):
        from hm440_sim.config import load_params
        base = load_params(study.params_file)
        slip = np.linspace(0.0, MU_SLIP_MAX, 200)
        fig, ax = plt.subplots(figsize=(6, 4))
        for i in range(min(len(samples), MU_CURVES_MAX)):
            abc = {k: base.value(f"friction.mu_{k}") for k in "abc"}
            abc.update({n[-1]: samples[i, j] for j, n in enumerate(names) if n.startswith("friction.mu_")})
            ax.plot(slip, abc["a"] + abc["b"] * np.exp(-abc["c"] * slip), color="tab:blue", alpha=0.15, lw=0.8)
        nominal = {k: base.value(f"friction.mu_{k}") for k in "abc"}
        ax.plot(slip, nominal["a"] + nominal["b"] * np.exp(-nominal["c"] * slip), color="black", lw=2,
                label="nominal (6.11)")
        ax.set_xlabel("slip (rad/s)")
        ax.set_ylabel("friction coefficient mu")
        ax.set_title("mu = A + B exp(-C |dw|) of the samples (cf. Fig. 6.44)")
        ax.legend()
        save(fig, "mu_curves.png")
    trace_dir = os.path.join(out_dir, TRACE_DIR)
    if os.path.isdir(trace_dir):
        for (scenario, controller), members in groups(study, rows).items():
            files = [os.path.join(trace_dir, f"run{r['run']:06d}.npz") for r in members]
            files = [f for f in files if os.path.isfile(f)]
            if not files:
                continue
            fig, ax = plt.subplots(figsize=(7, 4.5))
            colours = dict(zip(TRACE_SIGNALS, ("tab:blue", "tab:orange", "tab:green")))
            for k, f in enumerate(files):
                with np.load(f) as data:
                    for s in TRACE_SIGNALS:
                        ax.plot(data["t"], data[s], color=colours[s], alpha=0.3, lw=0.8,
                                label=s.replace("omega_", "") if k == 0 else None)
            ax.set_xlabel("t (s)")
            ax.set_ylabel("speed (rad/s)")
            ax.set_title(f"{scenario}, {controller}: {len(files)} runs (cf. Fig. 6.45)")
            ax.legend()
            save(fig, f"speeds_{slug(scenario)}_{slug(controller)}.png")
    grouped = groups(study, rows)
    fig, axes = grid(len(study.metrics))
    for ax, metric in zip(axes, study.metrics):
        for (scenario, controller), members in grouped.items():
            x = values(members, metric)
            if x.size:
                ax.hist(x, bins="auto", alpha=0.6 if len(grouped) > 1 else 1.0, edgecolor="white",
                        label=f"{controller}" + (f" ({scenario})" if len(study.scenarios) > 1 else ""))
        ax.set_xlabel(METRIC_LABELS.get(metric, metric))
        ax.set_ylabel("runs")
        if len(grouped) > 1:
            ax.legend()
    fig.suptitle(f"{study.name}: shift quality over the runs (cf. Figs. 6.46-6.49)")
    save(fig, "metrics.png")
    if len(study.controllers) > 1:
        for metric in study.metrics:
            fig, ax = plt.subplots(figsize=(6, 4))
            data, labels = [], []
            for (scenario, controller), members in grouped.items():
                x = values(members, metric)
                if x.size:
                    data.append(x)
                    labels.append(controller + (f"\n{scenario}" if len(study.scenarios) > 1 else ""))
            if data:
                ax.boxplot(data, tick_labels=labels, showfliers=True)
            ax.set_ylabel(METRIC_LABELS.get(metric, metric))
            ax.set_title(f"{study.name}: {metric} by controller")
            save(fig, f"compare_{slug(metric)}.png")


def write_outputs(study: Study, rows: list[dict], samples: np.ndarray, out_dir: str, plots: bool = True,
                  timing: dict | None = None) -> dict:
    """Every output of a finished (or partial) study; returns the summary."""
    write_table(study, rows, os.path.join(out_dir, "runs.csv"))
    summ = summary(study, rows)
    if timing:
        summ["timing"] = timing
    with open(os.path.join(out_dir, "summary.json"), "w", encoding="utf-8") as handle:
        json.dump(json_ready(summ), handle, indent=2, allow_nan=False)
    sens = sensitivity(study, rows)
    _write_csv(os.path.join(out_dir, "sensitivity.csv"), sens)
    indices = sobol(study, rows)
    if indices:
        _write_csv(os.path.join(out_dir, "sobol.csv"), indices)
    tables = {"seed_comparison.md": seed_table(study, summ), "comparison.md": comparison_table(study, summ),
              "sensitivity.md": sensitivity_table(study, sens) + sobol_table(study, indices)}
    for name, text in tables.items():
        if text:
            with open(os.path.join(out_dir, name), "w", encoding="utf-8") as handle:
                handle.write(text)
    if plots:
        figures(study, rows, samples, out_dir)
    return summ


def _write_csv(path: str, rows: list[dict]) -> None:
    with open(path, "w", newline="", encoding="utf-8") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]) if rows else ["parameter"])
        writer.writeheader()
        for row in rows:
            writer.writerow({k: _cell(v) for k, v in row.items()})


def sobol_table(study: Study, indices: list[dict]) -> str:
    """Markdown: first-order and total Sobol' index (95 % bootstrap interval) per metric."""
    if not indices:
        return ""
    out = []
    for scenario, controller in [(s, c) for s in study.scenarios for c in study.controllers]:
        mine = [r for r in indices if r["scenario"] == scenario and r["controller"] == controller]
        out.append(f"**{scenario}, {controller}** (Sobol' first-order / total index, "
                   f"{mine[0]['n'] if mine else 0} complete base samples)\n")
        out.append("| parameter | " + " | ".join(study.metrics) + " |")
        out.append("|" + "---|" * (1 + len(study.metrics)))
        for p in study.parameters:
            cells = []
            for m in study.metrics:
                r = next((r for r in mine if r["parameter"] == p.column and r["metric"] == m), None)
                cells.append("n/a" if r is None or not math.isfinite(r["first_order"]) else
                             f"{_fmt(r['first_order'], 2)} / {_fmt(r['total_order'], 2)}")
            out.append(f"| {p.column} | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out) + "\n"


def sensitivity_table(study: Study, sens: list[dict]) -> str:
    """Markdown: Spearman's rho of each parameter (rows) with each metric (columns), per group."""
    if not study.parameters:
        return ""
    out = []
    for scenario, controller in [(s, c) for s in study.scenarios for c in study.controllers]:
        out.append(f"**{scenario}, {controller}** (Spearman rank correlation)\n")
        out.append("| parameter | " + " | ".join(study.metrics) + " |")
        out.append("|" + "---|" * (1 + len(study.metrics)))
        for p in study.parameters:
            cells = [next((_fmt(r["spearman_rho"], 2) for r in sens if r["scenario"] == scenario and
                           r["controller"] == controller and r["parameter"] == p.column and r["metric"] == m), "n/a")
                     for m in study.metrics]
            out.append(f"| {p.column} | " + " | ".join(cells) + " |")
        out.append("")
    return "\n".join(out) + "\n"

