"""``hm440-plant``: the powertrain as a ROS 2 node (a thin adapter around Powertrain).

Publishes /clock and, every control step, the measured shaft speeds, the driver
inputs and the ground truth (topics.py); applies /hm440/pressure_command.

Timing modes:

* ``lockstep`` -- the plant publishes the state at t_k and advances to t_k+1
  only with the TCU's command stamped t_k. Deterministic: the same scenario
  gives the same messages, in one process or many, however slow any node is --
  no wall-clock timeout decides anything. With ``wait_for_recorders``
  it also publishes no state more than ``recorder_window_steps`` beyond the
  latest one every acknowledging recorder holds (/hm440/recorded,
  hm440_metrics.ros.recorder; the slowest sets the pace): a recorder short of CPU
  slows the run instead of losing messages from a full queue. At the end the plant
  exits (exit_ready) only once the recorders hold the final state: DDS repairs lost
  samples from the writer, so a process that leaves early takes the states still in
  flight with it. A wait is said (a WARN on /diagnostics and in the log every
  ``wait_warn_s``, naming whom the plant waits for) and lasts until the answer comes;
  the plant stops with an error (exit code 1) only when the TCU it waits for has left
  the graph (its process ended, or DDS declared it gone), and stops waiting for a
  recorder that has left (a WARN: its bag misses the rest). A TCU failure to study is
  a fault (``command_outage``, ``command_loss``: hm440_sim.faults), in simulated time:
  the link's fail-safe then releases every element after ``link.command_timeout`` of
  simulated time without a command.
* ``realtime`` -- a steady-clock timer advances one control step per period
  (``realtime_factor`` 1.0 = wall speed, 0 = as fast as possible) with the
  latest valid command held (zero-order hold), as a TCU on a vehicle bus sees it.
  With subscribers to wait for, the timer starts at the TCU's first answer to the
  first state, as lockstep's first step does: a TCU still matching the listeners of
  its commands must not spend the run's first second under the fail-safe.

Bad commands (NaN/inf, negative, wrong length, other element order) are
rejected with a WARN on /diagnostics and the last good command is held. In realtime,
if no valid command arrives for ``command_timeout_s`` wall seconds (default the truth's
``link.command_timeout``; for the first command, before which the plant does not step,
``first_command_timeout_s``, since a TCU answers only once it has discovered its
listeners), the plant applies its fail-safe -- every element released (neutral: no
tie-up is possible, the car coasts) -- and reports ERROR on /diagnostics until
commands return; the run then exits with code 1.
"""
from __future__ import annotations

import numpy as np
from rclpy.node import Node
from rosgraph_msgs.msg import Clock as ClockMsg
from sensor_msgs.msg import JointState
from std_msgs.msg import Header

from hm440_ros.lifetime import alive_publishers, gone_nodes
from hm440_ros.exit_codes import FAILED as EXIT_FAILED
from hm440_ros.exit_codes import UNTRUSTED as EXIT_UNTRUSTED
from hm440_ros.common import (ERROR, OK, WARN, CountedPublisher, Health, declare, declare_params_tree, joint_state,
                              stamp_from_seconds, stamp_ns, steady_clock, subscription, validate_vector, wall_time)
from hm440_sim import topics
from hm440_sim.faults import Faults, parse_fault, wear_scale
from hm440_sim.friction import ELEMENTS
from hm440_sim.hybrid import STAT_EVENTS
from hm440_sim.powertrain import COLUMNS, Powertrain
from hm440_sim.scenario import ACTUATOR_LIMITS, ACTUATOR_RELEASED, load_scenario
from hm440_sim.sensors import SpeedSensors
from hm440_sim.simulate import finite_rows, make_result, write_outputs

from .flow_control import RecorderGate

MODES = ("lockstep", "realtime")
KERNEL_PACKAGES = ()            # the plant's kernels are its stepper's, loaded by its warm step below
START_POLL_S = 0.02
START_SETTLE_S = 0.1            # graph matched: a moment for the readers to match our writers too (a
                                # sample one missed is repaired within the writers' heartbeat anyway)
