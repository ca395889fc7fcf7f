"""rclpy plumbing shared by the hm440 nodes: parameters, QoS, messages, diagnostics.

The physics never imports this module; the nodes are thin adapters around
plain Python objects (Powertrain, TransmissionControlUnit, observers, metrics).
"""
from __future__ import annotations

import math
import time
from itertools import repeat
from typing import Iterable, Sequence

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import PublisherEventCallbacks, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState

from hm440_sim.config import ParamTree, load_params, parse_assignments
from hm440_sim.jit import CompileWatch, preload
from hm440_sim.topics import NS_PER_S, ns_of_stamp, stamp_ns_of

# Reliable and deep enough that a lockstep run never drops a message and a
# recorder that lags a little still gets everything.
STREAM_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=2000, reliability=ReliabilityPolicy.RELIABLE)
LATEST_ONLY_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1, reliability=ReliabilityPolicy.RELIABLE)
DIAGNOSTICS_PERIOD_S = 1.0
MESSAGE_LIMIT = 2000            # characters of a status message (a rejected message may be huge)
PROBLEM_QUIET_S = 0.1           # repeated problems of one level: logged and published at most this often

OK, WARN, ERROR = DiagnosticStatus.OK, DiagnosticStatus.WARN, DiagnosticStatus.ERROR


def publisher(node: Node, msg_type, topic: str, qos=STREAM_QOS):
    """A publisher without rclpy's default QoS-event handlers: each one is a waitable
    that every executor wait would otherwise rebuild (most of the in-process cost)."""
    return node.create_publisher(msg_type, topic, qos,
                                 event_callbacks=PublisherEventCallbacks(use_default_callbacks=False))


SENT_PREFIX = "sent:"           # a status value "sent:<topic>" = messages this node published on it


class CountedPublisher:
    """A publisher that counts what it sends into its node's Health (``sent:<topic>`` in every
    status): recorders compare the counts with what they hold, so a loss is never silent."""

    __slots__ = ("publisher", "counts", "topic")

    def __init__(self, node: Node, health: "Health", msg_type, topic: str, qos=STREAM_QOS):
        self.publisher, self.counts, self.topic = publisher(node, msg_type, topic, qos), health.sent, topic
        self.counts.setdefault(topic, 0)

    def publish(self, msg):
        self.publisher.publish(msg)
        self.counts[self.topic] += 1

    def get_subscription_count(self) -> int:
        return self.publisher.get_subscription_count()


def subscription(node: Node, msg_type, topic: str, callback, qos=STREAM_QOS, raw: bool = False):
    return node.create_subscription(msg_type, topic, callback, qos, raw=raw,
                                    event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False))


CDR_HEADER = 4                  # bytes of the encapsulation header; alignment counts from after it
CDR_SIZES = {"boolean": 1, "octet": 1, "char": 1, "uint8": 1, "int8": 1, "uint16": 2, "int16": 2, "uint32": 4,
             "int32": 4, "uint64": 8, "int64": 8, "float": 4, "double": 8, "long double": 8, "wchar": 2}


def serialize_deterministic(msg) -> bytes:
    """CDR bytes of ``msg`` with its alignment padding, and the bytes past its end, zeroed.
    rclpy's serialize_message leaves them as the heap had them, so one message serialized
    twice can differ in bytes no reader looks at (a recorder writing its own messages into
    a lockstep bag must write the same bytes every run); DDS hands them over zeroed. The
    result is checked by decoding it: should a layout defeat the walk, rclpy's bytes are kept."""
    from rclpy.serialization import deserialize_message, serialize_message
    data = bytearray(serialize_message(msg))
    try:
        end = CDR_HEADER + _zero_padding(msg, data, 0)
        data[end:] = bytes(len(data) - end)
        if deserialize_message(bytes(data), type(msg)) == msg:
            return bytes(data)
    except (AttributeError, IndexError, KeyError, TypeError, ValueError):
        pass
    return serialize_message(msg)


def _zero_padding(msg, data: bytearray, offset: int) -> int:
    for name, kind in zip(type(msg).get_fields_and_field_types(), type(msg).SLOT_TYPES):
        offset = _zero_value(kind, getattr(msg, name), data, offset)
    return offset


