"""numba, set up once: ``njit`` with the cache on, and ``HM440_NO_JIT=1`` to run the
physics as plain Python (slow, but a debugger steps through it).

numba caches compiled code on disk but only notices edits to the file that
defines a function, not to the files it calls into (hm440.fast_loop compiles the
plant's and the TCU's functions into one loop). So the cache lives in a folder
named after a hash of every source numba compiles or reads constants from: the
packages with compiled code (COMPILED_PACKAGES, their ROS adapters left out) and the
application's compiled modules (COMPILED_FILES: the compiled loop, the bench's part
timer). An edit there starts a clean cache (``hm440 warmup`` fills it, once,
before the next run); an edit anywhere else (a node, the command line, a figure)
keeps it. The hash is computed once, here, before numba is imported, and handed to
every child process in NUMBA_CACHE_DIR; set that yourself to override.
"""
from __future__ import annotations

import hashlib
import os
import time

import numpy as np

NO_JIT = bool(os.environ.get("HM440_NO_JIT"))
COMPILED_PACKAGES = ("hm440_sim", "hm440_tcu", "hm440_observer")    # njit code, and what it reads
COMPILED_FILES = (os.path.join("hm440", "fast_loop.py"), os.path.join("hm440", "bench_parts.py"))  # the application's compiled modules
ADAPTERS = "ros"                                                    # no compiled code in a package's ros/


def source_hash() -> str:
    """The compiled sources' hash (module docstring), 16 hex digits."""
    top = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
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


def cache_dir() -> str:
    """The numba cache's folder: NUMBA_CACHE_DIR, set from source_hash() on first use."""
    if "NUMBA_CACHE_DIR" not in os.environ:
        base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
        os.environ["NUMBA_CACHE_DIR"] = os.path.join(base, "hm440-numba", source_hash())
    return os.environ["NUMBA_CACHE_DIR"]


if NO_JIT:
    def njit(*args, **kwargs):
        if len(args) == 1 and callable(args[0]) and not kwargs:
            return args[0]
        return lambda fn: fn

    def wall_seconds() -> float:
        return time.perf_counter()
else:
    cache_dir()                     # before numba reads its configuration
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


def record_rows(rows: np.ndarray) -> np.ndarray:
    """A structured array whose rows read as ``row.name``: compiled code does that on the
    plain array; plain Python needs the recarray view (its rows are numpy.void otherwise)."""
    return rows.view(np.recarray) if NO_JIT else rows


def float_record_dtype(names) -> np.dtype:
    """The aligned dtype of a record of float64 fields ``names`` (make_record, make_records)."""
    return np.dtype([(name, np.float64) for name in names], align=True)


def make_records(names, rows) -> np.ndarray:
    """A structured array of float64 fields ``names``, one row per tuple of ``rows`` (in
    ``names`` order), whose rows read as ``row.name`` in jit code (record_rows)."""
    out = np.zeros(len(rows), dtype=float_record_dtype(names))
    for i, row in enumerate(rows):
        out[i] = tuple(float(v) for v in row)
    return record_rows(out)


def make_record(fields: list[tuple[str, float]]) -> np.record:
    """A numpy record (one struct) with float64 fields, readable as ``rec.name`` in jit code."""
    arr = np.zeros(1, dtype=float_record_dtype([name for name, _ in fields]))
    for name, value in fields:
        arr[0][name] = value
    return arr.view(np.recarray)[0]


def arithmetic_platform() -> str:
    """What a run's floating-point results depend on besides the code: the CPU (model and
    the instruction sets libm and numba choose code paths by), the C library and the
    numpy/numba versions. Two runs agree to the bit only where this agrees: glibc picks
    exp/pow/log implementations by CPU feature, and the last bit of one of them is enough
    to move a stiff 2.5 s run by ~1e-13 rad/s."""
    import platform
    model, flags = "", set()
    try:
        with open("/proc/cpuinfo") as handle:
            for line in handle:
                key, _, value = line.partition(":")
                if key.strip() == "model name" and not model:
                    model = value.strip()
                elif key.strip() == "flags" and not flags:
                    flags = set(value.split())
    except OSError:
        model = platform.processor()
    features = ",".join(f for f in ("sse4_2", "avx", "avx2", "fma", "avx512f") if f in flags)
    try:
        import numba
        jit_version = "off" if NO_JIT else numba.__version__
    except ImportError:
        jit_version = "none"
    libc = "-".join(platform.libc_ver())
    return (f"{platform.machine()} {model} [{features}]; {libc}; numpy {np.__version__}; "
            f"numba {jit_version}")


def cached_dispatchers(prefixes: tuple[str, ...]) -> list:
    """The numba dispatchers with an on-disk cache that the loaded modules named ``prefixes``
    define at module level (the functions a factory builds at run time load at their first
    call: the plant node steps once before it starts)."""
    if NO_JIT:
        return []
    import sys

    from numba.core.caching import FunctionCache
    from numba.core.dispatcher import Dispatcher
    found = {}
    for name, module in list(sys.modules.items()):
        if module is None or not name.startswith(prefixes):
            continue
        for value in list(vars(module).values()):
            if isinstance(value, Dispatcher) and isinstance(value._cache, FunctionCache):
                found[id(value)] = value
    return list(found.values())


def preload(prefixes: tuple[str, ...]) -> int:
    """Load every signature numba's cache holds for the dispatchers of ``prefixes``
    (cached_dispatchers), so that a node's first shift does not stop to read machine code
    from the disk. Only signatures whose cache entry matches the source are asked for (a
    changed source is left to be compiled where it is called); one whose entry cannot be
    read is compiled here, before the node is ready, rather than in the run. Returns the
    number of signatures loaded. Uses numba's cache index (numba.core.caching): if its
    layout changes, nothing is preloaded."""
    loaded = 0
    for dispatcher in cached_dispatchers(prefixes):
        try:
            cache = dispatcher._cache
            codegen = dispatcher.targetctx.codegen()
            index = cache._cache_file._load_index()
            for key in index:
                sig = key[0]
                if key != cache._index_key(sig, codegen) or tuple(sig) in dispatcher.overloads:
                    continue
                dispatcher.compile(sig)
                loaded += 1
        except Exception:       # noqa: BLE001 -- a preload that fails leaves the first call to load it
            continue
    return loaded


class CompileWatch:
    """Counts numba compilations (not cache loads: numba announces those apart) from
    ``start()`` on, e.g. once a node has preloaded its kernels and reports ready: a
    compilation in the middle of a run is a warm-up that missed something (hm440 warmup).
    ``names`` lists what was compiled, outermost first."""

    def __init__(self):
        self.count, self.names, self.depth = 0, [], 0
        self.active = False

    def start(self) -> "CompileWatch":
        if NO_JIT or self.active:
            return self
        from numba.core import event

        class _Listener(event.Listener):
            def on_start(inner, ev):
                if self.depth == 0:
                    self.count += 1
                    dispatcher = (ev.data or {}).get("dispatcher")
                    self.names.append(getattr(getattr(dispatcher, "py_func", None), "__qualname__", "?"))
                self.depth += 1

            def on_end(inner, ev):
                self.depth -= 1
        event.register("numba:compile", _Listener())
        self.active = True
        return self
