"""The floor the middleware sets under the lockstep stack: its exchange with no-op nodes.

``hm440 bench`` measures the four-process stack. This module measures, in the same
run, what rclpy and Fast DDS cost on this machine for the same per-step traffic when
the nodes do nothing else: each role is a separate process with the stack's topics,
message types and sizes, QoS (hm440_ros.common.STREAM_QOS) and executor, and its
callback only pairs stamps and answers. Whatever the nodes' own work costs comes on
top, so the stack's lockstep rate cannot pass the ``stack`` layout's.

Layouts (``LAYOUTS``; who publishes and who takes what, per control step):

* ``stack`` -- as hm440 launch in lockstep with the PID: the plant publishes /clock,
  driver, speeds and truth (in the plant node's order) and steps on the TCU's command;
  the TCU takes driver, speeds and /clock (its sim-time clock) and publishes command and
  gear; the observer takes speeds, command and /clock and publishes its estimate; the
  recorder (the metrics node) takes every per-step stream raw and /clock.
* ``no_listeners`` -- the same plant and TCU without the observer and the recorder.
* ``lean`` -- a contract cut to the bone: one state message per step (no /clock, driver
  or truth stream, no sim-time clock in the nodes), command back, the observer's
  estimate, the recorder taking those three.
* ``pair`` -- the least any lockstep exchange needs: speeds out, command back.

Per role it reports the CPU time per step (user + system, the role's own process),
so the cost of one taken message shows: the recorder's CPU per step over the streams
it takes.
"""
from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time

ROLES = ("plant", "tcu", "observer", "recorder")
# role -> (topics it takes, topics it publishes); the plant publishes in this order each step
LAYOUTS = {
    "stack": {
        "plant": (("pressure_command",), ("clock", "driver", "speeds", "truth")),
        "tcu": (("driver", "speeds", "clock"), ("pressure_command", "gear")),
        "observer": (("speeds", "pressure_command", "clock"), ("torque_estimate",)),
        "recorder": (("clock", "speeds", "driver", "truth", "pressure_command", "gear", "torque_estimate", "clock"),
                     ()),
    },
    "no_listeners": {
        "plant": (("pressure_command",), ("clock", "driver", "speeds", "truth")),
        "tcu": (("driver", "speeds", "clock"), ("pressure_command", "gear")),
    },
    "lean": {
        "plant": (("pressure_command",), ("speeds",)),
        "tcu": (("speeds",), ("pressure_command",)),
        "observer": (("speeds", "pressure_command"), ("torque_estimate",)),
        "recorder": (("speeds", "pressure_command", "torque_estimate"), ()),
    },
    "pair": {
        "plant": (("pressure_command",), ("speeds",)),
        "tcu": (("speeds",), ("pressure_command",)),
    },
}
DISCOVERY_TIMEOUT_S = 20.0
SETTLE_S = 1.0
RUN_TIMEOUT_S = 120.0


def _topic(key: str) -> tuple[str, type, int]:
    """(name, message type, entries) of a stream, from the topic contract."""
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from hm440_sim import topics
    from hm440_sim.friction import ELEMENTS
    table = {"clock": (topics.CLOCK, Clock, 0), "speeds": (topics.SPEEDS, JointState, len(topics.SPEED_NAMES)),
             "driver": (topics.DRIVER, JointState, len(topics.DRIVER_NAMES)),
             "truth": (topics.TRUTH, JointState, len(topics.TRUTH_NAMES)),
             "pressure_command": (topics.PRESSURE_COMMAND, JointState, len(ELEMENTS)),
             "gear": (topics.GEAR, JointState, len(topics.GEAR_NAMES)),
             "torque_estimate": (topics.TORQUE_ESTIMATE, JointState, len(ELEMENTS))}
    return table[key]


