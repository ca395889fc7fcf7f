"""Recording live topics into a rosbag2 MCAP bag, and playing a bag back.

``TopicRecorder`` subscribes (serialized, no decoding) to the topics of a graph
-- all of them, discovered as they appear, or a given list -- and writes every
message into a :class:`~hm440_metrics.bag.BagWriter` as it arrives. The log
time is the message's own stamp when its type starts with one (a header, or
/clock's time), or for a shift event the time its JSON carries, so lockstep bags
are identical run after run; otherwise the bag's one time base: the latest /clock
heard (0 before the first), or with ``wall_time`` the wall clock. The metrics node
and ``hm440 bag record`` both use it.

Flow control: a recorder acknowledges on /hm440/recorded (std_msgs/Header) the
latest state up to which it has taken every lockstep stream it has heard from
(topics.LOCKSTEP_STREAMS; a stream whose publisher has left the graph, or whose
node the launcher saw die, no longer holds it back: hm440_ros.lifetime), every
ACK_EVERY_MESSAGES of them, and again while its streams are quiet
(ACK_IDLE_PERIOD_S, for ACK_IDLE_FOR_S: a plant waiting for it gets the last word
even if an acknowledgement was lost; and later whenever it holds more than it said). A lockstep plant that waits
for recorders publishes no more than a window of states beyond that stamp, so a
recorder starved of CPU slows the run down instead of losing messages from a
full DDS queue. When the stamps start again from an earlier
time (a new run), the recorder starts over.

``BagPlayer`` republishes a bag's messages with the recorded timing scaled by a
rate, optionally looping, from an offset, for a subset of topics, and with
/clock published from the bag's time so nodes on ``use_sim_time`` follow it.
"""
from __future__ import annotations

import importlib
import json
import os
import secrets
import struct
import time

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.serialization import deserialize_message
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import Header, String

from hm440_sim import topics as hm440_topics
from hm440_ros.lifetime import alive_publishers
from hm440_ros.common import NS_PER_S as NS
from hm440_ros.common import (OK, SENT_PREFIX, WARN, Health, declare, publisher, stamp_from_ns, steady_clock,
                              subscription)

from hm440_metrics.bag import SENT_KEY, TIME_BASE_KEY, BagError, BagWriter, read_bag, scan_bag

DISCOVERY_PERIOD_S = 0.5
# types whose CDR starts with a builtin_interfaces/Time (directly or as header.stamp)
# that carries simulated time here; anything else (diagnostics are stamped by
# whoever publishes them, often on the wall clock) is logged on the recorder's clock
STAMPED_FIRST = {"sensor_msgs/msg/JointState", "rosgraph_msgs/msg/Clock", "std_msgs/msg/Header"}
# an acknowledgement per this many lockstep-stream messages (7 per control step):
# a few control steps, far below any plant's window of unacknowledged steps
ACK_EVERY_MESSAGES = 20
ACK_IDLE_PERIOD_S = 0.02        # while no stream message comes: acknowledge again this often ...
ACK_IDLE_FOR_S = 1.0            # ... for this long after the last one
STATUS_TAKE_LIMIT = 1000        # queued statuses taken at close, at the most
MAX_STAMP_NS = 1 << 64          # MCAP log times are uint64 nanoseconds


def message_class(type_name: str):
    pkg, _, name = type_name.split("/")
    return getattr(importlib.import_module(f"{pkg}.msg"), name)


def event_time_ns(data: bytes) -> int | None:
    """The simulated time a shift event carries in its JSON (its ``t``), None if unreadable:
    a lockstep bag logs it at that time, not at whatever /clock the recorder last heard."""
    try:
        t = json.loads(deserialize_message(data, String).data)["t"]
        return hm440_topics.stamp_ns_of(float(t))
    except Exception:           # noqa: BLE001 -- any bad event is logged on the bag's time base
        return None


def leading_stamp_ns(data: bytes) -> int | None:
    """Time at the start of a CDR message (after the 4-byte encapsulation header)."""
    if len(data) < 12:
        return None
    sec, nanosec = struct.unpack_from("<iI" if data[1] == 1 else ">iI", data, 4)
    return sec * NS + nanosec


