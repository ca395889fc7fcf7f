"""hm440 tune: gains tuned by optimisation on shift quality (docs/tuning.md).

Small tunes (a few trials of a few samples of seed-6.2's friction spread) check what a
large one rests on: the objective is reproduced by the belief file it writes, the same
seed gives the same trials whatever the worker count, a bad tune file is one line naming
the field, and a killed tune resumes from its finished trials."""
from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time

import pytest
import yaml

from hm440.tune import load_tune, run_tune
from hm440.tune.report import BELIEF_FILE, write_outputs
from hm440_sim.config import ConfigError

GAINS = {"tcu.pid.1-2.proportional_authority": {"low": 0.5, "high": 100, "log": True},
         "tcu.pid.1-2.integral_authority": {"low": 0.5, "high": 300, "log": True},
         "tcu.pid.1-2.plan_hold_error": {"low": 0.0, "high": 30.0}}      # the hand-set gains lie within


def tune_file(tmp_path, name="small", trials=4, runs=3, **change) -> str:
    raw = {"name": name, "controller": "pid", "scenarios": "shift-12", "shift": 1, "gains": GAINS,
           "samples": {"study": "seed-6.2", "runs": runs, "seed": 3, "nominal": True},
           "objective": {"terms": [{"metric": "map", "statistic": "mean", "weight": 1.0},
                                   {"metric": "peak_jerk", "statistic": "p95", "weight": 0.005}],
                         "incomplete_penalty": 0.05},
           "trials": trials, "seed": 11, "holdout": {"runs": 3, "seed": 4}}
    for key, value in change.items():
        if key in ("samples", "holdout"):             # a change to some of their fields
            raw[key] = {**raw[key], **value}
        else:
            raw[key] = value
    path = tmp_path / f"{name}.yaml"
    path.write_text(yaml.safe_dump(raw))
    return str(path)


def trials_of(folder) -> list[list[str]]:
    with open(os.path.join(folder, "trials.csv"), newline="") as handle:
        return [row[:2 + 1 + len(GAINS)] for row in csv.reader(handle)]


def test_the_belief_file_reproduces_the_tuned_score_and_the_held_out_scoring_is_side_by_side(tmp_path):
    from hm440.closed_loop import run_closed_loop
    from hm440.report import Scoring, run_from_result, score
    from hm440.tune import evaluate_gains
    from hm440.tune.spec import objective_value
    from hm440_sim.config import load_params
    from hm440_sim.scenario import load_scenario
    tune = load_tune(tune_file(tmp_path))
    out = tmp_path / "out"
    result = run_tune(tune, str(out), workers=2, progress=False)
    summary = write_outputs(tune, result, str(out), 2, None, held_out=True, plots=True)
    best = result["study"].best_trial
    trials = result["study"].trials
    assert trials[0].params == summary["hand_set"]["gains"]            # trial 0: the file's own gains ...
    assert trials[0].value == summary["hand_set"]["objective"]         # ... scored alike, to the bit
    assert summary["best"]["objective"] == best.value <= trials[0].value
    # the belief file: the tuned values, each with the tune as its source
    belief = load_params(str(out / BELIEF_FILE))
    for name, value in best.params.items():
        assert belief.value(name) == value
        leaf = yaml.safe_load((out / BELIEF_FILE).read_text())
        for part in name.split("."):
            leaf = leaf[part]
        assert leaf["value"] == value and leaf["source"].startswith("tuned: hm440 tune small.yaml (seed 11, trial ")
    # the tuned score again, from the gains and from the file: the same to the bit
    rows = evaluate_gains(tune, tune.samples, best.params, workers=1)
    assert objective_value(tune, rows)[0] == best.value
    nominal = [r for r in rows if r["sample"] == 0][0]              # the nominal plant, sample 0
    truth = load_params(None)
    run = run_closed_loop(load_scenario("shift-12"), truth, "pid", belief=belief)
    quality = score(run_from_result(run, "shift-12"), Scoring.from_params(truth))[0]
    for metric in ("map", "peak_jerk", "duration_s"):
        assert quality[metric] == nominal[metric]
    # the CLI takes the file as a belief
    sim = subprocess.run([sys.executable, "-m", "hm440.cli", "sim", "shift-12", "--plant-only", "--no-plots",
                          "--belief", str(out / BELIEF_FILE), "--out", str(tmp_path / "sim")],
                         capture_output=True, text=True, timeout=300)
    assert sim.returncode == 0, sim.stderr
    table = (out / "holdout.md").read_text()
    assert "| hand-set | tuned | seed |" in table and "shift-12 | completed | " in table
    assert summary["holdout"]["tuned"]["objective"] > 0 and summary["holdout"]["hand-set"]["objective"] > 0
    for name in ("history.png", "importances.png", "metrics_shift-12.png"):
        assert (out / "figures" / name).stat().st_size > 10_000


