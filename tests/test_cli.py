"""The hm440 command line: ratios, sim outputs, bench, and one-line errors with exit code 2."""
import csv
import json

import pytest
from conftest import hm440

REQUIRED = (["t", "omega_engine", "omega_turbine", "omega_sun1", "omega_carrier1_ring2", "omega_sun2",
             "omega_carrier2_ring1", "vehicle_speed", "vehicle_accel", "jerk", "torque_output_shaft"]
            + [f"{q}_{e}" for q in ("pressure", "capacity", "torque", "mode")
               for e in ("c1", "c2", "c3", "c4", "b12", "br")])



def test_ratios_json():
    out = hm440("ratios", "--json")
    assert out.returncode == 0, out.stderr
    ratios = json.loads(out.stdout)
    assert set(ratios) == {"1", "2", "3", "4", "R", "sun1_per_turbine_2nd"}
    assert ratios["R"] < 0 < ratios["4"] < ratios["3"] < ratios["2"] < ratios["1"]


def test_sim_writes_trace_and_summary(seed53_cli_run):
    out, tmp_path = seed53_cli_run
    assert out.returncode == 0, out.stderr
    with open(tmp_path / "trace.csv") as handle:
        rows = list(csv.reader(handle))
    header = rows[0]
    for column in REQUIRED:
        assert column in header, column
    assert len(rows) - 1 == 20000               # one row per 1 ms output step
    assert float(rows[-1][header.index("t")]) == pytest.approx(20.0)
    summary = json.loads((tmp_path / "summary.json").read_text())
    speeds = summary["vehicle_speed_at_second_m_s"]
    assert list(speeds) == [str(s) for s in range(21)]
    assert speeds["20"] == pytest.approx(summary["final"]["vehicle_speed"], rel=1e-6)
    assert summary["final"]["mode_c4"] == "captured-static"


def write(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


@pytest.mark.parametrize("text, field", [
    ("duration: 5\nmodel: {friction: sticky}\n", "model.friction"),
    ("duration: 5\nactuators: {c9: [[0, 1]]}\n", "actuators.c9"),
    ("duration: 5\nmodel: {actuator: valve}\nactuators: {c2: [[0, 3.0]]}\n", "actuators.c2[0]"),
    ("duration: 5\ndriver: {throttle: [[1, 10], [0.5, 20]]}\n", "driver.throttle[1]"),
    ("duration: -1\n", "duration"),
    ("duration: 5\ninitial: {gear: 7}\n", "initial.gear"),
    ("duration: 5\nwheels: 4\n", "wheels"),
    ("duration: [5\n", "line"),
])
def test_bad_scenario_gives_one_line_and_exit_2(tmp_path, text, field):
    path = write(tmp_path, "bad.yaml", text)
    out = hm440("sim", path, "--out", str(tmp_path / "o"), "--no-plots", "--plant-only")
    assert out.returncode == 2
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and path in lines[0] and field in lines[0], out.stderr
    assert "Traceback" not in out.stderr


def test_bad_parameter_file_gives_one_line_and_exit_2(tmp_path):
    from hm440_sim.config import DEFAULT_PARAMS
    text = open(DEFAULT_PARAMS).read().replace("final_drive_ratio: {value: 2.84", "final_drive_ratio: {value: abc")
    path = write(tmp_path, "params.yaml", text)
    out = hm440("ratios", "--params", path)
    assert out.returncode == 2
    assert out.stderr.count("\n") == 1 and "driveline.final_drive_ratio" in out.stderr and path in out.stderr


@pytest.mark.parametrize("target", ["does-not-exist", "/nonexistent/x.yaml"])
def test_unknown_scenario_gives_exit_2(tmp_path, target):
    out = hm440("sim", target, "--out", str(tmp_path), "--no-plots", "--plant-only")
    assert out.returncode == 2 and "no such scenario" in out.stderr


def test_bench_json_reports_the_realtime_factor():
    """The report's keys, on shift-12 (2.5 s; the default seed-5.3 is 20 s: hm440 bench's)."""
    out = hm440("bench", "--json", "--plant-only", "--no-loops", "--scenario", "shift-12")
    assert out.returncode == 0, out.stderr
    report = json.loads(out.stdout)
    assert report["realtime_factor"] > 0
    assert set(report["plant"]["seconds"]) >= {"integration_with_trace", "startup_and_jit_load", "file_output"}
    assert "loops" not in report


def test_bench_times_each_loop_compiled_and_in_python():
    from hm440.bench import bench_loops, format_loops
    cases = bench_loops((("smc, noisy", "shift-12", "smc", "kalman", "estimate", {"sensors.speed_noise_sd": 0.05}),
                         ("thau", "shift-12", "pid", "thau", "truth", {})), repeats=1)
    assert [c["fused"] for c in cases] == [True, False]
    assert all(c["compiled_realtime_factor"] > 0 and c["python_realtime_factor"] > 0 for c in cases)
    assert "not compiled" in format_loops(cases).splitlines()[2]


def test_every_node_of_the_stack_reads_the_same_physics_file():
    """The plant, the TCU, the observer and the metrics node (ratios, detection, scoring)
    all get --physics."""
    from hm440.stack import NODES, StackOptions, node_parameters
    params = node_parameters(StackOptions(scenario="shift-12", physics_params="/some/physics.yaml", bag_dir="b"))
    assert {name: params[name]["params_file"] for name in NODES} == {name: "/some/physics.yaml" for name in NODES}
