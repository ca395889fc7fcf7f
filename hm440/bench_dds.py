"""The floor the middleware sets under the stack: its exchange with no-op nodes.

``hm440 bench`` measures the four-process stack. This module measures, in the same
run, what rclpy and Fast DDS cost on this machine for the same per-step traffic when
the nodes do nothing else: each role is a separate process with the stack's topics,
message types and sizes, QoS (hm440_ros.common.STREAM_QOS) and executor, and its
callback only pairs stamps and answers. Whatever the nodes' own work costs comes on
top, so the stack's lockstep rate cannot pass the ``stack`` layout's. In realtime
(``rate_hz``) the plant publishes on a steady timer, as the plant node does, and the
publish jitter, the answers' latency and the answered fraction it gets are the best
the stack can get on that traffic.

Layouts (``LAYOUTS``; who publishes and who takes what, per control step):

* ``stack`` -- as hm440 launch in lockstep with the PID: the plant publishes /clock,
  driver, speeds and truth (in the plant node's order) and steps on the TCU's command;
  the TCU takes driver, speeds and /clock (its sim-time clock) and publishes command and
  gear; the observer takes speeds, command and /clock and publishes its estimate; the
  recorder (the metrics node) takes every per-step stream raw and /clock.
* ``stack_bag_record`` -- ``stack`` with one more recorder of every stream (the issue's
  "one extra ``bag record`` running too").
* ``no_listeners`` -- the same plant and TCU without the observer and the recorder.
* ``lean`` -- a contract cut to the bone: one state message per step (no /clock, driver
  or truth stream, no sim-time clock in the nodes), command back, the observer's
  estimate, the recorder taking those three; ``lean_bag_record`` with one more recorder.
* ``pair`` -- the least any lockstep exchange needs: speeds out, command back.

Per role it reports the CPU time per step (user + system, the role's own process),
so the cost of one taken message shows: the recorder's CPU per step over the streams
it takes.
"""
from __future__ import annotations

import functools
import json
import os
import resource
import subprocess
import sys
import time