START_WAIT_WARN_S = 10.0        # not all matched after this long: say who is missing (and again as often)
MAX_CATCH_UP_STEPS = 5
WATCHDOG_PERIOD_S = 0.05


class PlantNode(Node):
    def __init__(self, **node_kwargs):
        super().__init__("hm440_plant", **node_kwargs)
        p = self.parameters = {
            "scenario": declare(self, "scenario", "seed-5.3", "scenario name or YAML path"),
            "mode": declare(self, "mode", "lockstep", "timing mode", choices=MODES),
            "rate_hz": declare(self, "rate_hz", 1000.0, "control/publish rate, Hz", *topics.RATE_HZ_RANGE),
            "realtime_factor": declare(self, "realtime_factor", 1.0,
                                       "realtime mode: simulated s per wall s (0 = as fast as possible)",
                                       *topics.REALTIME_FACTOR_RANGE),
            "first_command_timeout_s": declare(self, "first_command_timeout_s", 10.0,
                                               "realtime: command_timeout_s for the first command (the plant "
                                               "has not stepped yet): a TCU answers once it has discovered "
                                               "every listener of its commands, which can take seconds on a "
                                               "loaded machine", 0.001, 3600.0),
            "wait_for_subscribers": declare(self, "wait_for_subscribers", 1,
                                            "start once this many nodes subscribe to the speeds", 0, 100),
            "wait_for_recorders": declare(self, "wait_for_recorders", 0,
                                          "...and this many recorders to the commands, gear and estimates "
                                          "(lockstep: and keep within recorder_window_steps of them)", 0, 100),
            "truth_consumers": declare(self, "truth_consumers", 0,
                                       "start once this many nodes besides the recorders subscribe to the truth "
                                       "(a TCU that measures the true torques)", 0, 100),
            "recorder_window_steps": declare(self, "recorder_window_steps", 200,
                                             "lockstep: states the plant may publish beyond the latest one the "
                                             "recorders acknowledged (well below the 2000-message queues; at "
                                             "least 10: a recorder acknowledges every 20 stream messages, about "
                                             "3 steps)", 10, 1000),
            "wait_warn_s": declare(self, "wait_warn_s", 5.0,
                                   "lockstep: a wait for the TCU or a recorder longer than this is said (a WARN "
                                   "naming whom the plant waits for), and again as often; it decides nothing",
                                   0.001, 3600.0),
            "trace_out": declare(self, "trace_out", "", "folder for trace.csv and summary.json ('' = none)"),
        }
        self.health = Health(self, "hm440_plant", stamp=lambda: stamp_from_seconds(self.state.t if self.state else 0.0))
        self.state = None
        self.scenario = load_scenario(p["scenario"])
        extra = declare(self, "faults", [""], "faults added to the scenario's (KIND:key=value,..., hm440_sim.faults)")
        faults = self.scenario.faults + tuple(parse_fault(text, "parameter faults", f"faults[{i}]")
                                              for i, text in enumerate(t for t in extra if t))
        truth = declare_params_tree(self, "the plant's truth")
        link_timeout = truth.section("link").number("command_timeout", positive=True)
        p["command_timeout_s"] = declare(self, "command_timeout_s", link_timeout,
                                         "realtime: wall seconds without a valid command before the fail-safe "
                                         "(default: the truth's link.command_timeout)", 0.001, 3600.0)
        # the final status is a WARN when more of the states than this went unanswered by the
        # TCU: the scoring's own threshold (metrics.scoring.tcu_missed_warn_pct), one owner
        self.unanswered_warn_fraction = truth.section("metrics").sub("scoring").number(
            "tcu_missed_warn_pct", minimum=0.0, maximum=100.0) / 100.0
        self.plant = Powertrain(truth, self.scenario.variants,
                                wear=wear_scale(faults))
        try:
            self.substeps = self.plant.substeps_for(p["rate_hz"])
        except ValueError as exc:
            raise ValueError(f"parameter rate_hz: {exc}") from None
        self.control_period = self.substeps * self.plant.time_step
        self.n_control = int(round(self.scenario.duration / self.control_period))
        self.faults = Faults(faults, self.control_period, self.scenario.initial.actuator_states, link_timeout,
                             ACTUATOR_RELEASED[self.scenario.variants.actuator])
        self.sensors = SpeedSensors.from_params(self.plant.params, self.control_period, self.faults)
        self.state = self.plant.initial_state(self.scenario.initial)
        # compile (or load) the plant's code now, not inside the first timed step
        warm = self.state.copy()
        self.plant.observe(warm, self.driver_inputs(warm.t), self.scenario.initial.actuator_states)
        self.plant.step(warm, 1, self.driver_inputs(warm.t), self.scenario.initial.actuator_states,
                        np.zeros((1, len(COLUMNS))))
        self.health.load_kernels(KERNEL_PACKAGES)      # (a compilation from here on is counted)
        self.trace = np.zeros((self.n_control * self.substeps, len(COLUMNS)))
        self.rows = 0
        self.k = 0                                  # control steps taken
        self.state_stamp_ns, self.driver_now = None, None   # of the last published state (publish_state)
        self.command = np.array(self.scenario.initial.actuator_states, dtype=float)
        # a live command obeys the same bounds as a scenario's actuator profile
        self.command_limits = ACTUATOR_LIMITS[self.scenario.variants.actuator]
        self.rejected = 0
        self.stale_commands = 0
        self.late_commands = 0                      # arrived after the run ended
        self.commands_valid = 0                     # valid commands applied
        self.unanswered = 0                         # published states the TCU never answered
        self.exit_code = 0                          # run_node's (hm440_ros.exit_codes)
        self.recorder_lost = False                  # lockstep: a recorder waited for left the graph
        self.final_warnings = 0                     # said while waiting for the recorders at the end
        self.failsafe = False
        self.failsafe_entries = 0                   # times the (realtime, wall-clock) fail-safe was entered
        self.link_failsafe = False                  # the link's fail-safe (an injected fault) said engaged
        self.started = False
        self.on_start = None            # called once the plant starts stepping
        self.done = False
        self.done_wall = None
        self.last_valid_wall = None
        self.wait_warnings = 0                      # said during the wait for the TCU in progress
        self.tcu_seen = False                       # lockstep: a TCU's command publisher was in the graph
        self.published_wall: dict[int, float] = {}
        self.published_stamps: list[int] = []       # of every state, in order (k -> stamp)
        self.answered_ns = None                     # lockstep: latest state the TCU answered
        # flow control with the recorders (lockstep only)
        self.gate = RecorderGate(self.published_stamps, p["wait_for_recorders"], p["recorder_window_steps"],
                                 p["wait_warn_s"], p["mode"] == "lockstep", wall_time,
                                 lambda message, **values: self.health.problem(WARN, message, **values))
        self.latencies: list[float] = []
        self.publish_walls: list[float] = []
        self.wall_start = None

        self.pub_clock = CountedPublisher(self, self.health, ClockMsg, topics.CLOCK)
        self.pub_speeds = CountedPublisher(self, self.health, JointState, topics.SPEEDS)
        self.pub_driver = CountedPublisher(self, self.health, JointState, topics.DRIVER)
        self.pub_truth = CountedPublisher(self, self.health, JointState, topics.TRUTH)
        subscription(self, JointState, topics.PRESSURE_COMMAND, self.on_command)
        subscription(self, Header, topics.RECORDED, self.on_recorded)
        self.start_timer = self.create_timer(START_POLL_S, self.try_start, clock=steady_clock())
        self.watchdog = self.create_timer(WATCHDOG_PERIOD_S, self.watch, clock=steady_clock())
        self.step_timer = None
        self.awaiting_first_command = False       # realtime: the clock waits for the TCU's first answer
        self.ready_since = None
        self.waiting_since = wall_time()
        self.start_warnings = 0
        self.health.set(OK, "waiting for subscribers", mode=p["mode"], scenario=self.scenario.name)

    # ------------------------------------------------------------------ start
    def graph_shortfall(self) -> list[str]:
        """Who must hear the first state and is not matched yet ([] = everyone is): our own
        publishers by their writer-side match counts, the TCU's topics by the graph."""
        p = self.parameters
        recorders = p["wait_for_recorders"]
        consumers = p["wait_for_subscribers"]       # TCU, observer, ... each on sim time
        tcu = 1 if consumers else 0
        wanted = [(topics.SPEEDS, "readers", self.pub_speeds.get_subscription_count(), consumers),
                  (topics.CLOCK, "readers", self.pub_clock.get_subscription_count(), consumers + recorders),
                  (topics.DRIVER, "readers", self.pub_driver.get_subscription_count(), tcu + recorders),
                  (topics.TRUTH, "readers", self.pub_truth.get_subscription_count(),
                   recorders + p["truth_consumers"]),
                  (topics.PRESSURE_COMMAND, "readers", self.count_subscribers(topics.PRESSURE_COMMAND),
                   1 + recorders),
                  (topics.GEAR, "readers", self.count_subscribers(topics.GEAR), recorders),
                  (topics.TORQUE_ESTIMATE, "readers", self.count_subscribers(topics.TORQUE_ESTIMATE), recorders),
                  (topics.PRESSURE_COMMAND, "publishers", self.count_publishers(topics.PRESSURE_COMMAND), tcu)]
        return [f"{topic}: {have} of {need} {kind}" for topic, kind, have, need in wanted if have < need]

    def graph_ready(self) -> bool:
        return not self.graph_shortfall()

    def say_what_is_missing(self, now: float):
        """Still waiting after START_WAIT_WARN_S (and every as long again): a WARN naming what
        is not matched, so a stack that cannot start says why instead of waiting silently."""
        waited = now - self.waiting_since
        if waited >= START_WAIT_WARN_S * (self.start_warnings + 1):
            self.start_warnings += 1
            self.health.problem(WARN, f"waiting {waited:.0f} s for subscribers: " +
                                "; ".join(self.graph_shortfall()), waiting_s=round(waited, 1))

    def authority_conflict(self) -> str:
        """Why the run cannot be trusted ('' if it can): another plant on this domain, or
        more than one publisher of commands (a message does not say who sent it, so two
        cannot be told apart)."""
        plants = self.count_publishers(topics.SPEEDS)
        if plants > 1:
            return f"{plants - 1} other publisher(s) of {topics.SPEEDS} on this ROS domain (another stack?)"
        tcus = self.count_publishers(topics.PRESSURE_COMMAND)
        if tcus > 1:
            return f"{tcus} publishers of {topics.PRESSURE_COMMAND}: this plant obeys one TCU"
        return ""

    def stop_for(self, reason: str):
        """End the run under the fail-safe with ERROR (run_node exits with 3)."""
        if not self.failsafe:
            self.failsafe_entries += 1
        self.failsafe = True
        self.command = self.faults.released.copy()
        self.exit_code = EXIT_UNTRUSTED
        self.health.problem(ERROR, f"{reason}: fail-safe, all elements released, run stopped", failsafe="neutral")
        self.finish(f"{reason}: run stopped at t = {self.state.t:.3f} s")

    def stop(self):
        """Told to stop (Ctrl-C): end the run here, as at its normal end."""
        if not self.done:
            self.get_logger().info(f"stopped at t = {self.state.t:.3f} s")
            self.finish()

    def try_start(self):
        if self.started:
            return
        conflict = self.authority_conflict()
        if conflict:
            self.stop_for(conflict)
            return
        now = wall_time()
        if not self.graph_ready():
            self.ready_since = None
            self.say_what_is_missing(now)
            return
        if self.ready_since is None:
            self.ready_since = now
        if now - self.ready_since < START_SETTLE_S and self.parameters["wait_for_subscribers"] > 0:
            return
        self.start_timer.cancel()
        self.started = True
        self.tcu_seen = self.count_publishers(topics.PRESSURE_COMMAND) > 0
        if self.on_start is not None:
            self.on_start()             # run as a process: the launcher learns it (hm440_ros.process)
        self.wall_start = now
        self.last_valid_wall = now
        self.health.set(OK, "running")
        self.publish_state()
        if self.parameters["mode"] == "realtime":
            if self.parameters["wait_for_subscribers"] > 0:
                # the clock starts with the TCU's first answer (to the state just published):
                # a TCU still matching its listeners must not cost the run its first second
                self.awaiting_first_command = True
            else:
                self.start_realtime_clock(now)

    def start_realtime_clock(self, now: float):
        """Realtime: step on a steady timer from ``now``, the first state's schedule time."""
        self.awaiting_first_command = False
        self.wall_start = now
        if not self.failsafe:
            self.last_valid_wall = max(self.last_valid_wall, now)    # its silence counts from here
        if self.publish_walls:
            self.publish_walls[0] = now
        rtf = self.parameters["realtime_factor"]
        period = self.control_period / rtf if rtf > 0 else 0.0
        self.step_timer = self.create_timer(period, self.realtime_tick, clock=steady_clock())

    # ------------------------------------------------------------------ stepping
    def driver_inputs(self, t: float) -> list[float]:
        return self.scenario.driver_at(t).tolist()

    def advance(self):
        if self.done:
            return
        out = self.trace[self.rows:self.rows + self.substeps]
        applied = self.faults.applied(self.state.t, self.command)
        if self.faults.failsafe != self.link_failsafe:
            self.say_link_failsafe()
        written = self.plant.step(self.state, self.substeps, self.driver_now, applied, out)
        self.rows += written
        self.k += 1
        if not (np.isfinite(self.state.x).all() and np.isfinite(out[:written]).all()):
            self.exit_code = EXIT_FAILED
            self.finish(f"plant state became non-finite at t = {self.state.t:.3f} s: run stopped", level=ERROR)
            return
        self.publish_state()
        if self.k >= self.n_control:
            self.finish()

    def say_link_failsafe(self):
        """The link's fail-safe (an injected fault: hm440_sim.faults) engaged or let go."""
        self.link_failsafe = self.faults.failsafe
        if self.faults.failsafe:
            self.health.problem(ERROR, f"no command through the link for {self.faults.silent_steps} control steps "
                                       f"(injected fault): fail-safe, all elements released", link="failsafe")
        else:
            self.health.set(OK, "running (commands come through the link again)", publish_now=True, link="ok")

    def publish_state(self):
        """Publish the state at ``state.t``; its driver input (``driver_now``) and stamp
        (``state_stamp_ns``) are kept for the next step and the commands that answer it."""
        stamp = stamp_from_seconds(self.state.t)
        self.state_stamp_ns = stamp_ns(stamp)
        self.published_stamps.append(self.state_stamp_ns)
        self.wait_warnings = 0
        self.driver_now = self.driver_inputs(self.state.t)
        row = self.trace[self.rows - 1] if self.rows else \
            self.plant.observe(self.state, self.driver_now, self.command)
        # the TCU answers once it has this instant's driver input and speeds: those go
        # first, the (large) truth message for the recorder last
        self.pub_clock.publish(ClockMsg(clock=stamp))
        self.pub_driver.publish(joint_state(stamp, topics.DRIVER_NAMES, position=self.driver_now))
        now = wall_time()
        self.published_wall[self.state_stamp_ns] = now
        self.publish_walls.append(now)
        speeds = self.sensors.measure(self.state.t, row[topics.SPEED_IN_ROW])     # the truth stays exact
        self.pub_speeds.publish(joint_state(stamp, topics.SPEED_NAMES, velocity=speeds))
        self.pub_truth.publish(joint_state(stamp, topics.TRUTH_NAMES, position=row[1:]))

    def realtime_tick(self):
        """Advance to where the wall clock says simulated time should be (a few steps
        at most per tick, so a late tick catches up instead of stretching time)."""
        if self.done:
            return
        rtf = self.parameters["realtime_factor"]
        if rtf <= 0.0:
            self.advance()
            return
        due = int((wall_time() - self.wall_start) * rtf / self.control_period)
        for _ in range(MAX_CATCH_UP_STEPS):
            if self.k >= due or self.done:
                break
            self.advance()

    # ------------------------------------------------------------------ commands
    def on_command(self, msg: JointState):
        if self.done:                   # the run is over: its final status stands
            self.late_commands += 1
            return
        stamp = stamp_ns(msg.header.stamp)
        if self.parameters["mode"] == "lockstep" and self.started and (stamp != self.state_stamp_ns
                                                                       or self.answered_ns == stamp):
            # lockstep obeys one answer to the state it published: anything else is another
            # publisher's, or a late answer to a state already past (under the fail-safe a
            # slow TCU's backlog: counted, the ERROR stays)
            self.stale_commands += 1
            if self.failsafe:
                self.health.set(ERROR, self.health.message, stale_commands=self.stale_commands)
                return
            self.health.problem(WARN, f"ignored {topics.PRESSURE_COMMAND} stamped {stamp * 1e-9:.6f} s: "
                                      + ("a second answer to" if stamp == self.state_stamp_ns else "it does not answer")
                                      + f" the state at {self.state.t:.6f} s", stale_commands=self.stale_commands)
            return
        values, reason = validate_vector(msg, "position", ELEMENTS, *self.command_limits)
        if values is None:
            self.rejected += 1
            self.health.problem(WARN, f"rejected {topics.PRESSURE_COMMAND}: {reason}; holding the last good command",
                                rejected=self.rejected)
        else:
            self.command = values
            self.commands_valid += 1
            self.last_valid_wall = wall_time()
            if self.failsafe:
                self.failsafe = False
                self.health.set(OK, "running (commands are back)", publish_now=True, failsafe="none")
        sent = self.published_wall.pop(stamp, None)
        if self.awaiting_first_command:
            # the TCU answers (a rejected command too: the last good one is held, and
            # command_timeout_s counts from here as usual); its latency is its start-up
            sent = None
            self.start_realtime_clock(wall_time())
        for old in [s for s in self.published_wall if s < stamp]:
            del self.published_wall[old]      # states the TCU skipped (realtime): no answer will come
            self.unanswered += 1
        if sent is not None and values is not None:
            self.latencies.append(wall_time() - sent)
        if (self.parameters["mode"] == "lockstep" and self.started and not self.done
                and stamp == self.state_stamp_ns):
            self.answered_ns = stamp
            self.step_when_recorded()

    # ------------------------------------------------------------------ recorders (lockstep)
    def on_recorded(self, msg: Header):
        if self.gate.on_ack(msg.frame_id, stamp_ns(msg.stamp), self.state_stamp_ns) \
                and self.answered_ns is not None and self.answered_ns == self.state_stamp_ns and not self.done:
            self.step_when_recorded()

    def step_when_recorded(self):
        """Advance from the answered state now, or once the recorders have caught up."""
        if self.gate.waiting(self.k):
            return
        self.gate.note_step(self.k)
        self.advance()

    def drop_gone_recorders(self):
        """Lockstep waits for every recorder until it has left the graph, or the launcher saw
        its process die (RecorderGate.drop_gone)."""
        live: dict[str, int] = {}
        dead = gone_nodes()
        for info in self.get_publishers_info_by_topic(topics.RECORDED):
            name = f"{info.node_namespace.rstrip('/')}/{info.node_name}"
            if name not in dead:
                live[name] = live.get(name, 0) + 1
        if self.gate.drop_gone(live):
            self.recorder_lost = True

    # ------------------------------------------------------------------ watchdog
    def watch(self):
        """Every WATCHDOG_PERIOD_S: another plant or TCU on the domain stops the run; lockstep
        says whom it waits for and notices who has left; realtime applies the fail-safe."""
        if not self.started or self.done or self.last_valid_wall is None:
            if self.done and self.parameters["mode"] == "lockstep":
                self.drop_gone_recorders()          # exit_ready waits for them
            return
        conflict = self.authority_conflict()
        if conflict:
            self.stop_for(conflict)
            return
        if self.parameters["mode"] == "lockstep":
            self.watch_lockstep()
        else:
            self.check_command_timeout()

    def watch_lockstep(self):
        """Waiting for the recorders (the gate says so itself) or for the TCU's answer: a WARN
        every wait_warn_s naming whom; a TCU that has left the graph ends the run."""
        self.drop_gone_recorders()
        if self.gate.wait_since is not None:
            self.step_when_recorded()               # a recorder left: maybe no wait any more
            return
        if self.answered_ns == self.state_stamp_ns:
            return                                  # answered: the step is under way
        tcus = alive_publishers(self, topics.PRESSURE_COMMAND)
        self.tcu_seen = self.tcu_seen or tcus > 0
        if self.tcu_seen and tcus == 0:
            self.exit_code = EXIT_FAILED
            self.health.problem(ERROR, f"the TCU left the graph while the plant waited for its answer to the "
                                       f"state at {self.state.t:.3f} s: run stopped")
            self.finish(f"the TCU left the graph: run stopped at t = {self.state.t:.3f} s", level=ERROR)
            return
        waited = wall_time() - self.published_wall.get(self.state_stamp_ns, wall_time())
        warn_every = self.parameters["wait_warn_s"]
        if waited >= warn_every * (self.wait_warnings + 1):
            self.wait_warnings += 1
            self.health.problem(WARN, f"waiting {waited:.0f} s for the TCU's answer to the state at "
                                      f"{self.state.t:.3f} s (lockstep waits; {tcus} publisher(s) of "
                                      f"{topics.PRESSURE_COMMAND})", waiting_for="tcu", waiting_s=round(waited, 1))

    def check_command_timeout(self):
        """Realtime: no valid command for command_timeout_s wall seconds engages the fail-safe."""
        silent = wall_time() - self.last_valid_wall
        # a plant that waits for the first answer before its clock starts may wait longer
        patient = not self.commands_valid and self.awaiting_first_command
        timeout = max(self.parameters["command_timeout_s"], self.parameters["first_command_timeout_s"]) \
            if patient else self.parameters["command_timeout_s"]
        if silent < timeout or self.failsafe:
            return
        self.failsafe = True
        self.failsafe_entries += 1
        self.command = self.faults.released.copy()
        self.health.problem(ERROR, f"TCU silent for {silent:.2f} s: fail-safe, all elements released",
                            failsafe="neutral")
        if self.awaiting_first_command:     # run on under the fail-safe
            self.start_realtime_clock(wall_time())

    # ------------------------------------------------------------------ end
    def timing(self) -> dict:
        walls = np.array(self.publish_walls)
        rtf = self.parameters["realtime_factor"]
        if self.parameters["mode"] == "realtime" and rtf > 0 and len(walls) > 2:
            # publish jitter: how far each state went out from its scheduled wall time
            schedule = walls[0] + np.arange(len(walls)) * self.control_period / rtf
            jitter = np.abs(walls - schedule)
        else:
            jitter = np.abs(np.diff(walls) - np.median(np.diff(walls))) if len(walls) > 2 else np.zeros(1)
        lat = np.array(self.latencies) if self.latencies else np.zeros(1)
        elapsed = (walls[-1] - walls[0]) if len(walls) > 1 else float("nan")
        gaps = np.diff(walls) if len(walls) > 1 else np.zeros(1)
        longest = int(np.argmax(gaps))           # the longest wall time between two states, and where
        return {
            "mode": self.parameters["mode"], "rate_hz": self.parameters["rate_hz"],
            "steps": self.k, "wall_s": elapsed,
            "achieved_rate_hz": (len(walls) - 1) / elapsed if elapsed and elapsed > 0 else float("nan"),
            "jitter_p50_ms": 1e3 * float(np.percentile(jitter, 50)),
            "jitter_p99_ms": 1e3 * float(np.percentile(jitter, 99)),
            "latency_p50_ms": 1e3 * float(np.percentile(lat, 50)),
            "latency_p99_ms": 1e3 * float(np.percentile(lat, 99)),
            "step_wall_max_s": float(gaps[longest]), "step_wall_max_at_s": longest * self.control_period,
            "rejected_commands": self.rejected, "stale_commands": self.stale_commands,
            "commands_lost": self.faults.lost,
            # the states never answered (the last one cannot be yet when the run ends)
            "unanswered_states": self.unanswered + max(len(self.published_wall) - 1, 0),
            "failsafe_entries": self.failsafe_entries,
            "link_failsafe_entries": self.faults.failsafe_entries,
            "recorder_lost": self.recorder_lost,
            "compiled_in_run": self.health.compiles.count if self.health.compiles else 0,
            "sent": dict(self.health.sent),
            **self.gate.timing(),
        }

    def exit_ready(self) -> bool:
        """Done, and the recorders waited for hold the final state: a process that left
        before then would take the last states, still unacknowledged in its writers, with
        it. Lockstep waits for them as long as they are in the graph (the watchdog drops one
        that left), saying so every wait_warn_s."""
        if not self.done:
            return False
        if not self.started or self.gate.holds_final(self.k):
            return True
        waited = wall_time() - self.done_wall
        if waited >= self.parameters["wait_warn_s"] * (self.final_warnings + 1):
            self.final_warnings += 1
            self.health.problem(WARN, f"waiting {waited:.0f} s for {self.gate.slowest()} to hold the final state "
                                      f"(they hold state {self.gate.recorded_step()} of {self.k})")
        return False

    def finish(self, message: str | None = None, level=None):
        if self.done:
            return
        self.done = True
        self.done_wall = wall_time()
        self.start_timer.cancel()
        if self.step_timer is not None:
            self.step_timer.cancel()
        timing = self.timing()
        late = timing["unanswered_states"] / max(self.k + 1, 1)
        level = level if level is not None else ERROR if self.failsafe else \
            WARN if late > self.unanswered_warn_fraction else OK
        if level == WARN and message is None:
            message = (f"scenario complete; the TCU did not answer {timing['unanswered_states']} of the "
                       f"{self.k + 1} states ({100 * late:.1f} %)")
        if self.failsafe_entries and not self.exit_code:
            # realtime: the wall-clock fail-safe is the machine's doing, not the controller's
            self.exit_code = EXIT_FAILED
            level, message = ERROR, (f"the fail-safe engaged {self.failsafe_entries} time(s) without an injected "
                                     f"fault (the TCU was silent for {self.parameters['command_timeout_s']:g} wall "
                                     f"seconds): the run does not show the controller")
        if level == ERROR and message:
            self.health.log(ERROR, message)     # the node's last words (the launcher quotes them)
        self.health.set(level, message or (
                        "scenario complete" if self.k >= self.n_control else f"stopped at t = {self.state.t:.3f} s"),
                        publish_now=True,
                        **{k: f"{v:.4g}" if isinstance(v, float) else v for k, v in timing.items() if k != "sent"})
        out_dir = self.parameters["trace_out"]
        rows = self.trace[:self.rows]
        rows = rows[:finite_rows(rows)]     # a run that went non-finite: the rows before it
        if out_dir and len(rows):
            result = make_result(self.scenario, self.plant, self.state, rows, float(timing["wall_s"]))
            # plus the node's own timing: rates, jitter, latency
            write_outputs(result, out_dir, extra={"timing": timing})
        self.get_logger().info(f"scenario {self.scenario.name} complete at t = {self.state.t:.3f} s "
                               f"({self.k} control steps, {int(self.state.stats[STAT_EVENTS])} friction events)")


def main(argv=None):
    from hm440_ros.process import run_node
    return run_node(PlantNode, argv, until_done=True)


if __name__ == "__main__":
    import sys
    sys.exit(main())