def _zero_value(kind, value, data: bytearray, offset: int) -> int:
    from rosidl_parser.definition import AbstractSequence, AbstractString, Array, BasicType, NamespacedType

    def align(n: int) -> int:
        pad = (-offset) % n
        data[CDR_HEADER + offset:CDR_HEADER + offset + pad] = bytes(pad)
        return offset + pad
    if isinstance(kind, BasicType):
        size = CDR_SIZES[kind.typename]
        return align(size) + size
    if isinstance(kind, AbstractString):
        return align(4) + 4 + len(value.encode()) + 1
    if isinstance(kind, NamespacedType):
        return _zero_padding(value, data, offset)
    if isinstance(kind, (AbstractSequence, Array)):
        if isinstance(kind, AbstractSequence):
            offset = align(4) + 4
        for item in value:
            offset = _zero_value(kind.value_type, item, data, offset)
        return offset
    raise TypeError(f"no CDR layout for {kind}")


def stamp_from_seconds(t: float) -> Time:
    return stamp_from_ns(stamp_ns_of(t))


def stamp_from_ns(ns: int) -> Time:
    return Time(sec=ns // NS_PER_S, nanosec=ns % NS_PER_S)


stamp_ns = ns_of_stamp          # a builtin_interfaces Time -> integer nanoseconds


def joint_state(stamp, names: Sequence[str], position=None, velocity=None, effort=None) -> JointState:
    """A JointState stamped ``stamp``: a builtin_interfaces Time, or seconds."""
    msg = JointState()
    msg.header.stamp = stamp if isinstance(stamp, Time) else stamp_from_seconds(stamp)
    msg.name = list(names)
    if position is not None:
        msg.position = [float(v) for v in position]
    if velocity is not None:
        msg.velocity = [float(v) for v in velocity]
    if effort is not None:
        msg.effort = [float(v) for v in effort]
    return msg


def declare(node: Node, name: str, default, description: str, lo=None, hi=None, choices=None):
    """Declare a ROS parameter with a descriptor (and range); returns its value."""
    desc = ParameterDescriptor(description=description)
    if choices:
        desc.additional_constraints = "one of: " + ", ".join(choices)
    if lo is not None and isinstance(default, float):
        desc.floating_point_range = [FloatingPointRange(from_value=float(lo), to_value=float(hi), step=0.0)]
    elif lo is not None and isinstance(default, int) and not isinstance(default, bool):
        desc.integer_range = [IntegerRange(from_value=int(lo), to_value=int(hi), step=1)]
    value = node.declare_parameter(name, default, desc).value
    if choices and value not in choices:
        raise ValueError(f"parameter {name}: expected one of {', '.join(choices)}, got {value!r}")
    return value


from . import OVERRIDES_PARAMETER  # noqa: E402 -- rclpy-free, so the launcher names it without ROS


def declare_params_tree(node: Node, whose: str) -> ParamTree:
    """``params_file`` and ``params_overrides`` (NAME=VALUE strings) of a node: the
    parameter tree its model is built from (``whose``: the plant's truth, the TCU's
    belief, ...)."""
    path = declare(node, "params_file", "", f"parameter YAML of {whose} ('' = the packaged hm440.yaml)")
    texts = declare(node, OVERRIDES_PARAMETER, [""],
                    f"NAME=VALUE overrides of {whose}, e.g. friction.mu_a=0.07 ('' = none)")
    return load_params(path or None, parse_assignments(texts, f"parameter {OVERRIDES_PARAMETER}"),
                       source=f"parameter {OVERRIDES_PARAMETER}")


def with_sim_time(node_kwargs: dict) -> dict:
    """Nodes other than the plant follow /clock: use_sim_time defaults to true."""
    from rclpy.parameter import Parameter
    overrides = list(node_kwargs.get("parameter_overrides", []))
    if not any(p.name == "use_sim_time" for p in overrides):
        overrides.append(Parameter("use_sim_time", Parameter.Type.BOOL, True))
    return {**node_kwargs, "parameter_overrides": overrides}


def steady_clock() -> Clock:
    return Clock(clock_type=ClockType.STEADY_TIME)


class Health:
    """A node's /diagnostics status: level, message and key values, published ~1 Hz
    and at once when something goes wrong."""

    def __init__(self, node: Node, name: str, hardware_id: str = "hm440", stamp=None):
        """``stamp()`` gives the header time (default: the node's clock)."""
        self.node, self.name, self.hardware_id = node, name, hardware_id
        self.stamp = stamp or (lambda: node.get_clock().now().to_msg())
        self.level, self.message = OK, "starting"
        self.values: dict[str, str] = {}
        self.report_failures = 0           # logs or publications that failed (never fatal)
        self.problems, self.last_problem_s = 0, -float("inf")
        self.sent: dict[str, int] = {}     # messages published per topic (CountedPublisher)
        self.compiles = None               # CompileWatch of load_kernels
        self.compiles_said = 0
        self.publisher = publisher(node, DiagnosticArray, "/diagnostics", 10)
        self.timer = node.create_timer(DIAGNOSTICS_PERIOD_S, self.publish, clock=steady_clock())

    def set(self, level: int, message: str, publish_now: bool = False, **values):
        self.level, self.message = level, message
        self.values.update({k: str(v) for k, v in values.items()})
        if publish_now:
            self.publish()

    def problem(self, level: int, message: str, **values):
        """Log and publish a problem at once; the status stays until set() again. Problems of
        the level in force within PROBLEM_QUIET_S of the last are only counted and go out
        with the next periodic status (a flood of bad messages is not a flood of logs)."""
        now = time.monotonic()
        self.problems += 1
        quiet = level == self.level and now - self.last_problem_s < PROBLEM_QUIET_S
        self.last_problem_s = now
        if quiet:
            self.set(level, message, problems=self.problems, **values)
            return
        self.log(level, message)
        self.set(level, message, publish_now=True, problems=self.problems, **values)

    def log(self, level: int, message: str):
        """Log at the status's severity. rclpy ties a severity to each call site (it raises
        "Logger severity cannot be changed between calls"), so every severity has a line
        of its own; a failure to log is counted, never fatal."""
        try:
            log = self.node.get_logger()
            if level >= ERROR:
                log.error(message)
            elif level == WARN:
                log.warning(message)
            else:
                log.info(message)
        except Exception:           # noqa: BLE001 -- reporting must not end the node
            self.report_failures += 1

    def load_kernels(self, prefixes: tuple[str, ...]) -> int:
        """Load the node's compiled kernels from numba's cache now, before it reports ready
        (hm440_sim.jit.preload), then count every compilation after (``compiled_in_run`` in
        each status; a WARN names them: the warm-up, hm440 warmup, missed them)."""
        loaded = preload(prefixes)
        self.compiles = CompileWatch().start()
        self.values["compiled_in_run"] = "0"
        return loaded

    def say_compiles(self):
        watch = self.compiles
        if watch is None or watch.count == self.compiles_said:
            return
        self.compiles_said = watch.count
        self.values["compiled_in_run"] = str(watch.count)
        self.log(WARN, f"compiled {watch.count} kernel(s) during the run ({', '.join(watch.names[-5:])}): the "
                       "warm-up (hm440 warmup) missed them; lockstep waited, a realtime run lost its pace")

    def publish(self):
        self.say_compiles()
        try:
            values = [KeyValue(key=k, value=v) for k, v in sorted(self.values.items())]
            values += [KeyValue(key=SENT_PREFIX + topic, value=str(n)) for topic, n in sorted(self.sent.items())]
            status = DiagnosticStatus(level=self.level, name=self.name, message=self.message[:MESSAGE_LIMIT],
                                      hardware_id=self.hardware_id, values=values)
            msg = DiagnosticArray(status=[status])
            msg.header.stamp = self.stamp()
            self.publisher.publish(msg)
        except Exception:           # noqa: BLE001 -- e.g. the context is shutting down
            self.report_failures += 1


def finite(values: Iterable[float]) -> bool:
    return all(math.isfinite(v) for v in values)


def validate_vector(msg: JointState, field: str, expected_names: Sequence[str], lo, hi):
    """Check a JointState: names, length, finite values in [lo, hi] (scalars, or one
    bound per name).

    Returns (values, None) or (None, reason)."""
    names = list(msg.name)
    values = list(getattr(msg, field))
    if names != list(expected_names):
        return None, f"element order {names} is not {list(expected_names)}"
    if len(values) != len(expected_names):
        return None, f"{field} has {len(values)} values, expected {len(expected_names)}"
    if not finite(values):
        return None, f"{field} has non-finite values {values}"
    lows, highs = (repeat(b) if isinstance(b, (int, float)) else b for b in (lo, hi))
    if any(v < low or v > high for v, low, high in zip(values, lows, highs)):     # plain Python: ~1 us
        return None, f"{field} outside [{lo}, {hi}]: {values}"
    return np.array(values, dtype=float), None


def wall_time() -> float:
    return time.perf_counter()