def test_the_same_seed_gives_the_same_trials_with_one_and_two_workers(tmp_path):
    path = tune_file(tmp_path, trials=5)
    tune = load_tune(path)
    for workers in (1, 2):
        result = run_tune(tune, str(tmp_path / f"w{workers}"), workers=workers, progress=False)
        write_outputs(tune, result, str(tmp_path / f"w{workers}"), workers, None, held_out=False, plots=False)
    assert trials_of(tmp_path / "w1") == trials_of(tmp_path / "w2")
    assert len(trials_of(tmp_path / "w1")) == 1 + 5
    best = [json.load(open(tmp_path / f"w{w}" / "summary.json"))["best"] for w in (1, 2)]
    assert best[0] == best[1]
    other = load_tune(tune_file(tmp_path, name="other", trials=5, seed=12))
    result = run_tune(other, str(tmp_path / "other"), workers=2, progress=False)
    write_outputs(other, result, str(tmp_path / "other"), 2, None, held_out=False, plots=False)
    assert trials_of(tmp_path / "other")[2:] != trials_of(tmp_path / "w1")[2:]    # another seed, other trials


@pytest.mark.parametrize("change, field", [
    ({"gains": {"tcu.pid.1-2.nope": {"low": 1, "high": 2}}}, "gains.tcu.pid.1-2.nope"),
    ({"gains": {"tcu.pid.1-2.integral_authority": {"low": 5, "high": 5}}}, "gains.tcu.pid.1-2.integral_authority.high"),
    ({"gains": {"tcu.pid.1-2.integral_authority": {"low": 0, "high": 5, "log": True}}},
     "gains.tcu.pid.1-2.integral_authority.low"),
    ({"gains": {"friction.mu_a": {"low": 0.05, "high": 0.07}}}, "gains.friction.mu_a"),     # the truth's, not a gain
    ({"gains": {}}, "gains"),
    ({"objective": {"terms": [{"metric": "smoothness", "statistic": "mean"}]}}, "objective.terms[0].metric"),
    ({"objective": {"terms": [{"metric": "map", "statistic": "p42"}]}}, "objective.terms[0].statistic"),
    ({"controller": "nope"}, "controller"),
    ({"trials": 0}, "trials"),
    ({"samples": {"study": "no-such-study"}}, "samples.study"),
    ({"holdout": {"seed": 3}}, "holdout.seed"),
    ({"colour": "red"}, "colour"),
])
def test_a_bad_tune_file_is_one_line_naming_the_field_and_exit_2(tmp_path, change, field):
    path = tune_file(tmp_path, **change)
    with pytest.raises(ConfigError) as info:
        load_tune(path)
    assert info.value.field == field
    if field not in CLI_CHECKED:
        return
    out = subprocess.run([sys.executable, "-m", "hm440.cli", "tune", path, "--out", str(tmp_path / "o"), "--quiet"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and field in lines[0] and "Traceback" not in out.stderr
    assert not os.path.exists(tmp_path / "o")                # refused before anything ran


# the three through the command line too (each a process: ~3 s of imports)
CLI_CHECKED = ("gains.tcu.pid.1-2.nope", "gains.tcu.pid.1-2.integral_authority.high", "objective.terms[0].metric")


def _completed(folder) -> int:
    from optuna.trial import TrialState

    from hm440.tune import _storage
    import optuna
    try:
        study = optuna.load_study(study_name="small", storage=_storage(str(folder)))
    except KeyError:                    # the journal has no study yet
        return 0
    return len(study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)))


def test_resume_after_killing_the_tune_goes_on_from_the_finished_trials(tmp_path):
    trials = 12
    path = tune_file(tmp_path, trials=trials)
    out = tmp_path / "killed"
    proc = subprocess.Popen([sys.executable, "-m", "hm440.cli", "tune", path, "--out", str(out), "--workers", "1",
                             "--quiet", "--no-plots", "--no-holdout"], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline and proc.poll() is None and \
                not (os.path.isfile(out / "optuna.journal") and _completed(out) >= 3):
            time.sleep(0.2)
        assert proc.poll() is None, proc.stderr.read().decode()
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    before = trials_of(out) if os.path.isfile(out / "trials.csv") else None
    assert before is None                               # killed before it wrote its outputs
    done = _completed(out)
    assert 3 <= done < trials
    tune = load_tune(path)
    with pytest.raises(ConfigError, match="--resume"):
        run_tune(tune, str(out), workers=1, progress=False)
    import optuna
    from hm440.tune import _storage
    kept = [(t.number, t.params) for t in optuna.load_study(study_name="small", storage=_storage(str(out))).trials
            if t.state.name == "COMPLETE"]
    result = run_tune(tune, str(out), workers=2, resume=True, progress=False)
    assert result["timing"]["trials_resumed"] == done and result["timing"]["trials_run"] == trials - done
    after = [(t.number, t.params) for t in result["study"].trials if t.state.name == "COMPLETE"]
    assert len(after) == trials and after[:done] == kept          # the finished trials are the ones kept
    other = load_tune(tune_file(tmp_path, name="small", trials=trials, seed=99))
    with pytest.raises(ConfigError, match="another tune"):
        run_tune(other, str(out), resume=True, progress=False)