class TopicRecorder:
    def __init__(self, node: Node, bag: BagWriter | None, topics: list[str] | None = None,
                 known: dict[str, str] | None = None, listener=None, wall_time: bool = False):
        """Record ``topics`` (None: everything) into ``bag`` (None: only listen).

        ``known`` maps topics to types to subscribe to at once; ``listener(topic,
        type_name, data, t_ns)`` sees every message (the metrics node scores with it);
        ``wall_time``: log unstamped messages on the wall clock, not the simulated time.
        """
        self.node, self.bag, self.wanted, self.listener = node, bag, topics, listener
        self.subscribed: dict[str, str] = {}
        self.closed = False
        self.last_message_s = time.monotonic()
        self.health = getattr(node, "health", None)
        # flow control: newest stamp per lockstep stream, and what was acknowledged, as
        # this recorder (node name and process: two `bag record`s share a node name)
        self.stream_stamps: dict[str, int] = {}
        self.unacknowledged = 0
        self.acknowledged_ns = -1
        self.identity = f"{node.get_fully_qualified_name()} (pid {os.getpid()}, {secrets.token_hex(3)})"
        self.last_stream_message_s = None       # of the lockstep streams only (idle acknowledgements)
        self.clock_ns = None                         # the latest /clock heard
        self.time_base = "wall" if wall_time else "simulated"
        if bag:
            bag.custom_data[TIME_BASE_KEY] = self.time_base
        self.sent: dict[tuple, int] = {}             # (node status, topic) -> messages it says it sent
        self.subscriptions: dict = {}
        self.bad_stamps = self.failed_messages = 0
        self.pub_recorded = publisher(node, Header, hm440_topics.RECORDED)
        self.skip(hm440_topics.RECORDED, "std_msgs/msg/Header")     # flow control, not data
        for name, type_name in (known or {}).items():
            if self.wants(name):
                self.subscribe(name, type_name)
        node.create_timer(DISCOVERY_PERIOD_S, self.discover, clock=steady_clock())
        node.create_timer(ACK_IDLE_PERIOD_S, self.acknowledge_when_idle, clock=steady_clock())

    def wants(self, name: str) -> bool:
        return self.wanted is None or name in self.wanted

    def skip(self, name: str, type_name: str):
        """Mark a topic as handled elsewhere (e.g. our own output written directly)."""
        self.subscribed[name] = type_name

    def subscribe(self, name: str, type_name: str):
        if name in self.subscribed:
            return
        self.subscribed[name] = type_name
        try:
            cls = message_class(type_name)
        except (ImportError, AttributeError, ValueError):
            if self.health:
                self.health.problem(WARN, f"cannot record {name}: unknown type {type_name}")
            return
        if self.bag:
            self.bag.add_topic(name, type_name)
        self.subscriptions[name] = subscription(
            self.node, cls, name, lambda data, n=name, tn=type_name: self.on_message(n, tn, data), raw=True)

    def discover(self):
        for name, types in self.node.get_topic_names_and_types():
            if name not in self.subscribed and types and self.wants(name):
                self.subscribe(name, types[0])

    def quiet_for(self) -> float:
        """Seconds since the last message arrived (a stopping recorder drains until quiet)."""
        return time.monotonic() - self.last_message_s

    def report(self, message: str, **values):
        if self.health:
            self.health.problem(WARN, message, **values)

    def note_sent(self, data: bytes):
        """Keep each node's latest "sent:<topic>" counts from its /diagnostics status."""
        try:
            array = deserialize_message(data, DiagnosticArray)
        except Exception:           # noqa: BLE001 -- not ours to judge; it is recorded as it came
            return
        for status in array.status:
            for kv in status.values:
                if kv.key.startswith(SENT_PREFIX) and kv.value.isdigit():
                    self.sent[(status.name, kv.key[len(SENT_PREFIX):])] = int(kv.value)

    def sent_per_topic(self) -> dict:
        """{topic: messages its publishers said they sent} (their latest statuses, summed)."""
        totals: dict[str, int] = {}
        for (_, topic), count in self.sent.items():
            totals[topic] = totals.get(topic, 0) + count
        return totals

    def unstamped_time_ns(self) -> int:
        """The log time of a message without a stamp of its own, on the bag's one time base:
        simulated -- the latest /clock heard, 0 before the first (rosbag2 with use_sim_time)
        -- or the wall clock."""
        return (self.clock_ns or 0) if self.time_base == "simulated" else time.time_ns()

    def on_message(self, name: str, type_name: str, data: bytes):
        self.last_message_s = time.monotonic()
        t_ns = leading_stamp_ns(data) if type_name in STAMPED_FIRST else \
            event_time_ns(data) if name == hm440_topics.SHIFT_EVENT else None
        if t_ns is not None and not 0 <= t_ns < MAX_STAMP_NS:
            self.bad_stamps += 1        # before 1970 or beyond MCAP's range: logged on the bag's time base
            self.report(f"{name}: a stamp of {t_ns} ns is outside a bag's time range", bad_stamps=self.bad_stamps)
            t_ns = None
        if name == hm440_topics.CLOCK and t_ns is not None:
            self.clock_ns = t_ns
        elif name == hm440_topics.DIAGNOSTICS:
            self.note_sent(data)
        if t_ns is None:
            t_ns = self.unstamped_time_ns()
        try:
            if self.bag and not self.closed:
                self.bag.write(name, data, t_ns)
            if self.listener:
                self.listener(name, type_name, data, t_ns)
        except Exception as exc:        # noqa: BLE001 -- one message must not end the recording
            self.failed_messages += 1
            self.report(f"{name}: a message could not be taken ({type(exc).__name__}: {str(exc)[:120]})",
                        failed_messages=self.failed_messages)
        if name in hm440_topics.LOCKSTEP_STREAMS:
            self.last_stream_message_s = self.last_message_s
            if t_ns < self.stream_stamps.get(name, t_ns):
                self.stream_stamps.clear()          # time went back: a new run
                self.acknowledged_ns = -1
            self.stream_stamps[name] = t_ns
            self.unacknowledged += 1
            if self.unacknowledged >= ACK_EVERY_MESSAGES:
                self.acknowledge()

    def held_ns(self) -> int:
        """The stamp up to which every live lockstep stream has been taken: a stream behind
        the newest counts while its topic still has a publisher."""
        newest = max(self.stream_stamps.values())
        return min(stamp for name, stamp in self.stream_stamps.items()
                   if stamp == newest or alive_publishers(self.node, name) > 0)

    def acknowledge(self, again: bool = False):
        """Publish the latest state held (``again``: even if it was acknowledged already)."""
        self.unacknowledged = 0
        if not self.stream_stamps or self.closed:
            return
        held_ns = self.held_ns()
        if held_ns > self.acknowledged_ns or again:
            self.acknowledged_ns = max(held_ns, self.acknowledged_ns)
            self.pub_recorded.publish(Header(stamp=stamp_from_ns(held_ns), frame_id=self.identity))

    def acknowledge_when_idle(self):
        """While the streams are quiet (other topics, such as our own /diagnostics, do not
        count): say the last word again for ACK_IDLE_FOR_S after their last message, and
        after that still acknowledge what is held and not yet said, however long it has been
        quiet (a recorder paused after the run's last state would otherwise never say it,
        and the lockstep plant waits for it)."""
        if self.last_stream_message_s is None:
            return
        quiet = time.monotonic() - self.last_stream_message_s
        if ACK_IDLE_PERIOD_S <= quiet <= ACK_IDLE_FOR_S:
            self.acknowledge(again=True)
        elif quiet > ACK_IDLE_FOR_S and self.stream_stamps and self.held_ns() > self.acknowledged_ns:
            self.acknowledge()

    def take_queued_statuses(self):
        """Record the /diagnostics statuses still queued, ahead of any data backlog: the
        nodes' last "sent:" counts must be in the bag even when the data is not."""
        sub = self.subscriptions.get(hm440_topics.DIAGNOSTICS)
        for _ in range(STATUS_TAKE_LIMIT if sub is not None else 0):
            try:
                taken = sub.handle.take_message(sub.msg_type, sub.raw)
            except Exception:           # noqa: BLE001 -- the context may be going down
                return
            if taken is None:
                return
            self.on_message(hm440_topics.DIAGNOSTICS, self.subscribed[hm440_topics.DIAGNOSTICS], taken[0])

    def close(self):
        if not self.closed:
            self.take_queued_statuses()
            self.closed = True
            if self.bag:
                self.bag.custom_data[SENT_KEY] = json.dumps(self.sent_per_topic(), sort_keys=True)
                self.bag.close()


