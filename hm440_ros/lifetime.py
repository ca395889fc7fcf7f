"""A node process's life under a launcher, without rclpy: it dies with its launcher, it
says on stderr when it has started and what it sent, it shows its progress in a
heartbeat file the launcher's watchdog reads, and it learns from the launcher which
nodes' processes have died (hm440.stack).

Why the last: a node knows another is gone when its endpoints leave the graph, which
DDS decides by a lease (20 s by default); a node paused longer than the lease (in a
debugger) would be declared gone too. Under the launcher the lease is long
(LAUNCH_LEASE_S: a paused node stays a member) and the launcher, which sees a child
exit at once, writes the dead node's name into the gone file ($HM440_GONE); the nodes
count such a node's endpoints as gone (``alive_publishers``)."""
from __future__ import annotations

import mmap
import os
import signal
import struct
import time

SENT_LINE = "hm440-sent "      # + JSON {topic: count}: the node's last word on stderr, for the launcher
STARTED_LINE = "hm440-started"  # the plant's word on stderr that it has started stepping, for the launcher
PARENT_ENV = "HM440_PARENT_PID"        # set by a launcher: the process a node must die with
HEARTBEAT_ENV = "HM440_HEARTBEAT"      # set by a launcher: the file a node's loop writes its progress to
GONE_ENV = "HM440_GONE"                # set by a launcher: the file of the nodes whose processes died
PR_SET_PDEATHSIG = 1                   # prctl(2): the signal a process gets when its parent dies
LAUNCH_LEASE_S = 3600                  # DDS participant lease under the launcher (it sees deaths itself)
LEASE_ANNOUNCEMENT_S = 1               # DDS participant announcements (Fast DDS's default 3 s): one
                                       # missed at start-up delayed a pair's matching by ~2 s in 1 launch of 11
INITIAL_ANNOUNCEMENTS = 10             # ... and at start: this many (Fast DDS's 5) ...
INITIAL_ANNOUNCEMENT_PERIOD_NS = 50_000_000    # ... this far apart (its 100 ms)
HEARTBEAT_PERIOD_NS = 50_000_000       # a reliable writer's heartbeat: how soon a sample a reader missed
                                       # (it had not matched the writer yet) is repaired; Fast DDS's 3 s
                                       # default stalled a lockstep run's first state 2 s in 1 of 3 launches
FASTDDS_PROFILES_ENV = "FASTRTPS_DEFAULT_PROFILES_FILE"     # Fast DDS's XML profile file (rmw_fastrtps)
HEARTBEAT = struct.Struct("<qqq")      # monotonic ns of the last loop, loops, callbacks run


def die_with_parent(signum: int = signal.SIGKILL, parent_pid: int | None = None) -> None:
    """Have the kernel send ``signum`` when the parent dies (whatever kills it: SIGKILL
    leaves it no time to stop its children). ``parent_pid``: the parent expected (default
    $HM440_PARENT_PID; with neither, a process is not tied to its parent: a user's own
    ``hm440 bag record`` outlives its shell). A process whose parent died before prctl took
    effect exits at once."""
    if parent_pid is None:
        text = os.environ.get(PARENT_ENV, "")
        if not text.isdigit():
            return
        parent_pid = int(text)
    try:
        import ctypes
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, signum)
    except (OSError, AttributeError):   # not Linux: the parent's normal exit still ends them
        return
    if os.getppid() != parent_pid:
        os._exit(1)


class Heartbeat:
    """The node's side: ``beat(loops, callbacks)`` after every executor spin (a few hundred
    nanoseconds: a struct into a shared page, no system call)."""

    def __init__(self, path: str):
        self.file = open(path, "r+b")
        self.map = mmap.mmap(self.file.fileno(), HEARTBEAT.size)

    @classmethod
    def from_env(cls) -> "Heartbeat | None":
        path = os.environ.get(HEARTBEAT_ENV)
        try:
            return cls(path) if path else None
        except (OSError, ValueError):       # no heartbeat is no reason not to run
            return None

    def beat(self, loops: int, callbacks: int) -> None:
        HEARTBEAT.pack_into(self.map, 0, time.monotonic_ns(), loops, callbacks)