ROLES = ("plant", "tcu", "observer", "recorder", "bag_record")
RECORDERS = ("recorder", "bag_record")      # take every stream raw, answer nothing
# role -> (topics it takes, topics it publishes); the plant publishes in this order each step
LAYOUTS = {
    "stack": {
        "plant": (("pressure_command",), ("clock", "driver", "speeds", "truth")),
        "tcu": (("driver", "speeds", "clock"), ("pressure_command", "gear")),
        "observer": (("speeds", "pressure_command", "clock"), ("torque_estimate",)),
        "recorder": (("clock", "speeds", "driver", "truth", "pressure_command", "gear", "torque_estimate", "clock"),
                     ()),
    },
    "stack_bag_record": {       # the stack with one more recorder of every stream (hm440 bag record)
        "plant": (("pressure_command",), ("clock", "driver", "speeds", "truth")),
        "tcu": (("driver", "speeds", "clock"), ("pressure_command", "gear")),
        "observer": (("speeds", "pressure_command", "clock"), ("torque_estimate",)),
        "recorder": (("clock", "speeds", "driver", "truth", "pressure_command", "gear", "torque_estimate", "clock"),
                     ()),
        "bag_record": (("clock", "speeds", "driver", "truth", "pressure_command", "gear", "torque_estimate"), ()),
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
    "lean_bag_record": {        # the lean contract with one more recorder of its streams
        "plant": (("pressure_command",), ("speeds",)),
        "tcu": (("speeds",), ("pressure_command",)),
        "observer": (("speeds", "pressure_command"), ("torque_estimate",)),
        "recorder": (("speeds", "pressure_command", "torque_estimate"), ()),
        "bag_record": (("speeds", "pressure_command", "torque_estimate"), ()),
    },
    "pair": {
        "plant": (("pressure_command",), ("speeds",)),
        "tcu": (("speeds",), ("pressure_command",)),
    },
}
DISCOVERY_TIMEOUT_S = 20.0      # every role's publishers and subscriptions matched within this
SETTLE_S = 0.5                  # the plant waits this long more once every role is ready
RUN_TIMEOUT_S = 120.0           # a role gives up after this long
STOP_TIMEOUT_S = 10.0           # a listener told to stop reports within this
STEP_NS = 1_000_000             # a state's stamp: step k at k ms (the stack's 1 kHz control)
ANSWER_GRACE_S = 0.2            # realtime: the plant waits this long after its last state for answers
READY_FILE = "{role}.ready"     # a role's word, in the run's folder, that it is matched


@functools.lru_cache(maxsize=None)
def _streams() -> dict:
    """{stream: (topic name, message type, entry names)} from the topic contract; built once
    per process (a message is made every step: no import or table on that path)."""
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState

    from hm440_sim import topics
    from hm440_sim.friction import ELEMENTS
    return {"clock": (topics.CLOCK, Clock, ()), "speeds": (topics.SPEEDS, JointState, topics.SPEED_NAMES),
            "driver": (topics.DRIVER, JointState, topics.DRIVER_NAMES),
            "truth": (topics.TRUTH, JointState, topics.TRUTH_NAMES),
            "pressure_command": (topics.PRESSURE_COMMAND, JointState, ELEMENTS),
            "gear": (topics.GEAR, JointState, topics.GEAR_NAMES),
            "torque_estimate": (topics.TORQUE_ESTIMATE, JointState, ELEMENTS)}


def _topic(key: str) -> tuple[str, type]:
    """(name, message type) of a stream."""
    name, cls, _ = _streams()[key]
    return name, cls


# the JointState field each stream carries its values in (the rest: position)
VALUE_FIELD = {"speeds": "velocity", "torque_estimate": "effort"}


def _message(key: str, stamp, k: int):
    """Step k's message on stream ``key``: the stack's type and size, stamped ``stamp``."""
    from hm440_ros.common import joint_state
    _, cls, names = _streams()[key]
    if key == "clock":
        return cls(clock=stamp)
    return joint_state(stamp, names, **{VALUE_FIELD.get(key, "position"): [float(k)] * len(names)})


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _expected_matches(layout: str, role: str) -> tuple[dict, dict]:
    """({published key: subscriptions of other roles}, {taken key: publishers of other roles})."""
    roles = LAYOUTS[layout]
    takes, publishes = roles[role]
    subs = {key: sum(roles[r][0].count(key) for r in roles if r != role) for key in publishes}
    pubs = {key: sum(1 for r in roles if r != role and key in roles[r][1]) for key in set(takes)}
    return subs, pubs


def run_role(layout: str, role: str, steps: int, folder: str, rate_hz: float = 0.0):
    """One process of a layout. Every role first waits until its publishers and
    subscriptions are matched and says so (READY_FILE in ``folder``); the plant, once
    every other role is ready, publishes state 0 and then, in lockstep (``rate_hz`` 0),
    steps on each answering command until ``steps`` states are answered, or in realtime
    publishes state k at k / ``rate_hz`` on a steady timer (as the plant node does) and
    notes every answer; the others run until SIGTERM (or RUN_TIMEOUT_S), timing from
    their first message taken to their last. In realtime the TCU and the observer answer
    each speeds message with the newest of the rest, as the stack's nodes do. Returns the
    role's numbers and the teardown to call once they are out (main prints them first:
    a slow teardown cannot cost the measurement)."""
    import signal

    import numpy as np
    import rclpy
    from rclpy.node import Node

    from hm440_ros.executor import make_executor

    from hm440_ros.common import (LATEST_ONLY_QOS, STREAM_QOS, publisher, stamp_from_ns, stamp_ns, steady_clock,
                                  subscription)
    takes, publishes = LAYOUTS[layout][role]
    realtime = rate_hz > 0.0
    stop = {"flag": False}
    context = rclpy.Context()
    rclpy.init(context=context)
    signal.signal(signal.SIGTERM, lambda *_: stop.update(flag=True))      # ours, over rclpy's
    node = Node(f"hm440_bench_dds_{role}", context=context)
    executor = make_executor(context)         # $HM440_EXECUTOR: the bench compares them
    executor.add_node(node)
    # the nodes' own publishers and subscriptions (no QoS-event handlers: hm440_ros.common)
    pubs = {key: publisher(node, _topic(key)[1], _topic(key)[0], STREAM_QOS) for key in publishes}
    state = {"k": 0, "seen": 0, "answered": 0, "t0": None, "cpu0": None, "t1": None, "cpu1": None}
    pending: dict = {}
    sent_at: list[float] = []               # realtime plant: when state k went out
    scheduled_at: list[float] = []          # ... and when it was due
    latencies: list[float] = []             # ... each answer's, from its state's publication
    answered: set = set()
    # what a state needs before it is answered: the TCU every stream it takes but its
    # clock, the observer the command; in realtime both answer the speeds
    if realtime:
        need = {"speeds"}
    else:
        need = {k for k in takes if k != "clock"} if role == "tcu" else {"pressure_command"}

    def mark():
        now, cpu = time.perf_counter(), _cpu_s()
        if state["t0"] is None:
            state["t0"], state["cpu0"] = now, cpu
        state["t1"], state["cpu1"] = now, cpu

    published = dict.fromkeys(publishes, 0)

    def publish(k: int):
        stamp = stamp_from_ns(k * STEP_NS)
        for key in publishes:
            pubs[key].publish(_message(key, stamp, k))
            published[key] += 1

    def on_message(key: str, data):
        state["seen"] += 1
        if role in RECORDERS or key == "clock":     # taken (raw, as the recorder does), nothing to answer
            mark()
            return
        k = stamp_ns(data.header.stamp) // STEP_NS
        if role == "plant":                 # the command answering the state: the next state
            if realtime:
                if 0 <= k < len(sent_at) and k not in answered:
                    answered.add(k)
                    latencies.append(time.perf_counter() - sent_at[k])
                return
            if k != state["k"]:
                return
            mark()
            state["k"] = k + 1
            if state["k"] < steps:
                publish(state["k"])
            return
        if key not in need:
            return
        got = pending.setdefault(k, set())
        got.add(key)
        if got >= need:
            del pending[k]
            mark()
            state["answered"] += 1
            publish(k)

    if realtime and role == "plant":
        from hm440_sim.ros.plant_node import MAX_CATCH_UP_STEPS     # the plant node's catch-up rule

    def tick():
        """Realtime plant: publish every state now due (a few at most: a late tick catches up)."""
        now = time.perf_counter()
        due = int((now - state["t0"]) * rate_hz)
        for _ in range(MAX_CATCH_UP_STEPS):
            k = state["k"]
            if k > due or k >= steps:
                break
            sent_at.append(time.perf_counter())
            scheduled_at.append(state["t0"] + k / rate_hz)
            publish(k)
            state["k"] = k + 1
        state["t1"], state["cpu1"] = time.perf_counter(), _cpu_s()

    subs = {}
    for key in takes:
        name, cls = _topic(key)
        # the realtime TCU reads the newest of each input (the stack's TCU node)
        qos = LATEST_ONLY_QOS if realtime and role == "tcu" else STREAM_QOS
        subs.setdefault(key, []).append(subscription(
            node, cls, name, lambda data, key=key: on_message(key, data), qos, raw=(role in RECORDERS)))
    want_subs, want_pubs = _expected_matches(layout, role)
    others = [r for r in LAYOUTS[layout] if r != role]
    deadline = time.monotonic() + DISCOVERY_TIMEOUT_S

    def matched() -> bool:
        return all(pubs[key].get_subscription_count() >= n for key, n in want_subs.items()) and \
            all(sub.get_publisher_count() >= want_pubs[key] for key, group in subs.items() for sub in group)
    while not matched() or (role == "plant" and not all(
            os.path.exists(os.path.join(folder, READY_FILE.format(role=r))) for r in others)):
        executor.spin_once(timeout_sec=0.05)
        if time.monotonic() > deadline:
            raise RuntimeError(f"bench_dds {layout} {role}: not matched within {DISCOVERY_TIMEOUT_S:.0f} s")
    if role == "plant":
        settle = time.monotonic() + SETTLE_S
        while time.monotonic() < settle:
            executor.spin_once(timeout_sec=0.01)
        if realtime:
            state["t0"], state["cpu0"] = time.perf_counter(), _cpu_s()
            timer = node.create_timer(1.0 / rate_hz, tick, clock=steady_clock())
            tick()
        else:
            publish(0)
    else:
        open(os.path.join(folder, READY_FILE.format(role=role)), "w").close()
    deadline = time.monotonic() + RUN_TIMEOUT_S
    while context.ok() and not stop["flag"] and time.monotonic() < deadline and \
            not (role == "plant" and state["k"] >= steps):
        executor.spin_once(timeout_sec=0.05)
    if role == "plant" and realtime:
        timer.cancel()
        grace = time.monotonic() + ANSWER_GRACE_S       # the last states' answers
        while time.monotonic() < grace and len(answered) < steps:
            executor.spin_once(timeout_sec=0.01)

    def teardown():
        executor.remove_node(node)          # as hm440_ros.process does, before the node goes
        node.destroy_node()
        rclpy.shutdown(context=context)
    out = {"role": role, "messages_taken": state["seen"], "published": published,
           "complete": state["t1"] is not None and (role != "plant" or state["k"] >= steps)}
    if state["t1"] is None or state["t1"] <= state["t0"]:
        return out, teardown
    wall = state["t1"] - state["t0"]
    out.update(wall_s=wall, steps_per_s=(steps - 1) / wall,
               cpu_ms_per_step=1e3 * (state["cpu1"] - state["cpu0"]) / max(steps - 1, 1))
    if role == "plant" and realtime:
        late = np.array(sent_at) - np.array(scheduled_at)
        jitter = np.abs(late)
        lat = np.array(latencies) if latencies else np.full(1, np.nan)
        out.update(achieved_rate_hz=(len(sent_at) - 1) / (sent_at[-1] - sent_at[0]),
                   jitter_p50_ms=1e3 * float(np.percentile(jitter, 50)),
                   jitter_p99_ms=1e3 * float(np.percentile(jitter, 99)),
                   latency_p50_ms=1e3 * float(np.percentile(lat, 50)),
                   latency_p99_ms=1e3 * float(np.percentile(lat, 99)),
                   answered_fraction=len(answered) / steps, early_states=int(np.count_nonzero(late < 0.0)))
    return out, teardown


def measure(layout: str, steps: int = 3000, env: dict | None = None, rate_hz: float = 0.0) -> dict:
    """Run one layout as separate processes (on a domain of its own unless ``env`` says
    otherwise), in lockstep or (``rate_hz`` > 0) in realtime; the plant's steps/s (and in
    realtime its jitter, latency and answered fraction) and each role's CPU per step.
    Raises RuntimeError, naming the role and its last line, if any role fails or does
    not finish."""
    import signal
    import tempfile

    from .stack import ros_environment
    roles = list(LAYOUTS[layout])
    env = ros_environment() if env is None else dict(env)
    procs, logs = {}, {}
    with tempfile.TemporaryDirectory(prefix="hm440_bench_dds_") as folder:
        try:
            for role in roles:          # outputs to files: a chatty role never blocks on a pipe
                logs[role] = (open(os.path.join(folder, f"{role}.out"), "w+"),
                              open(os.path.join(folder, f"{role}.err"), "w+"))
                procs[role] = subprocess.Popen(
                    [sys.executable, "-m", "hm440.bench_dds", layout, role, str(steps), folder, repr(rate_hz)],
                    stdout=logs[role][0], stderr=logs[role][1], text=True, env=env)
            procs["plant"].wait(timeout=DISCOVERY_TIMEOUT_S + RUN_TIMEOUT_S + SETTLE_S)
            for role in roles:
                if role != "plant" and procs[role].poll() is None:
                    procs[role].send_signal(signal.SIGTERM)
            slow_exit = []          # told to stop, its numbers out, but it did not exit: killed, and said
            for role in roles:
                try:
                    procs[role].wait(timeout=STOP_TIMEOUT_S)
                except subprocess.TimeoutExpired:
                    if not _read(logs[role][0]).strip():
                        raise
                    procs[role].kill()
                    procs[role].wait()
                    slow_exit.append(role)
            out = {}
            for role in roles:
                stdout, stderr = (_read(f) for f in logs[role])
                if (procs[role].returncode != 0 and role not in slow_exit) or not stdout.strip():
                    last = (stderr.strip().splitlines() or ["no output"])[-1]
                    raise RuntimeError(f"bench_dds {layout} {role} exited {procs[role].returncode}: {last}")
                out[role] = json.loads(stdout.strip().splitlines()[-1])
                if not out[role]["complete"] or "cpu_ms_per_step" not in out[role]:
                    raise RuntimeError(f"bench_dds {layout} {role}: did not finish ({out[role]})")
            sent = {key: n for r in out.values() for key, n in r["published"].items()}
            for r in out.values():          # all that was published on the streams it takes
                r["messages_expected"] = sum(sent[key] for key in LAYOUTS[layout][r["role"]][0])
        except subprocess.TimeoutExpired as exc:
            raise RuntimeError(f"bench_dds {layout}: a role did not finish in time ({exc})") from None
        finally:
            for p in procs.values():
                if p.poll() is None:
                    p.terminate()
                    try:
                        p.wait(timeout=STOP_TIMEOUT_S)
                    except subprocess.TimeoutExpired:
                        p.kill()
                        p.wait()
            for pair in logs.values():
                for f in pair:
                    f.close()
    result = {"layout": layout, "steps": steps, "rate_hz": rate_hz, "steps_per_s": out["plant"]["steps_per_s"],
              "cpu_ms_per_step": {r: out[r]["cpu_ms_per_step"] for r in roles},
              "messages_taken_per_step": {r: len(LAYOUTS[layout][r][0]) for r in roles},
              # of what was published on the streams a role takes; a realtime TCU reads the
              # newest state only: what it skips is not a loss
              "messages_missing": {r: out[r]["messages_expected"] - out[r]["messages_taken"] for r in roles
                                   if r != "plant" and out[r]["messages_taken"] < out[r]["messages_expected"]}}
    result.update({key: out["plant"][key] for key in REALTIME_KEYS if key in out["plant"]})
    if slow_exit:
        result["killed_after_stop"] = slow_exit
    return result


REALTIME_KEYS = ("achieved_rate_hz", "jitter_p50_ms", "jitter_p99_ms", "latency_p50_ms", "latency_p99_ms",
                 "answered_fraction", "early_states")


def _read(handle) -> str:
    handle.flush()
    handle.seek(0)
    return handle.read()


def bench_dds_floor(steps: int = 3000, layouts=tuple(LAYOUTS)) -> dict:
    """Every layout, one after the other, in this run."""
    return {name: measure(name, steps) for name in layouts}


REALTIME_LAYOUTS = ("stack", "stack_bag_record", "lean", "lean_bag_record", "pair")


def bench_dds_realtime_floor(rate_hz: float = 1000.0, steps: int = 3000, layouts=REALTIME_LAYOUTS) -> dict:
    """The realtime floor: no-op nodes on the stack's traffic at ``rate_hz``, every layout
    in turn: what jitter, latency and answered fraction the middleware alone leaves."""
    return {name: measure(name, steps, rate_hz=rate_hz) for name in layouts}


def _slow_exits(floor: dict) -> list[str]:
    return [f"  ({name}: {', '.join(r['killed_after_stop'])} reported but did not exit within {STOP_TIMEOUT_S:.0f} s "
            f"of being told to stop: killed)" for name, r in floor.items() if r.get("killed_after_stop")]


def format_realtime_floor(floor: dict) -> str:
    rate = next(iter(floor.values()))["rate_hz"]
    lines = [f"hm440 bench: the middleware's realtime floor at {rate:.0f} Hz (no-op nodes, separate processes)",
             "  layout            achieved Hz  jitter p50/p99 ms  latency p50/p99 ms  answered  recorder drops"
             "  CPU ms per step (all roles)"]
    for name, r in floor.items():
        drops = sum(n for role, n in r["messages_missing"].items() if role in RECORDERS)
        lines.append(f"  {name:<18}{r['achieved_rate_hz']:11.1f}  {r['jitter_p50_ms']:7.3f} / {r['jitter_p99_ms']:7.3f}"
                     f"   {r['latency_p50_ms']:7.3f} / {r['latency_p99_ms']:7.3f}  {100 * r['answered_fraction']:7.2f} %"
                     f"  {drops:14d}  {sum(r['cpu_ms_per_step'].values()):8.3f}")
    return "\n".join(lines + _slow_exits(floor))


def format_floor(floor: dict, lockstep_steps_per_s: float | None = None) -> str:
    lines = ["hm440 bench: the middleware's floor (no-op nodes, the stack's topics and QoS, separate processes)",
             "  layout              steps/s   CPU ms per step: " + "  ".join(f"{r:>10}" for r in ROLES)]
    for name, r in floor.items():
        cpu = "  ".join(f"{r['cpu_ms_per_step'][role]:10.3f}" if role in r["cpu_ms_per_step"] else f"{'-':>10}"
                        for role in ROLES)
        lines.append(f"  {name:<18}{r['steps_per_s']:8.0f}                    {cpu}")
    lines += _slow_exits(floor)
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
    layout, role, steps, folder = argv[0], argv[1], int(argv[2]), argv[3]
    rate_hz = float(argv[4]) if len(argv) > 4 else 0.0
    out, teardown = run_role(layout, role, steps, folder, rate_hz)
    print(json.dumps(out), flush=True)
    teardown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
