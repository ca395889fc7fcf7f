"""``hm440-tcu``: the transmission control unit as a ROS 2 node (adapter around tcu.py).

Subscribes /hm440/speeds and /hm440/driver (throttle); publishes, for every
speeds message, /hm440/pressure_command stamped with that message's stamp (the
state it answers -- what makes lockstep exact) and /hm440/gear (gear, target
gear, shift phase code). The answer to the state at t uses the driver inputs of
the same t: if they have not arrived yet the answer waits for them, so the
result does not depend on the order DDS delivers the two topics.

``controller`` picks the shift control: ``profile`` replays the scenario's
actuator profiles (the seed's open-loop experiments), ``open`` the calibrated
open-loop shift profiles, ``pid`` the PID controllers of Table 6.1.
"""
from __future__ import annotations

import json

import numpy as np
from rclpy.node import Node
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from hm440_sim import topics
from hm440_sim.config import load_params
from hm440_sim.friction import ELEMENTS
from hm440_ros.common import (LATEST_ONLY_QOS, OK, STREAM_QOS, WARN, Health, declare, joint_state, publisher,
                                  stamp_ns, stamp_seconds, steady_clock, subscription, validate_vector, with_sim_time)
from hm440_sim.scenario import TCU_CONTROLLERS, TcuSettings, load_scenario

from hm440_tcu.sequencer import PHASE_CODES



class ProfileController:
    """Replays the scenario's actuator profiles (held over each control step)."""

    def __init__(self, scenario):
        self.scenario = scenario
        self.gear = scenario.initial.gear
        if self.gear == "N" and scenario.shifts:
            self.gear = scenario.shifts[0].from_gear     # the seed's "immediate engagement of 1st"
        self.target_gear = self.gear
        self.phase = "idle"

    def step(self, t, speeds, throttle):
        for s in self.scenario.shifts:
            if s.t <= t:
                self.gear = self.target_gear = s.to_gear
        return np.array([np.interp(t, *self.scenario.actuators[e]) for e in ELEMENTS])


class TcuNode(Node):
    def __init__(self, **node_kwargs):
        super().__init__("hm440_tcu", **with_sim_time(node_kwargs))
        scenario_name = declare(self, "scenario", "seed-5.3", "scenario name or YAML path")
        params_file = declare(self, "params_file", "", "physics/TCU parameter YAML ('' = packaged)")
        controller = declare(self, "controller", "", "'' = the scenario's; or profile | open | pid",
                             choices=("",) + TCU_CONTROLLERS)
        rate_hz = declare(self, "rate_hz", 1000.0, "control rate, Hz (the plant's publish rate)", 1.0, 5000.0)
        self.realtime = declare(self, "mode", "lockstep", "lockstep: answer with the same-stamp driver input",
                                choices=("lockstep", "realtime")) == "realtime"
        self.recorders = declare(self, "wait_for_recorders", 0,
                                 "answer once this many recorders hear the gear topic", 0, 100)
        self.command_listeners = declare(self, "wait_for_command_subscribers", 1,
                                         "...and this many nodes the commands (plant, observer, recorders)", 0, 100)
        self.scenario = load_scenario(scenario_name)
        settings = self.scenario.tcu or TcuSettings()
        if controller:
            settings = TcuSettings(controller=controller, schedule=settings.schedule)
        self.settings = settings
        if settings.controller == "profile":
            self.logic = ProfileController(self.scenario)
        else:
            from hm440_tcu.tcu import TransmissionControlUnit
            self.logic = TransmissionControlUnit(load_params(params_file or None), settings, self.scenario.shifts,
                                                 self.scenario.initial.gear, 1.0 / rate_hz)
        self.health = Health(self, "hm440_tcu")
        self.driver: dict[int, float] = {}
        self.latest_throttle = float(self.scenario.driver["throttle"][1][0])
        self.pending: list[JointState] = []
        self.last_command = np.array(self.scenario.initial.actuator_states, dtype=float)
        self.rejected = 0
        self.answered = 0
        self.pub_command = publisher(self, JointState, topics.PRESSURE_COMMAND)
        self.pub_gear = publisher(self, JointState, topics.GEAR)
        self.pub_event = publisher(self, String, topics.SHIFT_EVENT)
        self.last_state = None
        # lockstep answers every state (deep, reliable queue); realtime controls from the
        # newest state only, like a TCU reading its sensors, so no backlog builds up
        qos = LATEST_ONLY_QOS if self.realtime else STREAM_QOS
        subscription(self, JointState, topics.SPEEDS, self.on_speeds, qos)
        subscription(self, JointState, topics.DRIVER, self.on_driver, qos)
        self.create_timer(0.05, self.answer_pending, clock=steady_clock())
        self.health.set(OK, "running", controller=settings.controller, schedule=settings.schedule)

    def on_driver(self, msg: JointState):
        values, reason = validate_vector(msg, "position", topics.DRIVER_NAMES, -1e3, 1e3)
        if values is None:
            self.rejected += 1
            self.health.problem(WARN, f"ignored {topics.DRIVER}: {reason}", rejected=self.rejected)
            return
        self.latest_throttle = float(values[0])
        self.driver[stamp_ns(msg.header.stamp)] = float(values[0])
        self.answer_pending()

    def on_speeds(self, msg: JointState):
        self.pending.append(msg)
        self.answer_pending()

    def answer_pending(self):
        # a recorder that is not matched yet would miss the first answers
        if self.pub_command.get_subscription_count() < self.command_listeners or \
                self.pub_gear.get_subscription_count() < self.recorders:
            return
        while self.pending:
            msg = self.pending[0]
            stamp = stamp_ns(msg.header.stamp)
            if self.realtime:
                throttle = self.latest_throttle
            elif stamp in self.driver:
                throttle = self.driver.pop(stamp)
            else:
                return                 # lockstep: wait for this instant's driver input
            self.pending.pop(0)
            for old in [s for s in self.driver if s < stamp]:
                del self.driver[old]
            self.answer(msg, throttle)

    def answer(self, msg: JointState, throttle: float):
        t = stamp_seconds(msg.header.stamp)
        speeds, reason = validate_vector(msg, "velocity", topics.SPEED_NAMES, -topics.SPEED_LIMIT,
                                         topics.SPEED_LIMIT)
        if speeds is None:
            self.rejected += 1
            self.health.problem(WARN, f"bad {topics.SPEEDS}: {reason}; repeating the last command",
                                rejected=self.rejected)
            command = self.last_command
        else:
            command = np.asarray(self.logic.step(t, speeds, throttle), dtype=float)
            self.last_command = command
        self.pub_command.publish(joint_state(msg.header.stamp, ELEMENTS, position=command))
        self.pub_gear.publish(joint_state(msg.header.stamp, topics.GEAR_NAMES, position=[
            topics.GEAR_CODES[self.logic.gear], topics.GEAR_CODES[self.logic.target_gear],
            PHASE_CODES.get(self.logic.phase, -1)]))
        state = (self.logic.gear, self.logic.target_gear, self.logic.phase)
        if state != self.last_state:
            self.last_state = state
            self.pub_event.publish(String(data=json.dumps(
                {"t": round(t, 9), "gear": state[0], "target_gear": state[1], "phase": state[2]})))
        self.answered += 1


def main(argv=None):
    from hm440_ros.process import run_node
    return run_node(TcuNode, argv)


if __name__ == "__main__":
    import sys
    sys.exit(main())
