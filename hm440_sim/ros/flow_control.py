"""Lockstep flow control between the plant and the recorders (no rclpy: the plant node
feeds it the acknowledgements and the graph, and asks it whether to step).

A recorder acknowledges on /hm440/recorded the latest state up to which it holds every
per-step stream (hm440_metrics.ros.recorder). The plant publishes no state more than
``window`` steps beyond the latest one *every* acknowledging recorder holds (the
slowest sets the pace), so a recorder short of CPU slows the run instead of losing
messages from a full DDS queue. Lockstep never gives up on a recorder for being slow:
the wait is said (a WARN every ``warn_every_s`` naming whom the plant waits for) and
lasts until the recorder catches up, or until it has left the graph (``drop_gone``: its
process ended, or DDS declared it gone), which is a loss the plant reports.
"""
from __future__ import annotations

from bisect import bisect_right
from typing import Callable


def recorder_node(identity: str) -> str:
    """The node name a recorder's identity starts with ("/hm440_metrics (pid 12, ab12cd)")."""
    return identity.split(" (pid", 1)[0]


class RecorderGate:
    """The plant's side of the flow control; ``published_stamps`` is the plant's list of
    the stamps it has published, in order (state k at index k)."""

    def __init__(self, published_stamps: list, needed: int, window: int, warn_every_s: float, enabled: bool,
                 clock: Callable[[], float], warn: Callable[..., None]):
        self.published_stamps = published_stamps
        self.needed = needed                  # recorders waited for (fewer once some have left)
        self.window, self.warn_every_s = window, warn_every_s
        self.enabled = enabled and needed > 0
        self.clock, self.warn = clock, warn   # the clock only times the waits; it decides nothing
        self.acks: dict[str, int] = {}        # newest acknowledged stamp per recorder
        self.dropped: set[str] = set()        # left the graph: no longer waited for
        self.wait_since = None
        self.warnings = 0                     # said during the wait in progress
        self.live_max = 0                     # most /hm440/recorded publishers seen (drop_gone)
        self.wait_s, self.waits, self.lead_max = 0.0, 0, 0

    def on_ack(self, recorder: str, stamp_ns: int, newest_published_ns: int | None) -> bool:
        """File an acknowledgement; False for a dropped recorder's, or one of a state this
        plant never published (another run's)."""
        if recorder in self.dropped or newest_published_ns is None or stamp_ns > newest_published_ns:
            return False
        self.acks[recorder] = max(stamp_ns, self.acks.get(recorder, stamp_ns))
        return True

    def recorded_step(self) -> int:
        """The latest state (control step) every recorder holds, once ``needed`` of them have
        acknowledged; -1: none yet."""
        if len(self.acks) < self.needed:
            return -1
        return bisect_right(self.published_stamps, min(self.acks.values())) - 1

    def keeps_up(self, k: int) -> bool:
        """State k + 1 would be within the window of what the recorders hold."""
        return not self.enabled or k + 1 - self.recorded_step() <= self.window

    def waiting(self, k: int) -> bool:
        """True while the recorders are more than the window behind state k + 1 (timed,
        and said every ``warn_every_s``)."""
        if self.keeps_up(k):
            self.end_wait()
            return False
        now = self.clock()
        if self.wait_since is None:
            self.wait_since, self.warnings = now, 0
            self.waits += 1
        elif now - self.wait_since >= self.warn_every_s * (self.warnings + 1):
            self.warnings += 1
            self.warn(f"waiting {now - self.wait_since:.0f} s for {self.slowest()} to acknowledge the states "
                      f"before {k + 1 - self.window} on /hm440/recorded (lockstep waits for every recorder)",
                      recorder_wait_s=round(now - self.wait_since, 1))
        return True

    def slowest(self) -> str:
        """Who holds the plant back: the recorders that never acknowledged, or the slowest ones."""
        if len(self.acks) < self.needed:
            return f"{self.needed - len(self.acks)} of the {self.needed} recorders (not acknowledged yet)"
        slowest = min(self.acks.values())
        return ", ".join(sorted(name for name, stamp in self.acks.items() if stamp == slowest))

    def note_step(self, k: int):
        """State k + 1 goes out: keep the largest lead over the recorders."""
        if self.enabled:
            self.lead_max = max(self.lead_max, k + 1 - self.recorded_step())

    def drop_gone(self, live: dict[str, int]) -> list[str]:
        """Stop waiting for recorders that have left the graph. ``live``: the publishers of
        /hm440/recorded in the graph now, per fully qualified node name (a recorder's identity
        starts with it; two ``bag record``s share one). Of the recorders of a name with fewer
        publishers left than acknowledging recorders, the slowest are the ones gone (they
        stopped acknowledging); once fewer publishers are left than were ever seen, no more
        recorders are waited for than are left. Returns who was dropped; a WARN says so
        (their bags miss the states after their last acknowledgement)."""
        total = sum(live.values())
        self.live_max = max(self.live_max, total)
        if not self.enabled or total >= self.live_max:
            return []
        gone = []
        for name in sorted({recorder_node(r) for r in self.acks}):
            mine = sorted((stamp, r) for r, stamp in self.acks.items() if recorder_node(r) == name)
            for _, recorder in mine[:max(len(mine) - live.get(name, 0), 0)]:
                gone.append(recorder)
                del self.acks[recorder]
                self.dropped.add(recorder)
        needed = min(self.needed, max(total, len(self.acks)))
        if not gone and needed == self.needed:
            return []
        if needed < self.needed and not gone:
            gone.append(f"{self.needed - needed} recorder(s) that never acknowledged")
        self.needed = needed
        self.enabled = needed > 0
        self.live_max = total
        self.warn(f"{', '.join(gone)} left the graph: lockstep no longer waits for it; its bag misses the states "
                  "after its last acknowledgement", recorders_dropped=", ".join(sorted(self.dropped)) or "none",
                  recorders=", ".join(sorted(self.acks)) or "none")
        return gone

    def end_wait(self):
        """End a wait in progress."""
        if self.wait_since is None:
            return
        self.wait_s += self.clock() - self.wait_since
        self.wait_since = None

    def holds_final(self, k: int) -> bool:
        """The recorders waited for hold state k (or nobody is waited for)."""
        return not self.enabled or self.recorded_step() >= k

    def timing(self) -> dict:
        """Time spent waiting for the recorders, and the most states published beyond the
        latest one they held."""
        return {"recorder_wait_s": self.wait_s, "recorder_waits": self.waits,
                "recorder_lead_max_steps": self.lead_max}
