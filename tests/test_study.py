"""Robustness studies (hm440 study): sampling, the table, failures, workers, resume, Dask."""
from __future__ import annotations

import csv
import json
import math
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from hm440.study import load_study, run_study
from hm440.study.runner import RUNS_FILE, evaluate, read_rows, simulate, tasks_of
from hm440_sim.config import ConfigError, load_params

NOMINAL = load_params()


def study_file(tmp_path, runs=4, name="small", **extra) -> str:
    body = {
        "name": name, "scenarios": "shift-12", "controllers": "pid", "runs": runs, "seed": 5,
        "overlay_runs": 0,
        # narrow enough that the nominal-belief PID completes every shift of the first few
        # dozen runs (of 200, run 102 does not lock)
        "parameters": {"friction.mu_a": {"distribution": "normal", "mean": 0.0631, "sd": 0.003},
                       "friction.mu_c": {"distribution": "uniform", "low": 0.03, "high": 0.036}},
    }
    body.update(extra)
    path = tmp_path / f"{name}.yaml"
    path.write_text(json.dumps(body))             # JSON is YAML
    return str(path)


def table(folder) -> list[list[str]]:
    with open(os.path.join(folder, "runs.csv"), newline="") as handle:
        return list(csv.reader(handle))


def test_the_same_seed_gives_the_same_table_with_one_and_two_workers(tmp_path):
    study = load_study(study_file(tmp_path, runs=4))
    run_study(study, str(tmp_path / "one"), workers=1, progress=False, plots=False)
    run_study(study, str(tmp_path / "two"), workers=2, progress=False, plots=False)
    one, two = table(tmp_path / "one"), table(tmp_path / "two")
    assert one == two and len(one) == 5
    statuses = [r[one[0].index("status")] for r in one[1:]]
    assert statuses == ["ok"] * 4
    # and the samples are the study's, in run order
    a = [float(r[one[0].index("friction.mu_a")]) for r in one[1:]]
    np.testing.assert_array_equal(a, study.samples()[:, 0])


def test_sliding_mode_on_an_estimator_joins_a_study(tmp_path):
    """``smc@kalman``: the sliding-mode TCU on the kalman estimator's torques, beside the PID."""
    study = load_study(study_file(tmp_path, runs=2, controllers=["pid", "smc@kalman"]))
    run_study(study, str(tmp_path / "out"), workers=1, progress=False, plots=False)
    rows = table(tmp_path / "out")
    head = rows[0]
    assert [r[head.index("controller")] for r in rows[1:]] == ["pid", "smc@kalman"] * 2
    assert [r[head.index("status")] for r in rows[1:]] == ["ok"] * 4
    task = next(t for t in tasks_of(study, study.samples(), str(tmp_path)) if t.controller == "smc@kalman")
    result, _ = simulate(task)
    assert result.observer is not None and result.estimates is not None and not result.shifts[0].note


def test_sampled_friction_reaches_the_plant_and_not_the_controller(tmp_path):
    study = load_study(study_file(tmp_path, runs=2))
    task = tasks_of(study, study.samples(), str(tmp_path))[0]
    result, truth = simulate(task)
    sampled = dict(task.truth)
    assert truth.value("friction.mu_a") == sampled["friction.mu_a"] != NOMINAL.value("friction.mu_a")
    assert json.loads(result.params_overrides)["friction.mu_a"] == sampled["friction.mu_a"]
    # the TCU runs on its nominal belief
    assert result.tcu.params.value("friction.mu_a") == NOMINAL.value("friction.mu_a")
    assert result.tcu.params.value("friction.mu_c") == NOMINAL.value("friction.mu_c")
    # and the plant felt it: the trace is not the nominal one
    from dataclasses import replace
    nominal_result, _ = simulate(replace(task, truth=()))
    c2 = result.columns.index("torque_c2")
    assert not np.allclose(result.data[:, c2], nominal_result.data[:, c2])


def test_a_belief_parameter_reaches_the_controller_and_not_the_plant(tmp_path):
    path = study_file(tmp_path, runs=1, parameters={
        "friction.mu_a": {"distribution": "uniform", "low": 0.07, "high": 0.08, "target": "belief"}})
    study = load_study(path)
    task = tasks_of(study, study.samples(), str(tmp_path))[0]
    result, truth = simulate(task)
    assert truth.value("friction.mu_a") == NOMINAL.value("friction.mu_a")
    assert 0.07 <= result.tcu.params.value("friction.mu_a") <= 0.08
    assert study.parameters[0].column == "belief:friction.mu_a"


