"""Fault injection (issue 13): each kind does what hm440_sim/faults.py says, from a scenario
or the command line, and a faulty run is scored like any other."""
from __future__ import annotations

import math

import numpy as np
import pytest
from conftest import hm440

from hm440_sim.config import ConfigError
from hm440_sim.faults import Faults, parse_fault
from hm440_sim.friction import ELEMENTS
from hm440_sim.scenario import load_scenario
from hm440_sim.topics import SPEED_NAMES

TURBINE, C2 = SPEED_NAMES.index("turbine"), ELEMENTS.index("c2")


def run_with(*specs, capture=None):
    from hm440.closed_loop import run_closed_loop
    scenario = load_scenario("shift-12")
    scenario.faults = tuple(parse_fault(s, "--fault", "f") for s in specs)
    seen = []
    r = run_closed_loop(scenario, estimator="thau", speed_filter=lambda t, y: seen.append((t, y.copy())) or y)
    return r, seen


@pytest.fixture(scope="module")
def nominal():
    return run_with()


def true_speeds(r):
    """The plant's speeds at the start of each control step (what the sensors measure)."""
    cols = [r.columns.index(f"omega_{n}") for n in SPEED_NAMES]
    rows = r.data[:, cols]
    return np.vstack([r.control_speeds[:1], rows[:-1]])


def test_sensor_noise_has_its_sigma_and_leaves_the_truth_exact(nominal):
    r, seen = run_with("sensor_noise:signal=turbine,sigma=0.5,seed=3")
    measured = np.array([y for _, y in seen])
    error = measured[:, TURBINE] - true_speeds(r)[:, TURBINE]
    assert np.std(error) == pytest.approx(0.5, rel=0.05) and abs(np.mean(error)) < 0.05
    others = [j for j in range(len(SPEED_NAMES)) if j != TURBINE]
    np.testing.assert_array_equal(measured[:, others], true_speeds(r)[:, others])
    assert np.all(np.isfinite(r.data)) and r.shifts and math.isfinite(r.shifts[0].t_lockup)


def test_a_stuck_sensor_holds_and_a_dropout_reads_nan_which_the_tcu_rides_out():
    r, seen = run_with("sensor_stuck:signal=turbine,t=1.1,duration=0.1")
    window = [y[TURBINE] for t, y in seen if 1.1 <= t < 1.2 - 1e-9]
    assert len(window) == 100 and len(set(window)) == 1
    r, seen = run_with("sensor_dropout:signal=turbine,t=1.1,duration=0.02")
    dropped = [t for t, y in seen if math.isnan(y[TURBINE])]
    assert len(dropped) == 20
    k0 = int(np.searchsorted(r.control_t, dropped[0] - 1e-9))
    held = r.commands[k0:k0 + 20]                              # each step held the last command
    assert np.all(held == r.commands[k0 - 1]) and not np.all(r.commands[k0 + 20] == r.commands[k0 - 1])
    assert np.all(np.isfinite(r.data)) and np.all(np.isfinite(r.estimates))
    assert math.isfinite(r.shifts[0].t_lockup)                 # the shift still completes


def test_valve_faults_act_on_the_actuator_command():
    f = Faults([parse_fault("valve_stuck:element=c2,t=0.002,duration=0.002", "x", "f"),
                parse_fault("valve_leak:element=b12,fraction=0.25", "x", "f"),
                parse_fault("pressure_offset:element=c1,offset=-5e4", "x", "f")], 1e-3)
    out = [f.actuated(k * 1e-3, [1e5 * k] * 6) for k in range(6)]
    assert [o[C2] for o in out] == [0.0, 1e5, 2e5, 2e5, 4e5, 5e5]      # held over [2, 4) ms
    assert out[4][ELEMENTS.index("b12")] == pytest.approx(0.75 * 4e5)
    assert out[4][0] == pytest.approx(4e5 - 5e4)


def test_a_leaking_band_holds_less_pressure_and_the_plant_feels_it(nominal):
    """B12 holds through the 1-2 at holding pressure: a 20 % leak leaves it 80 %."""
    r, _ = run_with("valve_leak:element=b12,fraction=0.2")
    late = r.column("t") > 2.3
    ratio = np.mean(r.column("pressure_b12")[late]) / np.mean(nominal[0].column("pressure_b12")[late])
    assert ratio == pytest.approx(0.8, rel=1e-6)


def test_wear_scales_the_elements_friction():
    """C2's capacity is P A r n mu(slip) (4.79, 6.11) times the wear's scale, row by row."""
    from hm440_sim.config import load_params
    from hm440_sim.friction import FrictionLaw
    r, _ = run_with("wear:element=c2,mu_scale=0.7")
    c2 = load_params().section("friction").sub("elements").sub("c2")
    arn = c2.number("area") * c2.number("radius") * c2.number("surfaces")
    law = FrictionLaw.from_params(load_params())
    p, cap, slip = r.column("pressure_c2"), r.column("capacity_c2"), r.column("slip_c2")
    on = p > 1e4
    expected = p[on] * arn * np.array([law.coefficient(s) for s in slip[on]])
    np.testing.assert_allclose(cap[on] / expected, 0.7, rtol=1e-9)


