"""``hm440-observer``: torque estimates for every element from speeds and commands only.

Subscribes /hm440/speeds and /hm440/pressure_command (what a TCU has), publishes
/hm440/torque_estimate (JointState, effort in N*m, element order c1 c2 c3 c4 b12
br) once per speeds message. The estimator is chosen by the ``estimator``
parameter; the seed's modified Thau observer is the only one so far.
"""
from __future__ import annotations

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState

from hm440_sim import topics
from hm440_sim.config import load_params
from hm440_sim.friction import ELEMENTS
from hm440_sim.powertrain import Variants
from hm440_ros.common import (OK, WARN, Health, declare, joint_state, publisher, stamp_seconds, subscription,
                                  validate_vector, with_sim_time)
from hm440_sim.scenario import load_scenario

from hm440_observer.thau import ThauObserver

ESTIMATORS = {"thau": ThauObserver}


class ObserverNode(Node):
    def __init__(self, **node_kwargs):
        super().__init__("hm440_observer", **with_sim_time(node_kwargs))
        estimator = declare(self, "estimator", "thau", "torque estimator", choices=tuple(ESTIMATORS))
        params_file = declare(self, "params_file", "", "physics parameter YAML ('' = packaged)")
        scenario = declare(self, "scenario", "", "scenario (its model variants); '' = defaults")
        variants = load_scenario(scenario).variants if scenario else Variants()
        self.estimator = ESTIMATORS[estimator](load_params(params_file or None), variants)
        self.recorders = declare(self, "wait_for_recorders", 0,
                                 "publish once this many recorders hear the estimates", 0, 100)
        self.waiting: list = []
        self.health = Health(self, "hm440_observer")
        self.commands = np.zeros(len(ELEMENTS))
        self.rejected = 0
        self.pub = publisher(self, JointState, topics.TORQUE_ESTIMATE)
        subscription(self, JointState, topics.SPEEDS, self.on_speeds)
        subscription(self, JointState, topics.PRESSURE_COMMAND, self.on_command)
        self.health.set(OK, "running", estimator=estimator)

    def on_command(self, msg: JointState):
        values, reason = validate_vector(msg, "position", ELEMENTS, -1e9, 1e9)
        if values is None:
            self.rejected += 1
            self.health.problem(WARN, f"ignored {topics.PRESSURE_COMMAND}: {reason}", rejected=self.rejected)
            return
        self.commands = values

    def on_speeds(self, msg: JointState):
        # a recorder that is not matched yet would miss the first estimates: hold them
        if self.pub.get_subscription_count() < self.recorders:
            self.waiting.append(msg)
            return
        while self.waiting:
            self.estimate(self.waiting.pop(0))
        self.estimate(msg)

    def estimate(self, msg: JointState):
        values, reason = validate_vector(msg, "velocity", topics.SPEED_NAMES, -topics.SPEED_LIMIT,
                                         topics.SPEED_LIMIT)
        if values is None:
            self.rejected += 1
            self.health.problem(WARN, f"ignored {topics.SPEEDS}: {reason}", rejected=self.rejected)
            return
        torques = self.estimator.update(stamp_seconds(msg.header.stamp), values, self.commands)
        self.pub.publish(joint_state(msg.header.stamp, ELEMENTS, effort=torques))


def main(argv=None):
    from hm440_ros.process import run_node
    return run_node(ObserverNode, argv)


if __name__ == "__main__":
    import sys
    sys.exit(main())
