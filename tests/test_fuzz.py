"""Property-based fuzzing (issue 13): scenario and parameter files, every message a node
subscribes to, bag bytes and driver inputs. Never a traceback, never a hang, never a NaN:
a bad input is one ConfigError or BagError, a bad message a rejection."""
from __future__ import annotations

import copy
import functools
import math
import os
from collections import Counter

import numpy as np
import pytest
import yaml
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hm440_sim.config import DEFAULT_PARAMS, ConfigError, load_params
from hm440_sim.scenario import load_scenario, resolve

# HM440_FUZZ_EXAMPLES=2000 for a deep run (docs/reliability.md); CI runs 60 per property
EXAMPLES = int(os.environ.get("HM440_FUZZ_EXAMPLES", "60"))
SETTINGS = settings(max_examples=EXAMPLES, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
scalars = (st.none() | st.booleans() | st.integers(-10 ** 12, 10 ** 12) | st.floats(allow_nan=True)
           | st.text(max_size=12))
values = st.recursive(scalars, lambda kids: st.lists(kids, max_size=4) | st.dictionaries(st.text(max_size=8), kids,
                                                                                           max_size=4), max_leaves=12)
SHIFT12 = yaml.safe_load(open(resolve("shift-12")))
PARAMS = yaml.safe_load(open(DEFAULT_PARAMS))


def paths_of(doc, prefix=()):
    """Every path to a node of a nested dict/list document."""
    yield prefix
    if isinstance(doc, dict):
        for k, v in doc.items():
            yield from paths_of(v, prefix + (k,))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            yield from paths_of(v, prefix + (i,))


def replaced(doc, path, value):
    doc = copy.deepcopy(doc)
    if not path:
        return value
    node = doc
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value
    return doc


SCENARIO_PATHS = list(paths_of(SHIFT12))
PARAM_PATHS = [p for p in paths_of(PARAMS) if p and p[-1] == "value"] + list(paths_of(PARAMS))[:50]


def write(tmp_path, doc, name="f.yaml"):
    path = tmp_path / name
    try:
        path.write_text(yaml.safe_dump(doc) if not isinstance(doc, str) else doc)
    except (yaml.YAMLError, ValueError):
        path.write_text(repr(doc))
    return str(path)


@SETTINGS
@given(path=st.sampled_from(SCENARIO_PATHS), value=values)
def test_a_mutated_scenario_loads_or_says_which_field(tmp_path, path, value):
    try:
        scenario = load_scenario(write(tmp_path, replaced(SHIFT12, path, value)))
    except ConfigError:
        return
    from hm440_tcu.controllers import check_controller
    try:
        check_controller(scenario.tcu.controller, scenario.path, "tcu.controller")
    except ConfigError:
        return
    assert math.isfinite(scenario.duration)


@SETTINGS
@given(text=st.text(max_size=300))
def test_any_text_as_a_scenario_is_loaded_or_refused_in_one_line(tmp_path, text):
    try:
        load_scenario(write(tmp_path, text, "t.yaml"))
    except ConfigError as exc:
        assert "\n" not in str(exc)


@SETTINGS
@given(path=st.sampled_from(PARAM_PATHS), value=values)
def test_a_mutated_parameter_file_builds_every_model_or_says_which_field(tmp_path, path, value):
    from hm440_metrics.quality import ScoringSettings
    from hm440_metrics.shifts import DetectionSettings
    from hm440_observer.estimator import make_estimator
    from hm440_sim.kinematics import Kinematics
    from hm440_sim.powertrain import Powertrain
    from hm440_tcu.controllers import make_controller
    scenario = load_scenario("shift-12")
    try:
        tree = load_params(write(tmp_path, replaced(PARAMS, path, value), "p.yaml"))
        plant = Powertrain(tree, scenario.variants)
        make_controller("pid", tree, scenario, 1e-3)
        make_controller("open", tree, scenario, 1e-3)
        make_estimator("thau", tree)
        Kinematics.from_params(tree), DetectionSettings.from_params(tree), ScoringSettings.from_params(tree)
    except ConfigError:
        return
    assert all(math.isfinite(v) for v in plant.ratios().values())


# --------------------------------------------------------------------------- messages

names = st.lists(st.sampled_from(["engine", "turbine", "c1", "c2", "x", "", "throttle", "sun1", "wheel"]),
                 max_size=9) | st.sampled_from([None])
numbers = st.lists(st.floats(allow_nan=True, allow_infinity=True) | st.floats(-1e4, 1e4), max_size=60)
stamps = st.tuples(st.integers(0, 2 ** 31 - 1), st.integers(0, 999_999_999))


@pytest.fixture(scope="module")
def nodes(module_ros_domain):
    import rclpy
    from rclpy.parameter import Parameter

    from hm440_observer.ros.node import ObserverNode
    from hm440_sim.ros.plant_node import PlantNode
    from hm440_tcu.ros.node import TcuNode
    context = rclpy.Context()
    rclpy.init(context=context)
    made = {"plant": PlantNode(context=context, parameter_overrides=[
                Parameter("scenario", value="shift-12"), Parameter("mode", value="realtime")]),
            "tcu": TcuNode(context=context, parameter_overrides=[Parameter("scenario", value="shift-12")]),
            "observer": ObserverNode(context=context, parameter_overrides=[Parameter("scenario", value="shift-12")])}
    yield made
    for node in made.values():
        node.destroy_node()
    rclpy.shutdown(context=context)


def joint_state(stamp, name, fields):
    from sensor_msgs.msg import JointState
    msg = JointState()
    msg.header.stamp.sec, msg.header.stamp.nanosec = stamp
    from hm440_sim import topics
    msg.name = list(name) if name is not None else list(topics.SPEED_NAMES)
    for field, vals in fields.items():
        setattr(msg, field, [float(v) for v in vals])
    return msg


@SETTINGS
@given(stamp=stamps, name=names, position=numbers, velocity=numbers, effort=numbers)
def test_no_message_can_break_a_node(nodes, stamp, name, position, velocity, effort):
    from std_msgs.msg import Header

    from hm440_sim import topics
    from hm440_tcu.interface import DRIVER, SPEEDS, TORQUE_ESTIMATE, TORQUE_TRUTH
    msg = joint_state(stamp, name, {"position": position, "velocity": velocity, "effort": effort})
    plant, tcu, observer = nodes["plant"], nodes["tcu"], nodes["observer"]
    plant.on_command(msg)
    plant.on_recorded(Header(stamp=msg.header.stamp, frame_id="fuzz"))
    readers = {SPEEDS: tcu.read_speeds, DRIVER: tcu.read_driver, TORQUE_ESTIMATE: tcu.read_estimate,
               TORQUE_TRUTH: tcu.read_truth}
    for input_name, read in readers.items():
        tcu.on_input(input_name, topics.SPEEDS, read, msg)
    observer.on_speeds(msg)
    observer.on_command(msg)
    assert np.all(np.isfinite(plant.command)) and np.all(np.isfinite(tcu.last_command))
    assert np.all(np.isfinite(observer.torques))
    assert len(tcu.pairing.pending) <= tcu.pairing.capacity


# --------------------------------------------------------------------------- bags

REFERENCE = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "bags", "shift-12-pid")


