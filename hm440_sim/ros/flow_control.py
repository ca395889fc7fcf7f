"""Lockstep flow control between the plant and the recorders (no rclpy: the plant node
feeds it the acknowledgements and asks it whether to step).

A recorder acknowledges on /hm440/recorded the latest state up to which it holds every
per-step stream (hm440_metrics.ros.recorder). The plant publishes no state more than
``window`` steps beyond the latest one *every* acknowledging recorder holds (the
slowest sets the pace), so a recorder short of CPU slows the run instead of losing
messages from a full DDS queue. A wait longer than ``timeout_s`` drops the recorders
that cause it (they are named in a WARN; their bags may miss messages), and the plant
stays held to the others.
"""
from __future__ import annotations

from bisect import bisect_right
from typing import Callable


class RecorderGate:
    """The plant's side of the flow control; ``published_stamps`` is the plant's list of
    the stamps it has published, in order (state k at index k)."""

    def __init__(self, published_stamps: list, needed: int, window: int, timeout_s: float, enabled: bool,
                 clock: Callable[[], float], warn: Callable[..., None]):
        self.published_stamps = published_stamps
        self.needed = needed                  # recorders waited for (fewer if some never answer)
        self.window, self.timeout_s = window, timeout_s
        self.enabled = enabled and needed > 0
        self.clock, self.warn = clock, warn
        self.acks: dict[str, int] = {}        # newest acknowledged stamp per recorder
        self.dropped: set[str] = set()        # timed out: no longer waited for
        self.wait_since = None
        self.ended_at = None                  # when the last wait ended (the plant takes it)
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
        """True while the recorders are more than the window behind state k + 1; the wait is
        timed, and after ``timeout_s`` the stalled recorders are dropped."""
        if self.keeps_up(k):
            self.end_wait()
            return False
        now = self.clock()
        if self.wait_since is None:
            self.wait_since = now
            self.waits += 1
        elif now - self.wait_since >= self.timeout_s:
            self.drop_stalled(now - self.wait_since)
            self.end_wait()
            return self.waiting(k)
        return True

    def note_step(self, k: int):
        """State k + 1 goes out: keep the largest lead over the recorders."""
        if self.enabled:
            self.lead_max = max(self.lead_max, k + 1 - self.recorded_step())

    def drop_stalled(self, waited: float):
        """Stop waiting for the recorders that hold the plant back (the slowest ones), or,
        if some of those waited for never acknowledged, wait only for those that did;
        with none left, for none."""
        need, acks = self.needed, self.acks
        if len(acks) >= need:
            slowest = min(acks.values())
            stalled = sorted(name for name, stamp in acks.items() if stamp == slowest)
            who = ", ".join(stalled)
            for name in stalled:
                del acks[name]
                self.dropped.add(name)
            self.needed = min(need, len(acks))
        else:                       # some never acknowledged at all: wait for those that do
            who = f"{need - len(acks)} of the {need} recorders waited for"
            self.needed = len(acks)
        if self.needed == 0:
            self.enabled = False
        self.warn(f"no acknowledgement on /hm440/recorded for {waited:.2f} s from {who}: "
                  "lockstep goes on without waiting for it; its bag may miss messages",
                  recorders_dropped=", ".join(sorted(self.dropped)) or "none",
                  recorders=", ".join(sorted(self.acks)) or "none")

    def end_wait(self):
        """End a wait in progress (``ended_at`` says when)."""
        if self.wait_since is None:
            return
        now = self.clock()
        self.wait_s += now - self.wait_since
        self.wait_since = None
        self.ended_at = now

    def holds_final(self, k: int) -> bool:
        """The recorders waited for hold state k (or nobody is waited for)."""
        return not self.enabled or self.recorded_step() >= k

    def timing(self) -> dict:
        """Time spent waiting for the recorders, and the most states published beyond the
        latest one they held."""
        return {"recorder_wait_s": self.wait_s, "recorder_waits": self.waits,
                "recorder_lead_max_steps": self.lead_max}
