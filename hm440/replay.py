"""Re-simulate a recorded run: drive the plant from a bag's pressure commands alone.

Open-loop replay: the plant starts from the scenario's initial state and, at
every recorded control step, applies the command the TCU sent for that state
(the command stamped t_k is held over [t_k, t_k+1]) with the recorded driver
inputs. For a lockstep bag this is exactly what the live plant did, so the
recomputed speeds equal the recorded ones bit for bit; for a realtime bag it
shows how far the zero-order-hold timing of the live run moved the trajectory.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hm440_sim import topics
from hm440_sim.config import ParamTree
from hm440_sim.friction import ELEMENTS
from hm440_sim.powertrain import COLUMNS
from hm440_sim.scenario import load_scenario
from hm440_sim.simulate import build_plant

SPEED_INDEX = [COLUMNS.index(c) for c in topics.SPEED_COLUMNS]


@dataclass
class Replay:
    t: np.ndarray                 # control instants of the recorded states (s)
    recorded: np.ndarray          # recorded speeds, SPEED_NAMES order (rad/s)
    resimulated: np.ndarray       # speeds of the replayed plant at the same instants

    @property
    def max_abs_error(self) -> float:
        return float(np.max(np.abs(self.recorded - self.resimulated))) if len(self.t) else 0.0


def resimulate(bag_dir: str, scenario_name: str, params: ParamTree | None = None,
               rate_hz: float = 1000.0) -> Replay:
    from rclpy.serialization import deserialize_message
    from sensor_msgs.msg import JointState

    from hm440_metrics.bag import read_bag

    from hm440_ros.common import stamp_ns
    scenario = load_scenario(scenario_name)
    plant = build_plant(scenario, params)
    substeps = int(round(1.0 / (rate_hz * plant.time_step)))
    by_topic = {topics.SPEEDS: {}, topics.PRESSURE_COMMAND: {}, topics.DRIVER: {}}
    for m in read_bag(bag_dir, topics=list(by_topic)):
        msg = deserialize_message(m.data, JointState)
        by_topic[m.topic][stamp_ns(msg.header.stamp)] = msg
    stamps = sorted(by_topic[topics.SPEEDS])
    state = plant.initial_state(scenario.initial)
    recorded, resim, times = [], [], []
    row = np.zeros((substeps, len(COLUMNS)))
    for k, stamp in enumerate(stamps):
        speeds = np.array(by_topic[topics.SPEEDS][stamp].velocity)
        if k > 0:
            resim.append(row[-1, SPEED_INDEX].copy())
        else:
            resim.append(plant.observe(state, list(by_topic[topics.DRIVER][stamp].position),
                                       scenario.initial.actuator_states)[SPEED_INDEX])
        recorded.append(speeds)
        times.append(stamp * 1e-9)
        command = by_topic[topics.PRESSURE_COMMAND].get(stamp)
        driver = by_topic[topics.DRIVER].get(stamp)
        if command is None or driver is None or k == len(stamps) - 1:
            break
        if list(command.name) != list(ELEMENTS):
            raise ValueError(f"{bag_dir}: command at t = {stamp * 1e-9:.3f} s has element order {command.name}")
        plant.step(state, substeps, list(driver.position), list(command.position), row)
    return Replay(np.array(times), np.array(recorded), np.array(resim))