def new_heartbeat_file(path: str) -> str:
    """The launcher's side: an empty heartbeat for a child to write."""
    with open(path, "wb") as handle:
        handle.write(bytes(HEARTBEAT.size))
    return path


def read_heartbeat(path: str) -> tuple[int, int, int]:
    """(monotonic ns of the last loop, loops, callbacks); zeros before the first."""
    try:
        with open(path, "rb") as handle:
            data = handle.read(HEARTBEAT.size)
        return HEARTBEAT.unpack(data) if len(data) == HEARTBEAT.size else (0, 0, 0)
    except OSError:
        return 0, 0, 0


_gone_cache: dict = {"key": None, "names": frozenset()}


def gone_nodes() -> frozenset:
    """Fully qualified names of the nodes the launcher saw die ($HM440_GONE; none without).
    Read again whenever the file's size changes (it only grows, a line a death; its mtime
    alone can be set before an append's bytes are there)."""
    path = os.environ.get(GONE_ENV)
    if not path:
        return frozenset()
    try:
        st = os.stat(path)
        key = (path, st.st_ino, st.st_size, st.st_mtime_ns)
        if _gone_cache["key"] != key:
            with open(path) as handle:
                text = handle.read()
            names = frozenset(line.strip() for line in text.splitlines() if line.strip())
            # cached under the size read, so a line still being written is read again
            _gone_cache.update(key=(path, st.st_ino, len(text.encode()), st.st_mtime_ns), names=names)
    except OSError:
        pass                            # the last names known stand
    return _gone_cache["names"]


def note_gone(path: str, node_name: str) -> None:
    """The launcher's side: a child's node has died."""
    with open(path, "a") as handle:
        handle.write(node_name + "\n")


def alive_publishers(node, topic: str) -> int:
    """Publishers of ``topic`` in ``node``'s graph, less those of nodes known to be dead."""
    gone = gone_nodes()
    if not gone:
        return node.count_publishers(topic)
    return sum(1 for info in node.get_publishers_info_by_topic(topic)
               if f"{info.node_namespace.rstrip('/')}/{info.node_name}" not in gone)


def fastdds_profile(path: str, lease_s: float = LAUNCH_LEASE_S) -> str:
    """An XML profile for the launcher's nodes: every participant's DDS lease ``lease_s`` and
    announcements (LEASE_ANNOUNCEMENT_S, INITIAL_ANNOUNCEMENTS), every writer's heartbeat
    HEARTBEAT_PERIOD_NS: start-up and repairs wait less."""
    with open(path, "w") as handle:
        handle.write(f"""<?xml version="1.0" encoding="UTF-8" ?>
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="hm440_launch" is_default_profile="true">
    <rtps><builtin><discovery_config>
      <leaseDuration><sec>{int(lease_s)}</sec></leaseDuration>
      <leaseAnnouncement><sec>{int(LEASE_ANNOUNCEMENT_S)}</sec></leaseAnnouncement>
      <initialAnnouncements><count>{INITIAL_ANNOUNCEMENTS}</count>
        <period><sec>0</sec><nanosec>{INITIAL_ANNOUNCEMENT_PERIOD_NS}</nanosec></period></initialAnnouncements>
    </discovery_config></builtin></rtps>
  </participant>
  <data_writer profile_name="hm440_launch_writer" is_default_profile="true">
    <times><heartbeatPeriod><sec>0</sec><nanosec>{HEARTBEAT_PERIOD_NS}</nanosec></heartbeatPeriod></times>
  </data_writer>
</profiles>
""")
    return path


def process_state(pid: int) -> str:
    """The kernel's one-letter state of a live process (R running, S sleeping, T stopped,
    t traced, Z zombie, ...), '' if it is gone."""
    try:
        with open(f"/proc/{pid}/stat") as handle:
            return handle.read().rsplit(")", 1)[1].split()[0]
    except (OSError, IndexError):
        return ""
