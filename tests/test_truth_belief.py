"""The plant's truth and the controller's belief are separate parameter trees (by default
the same file): an override of one reaches only the models built from it."""
from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import hm440

from hm440_sim.config import ConfigError, load_params, parse_assignments
from hm440_sim.friction import ELEMENTS
from hm440_sim.powertrain import Powertrain
from hm440_sim.scenario import load_scenario

NOMINAL_MU_A = load_params().value("friction.mu_a")
OTHER_MU_A = 0.09


def run(truth_sets=(), belief_sets=()):
    from hm440.closed_loop import run_closed_loop
    scenario = load_scenario("shift-12")
    truth = load_params(None, parse_assignments(truth_sets, "--set"))
    belief = load_params(None, parse_assignments(belief_sets, "--set-belief"))
    plant = Powertrain(truth, scenario.variants)
    return plant, run_closed_loop(scenario, truth, belief=belief, plant=plant, estimator="thau")


@pytest.fixture(scope="module")
def nominal():
    return run()


def test_overriding_mu_for_the_plant_changes_the_trace_and_leaves_the_tcu_and_observer_nominal(nominal):
    plant, r = run(truth_sets=[f"friction.mu_a={OTHER_MU_A}"])
    _, r0 = nominal
    assert plant.friction_law.mu_a == OTHER_MU_A
    assert r.tcu.family.element_model.law.mu_a == NOMINAL_MU_A           # the TCU's belief
    assert r.observer.mu0 == pytest.approx(NOMINAL_MU_A + load_params().value("friction.mu_b"))
    during = (r.column("t") > 1.0) & (r.column("t") < 1.8)                 # the 1-2 shift
    assert np.max(np.abs(r.column("vehicle_accel") - r0.column("vehicle_accel"))[during]) > 0.05
    assert json.loads(r.params_overrides) == {"friction.mu_a": OTHER_MU_A}


def test_overriding_the_belief_changes_only_the_commands(nominal):
    plant, r = run(belief_sets=[f"friction.mu_a={OTHER_MU_A}"])
    _, r0 = nominal
    assert plant.friction_law.mu_a == NOMINAL_MU_A                        # the plant is as it was
    assert r.tcu.family.element_model.law.mu_a == OTHER_MU_A
    assert r.params_overrides == "{}"                                     # the run's truth is the file
    before = r.control_t < 1.0                                            # the shift is commanded at 1 s
    np.testing.assert_array_equal(r.commands[before], r0.commands[before])
    rows = int(before.sum()) - 1          # the last row's jerk (central difference) sees the next one
    np.testing.assert_array_equal(r.data[:rows], r0.data[:rows])
    c2 = ELEMENTS.index("c2")
    # a larger believed mu asks for less pressure for the same torque
    shift = (r.control_t > 1.0) & (r.control_t < 1.3)
    assert np.mean(r.commands[shift, c2]) < 0.95 * np.mean(r0.commands[shift, c2])


def test_overrides_are_checked_by_name_and_kind():
    for text, message in [("friction.mu_x=1", "no such parameter"), ("friction=1", "not a parameter"),
                          ("friction.mu_a=abc", "expected a finite number"),
                          ("friction.mu_a=.nan", "expected a finite number"), ("mu_a", "NAME=VALUE"),
                          ("tcu.gear_elements.1=5", "expected a list")]:
        with pytest.raises(ConfigError, match=message) as info:
            load_params(None, parse_assignments([text], "--set"), source="--set")
        assert str(info.value).startswith("--set: ")


def test_the_command_line_sets_truth_and_belief(tmp_path):
    out = tmp_path / "run"
    done = hm440("sim", "shift-12", "--plant-only", "--no-plots", "--out", str(out),
                 "--set", f"friction.mu_a={OTHER_MU_A}", "--set-belief", "tcu.release_ramp=0.2")
    assert done.returncode == 0, done.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["params_overrides"] == {"friction.mu_a": OTHER_MU_A}     # the truth is what the run records
    bad = hm440("sim", "shift-12", "--plant-only", "--no-plots", "--out", str(out), "--set", "friction.mu_x=1")
    assert bad.returncode == 2 and bad.stderr.count("\n") == 1 and "friction.mu_x" in bad.stderr


def test_nodes_build_their_models_from_their_own_trees(ros_domain):
    """The plant node on its overrides, the TCU and observer nodes on theirs."""
    import rclpy
    from rclpy.parameter import Parameter

    from hm440_observer.ros.node import ObserverNode
    from hm440_sim.ros.plant_node import PlantNode
    from hm440_tcu.ros.node import TcuNode
    context = rclpy.Context()
    rclpy.init(context=context)
    nodes = []
    try:
        truth = [Parameter("scenario", value="shift-12"), Parameter("wait_for_subscribers", value=0),
                 Parameter("params_overrides", value=[f"friction.mu_a={OTHER_MU_A}"])]
        nodes.append(PlantNode(context=context, parameter_overrides=truth))
        nodes.append(TcuNode(context=context, parameter_overrides=[Parameter("scenario", value="shift-12")]))
        nodes.append(ObserverNode(context=context, parameter_overrides=[
            Parameter("scenario", value="shift-12"), Parameter("params_overrides", value=["friction.mu_b=0.06"])]))
        plant, tcu, observer = nodes
        assert plant.plant.friction_law.mu_a == OTHER_MU_A
        assert tcu.logic.family.element_model.law.mu_a == NOMINAL_MU_A
        assert observer.estimator.mu0 == pytest.approx(NOMINAL_MU_A + 0.06)
    finally:
        for node in nodes:
            node.destroy_node()
        rclpy.shutdown(context=context)
