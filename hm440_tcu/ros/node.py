"""``hm440-tcu``: the transmission control unit as a ROS 2 node (an adapter around one
registered controller, hm440_tcu.controllers).

Subscribes every state's /hm440/speeds and /hm440/driver, and whatever else its
controller declares it measures (``Controller.measures``: /hm440/torque_estimate,
/hm440/truth for oracle studies); publishes, for every state, /hm440/pressure_command stamped with
that state's stamp (the state it answers: what makes lockstep exact), /hm440/gear
(gear, target gear, shift phase code) and, on a change, /hm440/shift_event.

Lockstep: the answer to the state at t waits until every declared input stamped t
has arrived, in whatever order DDS delivers them (hm440_ros.pairing), however long that
takes (a WARN every ``wait_warn_s`` names what is missing): element torques are given up
only once their publisher has left the graph (a dead observer; the controller then goes
on without them), never for being late. Every message is validated on arrival: a bad
one is a WARN and its slot holds the last good value; a state whose inputs can no longer
complete (a lost or mismatched message) is given up once a newer one completes.
Realtime: every speeds message is answered at once with the newest of the other inputs.
"""
from __future__ import annotations

import json
import math
import time

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from hm440_ros.common import (LATEST_ONLY_QOS, OK, STREAM_QOS, WARN, CountedPublisher, Health, declare,
                              declare_params_tree, joint_state, stamp_from_ns, stamp_ns, steady_clock, subscription,
                              validate_vector, with_sim_time)
from hm440_ros.lifetime import alive_publishers
from hm440_ros.pairing import StampPairing
from hm440_sim import topics
from hm440_sim.friction import ELEMENTS
from hm440_sim.scenario import DRIVER_LIMITS, load_scenario

from ..controllers import DEFAULT_TORQUE_FEEDBACK, INPUTS, TORQUE_FEEDBACK, Measurements, check_controller, \
    controller_names, make_controller
from ..interface import DRIVER, SPEEDS, TORQUE_ESTIMATE, TORQUE_TRUTH, ShiftingController
from ..sequencer import PHASE_CODES

ANSWER_POLL_S = 0.05
KERNEL_PACKAGES = ("hm440_tcu",)        # whose compiled kernels the node loads before it listens
DRIVER_LOW, DRIVER_HIGH = ([DRIVER_LIMITS[n][i] for n in topics.DRIVER_NAMES] for i in (0, 1))
STATE_INPUTS = frozenset({SPEEDS, DRIVER})     # every state's own messages: always taken (the plant waits
                                               # for a TCU on both before it starts)
TORQUE_INPUTS = frozenset({TORQUE_ESTIMATE, TORQUE_TRUTH})     # never held: a bad or missing one is None


