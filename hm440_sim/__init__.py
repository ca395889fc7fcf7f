"""hm440 plant library: the GM Hydramatic 440 powertrain, importable without ROS.

numba caches compiled code on disk but only notices edits to the file that
defines a function, not to the files it calls into. So the cache lives in a
folder named after a hash of this package's sources: any edit anywhere starts
a clean cache, and an unchanged tree reuses it across processes (set
NUMBA_CACHE_DIR yourself to override).
"""
from __future__ import annotations

import hashlib
import os


def _source_hash() -> str:
    root = os.path.dirname(os.path.abspath(__file__))
    digest = hashlib.sha256()
    for name in sorted(os.listdir(root)):
        if name.endswith(".py"):
            with open(os.path.join(root, name), "rb") as handle:
                digest.update(name.encode() + b"\0" + handle.read())
    return digest.hexdigest()[:16]


if "NUMBA_CACHE_DIR" not in os.environ:
    _base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    os.environ["NUMBA_CACHE_DIR"] = os.path.join(_base, "hm440-numba", _source_hash())
