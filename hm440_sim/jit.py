"""One switch for numba: ``HM440_NO_JIT=1`` runs the physics as plain Python.

The plant's hot loop is compiled (cache=True keeps the machine code between
processes); with the switch the same functions run interpreted, which is slow
but lets a debugger step through the physics.
"""
from __future__ import annotations

import os
import time

import numpy as np

if os.environ.get("HM440_NO_JIT"):
    def njit(*args, **kwargs):
        if len(args) == 1 and callable(args[0]) and not kwargs:
            return args[0]
        return lambda fn: fn

    def wall_seconds() -> float:
        return time.perf_counter()
else:
    from numba import njit as _njit

    def njit(*args, **kwargs):
        kwargs.setdefault("cache", True)
        kwargs.setdefault("nogil", True)
        # divisions compile without zero checks (IEEE inf/nan); simulate.run rejects
        # any non-finite result, so nothing silent gets through
        kwargs.setdefault("error_model", "numpy")
        if len(args) == 1 and callable(args[0]):
            return _njit(**kwargs)(args[0])
        return _njit(*args, **kwargs)

    from numba import objmode

    @njit(nogil=False)       # it holds the GIL for the Python call anyway
    def wall_seconds() -> float:
        """time.perf_counter() from compiled code (a benchmark's clock; ~1 us per call)."""
        with objmode(now="float64"):
            now = time.perf_counter()
        return now


def make_record(fields: list[tuple[str, float]]) -> np.record:
    """A numpy record (one struct) with float64 fields, readable as ``rec.name`` in jit code."""
    dtype = np.dtype([(name, np.float64) for name, _ in fields], align=True)
    arr = np.zeros(1, dtype=dtype)
    for name, value in fields:
        arr[0][name] = value
    return arr.view(np.recarray)[0]
