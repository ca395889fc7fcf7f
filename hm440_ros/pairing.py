"""Pairing a control step's inputs by stamp (no rclpy: the nodes feed it validated values).

Every per-step message carries the stamp of the plant state it belongs to (the
speeds, the driver inputs, the truth, an estimate; a command carries the stamp of
the state it answers). In lockstep a node acts on a state only once it holds all
of that state's inputs, whatever order DDS delivered them in; in realtime it acts
on the newest state with the newest value of every other input (zero-order hold).
"""
from __future__ import annotations

from collections import deque

DEFAULT_CAPACITY = 1000        # states waiting for an input before the oldest is given up
DEFAULT_PATIENCE = 100         # realtime: states waiting for their command before the oldest goes on without


class StampPairing:
    """The inputs of one step, gathered by stamp.

    ``put(name, stamp_ns, value)`` files an input (``value`` None: it arrived but was
    invalid; the node holds its last good one). A stamp is *complete* when every
    name in ``required`` has arrived; :meth:`take` returns the complete stamps in
    stamp order. A stamp that completes makes every older, incomplete one obsolete:
    those are given up and counted (``dropped``, states never answered), so one lost
    or mismatched message never blocks the states after it. At most ``capacity``
    stamps wait. An input for a state already acted on (or older) is counted in
    ``late`` and ignored.

    ``optional`` inputs (of ``required``) may be waited out: a stamp that has held every
    other input for ``wait_s`` (the caller's clock, ``now``) completes without them, and the
    missing ones count as *lost* -- later stamps do not wait for them (``waited_out``
    counts the stamps answered so) until a valid one of them arrives again, for any stamp
    (a late one too). An optional input that arrived invalid (None) stays None for its stamp: a
    good value for the same stamp (a second publisher) does not undo it. A TCU does not
    stall the lockstep for a dead observer, yet waits for a live one.
    """

    def __init__(self, required, capacity: int = DEFAULT_CAPACITY, optional=(), wait_s: float = 0.0):
        self.required = frozenset(required)
        self.capacity = int(capacity)
        self.optional = frozenset(optional) & self.required
        self.wait_s = float(wait_s)
        self.pending: dict[int, dict] = {}
        self.first_seen: dict[int, float] = {}     # when a stamp had all but its optional inputs
        self.arrived: dict[int, float] = {}        # when a stamp's first input came
        self.lost: set = set()
        self.dropped = 0
        self.late = 0
        self.waited_out = 0
        self.taken_ns: int | None = None        # newest stamp taken

    def put(self, name: str, stamp_ns: int, value, now: float = 0.0) -> None:
        if value is not None:
            self.lost.discard(name)             # it is there again (a late one too): wait for it
        if self.taken_ns is not None and stamp_ns <= self.taken_ns:
            self.late += 1                      # a state already acted on (or given up)
            return
        inputs = self.pending.setdefault(stamp_ns, {})
        self.arrived.setdefault(stamp_ns, now)
        if name in self.optional and name in inputs and inputs[name] is None:
            return                              # invalid once, invalid for this stamp
        inputs[name] = value
        if stamp_ns not in self.first_seen and (self.required - self.optional) <= inputs.keys():
            self.first_seen[stamp_ns] = now     # the wait for the optional ones starts here
        while len(self.pending) > self.capacity:
            oldest = min(self.pending)
            del self.pending[oldest]
            self.first_seen.pop(oldest, None)
            self.arrived.pop(oldest, None)
            self.dropped += 1

    def lose(self, names) -> None:
        """Give up waiting for these optional inputs (their publisher is gone): the stamps
        waiting for them complete without them, until a valid one arrives again."""
        self.lost |= frozenset(names) & self.optional

    def oldest_waiting(self):
        """(stamp, missing inputs) of the oldest stamp still waiting, or None."""
        if not self.pending:
            return None
        stamp = min(self.pending)
        return stamp, self.required - self.pending[stamp].keys()

    def complete(self, stamp_ns: int, now: float | None = None) -> bool:
        have = self.pending.get(stamp_ns, {}).keys()
        if self.required <= have:
            return True
        missing = self.required - have
        if not missing <= self.optional:
            return False
        if missing <= self.lost:
            return True
        if now is not None and stamp_ns in self.first_seen and now - self.first_seen[stamp_ns] >= self.wait_s:
            self.lost |= missing
            return True
        return False

    def take(self, now: float | None = None) -> list[tuple[int, dict]]:
        """Every complete stamp, oldest first, with its inputs; older incomplete ones are
        dropped. ``now``: the clock ``put`` was given, for waiting out optional inputs."""
        done = sorted(s for s in self.pending if self.complete(s, now))
        if not done:
            return []
        out = []
        for stamp in sorted(self.pending):
            if stamp > done[-1]:
                break
            inputs = self.pending.pop(stamp)
            self.first_seen.pop(stamp, None)
            self.arrived.pop(stamp, None)
            if stamp in done:
                out.append((stamp, inputs))
                if not self.required <= inputs.keys():
                    self.waited_out += 1
            else:
                self.dropped += 1
        self.taken_ns = done[-1]
        return out


class PreviousCommandPairing:
    """A state's speeds with the command in force over the step into it: the command
    that answered the previous state (the first state: ``initial``). That is what the
    plant applied, and it keeps an estimate free of the command it may feed.

    A state waits for that command; if ``patience`` later states arrive first (a lost
    command), the oldest goes on with the last command (counted in ``held``). The observer
    node gives lockstep infinite patience: the command comes, however late. Realtime
    (``hold_latest``): the newest command received.
    """

    def __init__(self, initial, hold_latest: bool = False, patience: float = DEFAULT_PATIENCE):
        self.last = initial
        self.hold_latest = hold_latest
        self.patience = patience
        self.commands: dict[int, object] = {}
        self.waiting: deque = deque()           # (stamp, speeds)
        self.previous_ns: int | None = None     # the last state paired
        self.held = 0

    def command(self, stamp_ns: int, value) -> None:
        if self.previous_ns is not None and stamp_ns < self.previous_ns:
            return                              # answers a state already past
        self.commands[stamp_ns] = value
        if self.hold_latest:
            self.last = value

    def state(self, stamp_ns: int, speeds) -> list[tuple[int, object, object]]:
        """File a state; returns (stamp, speeds, command) of every state ready, in order."""
        if self.previous_ns is not None and stamp_ns <= self.previous_ns:
            return []
        self.waiting.append((stamp_ns, speeds))
        return self.ready()

    def ready(self) -> list[tuple[int, object, object]]:
        out = []
        while self.waiting:
            stamp, speeds = self.waiting[0]
            if self.hold_latest or self.previous_ns is None:
                command = self.last
            elif self.previous_ns in self.commands:
                command = self.last = self.commands[self.previous_ns]
            elif len(self.waiting) > self.patience:
                command = self.last
                self.held += 1
            else:
                break
            self.waiting.popleft()
            self.previous_ns = stamp
            for old in [s for s in self.commands if s < stamp]:
                del self.commands[old]
            out.append((stamp, speeds, command))
        return out
