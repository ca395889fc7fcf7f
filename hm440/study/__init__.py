"""Robustness studies (``hm440 study``): Monte Carlo over parameters, any controller
(docs/robustness.md). spec: the study file and its samples; runner: the runs, local or
on Dask, resumable; results: the table, summary, sensitivity and figures."""
from __future__ import annotations

import os

from .results import write_outputs
from .runner import execute
from .spec import Study, load_study, study_names

__all__ = ["Study", "load_study", "run_study", "study_names"]


def run_study(study: Study, out_dir: str, workers: int | None = None, scheduler: str | None = None,
              resume: bool = False, progress: bool = True, plots: bool = True) -> dict:
    """Run (or finish) ``study`` into ``out_dir`` and write its outputs; returns the summary."""
    rows, timing = execute(study, out_dir, workers, scheduler, resume, progress)
    return write_outputs(study, rows, study.samples(), os.path.abspath(out_dir), plots, timing)
