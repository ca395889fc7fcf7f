"""hm440 report: tables and JSON from bags and sim folders, open vs closed loop."""
import json
import os

import pytest
from conftest import cli, closed_loop, hm440

BAG = os.path.join(os.path.dirname(__file__), "..", "bags", "shift-12-pid")



@pytest.fixture(scope="module")
def seed_folder(seed53_cli_run):
    out, folder = seed53_cli_run
    assert out.returncode == 0, out.stderr
    return str(folder)


def test_report_json_of_a_bag_has_the_stable_keys():
    out = cli("report", BAG, "--json")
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
    shifts = json.loads(cli("report", seed_folder, "--json").stdout)[os.path.basename(seed_folder)]
    assert [(s["from_gear"], s["to_gear"]) for s in shifts] == [("1", "2"), ("2", "3"), ("3", "4")]
    assert all(s["complete"] for s in shifts)


def test_two_runs_give_open_closed_reduction_tables(seed_folder, tmp_path):
    out = cli("report", seed_folder, BAG, "--figures", str(tmp_path))
    assert out.returncode == 0, out.stderr
    assert "reduction %" in out.stdout and "1-2 shift" in out.stdout
    assert os.path.exists(tmp_path / "shift-12-pid" / "shift_1-2.png")


def test_report_of_a_non_run_is_one_line_and_exit_2(tmp_path):
    out = hm440("report", str(tmp_path))
    assert out.returncode == 2 and len(out.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("shift", ["shift-12", "shift-23"])
def test_pid_cuts_map_and_output_torque_overshoot_at_least_in_half(shift):
    """Chapter 6's claim (Tables 6.2-6.3), on our plant: PID against our own open loop."""
    from hm440.report import run_from_result, score
    quality = {}
    for controller in ("open", "pid"):
        (q,) = score(run_from_result(closed_loop(shift, controller), controller))
        assert q["complete"]
        quality[controller] = q
    for key in ("map", "output_torque_overshoot_pct"):
        assert quality["pid"][key] < 0.5 * quality["open"][key], key


def _params_variant(path, edit):
    """A copy of the packaged parameter file with ``edit(raw)`` applied."""
    import yaml
    from hm440_sim.config import DEFAULT_PARAMS
    raw = yaml.safe_load(open(DEFAULT_PARAMS))
    edit(raw)
    path.write_text(yaml.safe_dump(raw))
    return str(path)


def _other_gearing(raw):
    """Other sun and pinion teeth on both planetary sets (same rings, same module):
    1st 2.857 instead of 2.921, 2nd 1.486 instead of 1.568."""
    g = raw["gearset"]
    for sun, pinion, teeth_sun, teeth_pinion in (("sun1", "pinion1", 22, 20), ("sun2", "pinion2", 36, 19)):
        module = g[f"radius_{sun}"]["value"] / g[f"teeth_{sun}"]["value"]
        g[f"teeth_{sun}"]["value"], g[f"teeth_{pinion}"]["value"] = teeth_sun, teeth_pinion
        g[f"radius_{sun}"]["value"], g[f"radius_{pinion}"]["value"] = teeth_sun * module, teeth_pinion * module


def test_a_bag_is_scored_with_the_gearing_its_recorder_noted(tmp_path):
    """The metrics node notes its parameter file in the bag's custom_data; the report
    detects with that file's ratios. The reference bag (packaged gearing) under another
    gearing never reaches the '2nd' ratio; --params puts the right file back."""
    import shutil

    import yaml
    from hm440_metrics.bag import PARAMS_FILE_KEY, read_metadata
    other = _params_variant(tmp_path / "other_gearing.yaml", _other_gearing)
    bag = tmp_path / "shift-12-pid"
    shutil.copytree(BAG, bag)
    meta_path = bag / "metadata.yaml"
    doc = yaml.safe_load(meta_path.read_text())
    doc["rosbag2_bagfile_information"]["custom_data"] = {PARAMS_FILE_KEY: other}
    meta_path.write_text(yaml.safe_dump(doc))
    assert read_metadata(bag)["custom_data"][PARAMS_FILE_KEY] == other

    def shift(*extra):
        out = cli("report", str(bag), "--json", *extra)
        assert out.returncode == 0, out.stderr
        [q] = json.loads(out.stdout)["shift-12-pid"]
        return q
    live = json.load(open(os.path.join(BAG, "shift_quality.json")))[0]
    assert not shift()["complete"]
    from hm440_sim.config import DEFAULT_PARAMS
    right = shift("--params", DEFAULT_PARAMS)
    assert right["complete"] and right["duration_s"] == pytest.approx(live["duration_s"], rel=1e-9)
    missing = cli("report", str(bag), "--params", str(tmp_path / "none.yaml"))
    assert missing.returncode != 0 and "none.yaml" in missing.stderr and "Traceback" not in missing.stderr
    os.remove(other)                    # the run's own file is not on this machine
    gone = cli("report", str(bag))
    assert gone.returncode != 0 and "Traceback" not in gone.stderr
    assert other in gone.stderr and "custom_data" in gone.stderr and "--params" in gone.stderr


def test_a_sim_result_records_its_parameter_file_and_is_scored_with_it(tmp_path):
    """summary.json keeps the plant's parameter file ('' for the packaged one); the
    report's scoring windows come from it: MAP over a 0.2 s window (2.1) of the same
    trace differs from the 0.1 s one."""
    import dataclasses

    from hm440.report import load_run, run_from_result, score
    from hm440_sim.simulate import write_outputs
    result = closed_loop("shift-12", "pid")
    assert result.params_file == ""                         # built from the packaged file

    def wider(raw):
        raw["metrics"]["scoring"]["map_window"]["value"] = 0.2
    variant = _params_variant(tmp_path / "wide_map.yaml", wider)
    relabelled = dataclasses.replace(result, params_file=variant)
    summary = write_outputs(relabelled, str(tmp_path / "run"))
    assert summary["params_file"] == variant
    assert load_run(str(tmp_path / "run")).params_file == variant
    [narrow] = score(run_from_result(result, "packaged"))
    [wide] = score(run_from_result(relabelled, "wide"))
    assert wide["duration_s"] == narrow["duration_s"]       # same detection thresholds
    assert wide["map"] != pytest.approx(narrow["map"], rel=1e-3)


def test_any_number_of_runs_side_by_side(tmp_path):
    """open, PID and SMC of one shift in one table, a column per run, each column the
    run's own score."""
    from hm440.report import load_run, score
    folders = []
    for controller in ("open", "pid", "smc"):
        folder = str(tmp_path / controller)
        out = cli("sim", "shift-32", "--plant-only", "--controller", controller, "--out", folder, "--no-plots")
        assert out.returncode == 0, out.stderr
        folders.append(folder)
    out = cli("report", *folders)
    assert out.returncode == 0, out.stderr
    lines = out.stdout.splitlines()
    assert lines[0] == "3-2 shift" and lines[1].split() == ["open", "pid", "smc"]
    peak_jerk = next(line for line in lines if line.startswith("Peak jerk"))
    expected = [f"{score(load_run(f))[0]['peak_jerk']:.2f}" for f in folders]
    assert peak_jerk.split()[-3:] == expected


def test_figures_of_detected_shifts_are_those_of_scored_ones(tmp_path):
    """The command line draws a run's figures from its detected shifts (no scoring): the
    same files, pixel for pixel, as from the scored shifts the report draws them from."""
    import numpy as np
    from PIL import Image

    from hm440.report import detect, figures, run_from_result, score
    run = run_from_result(closed_loop("shift-12", "pid"), "pid")
    drawn = {}
    for name, shifts in (("detected", detect(run)), ("scored", score(run))):
        drawn[name] = sorted(os.path.relpath(p, tmp_path / name) for p in figures(run, shifts, str(tmp_path / name)))
    assert drawn["detected"] == drawn["scored"] and "shift_1-2.png" in drawn["detected"]
    for png in drawn["detected"]:
        np.testing.assert_array_equal(np.asarray(Image.open(tmp_path / "detected" / png)),
                                      np.asarray(Image.open(tmp_path / "scored" / png)))


def test_bag_messages_read_in_place_are_what_rclpy_decodes():
    """The report reads a JointState's stamp and positions from its CDR bytes once the
    first message showed where they are: on every message of the reference bags, and on
    messages whose frame_id, names or length differ from the first, it gives exactly what
    rclpy decodes."""
    from types import SimpleNamespace

    import numpy as np
    from rclpy.serialization import deserialize_message, serialize_message
    from sensor_msgs.msg import JointState

    from hm440.report import _bag_decoders, _JointStates
    from hm440_metrics.bag import read_bag
    from hm440_sim import topics

    def check(decode, m, positions=True):
        stamp_ns, position = decode(m)
        msg = deserialize_message(m.data, JointState)
        assert stamp_ns == topics.ns_of_stamp(msg.header.stamp)
        np.testing.assert_array_equal(position, np.array(msg.position) if positions else position[:0])
    reference = os.path.join(os.path.dirname(BAG), "drive-wot-250hz")
    for bag in (BAG, reference):
        decoders = _bag_decoders(bag)
        for m in read_bag(bag, topics=list(decoders)):
            check(decoders[m.topic], m, decoders[m.topic]._positions)
        assert all(d._offset for d in decoders.values())            # every topic read in place
    decode = _JointStates("synthetic")
    unlike = [("ab", ["x", "yzw"], [1.0, -2.5], []), ("ab", ["x", "yzw"], [3.0, 4.0], []),
              ("abcd", ["x", "yzw"], [5.0, 6.0], []), ("ab", ["x"], [7.0], []),
              ("ab", ["x"], [8.0, 9.0], [1.0]),           # the first's length, its array 8 bytes earlier
              ("ab", ["x", "yzw"], [np.nan, np.inf], [])]
    for i, (frame, names, position, velocity) in enumerate(unlike):
        msg = JointState(name=names, position=position, velocity=velocity)
        msg.header.frame_id, msg.header.stamp.sec, msg.header.stamp.nanosec = frame, i, 1000 * i + 7
        check(decode, SimpleNamespace(data=serialize_message(msg), topic="synthetic", t_ns=i))
    assert decode._offset
