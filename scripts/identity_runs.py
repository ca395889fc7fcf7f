"""The identity runs of issue 23: dump a checkout's closed-loop results, compare two dumps.

    PYTHONPATH=<checkout> NUMBA_CACHE_DIR=<its own cache> .venv/bin/python scripts/identity_runs.py dump OUT.pkl
    .venv/bin/python scripts/identity_runs.py compare BEFORE.pkl AFTER.pkl

Six shifts x open/pid/smc, smc@kalman and pid@thau, the scenarios' own controllers
(coastdown, drive-wot, flare-2-3, tieup-2-3, seed-5.1/2/3), the SMC on coastdown and
drive-wot, two mid-shift fallbacks of the SMC to the PID, and smc@kalman / pid /
drive-wot with noisy speeds and with noisy, lagged, quantised speeds: every trace value,
command, measured speed, gear, phase, event, shift record, estimate and controller
warning. ``compare`` prints each difference and which runs went through the compiled
loop before and after.
"""
import pickle
import sys
import time

import numpy as np


def dump(path):
    from hm440.closed_loop import run_closed_loop
    from hm440_sim.config import load_params
    from hm440_sim.friction import ELEMENTS
    from hm440_sim.scenario import load_scenario
    from hm440_tcu.controllers import Measurements, make_controller

    def pack(r):
        return dict(data=r.data, commands=r.commands, speeds=r.control_speeds,
                    gear=None if r.gear is None else r.gear.copy(),
                    target=None if r.target_gear is None else r.target_gear.copy(),
                    phase=None if r.phase is None else list(r.phase), events=[repr(e) for e in r.events],
                    shifts=[repr(s) for s in r.shifts], estimates=r.estimates,
                    warnings=list(getattr(r.tcu, "warnings", [])), fused=r.stats.get("fused_loop"))

    out = {}
    t0 = time.time()
    shifts = ["shift-12", "shift-23", "shift-34", "shift-43", "shift-32", "shift-21"]
    for name in shifts:
        for c in ["open", "pid", "smc"]:
            out[(name, c)] = pack(run_closed_loop(load_scenario(name), controller=c))
    for name in ["shift-12", "shift-32"]:
        out[(name, "smc@kalman")] = pack(run_closed_loop(load_scenario(name), controller="smc", estimator="kalman",
                                                         torques="estimate"))
        out[(name, "pid@thau")] = pack(run_closed_loop(load_scenario(name), controller="pid", estimator="thau"))
    for name in ["coastdown", "drive-wot", "flare-2-3", "tieup-2-3", "seed-5.1", "seed-5.2", "seed-5.3"]:
        out[(name, "own")] = pack(run_closed_loop(load_scenario(name)))
    for name in ["coastdown", "drive-wot"]:          # the SMC's power-off downshifts and upshifts, scheduled
        out[(name, "smc")] = pack(run_closed_loop(load_scenario(name), controller="smc"))
    # the SMC's mid-shift fallback (tests/test_torque_feedback.py)
    sc = load_scenario("shift-12")
    for after in (0.05, 0.2):
        tcu = make_controller("smc", load_params(), sc, 1e-3, "truth")
        t_bad = sc.shifts[0].t + after
        smc_step = tcu.step
        def step(m, smc_step=smc_step, t_bad=t_bad):
            bad = np.full(len(ELEMENTS), np.nan) if m.t >= t_bad else m.torque_truth
            return smc_step(Measurements(m.t, m.speeds, m.driver, None, bad))
        tcu.step = step
        out[("shift-12", f"fallback{after}")] = pack(run_closed_loop(sc, tcu=tcu))
    # sensor noise, lag and resolution (the truth tree's sensors), with estimators
    noisy = load_params().with_overrides({"sensors.speed_noise_sd": 0.05})
    rough = load_params().with_overrides({"sensors.speed_noise_sd": 0.02, "sensors.speed_resolution": 0.01,
                                          "sensors.speed_lag": 0.002})
    for tag, tree in (("noisy", noisy), ("rough", rough)):
        for name in ("shift-12", "shift-32"):
            out[(name, f"smc@kalman-{tag}")] = pack(run_closed_loop(load_scenario(name), tree, controller="smc",
                                                                    estimator="kalman", torques="estimate"))
            out[(name, f"pid-{tag}")] = pack(run_closed_loop(load_scenario(name), tree, controller="pid"))
        out[("drive-wot", f"own-{tag}")] = pack(run_closed_loop(load_scenario("drive-wot"), tree))
    pickle.dump(out, open(path, "wb"))
    print("dumped", len(out), "in", round(time.time() - t0, 1), "s")


def compare(before, after) -> int:
    a, b = pickle.load(open(before, "rb")), pickle.load(open(after, "rb"))
    bad = 0
    for k in a:
        if k not in b:
            print("missing", k)
            bad += 1
            continue
        for f, va in a[k].items():
            vb = b[k][f]
            if f == "fused":
                continue
            if isinstance(va, np.ndarray):
                same = vb is not None and va.shape == vb.shape and np.array_equal(va, vb, equal_nan=True)
            else:
                same = va == vb
            if not same:
                bad += 1
                comparable = isinstance(va, np.ndarray) and vb is not None and va.shape == vb.shape
                print("DIFF", k, f, np.nanmax(np.abs(va - vb)) if comparable else "")
        print(k, "fused", a[k].get("fused"), "->", b[k].get("fused"))
    print("differences:", bad)
    return 1 if bad else 0


if __name__ == "__main__":
    if len(sys.argv) == 3 and sys.argv[1] == "dump":
        dump(sys.argv[2])
    elif len(sys.argv) == 4 and sys.argv[1] == "compare":
        sys.exit(compare(sys.argv[2], sys.argv[3]))
    else:
        sys.exit(__doc__)
