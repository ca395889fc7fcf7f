"""Values built from objects and found again by those objects' identity.

A parameter tree's mappings are not hashable, and trees made by
``ParamTree.with_overrides`` share every mapping no override touched, so what is
built from a tree (kinematics, a controller's shift laws) is found again by the
identity of what it read. The objects are held with the value, so an id is never
reused while its entry lives.
"""
from __future__ import annotations

from typing import Callable


class IdentityCache:
    """At most ``size`` values, each keyed by the identity of its objects (and plain ``extra``
    keys); the oldest goes first."""

    def __init__(self, size: int):
        self.size = size
        self._entries: dict = {}

    def get(self, objects: tuple, build: Callable, extra: tuple = ()):
        """The value built from ``objects`` (``build()`` the first time)."""
        key = tuple(map(id, objects)) + tuple(extra)
        hit = self._entries.get(key)
        if hit is not None and all(a is b for a, b in zip(hit[0], objects)):
            return hit[1]
        value = build()
        if len(self._entries) >= self.size:
            self._entries.pop(next(iter(self._entries)))
        self._entries[key] = (objects, value)
        return value
