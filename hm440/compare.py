"""``hm440 compare``: every shift under open loop, PID and sliding-mode control on three
torque sources, side by side (issue 10; docs/smc.md shows the table it writes).

Variants (``variants()``): ``open``, ``pid``, ``smc-truth`` (the plant's element
torques: an oracle, the seed's own assumption) and ``smc-<estimator>`` for every
registered estimator: ``smc-thau`` (the seed's observer, 6.4), ``smc-kalman``
(hm440_observer/kalman.py), each scored against the plant's torques. Each runs the
ROS-free closed loop (hm440.closed_loop) on a shift scenario with the plant's truth
(``--set``, sensor noise ``--noise``) and the controller's nominal belief.

Writes into the output folder ``comparison.md`` (a table per shift: shift quality
and the estimator's RMS and peak error per element, in % of the element's peak
torque), ``comparison.json``, and per shift the figures of the seed's section 6.3:
``<shift>_smc_vs_open.png`` (Figs. 6.51-6.54: speeds, acceleration, jerk, element
torques), ``<shift>_smc_pressures.png`` (Figs. 6.55, 6.58: pressures, output torque)
and ``<shift>_estimates.png`` (Figs. 6.61-6.64: true and estimated torques).
"""
from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass

import numpy as np

from hm440.closed_loop import run_closed_loop
from hm440.figures import save_figure
from hm440.report import format_value, run_from_result, score
from hm440_metrics.estimation import score_shift
from hm440_metrics.quality import json_ready
from hm440_metrics.shifts import handover_elements
from hm440_observer.estimator import estimator_names
from hm440_sim.config import load_params
from hm440_sim.friction import ELEMENTS
from hm440_sim.analysis import held_element
from hm440_sim.scenario import load_scenario

SHIFT_SCENARIOS = {"1-2": "shift-12", "2-3": "shift-23", "3-4": "shift-34", "4-3": "shift-43",
                   "3-2": "shift-32", "2-1": "shift-21"}


@dataclass(frozen=True)
class Variant:
    name: str
    controller: str
    torques: str            # the TCU's torque feedback (hm440_tcu.interface.TORQUE_FEEDBACK)
    estimator: str | None   # the estimator in the loop (scored when there is one)
    label: str


def variants() -> tuple:
    """open, pid, SMC on the plant's torques, and SMC on every registered estimator's."""
    return (Variant("open", "open", "truth", None, "open loop (calibrated profiles)"),
            Variant("pid", "pid", "truth", None, "PID (Table 6.1)"),
            Variant("smc-truth", "smc", "truth", None, "SMC on the plant's torques (oracle)"),
            *(Variant(f"smc-{name}", "smc", "estimate", name, f"SMC on the {name} estimator's torques")
              for name in estimator_names()))
QUALITY = (  # (column, key, format)
    ("dur s", "duration_s", "{:.3f}"), ("MAP", "map", "{:.4f}"), ("VDV", "vdv", "{:.3f}"),
    ("VDV W_d", "vdv_weighted", "{:.3f}"), ("jerk m/s^3", "peak_jerk", "{:.1f}"),
    ("a p-p m/s^2", "accel_peak_to_peak", "{:.3f}"), ("T_out ovs %", "output_torque_overshoot_pct", "{:.1f}"),
    ("oncoming ovs %", "oncoming_torque_overshoot_pct", "{:.1f}"),
)


def run_variant(shift: str, variant: Variant, truth, belief):
    r = run_closed_loop(load_scenario(SHIFT_SCENARIOS[shift]), params=truth, belief=belief,
                        controller=variant.controller, torques=variant.torques, estimator=variant.estimator)
    (q,) = [q for q in score(run_from_result(r, variant.name)) if f"{q['from_gear']}-{q['to_gear']}" == shift]
    row = {"variant": variant.name, "label": variant.label, "quality": q, "note": r.shifts[0].note if r.shifts else ""}
    if variant.estimator:
        row["estimator"] = {e: s.as_dict() for e, s in score_shift(r).items()}
    return r, row


def compare(out_dir: str, shifts=tuple(SHIFT_SCENARIOS), noise: float = 0.0, overrides=(), plots: bool = True,
            stream=None) -> dict:
    """Run every variant on every shift; write the table, the JSON and the figures."""
    os.makedirs(out_dir, exist_ok=True)
    truth = load_params(None, [*overrides, ("sensors.speed_noise_sd", noise)], source="--set")
    belief = load_params()
    results = {}
    for shift in shifts:
        runs = {}
        for v in variants():
            r, row = run_variant(shift, v, truth, belief)
            runs[v.name] = r
            results.setdefault(shift, []).append(row)
        if plots:
            write_figures(shift, runs, out_dir)
        if stream:
            print(f"{shift}: " + ", ".join(f"{row['variant']} MAP {row['quality']['map']:.4f}"
                                           for row in results[shift]), file=stream)
    with open(os.path.join(out_dir, "comparison.json"), "w") as f:
        json.dump(json_ready({"noise_rad_s": noise, "overrides": [f"{k}={v}" for k, v in overrides],
                              "shifts": results}), f, indent=2, allow_nan=False)
    with open(os.path.join(out_dir, "comparison.md"), "w") as f:
        f.write(table(results, noise, overrides))
    return results