def test_the_link_delays_and_loses_commands_deterministically():
    f = Faults([parse_fault("command_delay:delay=0.003", "x", "f")], 1e-3, [9.0] * 6)
    out = [f.deliver(k * 1e-3, [float(k)] * 6)[0] for k in range(6)]
    assert out == [9.0, 9.0, 9.0, 0.0, 1.0, 2.0]
    a = Faults([parse_fault("command_loss:probability=0.3,seed=7", "x", "f")], 1e-3)
    b = Faults([parse_fault("command_loss:probability=0.3,seed=7", "x", "f")], 1e-3)
    got = [a.deliver(k * 1e-3, [float(k)] * 6)[0] for k in range(1000)]
    assert got == [b.deliver(k * 1e-3, [float(k)] * 6)[0] for k in range(1000)]
    assert 250 < a.lost < 350 and all(g <= k for k, g in enumerate(got))


def test_a_tcu_outage_holds_the_last_command_then_the_link_fail_safe_releases_every_element():
    """command_outage from 2 ms for 10 ms with a 5 ms link timeout: the command of 1 ms holds
    for 4 steps, the fail-safe releases (-1: the valve drains) from the 5th silent step until
    the first command after the outage, in simulated time only."""
    f = Faults([parse_fault("command_outage:t=0.002,duration=0.010", "x", "f")], 1e-3, [9.0] * 6,
               command_timeout=0.005, released=-1.0)
    out = [f.deliver(k * 1e-3, [float(k)] * 6)[0] for k in range(15)]
    assert out == [0.0, 1.0, 1.0, 1.0, 1.0, 1.0, -1.0, -1.0, -1.0, -1.0, -1.0, -1.0, 12.0, 13.0, 14.0]
    assert f.lost == 10 and f.failsafe_entries == 1 and not f.failsafe


def test_a_delayed_link_shifts_the_pressures_by_the_delay(tmp_path):
    """Replayed profiles (no feedback): with the link 10 ms late, C2's pressure is the
    nominal one 10 ms later, to the step."""
    import yaml

    from hm440.closed_loop import run_closed_loop
    from hm440_sim.scenario import resolve
    raw = yaml.safe_load(open(resolve("shift-12")))
    raw.update(duration=1.5, tcu={"controller": "profile"},
               actuators={"c1": [[0, 1.0e6]], "b12": [[0, 1.0e6]], "c2": [[0, 0], [1.0, 0], [1.0, 4.0e5]]})
    path = tmp_path / "step.yaml"
    path.write_text(yaml.safe_dump(raw))
    rises = []
    for faults in ([], [{"kind": "command_delay", "delay": 0.01}]):
        path.write_text(yaml.safe_dump({**raw, "faults": faults}))
        r = run_closed_loop(load_scenario(str(path)))
        rises.append(r.column("t")[np.argmax(r.column("pressure_c2") > 1e5)])
    assert rises[1] - rises[0] == pytest.approx(0.01, abs=1e-9)


@pytest.mark.parametrize("spec,field,message", [
    ("sensor_noise:signal=turbine", "sigma", "needs sigma"),
    ("wear:element=c9,mu_scale=0.5", "element", "expected one of"),
    ("valve_leak:element=c2,fraction=1.5", "fraction", "outside"),
    ("bogus:x=1", "kind", "expected one of"),
    ("valve_leak:element=c2,fraction=0.2,when=1", "when", "not a key"),
])
def test_a_bad_fault_names_its_field(spec, field, message):
    with pytest.raises(ConfigError, match=f"{field}: .*{message}"):
        parse_fault(spec, "--fault", "--fault[0]")


def test_the_command_line_injects_faults_and_refuses_bad_ones(tmp_path):
    ok = hm440("sim", "shift-12", "--plant-only", "--no-plots", "--out", str(tmp_path / "a"),
               "--fault", "sensor_noise:signal=turbine,sigma=0.2", "--fault", "wear:element=c2,mu_scale=0.9")
    assert ok.returncode == 0, ok.stderr
    bad = hm440("sim", "shift-12", "--plant-only", "--no-plots", "--out", str(tmp_path / "b"),
                "--fault", "wear:element=c2")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "mu_scale" in bad.stderr


def test_the_stack_injects_the_same_faults_as_the_closed_loop(tmp_path, ros_domain):
    """Noise draws are per control step from the fault's seed: the in-process stack publishes
    the very speeds the ROS-free loop measured."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from hm440.stack import StackOptions, run_in_process
    from hm440_metrics.bag import read_bag
    from hm440_sim import topics
    spec = "sensor_noise:signal=turbine,sigma=0.5,seed=11"
    bag = str(tmp_path / "bag")
    run_in_process(StackOptions(scenario="shift-12", out_dir=str(tmp_path / "out"), bag_dir=bag, faults=(spec,)))
    published = [deserialize_message(m.data, JointState).velocity for m in read_bag(bag, topics=[topics.SPEEDS])]
    r, seen = run_with(spec)
    np.testing.assert_array_equal(np.array(published[:len(seen)]), np.array([y for _, y in seen]))