def test_the_summary_matches_the_table(tmp_path):
    study = load_study(study_file(tmp_path, runs=5))
    summary = run_study(study, str(tmp_path / "s"), workers=2, progress=False, plots=True)
    rows = table(tmp_path / "s")
    head, body = rows[0], rows[1:]
    for metric in ("duration_s", "peak_jerk", "vdv", "oncoming_torque_peak"):
        x = np.array([float(r[head.index(metric)]) for r in body if r[head.index("status")] == "ok"])
        stats = summary["groups"][0]["metrics"][metric]
        assert stats["n"] == x.size
        assert stats["mean"] == pytest.approx(np.mean(x), rel=1e-12)
        assert stats["sd"] == pytest.approx(np.std(x, ddof=1), rel=1e-12)
        assert (stats["min"], stats["max"]) == (x.min(), x.max())
        assert stats["p50"] == pytest.approx(np.median(x), rel=1e-12)
    with open(tmp_path / "s" / "summary.json") as handle:
        assert json.load(handle)["groups"][0]["ok"] == summary["groups"][0]["ok"]
    figures = sorted(os.listdir(tmp_path / "s" / "figures"))
    assert {"parameters.png", "mu_curves.png", "metrics.png"} <= set(figures)


def test_a_run_the_plant_refuses_is_a_row_with_its_reason_and_the_study_goes_on(tmp_path):
    # C drawn around 0: about half the samples are negative, which (6.11) cannot take
    path = study_file(tmp_path, runs=4, parameters={
        "friction.mu_c": {"distribution": "normal", "mean": 0.0, "sd": 0.03}})
    study = load_study(path)
    summary = run_study(study, str(tmp_path / "f"), workers=1, progress=False, plots=False)
    rows = read_rows(str(tmp_path / "f" / RUNS_FILE))
    negative = [r for r in rows if r["friction.mu_c"] < 0]
    assert negative and all(r["status"] == "invalid" and "friction.mu_c" in r["reason"] for r in negative)
    assert all(r["status"] == "ok" for r in rows if r["friction.mu_c"] >= 0)
    assert summary["groups"][0]["failed"] == {"invalid": len(negative)}


def test_a_run_that_raises_or_never_shifts_is_recorded():
    from hm440.study.runner import RunTask
    bad = RunTask(0, 0, "shift-12", "pid", (("friction.mu_a", float("inf")),), (), None, 1, None)
    row = evaluate(bad)
    assert row["status"] == "invalid" and "friction.mu_a" in row["reason"]
    no_second_shift = RunTask(1, 0, "shift-12", "pid", (), (), None, 2, None)
    row = evaluate(no_second_shift)
    assert row["status"] == "no_shift" and "1 shift(s) detected" in row["reason"]


@pytest.mark.parametrize("change, field", [
    ({"parameters": {"friction.nope": {"distribution": "normal", "mean": 1.0, "sd": 0.1}}}, "parameters.friction.nope"),
    ({"parameters": {"friction.mu_a": {"distribution": "normal", "mean": 0.06, "sd": -0.01}}},
     "parameters.friction.mu_a.sd"),
    ({"runs": 0}, "runs"),
    ({"controllers": ["pid", "nope"]}, "controllers[1]"),
    ({"controllers": ["pid", "pid@kalman"]}, "controllers[1]"),       # the PID reads no torques
    ({"controllers": ["smc@nope"]}, "controllers[0]"),
    ({"sampling": "sobol"}, "sampling"),
    ({"sensitivity": "sobol", "runs": 4}, "runs"),
    ({"parameters": {"friction.mu_a": {"distribution": "uniform", "low": 0.1, "high": 0.05}}},
     "parameters.friction.mu_a.high"),
    ({"parameters": {"friction.mu_a": {"distribution": ["normal"], "mean": 0.06, "sd": 0.01}}},
     "parameters.friction.mu_a.distribution"),
    ({"parameters": {"friction.mu_a": {"distribution": "normal", "mean": 0.06, "sd": 0.01, 1: "x"}}},
     "parameters.friction.mu_a.1"),
    ({"metrics": ["duraton_s"]}, "metrics[0]"),
    ({"shift": 2}, "shift"),                                 # shift-12 commands one shift
    ({"controllers": ["pid", "pid"]}, "controllers"),
    ({"parameters": {"driveline.road_grade": {"distribution": "uniform", "low": 0.9, "high": 1.1,
                                              "relative": True}}}, "parameters.driveline.road_grade.relative"),
])
def test_a_bad_study_file_is_one_line_naming_the_field_and_exit_2(tmp_path, capsys, change, field):
    """The command line's answer, in this process (a fresh interpreter's, for two of them:
    CLI_CHECKED; the rest would only repeat its start-up)."""
    from hm440.cli import main
    path = study_file(tmp_path, **change)
    with pytest.raises(ConfigError) as info:
        load_study(path)
    assert info.value.field == field
    argv = ["study", path, "--out", str(tmp_path / "o"), "--quiet"]
    if field in CLI_CHECKED:
        out = subprocess.run([sys.executable, "-m", "hm440.cli", *argv], capture_output=True, text=True, timeout=120)
        code, err = out.returncode, out.stderr
    else:
        code, err = main(argv), capsys.readouterr().err
    assert code == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1 and field in lines[0] and "Traceback" not in err
    assert not os.path.exists(tmp_path / "o")                # refused before anything ran