class TcuNode(Node):
    def __init__(self, **node_kwargs):
        super().__init__("hm440_tcu", **with_sim_time(node_kwargs))
        scenario_name = declare(self, "scenario", "seed-5.3", "scenario name or YAML path")
        belief = declare_params_tree(self, "the TCU's belief")
        controller = declare(self, "controller", "", "'' = the scenario's; or one of " + ", ".join(controller_names()))
        torques = declare(self, "torques", DEFAULT_TORQUE_FEEDBACK, "where a controller with torque feedback reads "
                          "them: truth (/hm440/truth, an oracle) or estimate (/hm440/torque_estimate)",
                          choices=tuple(TORQUE_FEEDBACK))
        rate_hz = declare(self, "rate_hz", 1000.0, "control rate, Hz (the plant's publish rate)", *topics.RATE_HZ_RANGE)
        self.realtime = declare(self, "mode", "lockstep", "lockstep: answer with the same-stamp inputs",
                                choices=("lockstep", "realtime")) == "realtime"
        self.recorders = declare(self, "wait_for_recorders", 0,
                                 "answer once this many recorders hear the gear topic", 0, 100)
        self.command_listeners = declare(self, "wait_for_command_subscribers", 1,
                                         "...and this many nodes the commands (plant, observer, recorders)", 0, 100)
        self.torque_timeout = declare(self, "torque_timeout_s", 0.5,
                                      "realtime: the oldest element torques it acts on, s of the state's time",
                                      0.001, 60.0)
        self.wait_warn = declare(self, "wait_warn_s", 5.0, "lockstep: a state waiting longer than this for its "
                                 "inputs is said (a WARN naming them), and again as often; it decides nothing",
                                 0.001, 3600.0)
        self.scenario = load_scenario(scenario_name)
        name = check_controller(controller or self.scenario.tcu.controller, self.scenario.path, "tcu.controller")
        self.logic = make_controller(name, belief, self.scenario, 1.0 / rate_hz, torques)
        self.measures = frozenset(self.logic.measures) | STATE_INPUTS
        self.health = Health(self, "hm440_tcu")
        self.health.load_kernels(KERNEL_PACKAGES)     # before it subscribes: the plant starts once it has
        # element torques come from another node: a state waits for them until their publisher
        # has left the graph (a dead observer must not stall the plant for ever); the controller
        # then goes on without them (the sliding-mode law hands the shift to the PID)
        self.pairing = StampPairing(self.measures, optional=self.measures & TORQUE_INPUTS, wait_s=math.inf)
        self.topic_of = {SPEEDS: topics.SPEEDS, DRIVER: topics.DRIVER, TORQUE_ESTIMATE: topics.TORQUE_ESTIMATE,
                         TORQUE_TRUTH: topics.TRUTH}
        self.publisher_seen: set = set()      # optional inputs whose publisher was in the graph
        self.waiting_warnings = (None, 0)     # (stamp waited on, WARNs said about it)
        self.torque_stamp = {name: None for name in TORQUE_INPUTS}     # realtime: the newest torques' stamps
        self.said_lost: set = set()           # torque inputs whose loss /diagnostics has been told
        self.newest_state_ns = None           # realtime: the newest state's stamp
        self.realtime_states: list = []       # realtime: the newest state, to answer with the newest inputs
        self.listeners_matched = False
        # the newest good value of every input (realtime; and what a bad message holds)
        self.latest = {DRIVER: self.scenario.driver_at(0.0), TORQUE_ESTIMATE: None, TORQUE_TRUTH: None}
        self.last_command = np.array(self.scenario.initial.actuator_states, dtype=float)
        self.rejected = 0
        self.answered = 0
        self.pub_command = CountedPublisher(self, self.health, JointState, topics.PRESSURE_COMMAND)
        self.pub_gear = CountedPublisher(self, self.health, JointState, topics.GEAR)
        self.pub_event = CountedPublisher(self, self.health, String, topics.SHIFT_EVENT)
        self.last_state = None
        # lockstep answers every state (deep, reliable queue); realtime controls from the
        # newest state only, like a TCU reading its sensors, so no backlog builds up
        qos = LATEST_ONLY_QOS if self.realtime else STREAM_QOS
        readers = {SPEEDS: self.read_speeds, DRIVER: self.read_driver, TORQUE_ESTIMATE: self.read_estimate,
                   TORQUE_TRUTH: self.read_truth}
        assert set(readers) == set(self.topic_of) == set(INPUTS)
        for input_name in sorted(self.measures):
            topic, read = self.topic_of[input_name], readers[input_name]
            subscription(self, JointState, topic,
                         lambda msg, n=input_name, tp=topic, r=read: self.on_input(n, tp, r, msg), qos)
        self.create_timer(ANSWER_POLL_S, self.watch, clock=steady_clock())
        self.health.set(OK, "running", controller=name, schedule=self.scenario.tcu.schedule,
                        measures=", ".join(sorted(self.measures)), torques=torques)

    # ------------------------------------------------------------------ inputs
    def read_speeds(self, msg):
        return validate_vector(msg, "velocity", topics.SPEED_NAMES, -topics.SPEED_LIMIT, topics.SPEED_LIMIT)

    def read_driver(self, msg):
        return validate_vector(msg, "position", topics.DRIVER_NAMES, DRIVER_LOW, DRIVER_HIGH)

    def read_estimate(self, msg):
        return validate_vector(msg, "effort", ELEMENTS, -topics.TORQUE_LIMIT, topics.TORQUE_LIMIT)

    def read_truth(self, msg):
        values, reason = validate_vector(msg, "position", topics.TRUTH_NAMES, -topics.TRUTH_LIMIT,
                                         topics.TRUTH_LIMIT)
        return (None, reason) if values is None else (values[topics.TRUTH_ELEMENT_TORQUES], None)

    def on_input(self, name: str, topic: str, read, msg: JointState):
        """Validate, then file by stamp (lockstep) or keep as the newest (realtime). A bad
        message's slot holds the last good value -- but element torques are never held: a
        bad one leaves its state without torques (and stays so if a good one follows for
        the same stamp: two publishers disagree)."""
        values, reason = read(msg)
        torques = name in TORQUE_INPUTS
        if torques and values is not None:
            self.publisher_seen.add(name)         # it has a publisher, whatever the graph said yet
        if values is None:
            self.rejected += 1
            self.health.problem(WARN, f"bad {topic}: {reason}; " + (
                "the controller goes on without element torques" if torques else "holding the last good value"),
                rejected=self.rejected)
        stamp = stamp_ns(msg.header.stamp)
        if name == SPEEDS and self.realtime:
            if self.newest_state_ns is not None and stamp < self.newest_state_ns:
                self.torque_stamp = dict.fromkeys(TORQUE_INPUTS)      # time went back (a bag looped)
            self.newest_state_ns = stamp
        if torques:
            ahead = self.realtime and self.newest_state_ns is not None and \
                stamp > self.newest_state_ns + self.torque_timeout * 1e9
            if ahead:       # torques of a state far beyond the newest: a bad clock or publisher
                self.rejected += 1
                self.health.problem(WARN, f"{topic} stamped {(stamp - self.newest_state_ns) / 1e9:.3f} s ahead of "
                                          f"the newest state: ignored", rejected=self.rejected)
            elif self.torque_stamp[name] is None or stamp >= self.torque_stamp[name]:     # the newest only
                self.latest[name] = values
                self.torque_stamp[name] = stamp
        elif values is not None and name != SPEEDS:
            self.latest[name] = values
        if not self.realtime:
            self.pairing.put(name, stamp, values, time.monotonic())
        elif name == SPEEDS:            # realtime controls from the newest state only
            self.realtime_states = [(stamp, {SPEEDS: values})]
        self.answer_pending()

    def watch(self):
        """Every ANSWER_POLL_S, lockstep: element torques whose publisher has left the graph are
        given up; a state waiting for its inputs is said every wait_warn_s. Then answer."""
        if not self.realtime:
            gone = set()
            for name in self.pairing.optional - self.pairing.lost:
                if alive_publishers(self, self.topic_of[name]) > 0:
                    self.publisher_seen.add(name)
                elif name in self.publisher_seen:
                    gone.add(name)
                    self.publisher_seen.discard(name)
            if gone:
                self.pairing.lose(gone)
            self.say_waiting()
        self.answer_pending()

    def say_waiting(self):
        waiting = self.pairing.oldest_waiting()
        if waiting is None or not self.listeners_matched:
            return
        stamp, missing = waiting
        first = self.pairing.arrived.get(stamp)
        said_for, said = self.waiting_warnings
        said = said if said_for == stamp else 0
        waited = time.monotonic() - first if first is not None else 0.0
        if missing and waited >= self.wait_warn * (said + 1):
            self.waiting_warnings = (stamp, said + 1)
            self.say(f"waiting {waited:.0f} s for {', '.join(self.topic_of[n] for n in sorted(missing))} of the "
                     f"state at {topics.seconds_of(stamp):.3f} s (lockstep waits while its publisher is in the graph)")

    def answer_pending(self):
        # a recorder that is not matched yet would miss the first answers (and the first shift
        # event, sent with the first answer: one in ~40 launches lost it); once all are there
        # the gate stays open (one leaving later must not stall the others)
        if not self.listeners_matched:
            if self.pub_command.get_subscription_count() < self.command_listeners or \
                    self.pub_gear.get_subscription_count() < self.recorders or \
                    self.pub_event.get_subscription_count() < self.recorders:
                return
            self.listeners_matched = True
        if self.realtime:
            ready, self.realtime_states = self.realtime_states, []
        else:
            before, waited = self.pairing.dropped, self.pairing.waited_out
            ready = self.pairing.take(time.monotonic())
            if self.pairing.waited_out > waited and self.pairing.lost != self.said_lost:
                self.said_lost = set(self.pairing.lost)     # once per loss, never lost in a flood of WARNs
                self.say(f"the publisher of {', '.join(self.topic_of[n] for n in sorted(self.pairing.lost))} has left "
                         "the graph: answering without element torques", without_torques=self.pairing.waited_out)
            elif not self.pairing.lost:
                self.said_lost = set()
            if self.pairing.dropped > before:
                self.health.problem(WARN, f"gave up {self.pairing.dropped - before} state(s) whose inputs never "
                                          f"all arrived ({', '.join(sorted(self.measures))})",
                                    unanswered=self.pairing.dropped)
        for stamp, inputs in ready:
            self.answer(stamp, inputs)

    def answer(self, stamp: int, inputs: dict):
        """The command for the state stamped ``stamp`` (held inputs fill any bad slot)."""
        held = {DRIVER: inputs.get(DRIVER) if inputs.get(DRIVER) is not None else self.latest[DRIVER]}
        for name in TORQUE_INPUTS:
            if not self.realtime:
                held[name] = inputs.get(name)
            else:       # the newest torques, unless older than torque_timeout_s of the state's time
                age = None if self.torque_stamp[name] is None else (stamp - self.torque_stamp[name]) / 1e9
                held[name] = self.latest[name] if age is not None and age <= self.torque_timeout else None
        speeds = inputs.get(SPEEDS)
        if speeds is None:          # a bad speeds message: nothing to control from
            command = self.last_command
        else:
            m = Measurements(topics.seconds_of(stamp), speeds, held[DRIVER], held[TORQUE_ESTIMATE],
                             held[TORQUE_TRUTH])
            command = np.asarray(self.logic.step(m), dtype=float)
            self.last_command = command
            while self.logic.warnings:          # the controller changed itself (a fallback)
                self.say(self.logic.warnings.pop(0))
        header_stamp = stamp_from_ns(stamp)
        self.pub_command.publish(joint_state(header_stamp, ELEMENTS, position=command))
        self.answered += 1
        if not isinstance(self.logic, ShiftingController):     # it decides no gear: nothing to say of one
            return
        self.pub_gear.publish(joint_state(header_stamp, topics.GEAR_NAMES, position=[
            topics.GEAR_CODES[self.logic.gear], topics.GEAR_CODES[self.logic.target_gear],
            PHASE_CODES.get(self.logic.phase, -1)]))
        state = (self.logic.gear, self.logic.target_gear, self.logic.phase)
        if state != self.last_state:
            self.last_state = state
            self.pub_event.publish(String(data=json.dumps(
                {"t": round(topics.seconds_of(stamp), 9), "gear": state[0], "target_gear": state[1],
                 "phase": state[2]})))

    def say(self, warning: str, **values):
        """A WARN that is always logged and published at once (Health.problem would fold it
        into a flood of bad-message WARNs); the level never drops."""
        self.health.log(WARN, warning)
        self.health.set(max(self.health.level, WARN), warning, publish_now=True, **values)

    def close(self):
        """The last status, with what was sent and answered (recorders compare the counts)."""
        self.health.set(self.health.level, f"stopped: {self.answered} states answered", publish_now=True,
                        answered=self.answered, unanswered=self.pairing.dropped,
                        late_inputs=self.pairing.late)


def main(argv=None):
    from hm440_ros.process import run_node
    return run_node(TcuNode, argv)


if __name__ == "__main__":
    import sys
    sys.exit(main())
