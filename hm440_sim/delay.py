"""Time history for the engine's speed-dependent transport delays (3.13), (3.16)-(3.17).

Samples are stored at the integrator's grid times in a ring buffer that lives in
the system workspace array ``ws``:
ws[0] index of the newest sample, ws[1] its time, ws[2] number of samples,
then ``n_channels`` rows of ``capacity`` samples each from ws[HEADER].
Reading at t - delay interpolates linearly between grid samples; a query newer
than the newest sample returns it (the delays exceed a grid step except above
~5000 rad/s), one older than the buffer returns the oldest.
"""
from __future__ import annotations

import numpy as np

from .jit import njit

HEADER = 3


def make_history(n_channels: int, capacity: int, t0: float, initial: list[float]) -> np.ndarray:
    ws = np.zeros(HEADER + n_channels * capacity)
    # prefilled: before t0 the engine is taken to have run steadily at its initial state
    ws[0], ws[1], ws[2] = 0.0, t0, float(capacity)
    for c, value in enumerate(initial):
        ws[HEADER + c * capacity: HEADER + (c + 1) * capacity] = value
    return ws


@njit
def history_advance(ws, capacity, t):
    """Open the sample at grid time ``t`` (the oldest falls out when full); returns its slot,
    which history_store fills channel by channel."""
    head = (int(ws[0]) + 1) % capacity
    ws[0] = head
    ws[1] = t
    ws[2] = min(ws[2] + 1.0, float(capacity))
    return head


@njit
def history_store(ws, capacity, channel, head, value):
    """``channel``'s value in the sample history_advance opened at slot ``head``."""
    ws[HEADER + channel * capacity + head] = value


@njit
def history_read(ws, capacity, channel, dt, t_query):
    head = int(ws[0])
    count = int(ws[2])
    base = HEADER + channel * capacity
    back = (ws[1] - t_query) / dt
    if back <= 0.0 or count == 1:
        return ws[base + head]
    if back >= count - 1:
        return ws[base + (head - count + 1) % capacity]
    i = int(back)
    w = back - i
    newer = ws[base + (head - i) % capacity]
    older = ws[base + (head - i - 1) % capacity]
    return newer + (older - newer) * w
