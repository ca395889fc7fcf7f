"""Speed sensors (hm440_sim/sensors.py): a first-order lag, noise and a resolution on what
the TCU and the observer measure; exact by default; the truth never changes."""
from __future__ import annotations

import math

import numpy as np
import pytest

from hm440_sim.config import load_params
from hm440_sim.sensors import SensorSettings, SpeedSensors

PERIOD = 1e-3


def sensors(noise=0.0, resolution=0.0, lag=0.0, seed=0):
    return SpeedSensors(SensorSettings(noise, resolution, lag, seed), PERIOD)


def test_the_packaged_sensors_are_exact():
    s = SpeedSensors.from_params(load_params(), PERIOD)
    x = np.array([100.0, 90.1234567, 0.0, -5.5, 1e-9, 33.3, 7.0])
    assert s.ideal and s.measure(0.0, x) is x


def test_the_lag_follows_a_step_as_the_closed_form():
    """x steps 0 -> 100 rad/s and is held: y_n = 100 (1 - exp(-n T / tau)) exactly."""
    tau = 0.005
    s = sensors(lag=tau)
    s.measure(0.0, np.zeros(7))
    for n in range(1, 31):
        y = s.measure(n * PERIOD, np.full(7, 100.0))
        assert y[0] == pytest.approx(100.0 * (1.0 - math.exp(-n * PERIOD / tau)), rel=1e-12)
    assert y[0] == pytest.approx(100.0 * (1 - math.exp(-6)), rel=1e-12)        # 6 tau: 99.75 %


def test_the_noise_has_its_sigma_and_no_bias_and_its_seed_repeats_it():
    a, b = sensors(noise=0.5, seed=3), sensors(noise=0.5, seed=3)
    x = np.full(7, 50.0)
    m = np.array([a.measure(0.0, x) for _ in range(4000)])
    assert np.std(m - 50.0) == pytest.approx(0.5, rel=0.03) and abs(np.mean(m - 50.0)) < 0.02
    np.testing.assert_array_equal(m[:10], [b.measure(0.0, x) for _ in range(10)])
    assert not np.array_equal(m[:10], [sensors(noise=0.5, seed=4).measure(0.0, x) for _ in range(10)])


def test_the_resolution_reads_whole_steps_within_half_a_step():
    s = sensors(resolution=0.1)
    x = np.linspace(-3.0, 3.0, 7) + 0.0371
    m = s.measure(0.0, x)
    np.testing.assert_allclose(m / 0.1, np.round(m / 0.1), atol=1e-9)
    assert np.max(np.abs(m - x)) <= 0.05 + 1e-12


def test_a_closed_loop_with_real_sensors_measures_them_and_the_truth_stays_exact():
    """On shift-12 PID: the measured speeds lag and scatter about the trace's; the trace is
    the plant's own; the shift still completes."""
    from hm440.closed_loop import run_closed_loop
    from hm440_sim.scenario import load_scenario
    truth = load_params(overrides={"sensors.speed_noise_sd": 0.05, "sensors.speed_resolution": 0.1,
                                   "sensors.speed_lag": 0.002})
    r = run_closed_loop(load_scenario("shift-12"), truth, "pid")
    cols = [r.columns.index(f"omega_{n}") for n in ("engine", "turbine", "sun1", "carrier1_ring2", "sun2",
                                                    "carrier2_ring1", "wheel")]
    true_at_steps = np.vstack([r.control_speeds[:1], r.data[:-1, cols]])       # the state each step measured
    error = r.control_speeds - true_at_steps
    steady = slice(100, 900)                                                    # in 1st, before the shift
    assert 0.03 < np.std(error[steady, 6]) < 0.2                               # noise + resolution on the wheel
    np.testing.assert_allclose(r.control_speeds / 0.1, np.round(r.control_speeds / 0.1), atol=1e-6)
    assert np.all(np.isfinite(r.data)) and r.shifts and math.isfinite(r.shifts[0].t_lockup)


def test_the_stack_measures_through_the_same_sensors_as_the_closed_loop(tmp_path, ros_domain):
    """The plant node's sensors are the closed loop's: the in-process stack publishes the very
    speeds the ROS-free loop measured (lag, noise and resolution from the truth's seed)."""
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from hm440.closed_loop import run_closed_loop
    from hm440.stack import StackOptions, run_in_process
    from hm440_metrics.bag import read_bag
    from hm440_sim import topics
    from hm440_sim.scenario import load_scenario
    overrides = (("sensors.speed_noise_sd", 0.05), ("sensors.speed_resolution", 0.1), ("sensors.speed_lag", 0.002))
    bag = str(tmp_path / "bag")
    run_in_process(StackOptions(scenario="shift-12", out_dir=str(tmp_path / "out"), bag_dir=bag,
                                truth_overrides=tuple(f"{k}={v}" for k, v in overrides)))
    published = np.array([deserialize_message(m.data, JointState).velocity
                          for m in read_bag(bag, topics=[topics.SPEEDS])])
    loop = run_closed_loop(load_scenario("shift-12"), load_params(overrides=overrides), "pid")
    np.testing.assert_array_equal(published[:len(loop.control_speeds)], loop.control_speeds)


def test_a_parameter_file_without_the_sensors_section_has_exact_sensors():
    import copy

    from hm440_sim.config import ParamTree
    params = load_params()
    raw = copy.deepcopy(dict(params.raw))
    del raw["sensors"]
    assert SensorSettings.from_params(ParamTree(params.path, raw)).ideal
