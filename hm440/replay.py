"""Re-simulate a recorded run: drive the plant from a bag's pressure commands alone.

The lockstep loop of closed_loop.py with the recorded commands as the controller
(closed_loop.RecordedCommands) and the recorded driver inputs: at every recorded
control step the plant applies the command the TCU sent for that state (held over
[t_k, t_k+1]), up to the first state whose command or driver input is not in the
bag. For a lockstep bag this is exactly what the live plant did, so the recomputed
speeds equal the recorded ones bit for bit. A realtime plant applied whatever
command was newest when it stepped, and its TCU answers only the newest state, so
a realtime bag replays only up to the first state left unanswered; over that span
the difference shows how far the live timing moved the trajectory.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hm440_sim import topics
from hm440_sim.config import ParamTree
from hm440_sim.friction import ELEMENTS
from hm440_sim.scenario import load_scenario

from .closed_loop import RecordedCommands, run_closed_loop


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

    from hm440_metrics.bag import BagError, read_bag
    scenario = load_scenario(scenario_name)
    by_topic = {topics.SPEEDS: {}, topics.PRESSURE_COMMAND: {}, topics.DRIVER: {}}
    for m in read_bag(bag_dir, topics=list(by_topic)):
        msg = deserialize_message(m.data, JointState)
        by_topic[m.topic][topics.ns_of_stamp(msg.header.stamp)] = msg
    speeds, commands, driver = (by_topic[t] for t in (topics.SPEEDS, topics.PRESSURE_COMMAND, topics.DRIVER))
    stamps = sorted(speeds)
    # the states whose command and driver input were recorded, up to the first gap
    replayable = 0
    for stamp in stamps[:-1]:
        if stamp not in commands or stamp not in driver:
            break
        if list(commands[stamp].name) != list(ELEMENTS):
            raise BagError(f"{bag_dir}: command at t = {stamp * 1e-9:.3f} s has element order "
                           f"{list(commands[stamp].name)}")
        replayable += 1
    recorded = {s: np.asarray(commands[s].position, dtype=float) for s in stamps[:replayable]}
    drive = {s: np.asarray(driver[s].position, dtype=float) for s in stamps[:replayable]}
    result = run_closed_loop(scenario, params, tcu=RecordedCommands(recorded), rate_hz=rate_hz,
                             driver_at=lambda t: drive[topics.stamp_ns_of(t)], stop_after=replayable)
    final = result.data[-1:, [result.columns.index(c) for c in topics.SPEED_COLUMNS]]
    resim = np.vstack([result.control_speeds, final]) if replayable else result.control_speeds
    kept = stamps[:len(resim)]
    return Replay(np.array([s * 1e-9 for s in kept]), np.array([speeds[s].velocity for s in kept]), resim)