def _message(key: str, k: int):
    """Step k's message on stream ``key``: the stack's type and size, stamp k ms."""
    from hm440_ros.common import joint_state, stamp_from_ns
    from hm440_sim import topics
    from hm440_sim.friction import ELEMENTS
    _, cls, n = _topic(key)
    stamp = stamp_from_ns(k * 1_000_000)
    if key == "clock":
        return cls(clock=stamp)
    names = {"speeds": topics.SPEED_NAMES, "driver": topics.DRIVER_NAMES, "truth": topics.TRUTH_NAMES,
             "gear": topics.GEAR_NAMES}.get(key, ELEMENTS)
    values = [float(k)] * n
    if key == "speeds":
        return joint_state(stamp, names, velocity=values)
    if key == "torque_estimate":
        return joint_state(stamp, names, effort=values)
    return joint_state(stamp, names, position=values)


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def run_role(layout: str, role: str, steps: int) -> dict:
    """One process of a layout until ``steps`` states have been answered (or, for the
    plant, published and answered); returns its rate and CPU per step."""
    import rclpy
    from rclpy.experimental import EventsExecutor
    from rclpy.node import Node

    from hm440_ros.common import STREAM_QOS, stamp_ns
    takes, publishes = LAYOUTS[layout][role]
    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node(f"hm440_bench_dds_{role}", context=context)
    executor = EventsExecutor(context=context)
    executor.add_node(node)
    pubs = {key: node.create_publisher(_topic(key)[1], _topic(key)[0], STREAM_QOS) for key in publishes}
    state = {"k": 0, "seen": 0, "t0": None, "cpu0": None, "t1": None, "cpu1": None}
    pending: dict = {}
    # what a state needs before it is answered: the TCU every stream it takes but its
    # clock, the observer the command
    need = {k for k in takes if k != "clock"} if role == "tcu" else {"pressure_command"}

    def mark(k: int):
        if state["t0"] is None:
            state["t0"], state["cpu0"] = time.perf_counter(), _cpu_s()
        if k >= steps - 1 and state["t1"] is None:
            state["t1"], state["cpu1"] = time.perf_counter(), _cpu_s()

    def publish_state(k: int):
        for key in publishes:
            pubs[key].publish(_message(key, k))

    def on_message(key: str, data):
        state["seen"] += 1
        if role == "recorder":              # raw bytes, as the recorder takes them: counted
            if state["seen"] == 1:
                mark(0)
            if state["seen"] >= steps * len(takes):
                mark(steps - 1)
            return
        if key == "clock":                  # a node's sim-time clock: taken, nothing to answer
            return
        k = stamp_ns(data.header.stamp) // 1_000_000
        if role == "plant":                 # the command answering the state: the next state
            if k != state["k"]:
                return
            mark(k)
            state["k"] = k + 1
            if state["k"] < steps:
                publish_state(state["k"])
            return
        got = pending.setdefault(k, set())
        got.add(key)
        if got >= need:
            del pending[k]
            mark(k)
            for out in publishes:
                pubs[out].publish(_message(out, k))

    for key in takes:
        name, cls, _ = _topic(key)
        node.create_subscription(cls, name, lambda data, key=key: on_message(key, data), STREAM_QOS,
                                 raw=(role == "recorder"))
    others = [r for r in LAYOUTS[layout] if r != "plant"]
    deadline = time.monotonic() + DISCOVERY_TIMEOUT_S
    if role == "plant":
        # every other role's subscriptions matched, and the TCU's command publisher
        want = {key: sum(LAYOUTS[layout][r][0].count(key) for r in others) for key in publishes}
        while any(pubs[key].get_subscription_count() < n for key, n in want.items()) or \
                node.count_publishers(_topic("pressure_command")[0]) < 1:
            executor.spin_once(timeout_sec=0.05)
            if time.monotonic() > deadline:
                raise RuntimeError(f"bench_dds {layout}: the other roles were not discovered in "
                                   f"{DISCOVERY_TIMEOUT_S:.0f} s")
        settle = time.monotonic() + SETTLE_S       # let every late match complete
        while time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.01)
        publish_state(0)
    deadline = time.monotonic() + RUN_TIMEOUT_S
    while state["t1"] is None and time.monotonic() < deadline and context.ok():
        executor.spin_once(timeout_sec=0.1)
    if role != "plant":                     # the last answers still in flight
        linger = time.monotonic() + 0.5
        while time.monotonic() < linger:
            executor.spin_once(timeout_sec=0.05)
    node.destroy_node()
    rclpy.shutdown(context=context)
    if state["t1"] is None or state["t0"] is None:
        return {"role": role, "complete": False}
    wall = state["t1"] - state["t0"]
    return {"role": role, "complete": True, "steps": steps, "wall_s": wall,
            "steps_per_s": (steps - 1) / wall if wall > 0 else float("inf"),
            "cpu_ms_per_step": 1e3 * (state["cpu1"] - state["cpu0"]) / max(steps - 1, 1)}