@SETTINGS
@given(edits=st.lists(st.tuples(st.floats(0.0, 1.0), st.integers(0, 255)), min_size=1, max_size=8),
       cut=st.none() | st.floats(0.0, 1.0))
def test_damaged_bag_bytes_are_read_or_refused(tmp_path_factory, edits, cut):
    import shutil

    from hm440_metrics.bag import BagError, bag_file_name, read_bag, scan_bag
    from hm440_metrics.bagtools import bag_info
    bag = tmp_path_factory.mktemp("fuzzbag") / "shift-12-pid"
    shutil.copytree(REFERENCE, bag)
    f = bag / bag_file_name(bag)
    data = bytearray(f.read_bytes())
    for where, byte in edits:
        data[int(where * (len(data) - 1))] = byte
    if cut is not None:
        del data[int(cut * len(data)):]
    f.write_bytes(bytes(data))
    whole = recording()
    try:        # a bag read whole is the recording: every damage is caught (CRCs), never read as data
        assert Counter(map(message_key, read_bag(str(bag)))) == whole
    except BagError as exc:
        assert str(bag) in str(exc), exc                         # the error names the bag
    try:        # a scan keeps messages of the recording only, and says if it lost any
        scan = scan_bag(str(bag))
        kept = Counter(map(message_key, scan.messages))
        assert not kept - whole
        assert kept == whole or scan.corrupt_chunks or not scan.complete
    except BagError as exc:
        assert str(bag) in str(exc), exc
    try:        # the counts never exceed the recording's, and one short of it says why
        info = bag_info(str(bag))
        assert info["message_count"] <= sum(whole.values())
        assert info["message_count"] == sum(whole.values()) or not info["intact"] or info["truncated_bytes"]
    except BagError as exc:
        assert str(bag) in str(exc), exc


def message_key(m):
    return m.topic, m.t_ns, bytes(m.data)


@functools.lru_cache(maxsize=1)
def recording():
    """The reference bag's messages, as a multiset of (topic, log time, bytes)."""
    from hm440_metrics.bag import read_bag
    return Counter(map(message_key, read_bag(REFERENCE)))


# --------------------------------------------------------------------------- drives

@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2 ** 31 - 1))
def test_random_driver_inputs_never_give_nan_or_over_rev(seed):
    from hm440.reliability import check_run, random_driver_scenario
    from hm440_sim.powertrain import Powertrain, Variants
    plant = Powertrain(None, Variants(friction="woods", shaft="compliant", actuator="fast"))
    problem, top = check_run(random_driver_scenario(seed, duration=2.0), plant)
    assert problem == "" and top < plant.ep.rev_limit