def table(results: dict, noise: float = 0.0, overrides=()) -> str:
    """Markdown: per shift, a row per variant: shift quality, then the estimator's error
    (RMS / peak, % of the element's peak torque) on the oncoming, off-going and held element."""
    lines = [f"Sensor noise {noise:g} rad/s" + (", plant " + ", ".join(f"{k}={v}" for k, v in overrides)
                                                 if overrides else "") + "; controllers on the nominal belief.", ""]
    for shift, rows in results.items():
        a, b = shift.split("-")
        on, off = handover_elements(a, b)
        held = held_element(a, b)
        head = ["variant", "done"] + [c for c, _, _ in QUALITY] + [f"est. {e} ({role}) RMS/peak %" for e, role in
                                                                    ((on, "on"), (off, "off"), (held, "held"))]
        lines += [f"### {shift}", "", "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
        for row in rows:
            q = row["quality"]
            cells = [row["variant"], "yes" if q["complete"] and "fallback" not in row["note"] else
                     ("fallback" if "fallback" in row["note"] else "no")]
            cells += [format_value(fmt, q.get(key)) for _, key, fmt in QUALITY]
            est = row.get("estimator")
            for e in (on, off, held):
                s = est.get(e) if est else None
                cells.append("-" if s is None else f"{format_value('{:.1f}', s['rms_percent'])} / "
                                                   f"{format_value('{:.1f}', s['peak_percent'])}")
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def write_figures(shift: str, runs: dict, out_dir: str) -> list:
    """The seed's section-6.3 figures of one shift (module docstring)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    a, b = shift.split("-")
    on, off = handover_elements(a, b)
    shown = [on, off, held_element(a, b)]
    s = runs["smc-truth"].shifts[0]
    lo, hi = s.t_command - 0.2, (s.t_complete if math.isfinite(s.t_complete) else s.t_command + 1.0) + 0.4

    def window(r):
        t = r.column("t")
        w = (t >= lo) & (t <= hi)
        return t[w], w

    paths = []
    fig, ax = plt.subplots(4, 2, figsize=(11, 11), sharex=True)
    for j, (name, title) in enumerate((("open", "(a) open loop"), ("smc-truth", "(b) sliding mode"))):
        r = runs[name]
        t, w = window(r)
        for member in ("turbine", "sun1", "carrier1_ring2", "sun2", "carrier2_ring1"):
            ax[0, j].plot(t, r.column(f"omega_{member}")[w], label=member)
        ax[1, j].plot(t, r.column("vehicle_accel")[w])
        ax[2, j].plot(t, r.column("jerk")[w])
        for e in shown:
            ax[3, j].plot(t, r.column(f"torque_{e}")[w], label=e.upper())
        ax[0, j].set_title(f"{shift}: {title}")
        for i, unit in enumerate(("speed (rad/s)", "acceleration (m/s^2)", "jerk (m/s^3)", "torque (N m)")):
            ax[i, j].set_ylabel(unit)
            ax[i, j].grid(alpha=0.3)
        ax[3, j].set_xlabel("time (s)")
    ax[0, 0].legend(fontsize=7)
    ax[3, 0].legend(fontsize=7)
    fig.tight_layout()
    paths.append(_save(fig, out_dir, f"{shift}_smc_vs_open.png"))

    fig, ax = plt.subplots(2, 1, figsize=(8, 7), sharex=True)
    r = runs["smc-truth"]
    t, w = window(r)
    for e in ELEMENTS:
        p = r.column(f"pressure_{e}")[w]
        if np.ptp(p) > 1.0:
            ax[0].plot(t, p / 1e3, label=e.upper())
    ax[0].set_ylabel("pressure (kPa)")
    ax[0].set_title(f"{shift}: sliding-mode pressures and output torque")
    ax[0].legend(fontsize=7)
    ax[1].plot(t, r.column("torque_output_shaft")[w])
    ax[1].set_ylabel("output shaft torque (N m)")
    ax[1].set_xlabel("time (s)")
    for x in ax:
        x.grid(alpha=0.3)
    fig.tight_layout()
    paths.append(_save(fig, out_dir, f"{shift}_smc_pressures.png"))

    estimated = [v.name for v in variants() if v.estimator and v.name in runs]
    fig, ax = plt.subplots(len(shown), len(estimated), figsize=(5.5 * len(estimated), 3 * len(shown)), sharex=True,
                           squeeze=False)
    for j, name in enumerate(estimated):
        r = runs[name]
        t_row = r.column("t")
        wc = (r.control_t >= lo) & (r.control_t <= hi)
        w = (t_row >= lo) & (t_row <= hi)
        for i, e in enumerate(shown):
            k = ELEMENTS.index(e)
            ax[i, j].plot(t_row[w], r.column(f"torque_{e}")[w], "k", label="true")
            ax[i, j].plot(r.control_t[wc], r.estimates[wc, k], "--", label="estimated")
            ax[i, j].set_ylabel(f"{e.upper()} torque (N m)")
            ax[i, j].grid(alpha=0.3)
        ax[0, j].set_title(f"{shift}: {name} (estimates in the loop)")
        ax[-1, j].set_xlabel("time (s)")
    ax[0, 0].legend(fontsize=7)
    fig.tight_layout()
    paths.append(_save(fig, out_dir, f"{shift}_estimates.png"))
    return paths


def _save(fig, out_dir: str, name: str) -> str:
    return save_figure(fig, out_dir, name, dpi=100)