CLI_CHECKED = ("parameters.friction.nope", "controllers[0]")


def _start(path, out, workers):
    return subprocess.Popen([sys.executable, "-m", "hm440.cli", "study", path, "--out", out, "--workers",
                             str(workers), "--quiet", "--no-plots"], start_new_session=True,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _wait_for_rows(out, n, proc, timeout=120.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline and proc.poll() is None:
        if len(read_rows(os.path.join(out, RUNS_FILE))) >= n:
            return True
        time.sleep(0.05)
    return False


def _cmdline(pid: int) -> bytes:
    with open(f"/proc/{pid}/cmdline", "rb") as handle:
        return handle.read()


def _workers(pid: int) -> list[int]:
    """The pool's workers: forked children with the study's own command line (not, e.g.,
    multiprocessing's resource tracker)."""
    with open(f"/proc/{pid}/task/{pid}/children") as handle:
        children = [int(p) for p in handle.read().split()]
    return [c for c in children if _cmdline(c) == _cmdline(pid)]


# a run takes ~15 ms, so a study this long is still running well after its first rows are
# seen (polled every 50 ms): the kills land mid-study, not after the last run
KILLED_STUDY_RUNS = 200


def test_killing_a_worker_loses_no_finished_run_and_the_study_completes(tmp_path):
    path = study_file(tmp_path, runs=KILLED_STUDY_RUNS)
    out = str(tmp_path / "k")
    proc = _start(path, out, workers=2)
    try:
        assert _wait_for_rows(out, 1, proc)
        before = {r["run"]: r for r in read_rows(os.path.join(out, RUNS_FILE))}
        workers = _workers(proc.pid)
        assert workers, "no worker processes"
        os.kill(workers[0], signal.SIGKILL)
        assert proc.wait(timeout=300) == 0, proc.stderr.read()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    rows = read_rows(os.path.join(out, RUNS_FILE))
    runs = [r["run"] for r in rows]
    assert sorted(runs) == list(range(KILLED_STUDY_RUNS)) and len(set(runs)) == len(runs)     # each once
    assert all(before[k] == next(r for r in rows if r["run"] == k) for k in before)
    # the killed runs ran again: the table is an uninterrupted study's (no worker_died row)
    run_study(load_study(path), str(tmp_path / "whole"), workers=2, progress=False, plots=False)
    assert table(out) == table(tmp_path / "whole")


ENDED_POOL_SCRIPT = """
import multiprocessing, os, sys, time
from concurrent.futures import ProcessPoolExecutor
import signal
from hm440.study.runner import end_pool
from hm440_ros.lifetime import die_with_parent

def stuck(flag):
    open(flag, "w").close()
    time.sleep(3600)

folder = sys.argv[1]
pool = ProcessPoolExecutor(max_workers=2, mp_context=multiprocessing.get_context("fork"),
                           initializer=die_with_parent, initargs=(signal.SIGKILL, os.getpid()))
flags = [os.path.join(folder, f"running{i}") for i in range(2)]
for flag in flags:
    pool.submit(stuck, flag)
while not all(os.path.exists(f) for f in flags):
    time.sleep(0.01)
end_pool(pool)
"""


def test_ending_the_pool_never_waits_on_its_workers(tmp_path):
    # workers that will never read a shutdown sentinel (here: each stuck in a run, as one is
    # when the other dies holding the call queue's lock) must not keep the study's process
    # from exiting: CPython's exit handler would join them forever
    proc = subprocess.Popen([sys.executable, "-c", ENDED_POOL_SCRIPT, str(tmp_path)], start_new_session=True)
    try:
        assert proc.wait(timeout=60) == 0
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()


def test_resume_after_killing_the_study_gives_the_table_of_an_uninterrupted_one(tmp_path):
    path = study_file(tmp_path, runs=KILLED_STUDY_RUNS)
    study = load_study(path)
    run_study(study, str(tmp_path / "whole"), workers=1, progress=False, plots=False)
    out = str(tmp_path / "killed")
    proc = _start(path, out, workers=1)
    try:
        assert _wait_for_rows(out, 2, proc)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    done = len(read_rows(os.path.join(out, RUNS_FILE)))
    assert 2 <= done < KILLED_STUDY_RUNS
    with pytest.raises(ConfigError, match="--resume"):
        run_study(study, out, workers=1, progress=False, plots=False)
    summary = run_study(study, out, workers=2, resume=True, progress=False, plots=False)
    assert summary["timing"]["runs_run"] == KILLED_STUDY_RUNS - done and summary["timing"]["runs_resumed"] == done
    assert table(out) == table(tmp_path / "whole")
    other = load_study(study_file(tmp_path, runs=KILLED_STUDY_RUNS, name="other", seed=6))
    with pytest.raises(ConfigError, match="another study"):
        run_study(other, out, resume=True, progress=False, plots=False)


def test_a_dask_local_cluster_gives_the_same_table(tmp_path):
    from dask.distributed import LocalCluster
    study = load_study(study_file(tmp_path, runs=4))
    run_study(study, str(tmp_path / "local"), workers=1, progress=False, plots=False)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        summary = run_study(study, str(tmp_path / "dask"), scheduler=cluster.scheduler_address, progress=False,
                            plots=False)
    assert table(tmp_path / "dask") == table(tmp_path / "local")
    assert summary["timing"]["workers"].startswith("dask ")


def test_latin_hypercube_puts_one_sample_in_each_stratum(tmp_path):
    study = load_study(study_file(tmp_path, runs=10, sampling="latin_hypercube", parameters={
        "friction.mu_a": {"distribution": "uniform", "low": 0.05, "high": 0.07}}))
    x = study.samples()[:, 0]
    strata = np.floor((x - 0.05) / 0.002).astype(int)
    assert sorted(strata) == list(range(10))
    assert np.array_equal(x, load_study(study.path).samples()[:, 0])            # the seed fixes them


def test_distributions_have_their_moments(tmp_path):
    study = load_study(study_file(tmp_path, runs=20000, parameters={
        "friction.mu_a": {"distribution": "normal", "mean": 0.06, "sd": 0.01},
        "friction.mu_b": {"distribution": "truncated_normal", "mean": 0.05, "sd": 0.02, "low": 0.04},
        "friction.mu_c": {"distribution": "lognormal", "median": 0.03, "sigma_log": 0.2},
        "driveline.mass_vehicle": {"distribution": "uniform", "low": 0.8, "high": 1.2, "relative": True}}))
    x = study.samples()
    assert np.mean(x[:, 0]) == pytest.approx(0.06, abs=3e-4) and np.std(x[:, 0]) == pytest.approx(0.01, rel=0.03)
    assert x[:, 1].min() >= 0.04
    alpha = (0.04 - 0.05) / 0.02            # closed form of a normal cut below: mu + sd phi(a) / (1 - Phi(a))
    phi, tail = math.exp(-alpha ** 2 / 2) / math.sqrt(2 * math.pi), 0.5 * math.erfc(alpha / math.sqrt(2))
    assert np.mean(x[:, 1]) == pytest.approx(0.05 + 0.02 * phi / tail, rel=0.01)
    assert np.median(x[:, 2]) == pytest.approx(0.03, rel=0.02)
    assert np.std(np.log(x[:, 2])) == pytest.approx(0.2, rel=0.03)
    mass = NOMINAL.value("driveline.mass_vehicle")
    assert 0.8 * mass <= x[:, 3].min() and x[:, 3].max() <= 1.2 * mass
    assert np.mean(x[:, 3]) == pytest.approx(mass, rel=0.01)
    assert np.isfinite(x).all()


def _deadly_for_run_2(task):
    """evaluate, except that run 2 SIGKILLs its worker (module level: the pool pickles it by name)."""
    if task.run == 2:
        os.kill(os.getpid(), signal.SIGKILL)
    return evaluate(task)


def test_a_run_that_kills_its_worker_is_recorded_and_the_runs_beside_it_are_not(monkeypatch, tmp_path):
    """Run 2 SIGKILLs its worker every time: it is recorded as worker_died once it has
    broken the pool with nothing else in flight; the run that was beside it runs again
    (alone) and is ok. The forked workers see the patched evaluate."""
    from hm440.study import runner
    monkeypatch.setattr(runner, "evaluate", _deadly_for_run_2)
    study = load_study(study_file(tmp_path, runs=4))
    rows = list(runner.local_pool(tasks_of(study, study.samples(), str(tmp_path)), workers=2))
    by_run = {r["run"]: r for r in rows}
    assert sorted(by_run) == [0, 1, 2, 3] and len(rows) == 4
    assert by_run[2]["status"] == "worker_died" and "no other run in flight" in by_run[2]["reason"]
    assert all(by_run[k]["status"] == "ok" for k in (0, 1, 3))


def test_a_torn_last_line_is_cut_before_a_resume_appends(tmp_path):
    study = load_study(study_file(tmp_path, runs=3))
    out = tmp_path / "t"
    run_study(study, str(out), workers=1, progress=False, plots=False)
    whole = table(out)
    lines = (out / RUNS_FILE).read_text().splitlines(keepends=True)
    (out / RUNS_FILE).write_text("".join(lines[:1]) + lines[1][:25])      # run 1 torn, run 2 lost
    summary = run_study(study, str(out), workers=1, resume=True, progress=False, plots=False)
    assert summary["timing"]["runs_run"] == 2
    assert table(out) == whole and len(read_rows(str(out / RUNS_FILE))) == 3


def test_sobol_indices_of_an_additive_metric_are_its_variance_shares(tmp_path):
    """On the Saltelli design, a metric 2 u1 + u2 of two independent, equally spread factors
    has first-order = total indices 4/5 and 1/5 (Var(2 u1) = 4 Var(u2))."""
    from hm440.study.results import sobol
    study = load_study(study_file(tmp_path, runs=2048, sensitivity="sobol", parameters={
        "driveline.mass_vehicle": {"distribution": "uniform", "low": 0.8, "high": 1.2, "relative": True},
        "driveline.mass_load": {"distribution": "uniform", "low": 0.8, "high": 1.2, "relative": True}}))
    x = study.samples()
    assert study.sample_count == 2048 * 4 and x.shape == (2048 * 4, 2)
    np.testing.assert_array_equal(x[2 * 2048:3 * 2048, 1], x[:2048, 1])        # AB_1: A with B's column 1
    np.testing.assert_array_equal(x[2 * 2048:3 * 2048, 0], x[2048:2 * 2048, 0])
    u = x / np.array([NOMINAL.value("driveline.mass_vehicle"), NOMINAL.value("driveline.mass_load")])
    rows = [{"run": s, "sample": s, "scenario": "shift-12", "controller": "pid", "status": "ok",
             "duration_s": 2 * u[s, 0] + u[s, 1]} for s in range(study.sample_count)]
    # with every run complete (n a power of 2), the estimator is scipy's
    from scipy.stats import sobol_indices

    from hm440.study.results import saltelli_indices
    f = np.array([[r["duration_s"] for r in rows[k * 2048:(k + 1) * 2048]] for k in range(4)])
    ours = saltelli_indices(f[0], f[1], f[2:])
    theirs = sobol_indices(func={"f_A": f[0][None, :], "f_B": f[1][None, :], "f_AB": f[2:][:, None, :]}, n=2048)
    np.testing.assert_allclose(ours[0], theirs.first_order, rtol=1e-12)
    np.testing.assert_allclose(ours[1], theirs.total_order, rtol=1e-12)
    rows[5]["status"] = "incomplete"                        # a failed run drops its base position
    indices = {r["parameter"]: r for r in sobol(study, rows) if r["metric"] == "duration_s"}
    first = [indices[p]["first_order"] for p in ("driveline.mass_vehicle", "driveline.mass_load")]
    total = [indices[p]["total_order"] for p in ("driveline.mass_vehicle", "driveline.mass_load")]
    np.testing.assert_allclose(first, [0.8, 0.2], atol=0.05)
    np.testing.assert_allclose(total, [0.8, 0.2], atol=0.05)
    assert indices["driveline.mass_vehicle"]["n"] == 2047
    assert indices["driveline.mass_vehicle"]["first_order_low"] < 0.8 < indices["driveline.mass_vehicle"]["first_order_high"]


def test_a_sobol_study_runs_its_design_and_writes_the_indices(tmp_path):
    study = load_study(study_file(tmp_path, runs=8, sensitivity="sobol", parameters={
        "friction.mu_a": {"distribution": "normal", "mean": 0.0631, "sd": 0.003}}))
    summary = run_study(study, str(tmp_path / "s"), workers=2, progress=False, plots=False)
    assert summary["samples"] == 24 and summary["groups"][0]["runs"] == 24
    with open(tmp_path / "s" / "sobol.csv", newline="") as handle:
        indices = list(csv.DictReader(handle))
    assert {r["metric"] for r in indices} == set(study.metrics) and all(r["n"] == "8" for r in indices)
    assert "Sobol'" in (tmp_path / "s" / "sensitivity.md").read_text()