class RecorderNode(Node):
    """``hm440 bag record``: every topic (or the listed ones) into ``bag_dir``."""

    drain_on_stop = True

    def __init__(self, **node_kwargs):
        super().__init__("hm440_recorder", **node_kwargs)
        bag_dir = declare(self, "bag_dir", "", "bag folder to create")
        topics = declare(self, "topics", [""], "topics to record (empty: all)")
        wall_time = declare(self, "wall_time", False, "log messages without a stamp on the wall clock "
                                                      "(default: the simulated time of /clock)")
        if not bag_dir:
            raise ValueError("parameter bag_dir: a bag folder is required")
        self.health = Health(self, "hm440_recorder")
        wanted = [t for t in topics if t] or None
        self.recorder = TopicRecorder(self, BagWriter(bag_dir), wanted, wall_time=wall_time)
        self.health.set(OK, "recording", bag_dir=bag_dir)

    def close(self):
        self.recorder.close()


class BagPlayer(Node):
    """``hm440 bag play``: republish a bag with its timing scaled by ``rate``."""

    def __init__(self, bag_dir: str, rate: float = 1.0, loop: bool = False, topics: list[str] | None = None,
                 start_offset: float = 0.0, clock_hz: float = 0.0, **node_kwargs):
        super().__init__("hm440_player", **node_kwargs)
        self.damage = ""           # what could not be read (a killed recorder's tail, damaged chunks)
        try:
            messages = read_bag(bag_dir, topics or None)
        except BagError:           # unclosed or damaged: what its intact chunks hold
            scan = scan_bag(bag_dir)
            messages = sorted(scan.messages, key=lambda m: m.t_ns)
            self.damage = ", ".join(filter(None, [
                "" if scan.complete else f"not closed ({scan.truncated_bytes} bytes unreadable)",
                f"{len(scan.corrupt_chunks)} damaged chunks skipped" if scan.corrupt_chunks else ""]))
        if clock_hz > 0:
            messages = [m for m in messages if m.topic != "/clock"]
        if topics:         # (scan_bag does not filter)
            messages = [m for m in messages if m.topic in topics]
        self.messages = messages
        self.rate, self.loop, self.clock_hz = rate, loop, clock_hz
        self.t0 = (messages[0].t_ns if messages else 0) + int(start_offset * NS)
        self.outputs = {}
        for m in messages:
            if m.topic not in self.outputs:
                self.outputs[m.topic] = publisher(self, message_class(m.type_name), m.topic)
        self.clock_pub = publisher(self, ClockMsg, "/clock") if clock_hz > 0 else None
        self.published = 0
        self.done = not messages

    def wait_for_subscribers(self, seconds: float, spin_once=None):
        """Wait until every topic has a subscriber (recorders discover topics late)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline and not all(
                p.get_subscription_count() > 0 for p in self.outputs.values()):
            if spin_once:
                spin_once()
            time.sleep(0.01)

    def play(self, spin_once=None):
        """Publish everything in time (blocking); ``spin_once`` lets callbacks run."""
        while not self.done:
            start = time.monotonic()
            next_clock = 0.0
            for m in self.messages:
                if m.t_ns < self.t0:
                    continue
                due = start + (m.t_ns - self.t0) / NS / self.rate
                while True:
                    now = time.monotonic()
                    if self.clock_pub and now >= next_clock:
                        bag_ns = self.t0 + int((now - start) * self.rate * NS)
                        self.clock_pub.publish(ClockMsg(clock=stamp_from_ns(min(bag_ns, m.t_ns))))
                        next_clock = now + 1.0 / self.clock_hz
                    if now >= due:
                        break
                    time.sleep(min(due - now, 1.0 / self.clock_hz if self.clock_pub else 0.01))
                self.outputs[m.topic].publish(m.data)
                self.published += 1
                if spin_once:
                    spin_once()
            self.done = not self.loop

    def wait_until_delivered(self, seconds: float) -> list[str]:
        """Wait until every subscriber acknowledged every message (reliable QoS): a player
        that left before would take its last samples with it. The topics not acknowledged."""
        deadline = time.monotonic() + seconds
        return [topic for topic, pub in self.outputs.items()
                if not pub.wait_for_all_acked(Duration(seconds=max(0.0, deadline - time.monotonic())))]
