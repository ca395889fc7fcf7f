"""hm440 report: tables and JSON from bags and sim folders, open vs closed loop."""
import json
import os

import pytest
from conftest import closed_loop, hm440

BAG = os.path.join(os.path.dirname(__file__), "..", "bags", "shift-12-pid")



@pytest.fixture(scope="module")
def seed_folder(seed53_cli_run):
    out, folder = seed53_cli_run
    assert out.returncode == 0, out.stderr
    return str(folder)


def test_report_json_of_a_bag_has_the_stable_keys():
    out = hm440("report", BAG, "--json")
    assert out.returncode == 0, out.stderr
    shifts = json.loads(out.stdout)["shift-12-pid"]
    assert len(shifts) == 1
    q = shifts[0]
    for key in ("from_gear", "to_gear", "duration_s", "map", "vdv", "vdv_weighted", "peak_jerk",
                "output_torque_overshoot_pct", "oncoming_torque_overshoot_pct", "oncoming_torque_oscillations"):
        assert key in q, key
    assert (q["from_gear"], q["to_gear"], q["oncoming"]) == ("1", "2", "c2")
    # the same numbers the live metrics node published
    live = json.load(open(os.path.join(BAG, "shift_quality.json")))[0]
    for key in ("duration_s", "map", "vdv", "peak_jerk", "output_torque_overshoot_pct"):
        assert q[key] == pytest.approx(live[key], rel=1e-9), key


def test_report_of_a_sim_folder_finds_the_three_upshifts(seed_folder):
    shifts = json.loads(hm440("report", seed_folder, "--json").stdout)[os.path.basename(seed_folder)]
    assert [(s["from_gear"], s["to_gear"]) for s in shifts] == [("1", "2"), ("2", "3"), ("3", "4")]
    assert all(s["complete"] for s in shifts)


def test_two_runs_give_open_closed_reduction_tables(seed_folder, tmp_path):
    out = hm440("report", seed_folder, BAG, "--figures", str(tmp_path))
    assert out.returncode == 0, out.stderr
    assert "reduction %" in out.stdout and "1-2 shift" in out.stdout
    assert os.path.exists(tmp_path / "shift-12-pid" / "shift_1-2.png")


def test_report_of_a_non_run_is_one_line_and_exit_2(tmp_path):
    out = hm440("report", str(tmp_path))
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("shift", ["shift-12", "shift-23"])
def test_pid_cuts_map_and_output_torque_overshoot_at_least_in_half(shift):
    """Chapter 6's claim (Tables 6.2-6.3), on our plant: PID against our own open loop."""
    from hm440_metrics.report import run_from_result, score
    quality = {}
    for controller in ("open", "pid"):
        (q,) = score(run_from_result(closed_loop(shift, controller), controller))
        assert q["complete"]
        quality[controller] = q
    for key in ("map", "output_torque_overshoot_pct"):
        assert quality["pid"][key] < 0.5 * quality["open"][key], key
