"""Process entry points for the nodes: rclpy init, spin, clean shutdown on SIGINT/SIGTERM."""
from __future__ import annotations

import json
import os
import signal
import sys
import time

import rclpy
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException

from hm440_sim.config import ConfigError

from .executor import make_executor
from .exit_codes import BAD_INPUT, FAILED
from .lifetime import PARENT_ENV, SENT_LINE, STARTED_LINE, Heartbeat, die_with_parent

SPIN_TIMEOUT_S = 0.1
# after a stop a recorder keeps taking queued messages until none has come for
# DRAIN_QUIET_S (a loaded machine may deliver the tail late), at most DRAIN_MAX_S
DRAIN_QUIET_S = 0.25
DRAIN_MAX_S = 3.0
LINGER_S = 0.5                  # after closing: time for the last messages to be delivered ...
LINGER_REPEAT_S = 0.1           # ... with the last status repeated this often
LINGER_LAUNCHED_S = 0.1         # ... under a launcher, which has the node's counts from its stderr


def node_finished(node) -> bool:
    """A node that ends by itself (the plant) is finished when it says it may exit."""
    ready = getattr(node, "exit_ready", None)
    return ready() if ready is not None else getattr(node, "done", False)


def run_node(node_class, argv=None, until_done: bool = False) -> int:
    """Run one node in its own process until it is done (plant) or told to stop.

    Told to stop (SIGINT, SIGTERM), a node with ``stop()`` (the plant) ends its run as
    at its normal end -- writes its outputs and spins on until it may exit (its recorders
    hold its last state) -- and a recorder (``drain_on_stop``) takes what is still queued.
    Exit code (hm440_ros.exit_codes): 2 for a bad file, field or ROS parameter; the node's
    ``exit_code`` (0 unless it says otherwise); 1, with one line, if closing it failed.
    Under a launcher ($HM440_PARENT_PID) the process is SIGKILLed by the kernel when the
    launcher dies, and its loop writes a heartbeat ($HM440_HEARTBEAT) for the launcher's
    watchdog.
    """
    die_with_parent()
    argv = sys.argv if argv is None else argv
    context = rclpy.Context()
    rclpy.init(args=argv, context=context)
    stop = {"flag": False}

    def on_signal(signum, frame):
        stop["flag"] = True
    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        node = node_class(context=context)
    except (ConfigError, ValueError, ParameterException) as exc:     # bad file, field or ROS parameter
        print(f"{getattr(node_class, '__name__', 'node')}: {exc}", file=sys.stderr)
        rclpy.shutdown(context=context)
        return BAD_INPUT
    if hasattr(node, "on_start"):       # a node that starts by itself (the plant) says so, for the launcher
        node.on_start = lambda: print(STARTED_LINE, file=sys.stderr, flush=True)
    executor = make_executor(context)
    executor.add_node(node)
    heartbeat = Heartbeat.from_env()
    loops = [0]                     # counted here: rclpy's executors (HM440_EXECUTOR) count nothing

    def spin(timeout_s: float):
        executor.spin_once(timeout_sec=timeout_s)
        loops[0] += 1
        if heartbeat is not None:
            heartbeat.beat(loops[0], getattr(executor, "callbacks", 0))
    code = 0
    try:
        while context.ok() and not stop["flag"] and not (until_done and node_finished(node)):
            spin(SPIN_TIMEOUT_S)
        if stop["flag"] and hasattr(node, "stop") and context.ok():
            node.stop()
            while context.ok() and not node_finished(node):
                spin(SPIN_TIMEOUT_S)
        if getattr(node, "drain_on_stop", False) and context.ok():
            deadline = time.monotonic() + DRAIN_MAX_S
            while time.monotonic() < deadline and context.ok() and node.recorder.quiet_for() < DRAIN_QUIET_S:
                spin(0.01)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        close = getattr(node, "close", None)
        try:
            if close is not None:
                close()
        except Exception as exc:            # noqa: BLE001 -- one line and a failing exit code
            print(f"{getattr(node_class, '__name__', 'node')}: closing failed: {type(exc).__name__}: {exc}",
                  file=sys.stderr)
            code = FAILED
        # a process that leaves at once takes its last messages (the final status: what it
        # sent) with it, DDS repairs lost samples from the writer: stay, and say it again
        start, said = time.monotonic(), 0
        linger = LINGER_LAUNCHED_S if os.environ.get(PARENT_ENV) else LINGER_S
        while context.ok() and time.monotonic() < start + linger:
            if hasattr(node, "health") and time.monotonic() >= start + said * LINGER_REPEAT_S:
                said += 1
                node.health.publish()
            executor.spin_once(timeout_sec=0.02)
        executor.remove_node(node)
        health = getattr(node, "health", None)
        if health is not None and health.sent:     # a pipe does not drop it, DDS under load may
            print(SENT_LINE + json.dumps(health.sent, sort_keys=True), file=sys.stderr, flush=True)
        node.destroy_node()
        if context.ok():
            rclpy.shutdown(context=context)
    return code or int(getattr(node, "exit_code", 0))
