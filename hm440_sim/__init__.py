"""hm440 plant library: the GM Hydramatic 440 powertrain, importable without ROS.

numba caches compiled code on disk but only notices edits to the file that
defines a function, not to the files it calls into (hm440.fast_loop compiles the
plant's and the TCU's functions into one loop). So the cache lives in a folder
named after a hash of the sources of every hm440 package beside this one: any
edit anywhere starts a clean cache, and an unchanged tree reuses it across
processes (set NUMBA_CACHE_DIR yourself to override).
"""
from __future__ import annotations

import hashlib
import os


def _source_hash() -> str:
    here = os.path.dirname(os.path.abspath(__file__))
    top = os.path.dirname(here)
    digest = hashlib.sha256()
    for package in sorted(p for p in os.listdir(top) if p.startswith("hm440") and os.path.isdir(os.path.join(top, p))):
        for folder, subfolders, files in sorted(os.walk(os.path.join(top, package))):
            subfolders.sort()
            for name in sorted(f for f in files if f.endswith(".py")):
                path = os.path.join(folder, name)
                with open(path, "rb") as handle:
                    digest.update(os.path.relpath(path, top).encode() + b"\0" + handle.read())
    return digest.hexdigest()[:16]


if "NUMBA_CACHE_DIR" not in os.environ:
    _base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    os.environ["NUMBA_CACHE_DIR"] = os.path.join(_base, "hm440-numba", _source_hash())
