"""``hm440-observer``: torque estimates for every element from speeds and commands only.

Subscribes /hm440/speeds and /hm440/pressure_command (what a TCU has), publishes
/hm440/torque_estimate (JointState, effort in N*m, element order c1 c2 c3 c4 b12
br) once per state, stamped with the state's stamp. ``estimator`` picks one of the
registry (hm440_observer.estimator), built on the observer's parameter tree (its
belief: ``params_file`` and ``params_overrides``). With ``wait_for_subscribers``
it subscribes only once that many nodes hear its estimates: a lockstep plant waits
for its speed readers, so none of its states goes by unestimated or unheard.

Pairing (hm440_ros.pairing.PreviousCommandPairing): the estimate of the state at
t_k uses the command that answered the state t_(k-1) -- the one the plant applied
over the step into t_k -- found by stamp, in whatever order DDS delivered the two
(lockstep: it waits for that command however late it comes, as the plant does; a DDS
repair of a sample sent before the match can take a while); in realtime the newest
command received. It listens to the commands first and to the speeds once its command
reader has matched the TCU's writer, so that the plant, which waits for its speed readers,
starts only once the observer will hear the answers. Every message is validated on
arrival; a bad one is a WARN: a bad command stands for the last good one (what the
plant holds), a state with bad speeds repeats the last estimate.
"""
from __future__ import annotations

import math

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState

from hm440_ros.common import (OK, WARN, CountedPublisher, Health, declare, declare_params_tree, joint_state,
                              stamp_from_ns, stamp_ns, steady_clock, subscription, validate_vector,
                              with_sim_time)
from hm440_ros.pairing import PreviousCommandPairing
from hm440_sim import topics
from hm440_sim.friction import ELEMENTS
from hm440_sim.powertrain import Variants
from hm440_sim.scenario import ACTUATOR_LIMITS, load_scenario

from ..estimator import DEFAULT_ESTIMATOR, estimator_names, make_estimator
from hm440_ros.pairing import DEFAULT_PATIENCE

KERNEL_PACKAGES = ("hm440_observer",)   # whose compiled kernels the node loads before it listens
LISTEN_POLL_S = 0.01            # how often the listeners' match is looked at, until they are all there


class ObserverNode(Node):
    def __init__(self, **node_kwargs):
        super().__init__("hm440_observer", **with_sim_time(node_kwargs))
        estimator = declare(self, "estimator", DEFAULT_ESTIMATOR, "torque estimator", choices=estimator_names())
        belief = declare_params_tree(self, "the observer's belief")
        scenario_name = declare(self, "scenario", "", "scenario (its model variants, initial actuator states); "
                                                      "'' = defaults")
        realtime = declare(self, "mode", "lockstep", "lockstep: pair each state with its command by stamp",
                           choices=("lockstep", "realtime")) == "realtime"
        scenario = load_scenario(scenario_name) if scenario_name else None
        variants = scenario.variants if scenario else Variants()
        self.estimator = make_estimator(estimator, belief, variants)
        initial = np.array(scenario.initial.actuator_states if scenario else np.zeros(len(ELEMENTS)), dtype=float)
        self.pairing = PreviousCommandPairing(initial, hold_latest=realtime,
                                              patience=DEFAULT_PATIENCE if realtime else math.inf)
        self.last_good = initial
        # a command obeys the bounds the plant checks it against
        self.command_limits = ACTUATOR_LIMITS[variants.actuator]
        self.listeners = declare(self, "wait_for_subscribers", 0,
                                 "listen (subscribe to speeds and commands) once this many nodes hear the "
                                 "estimates (recorders, a TCU that measures them)", 0, 100)
        self.torques = np.zeros(len(ELEMENTS))
        self.health = Health(self, "hm440_observer")
        self.health.load_kernels(KERNEL_PACKAGES)     # before it listens: the plant starts once it does
        self.rejected = 0
        self.pub = CountedPublisher(self, self.health, JointState, topics.TORQUE_ESTIMATE)
        self.estimator_name = estimator
        self.listen_timer = None
        if self.listeners_matched():
            self.listen()
        else:
            # nobody waits for the estimates, but the plant waits for its speed readers:
            # reading the speeds only once the listeners hear us makes it wait for them too
            self.health.set(OK, "waiting for listeners", estimator=estimator, listeners=self.listeners)
            self.listen_timer = self.create_timer(LISTEN_POLL_S, self.listen_when_matched, clock=steady_clock())

    def listeners_matched(self) -> bool:
        return self.pub.get_subscription_count() >= self.listeners

    def listen_when_matched(self):
        if self.listeners_matched():
            self.listen_timer.cancel()
            self.listen()

    def listen(self):
        """Subscribe to the commands, then (listen_to_speeds) to the speeds: from there every
        state gets its estimate."""
        self.command_sub = subscription(self, JointState, topics.PRESSURE_COMMAND, self.on_command)
        if self.commands_matched():
            self.listen_to_speeds()
        else:
            self.listen_timer = self.create_timer(LISTEN_POLL_S, self.listen_when_commands_matched,
                                                  clock=steady_clock())

    def commands_matched(self) -> bool:
        """Our command reader has matched a writer (the TCU's)."""
        return self.command_sub.handle.get_publisher_count() > 0

    def listen_when_commands_matched(self):
        if self.commands_matched():
            self.listen_timer.cancel()
            self.listen_to_speeds()

    def listen_to_speeds(self):
        subscription(self, JointState, topics.SPEEDS, self.on_speeds)
        self.health.set(OK, "running", estimator=self.estimator_name)

    def reject(self, topic: str, reason: str):
        self.rejected += 1
        self.health.problem(WARN, f"ignored {topic}: {reason}", rejected=self.rejected)

    def on_command(self, msg: JointState):
        values, reason = validate_vector(msg, "position", ELEMENTS, *self.command_limits)
        if values is None:              # the plant holds its last good command: so do we
            self.reject(topics.PRESSURE_COMMAND, reason)
            values = self.last_good
        self.last_good = values
        self.pairing.command(stamp_ns(msg.header.stamp), values)
        self.publish_ready(self.pairing.ready())

    def on_speeds(self, msg: JointState):
        values, reason = validate_vector(msg, "velocity", topics.SPEED_NAMES, -topics.SPEED_LIMIT,
                                         topics.SPEED_LIMIT)
        if values is None:          # the state still counts: its estimate repeats the last one
            self.reject(topics.SPEEDS, reason)
        held = self.pairing.held
        self.publish_ready(self.pairing.state(stamp_ns(msg.header.stamp), values))
        if self.pairing.held > held:
            self.health.problem(WARN, f"no command for {self.pairing.held} state(s): estimated with the last one",
                                unpaired=self.pairing.held)

    def publish_ready(self, paired: list):
        for stamp, speeds, command in paired:
            if speeds is not None:
                self.torques = self.estimator.update(topics.seconds_of(stamp), speeds, command)
            self.pub.publish(joint_state(stamp_from_ns(stamp), ELEMENTS, effort=self.torques))

    def close(self):
        """The last status, with what was sent (recorders compare the counts)."""
        self.health.set(self.health.level, "stopped", publish_now=True, unpaired=self.pairing.held)


def main(argv=None):
    from hm440_ros.process import run_node
    return run_node(ObserverNode, argv)


if __name__ == "__main__":
    import sys
    sys.exit(main())