def measure(layout: str, steps: int = 3000, env: dict | None = None) -> dict:
    """Run one layout as separate processes; the plant's steps/s and each role's CPU per step.
    The recorder role measures until the plant's last state and is stopped after it."""
    roles = list(LAYOUTS[layout])
    env = dict(os.environ if env is None else env)
    procs = {}
    try:
        # listeners first, the plant last (it waits for their subscriptions)
        for role in sorted(roles, key=lambda r: r == "plant"):
            procs[role] = subprocess.Popen([sys.executable, "-m", "hm440.bench_dds", layout, role, str(steps)],
                                           stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env)
        out = {}
        for role in roles:
            stdout, stderr = procs[role].communicate(timeout=RUN_TIMEOUT_S + DISCOVERY_TIMEOUT_S + 10)
            if procs[role].returncode != 0:
                last = (stderr.strip().splitlines() or ["no output"])[-1]
                raise RuntimeError(f"bench_dds {layout} {role} exited {procs[role].returncode}: {last}")
            out[role] = json.loads(stdout.strip().splitlines()[-1])
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
                p.wait()
    plant = out["plant"]
    if not plant.get("complete"):
        raise RuntimeError(f"bench_dds {layout}: the plant did not finish {steps} steps")
    return {"layout": layout, "steps": steps, "steps_per_s": plant["steps_per_s"],
            "cpu_ms_per_step": {r: out[r].get("cpu_ms_per_step") for r in roles},
            "messages_taken_per_step": {r: len(LAYOUTS[layout][r][0]) for r in roles}}


def bench_dds_floor(steps: int = 3000, layouts=tuple(LAYOUTS)) -> dict:
    """Every layout, one after the other, in this run."""
    return {name: measure(name, steps) for name in layouts}


def format_floor(floor: dict, lockstep_steps_per_s: float | None = None) -> str:
    lines = ["hm440 bench: the middleware's floor (no-op nodes, the stack's topics and QoS, separate processes)",
             "  layout          steps/s   CPU ms per step: " + "  ".join(f"{r:>8}" for r in ROLES)]
    for name, r in floor.items():
        cpu = "  ".join(f"{r['cpu_ms_per_step'][role]:8.3f}" if role in r["cpu_ms_per_step"] else f"{'-':>8}"
                        for role in ROLES)
        lines.append(f"  {name:<14}{r['steps_per_s']:8.0f}                    {cpu}")
    rec = floor.get("stack", {})
    if rec and rec["cpu_ms_per_step"].get("recorder"):
        per_msg = 1e3 * rec["cpu_ms_per_step"]["recorder"] / rec["messages_taken_per_step"]["recorder"]
        lines.append(f"  one message taken (recorder, raw): {per_msg:.0f} us of CPU")
    if lockstep_steps_per_s and rec:
        lines.append(f"  the stack's lockstep rate is {lockstep_steps_per_s / rec['steps_per_s']:.2f} of the "
                     f"stack layout's floor ({rec['steps_per_s']:.0f} steps/s)")
    return "\n".join(lines)


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    layout, role, steps = argv[0], argv[1], int(argv[2])
    print(json.dumps(run_role(layout, role, steps)), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
