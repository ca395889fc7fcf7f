"""hm440 plant library: the GM Hydramatic 440 powertrain, importable without ROS.

numba caches compiled code on disk but only notices edits to the file that
defines a function, not to the files it calls into (hm440.fast_loop compiles the
plant's and the TCU's functions into one loop). So the cache lives in a folder
named after a hash of every source numba compiles or reads constants from: the
packages with compiled code (COMPILED_PACKAGES, their ROS adapters left out) and the
fused loop. An edit there starts a clean cache (``hm440 warmup`` fills it, once,
before the next run); an edit anywhere else (a node, the command line, a figure)
keeps it. Set NUMBA_CACHE_DIR yourself to override.
"""
from __future__ import annotations

import hashlib
import os

COMPILED_PACKAGES = ("hm440_sim", "hm440_tcu", "hm440_observer")    # njit code, and what it reads
COMPILED_FILES = (os.path.join("hm440", "fast_loop.py"),)          # the application's one compiled module
ADAPTERS = "ros"                                                    # no compiled code in a package's ros/


def _source_hash() -> str:
    here = os.path.dirname(os.path.abspath(__file__))
    top = os.path.dirname(here)
    paths = list(COMPILED_FILES)
    for package in COMPILED_PACKAGES:
        for folder, subfolders, files in os.walk(os.path.join(top, package)):
            subfolders[:] = sorted(d for d in subfolders if d != ADAPTERS)
            paths += [os.path.relpath(os.path.join(folder, f), top) for f in files if f.endswith(".py")]
    digest = hashlib.sha256()
    for rel in sorted(paths):
        try:
            with open(os.path.join(top, rel), "rb") as handle:
                digest.update(rel.encode() + b"\0" + handle.read())
        except OSError:             # an installed copy without the application: hash what is there
            continue
    return digest.hexdigest()[:16]


if "NUMBA_CACHE_DIR" not in os.environ:
    _base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    os.environ["NUMBA_CACHE_DIR"] = os.path.join(_base, "hm440-numba", _source_hash())
