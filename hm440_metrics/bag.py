"""rosbag2-compatible MCAP bags, written without rosbag2 (and without an rclpy Context).

A bag is a folder ``DIR`` holding ``DIR_0.mcap`` and ``metadata.yaml``, laid out
as ``ros2 bag record -s mcap`` on Jazzy lays it out, so that ``ros2 bag
info/play``, Foxglove and PlotJuggler open it:

* MCAP profile ``ros2``; one schema per message type, named ``pkg/msg/Type``,
  encoding ``ros2msg``, holding the type's full definition the way
  rosbag2_storage_mcap writes it: the type's own ``.msg`` text, then for every
  nested type (depth first, dependencies of a type in sorted order, each type
  once) ``"\\n" + "=" * 80 + "\\n" + "MSG: pkg/Type\\n"`` and that type's text;
* one channel per topic, message encoding ``cdr``, metadata
  ``offered_qos_profiles`` (a YAML string) and ``topic_type_hash``;
* messages are CDR bytes (``rclpy.serialization.serialize_message``) with
  log_time = publish_time = the time the caller passes (int nanoseconds:
  simulated time here);
* an MCAP metadata record ``rosbag2`` with key ``serialized_metadata`` (the
  bag metadata as YAML), which rosbag2 reads to learn the metadata version
  (written at open so a crashed file has one, and again at close);
* ``metadata.yaml``: ``rosbag2_bagfile_information`` version 9.

Crash safety: messages are collected in chunks (``chunk_size`` bytes,
uncompressed by default like rosbag2); each finished chunk is written and
flushed to the OS at once, and ``metadata.yaml`` is rewritten then with the
counts of everything on disk. A recorder killed before ``close()`` loses only
the chunk in progress; :func:`scan_bag` reads what a truncated file holds and
:func:`recover_bag` writes a complete bag from it.

Importing this module needs neither ROS nor rclpy; ``rclpy.serialization`` is
imported only when a message object (not bytes) is written.
"""
from __future__ import annotations

import io
import json
import os
import re
import struct
import sys
import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Iterable, List, NamedTuple, Optional, Sequence, Tuple, Union

import yaml

__all__ = [
    "BagError", "BagWriter", "BagMessage", "ScanResult", "DEFAULT_QOS_YAML", "DEFAULT_CHUNK_SIZE",
    "qos_profile_yaml", "schema_text", "type_hash", "normalize_type_name", "type_name_of",
    "read_bag", "read_metadata", "scan_bag", "recover_bag", "bag_file_name", "PARAMS_FILE_KEY",
]

DEFAULT_CHUNK_SIZE = 256 * 1024
METADATA_FILE = "metadata.yaml"
METADATA_VERSION = 9
ROS_DISTRO = "jazzy"
SEPARATOR = "=" * 80
PROFILE = "ros2"
SCHEMA_ENCODING = "ros2msg"
MESSAGE_ENCODING = "cdr"

_MCAP_MAGIC = b"\x89MCAP0\r\n"
_OP_FOOTER = 0x02
_OP_CHUNK = 0x06

# rmw's "infinite" duration as rosbag2 writes it.
_INFINITE = {"sec": 9223372036, "nsec": 854775807}

_PRIMITIVES = frozenset({
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16",
    "int32", "uint32", "int64", "uint64", "string", "wstring",
})
_TYPE_RE = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:(msg|srv|action)/)?([A-Za-z][A-Za-z0-9_]*)$")


class BagError(ValueError):
    """A bag cannot be written or read as asked."""


# --------------------------------------------------------------------------- QoS

def qos_profile(reliability: str = "reliable", durability: str = "volatile",
                history: str = "unknown", depth: int = 0) -> Dict[str, Any]:
    """One offered QoS profile as rosbag2 (metadata version 9) records it.

    The defaults are what ``ros2 bag record`` stores for an ordinary rclpy/rclcpp
    publisher (history is reported as ``unknown`` by the graph)."""
    return {
        "history": history,
        "depth": int(depth),
        "reliability": reliability,
        "durability": durability,
        "deadline": dict(_INFINITE),
        "lifespan": dict(_INFINITE),
        "liveliness": "automatic",
        "liveliness_lease_duration": dict(_INFINITE),
        "avoid_ros_namespace_conventions": False,
    }


def _qos_list_to_yaml(profiles: Sequence[Dict[str, Any]]) -> str:
    """Serialize a list of QoS profiles the way yaml-cpp's Dump does in rosbag2
    (block sequence of maps, two-space indent, no trailing newline)."""
    if not profiles:
        return ""
    lines: List[str] = []
    for p in profiles:
        first = True
        for key, value in p.items():
            lead = "- " if first else "  "
            first = False
            if isinstance(value, dict):
                lines.append(f"{lead}{key}:")
                for k2, v2 in value.items():
                    lines.append(f"    {k2}: {_scalar(v2)}")
            else:
                lines.append(f"{lead}{key}: {_scalar(value)}")
    return "\n".join(lines)


def _scalar(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    return str(v)


def qos_profile_yaml(reliability: str = "reliable", durability: str = "volatile",
                     history: str = "unknown", depth: int = 0) -> str:
    """The ``offered_qos_profiles`` YAML string for one publisher with these policies
    (e.g. ``durability="transient_local"`` for latched topics)."""
    return _qos_list_to_yaml([qos_profile(reliability, durability, history, depth)])


DEFAULT_QOS_YAML = qos_profile_yaml()


def _parse_qos(qos: Union[str, Sequence[Dict[str, Any]], None]) -> Tuple[List[Dict[str, Any]], str]:
    """-> (list of profiles for metadata.yaml, YAML string for the MCAP channel)."""
    if qos is None:
        qos = DEFAULT_QOS_YAML
    if isinstance(qos, str):
        loaded = yaml.safe_load(qos) if qos.strip() else []
        if loaded is None:
            loaded = []
        if not isinstance(loaded, list) or not all(isinstance(p, dict) for p in loaded):
            raise BagError(f"offered QoS must be a YAML list of profiles, got {qos!r}")
        return loaded, qos
    profiles = [dict(p) for p in qos]
    return profiles, _qos_list_to_yaml(profiles)


# --------------------------------------------------------------------------- types and schemas

def normalize_type_name(type_name: str) -> str:
    """``pkg/Type`` or ``pkg/msg/Type`` -> ``pkg/msg/Type``."""
    m = _TYPE_RE.match(type_name or "")
    if not m:
        raise BagError(f"not a ROS 2 message type name: {type_name!r} (expected pkg/msg/Type)")
    return f"{m.group(1)}/{m.group(2) or 'msg'}/{m.group(3)}"


def type_name_of(msg_or_class: Any) -> str:
    """``pkg/msg/Type`` of a generated rclpy message class or instance."""
    cls = msg_or_class if isinstance(msg_or_class, type) else type(msg_or_class)
    parts = cls.__module__.split(".")
    if len(parts) < 2 or parts[1] not in ("msg", "srv", "action"):
        raise BagError(f"{cls.__module__}.{cls.__qualname__} is not a generated ROS 2 message class")
    return f"{parts[0]}/{parts[1]}/{cls.__name__}"


def _share_dirs() -> List[Path]:
    dirs: List[Path] = []
    for prefix in (sys.prefix, sys.base_prefix, *os.environ.get("AMENT_PREFIX_PATH", "").split(os.pathsep)):
        if prefix:
            d = Path(prefix) / "share"
            if d not in dirs:
                dirs.append(d)
    return dirs


def _interface_file(type_name: str, ext: str) -> Optional[Path]:
    pkg, ns, name = normalize_type_name(type_name).split("/")
    for share in _share_dirs():
        p = share / pkg / ns / f"{name}{ext}"
        if p.is_file():
            return p
    return None


def msg_dependencies(text: str, package: str) -> List[str]:
    """Nested (non-primitive) field types of a ``.msg`` text, as sorted ``pkg/Type``.

    Handles comments, constants (``int8 FOO=1``), defaults, arrays (``T[]``,
    ``T[N]``, ``T[<=N]``), bounded strings (``string<=N``) and types without a
    package, which belong to ``package`` (``Header`` in std_msgs is std_msgs/Header).
    """
    deps = set()
    for raw in text.splitlines():
        line = raw.split("#", 1)[0].strip()
        parts = line.split(None, 1)
        if len(parts) < 2:
            continue
        base = parts[0].split("[", 1)[0]
        base = base.split("<=", 1)[0]
        if not base or base in _PRIMITIVES:
            continue
        segs = base.split("/")
        if len(segs) == 1:
            dep = f"{package}/{segs[0]}"
        elif len(segs) == 2:
            dep = base
        elif len(segs) == 3:
            dep = f"{segs[0]}/{segs[2]}"
        else:
            raise BagError(f"cannot understand field type {parts[0]!r} in {package}")
        deps.add(dep)
    return sorted(deps)


def _load_msg(type_name: str) -> str:
    path = _interface_file(type_name, ".msg")
    if path is None:
        tried = ", ".join(str(d) for d in _share_dirs())
        raise BagError(f"no .msg file for {normalize_type_name(type_name)} under share/ of {tried}")
    return path.read_text(encoding="utf-8")


def schema_text(type_name: str) -> str:
    """The full ``ros2msg`` definition of a type, exactly as rosbag2_storage_mcap
    builds it: own text, then each nested type once (depth first, sorted) after a
    line of 80 '=' and ``MSG: pkg/Type``."""
    root = normalize_type_name(type_name)
    seen = set()
    cache: Dict[str, Tuple[str, List[str]]] = {}

    def spec(name: str) -> Tuple[str, List[str]]:
        if name not in cache:
            text = _load_msg(name)
            cache[name] = (text, msg_dependencies(text, name.split("/")[0]))
        return cache[name]

    def append(name: str, depth: int) -> str:
        if depth <= 0:
            raise BagError(f"recursion too deep resolving the definition of {root}")
        text, deps = spec(name)
        out = text
        for dep in deps:
            if dep not in seen:
                seen.add(dep)
                out += "\n" + SEPARATOR + "\n" + "MSG: " + dep + "\n" + append(dep, depth - 1)
        return out

    return append(root, 50)


def type_hash(type_name: str) -> str:
    """The type's RIHS01 hash from the installed type description (``<Type>.json``
    beside the ``.msg``), as rosbag2 stores it in ``type_description_hash``; "" if
    there is none."""
    name = normalize_type_name(type_name)
    path = _interface_file(name, ".json")
    if path is None:
        return ""
    try:
        for entry in json.loads(path.read_text(encoding="utf-8")).get("type_hashes", []):
            if entry.get("type_name") == name:
                return str(entry.get("hash_string", ""))
    except (OSError, ValueError):
        pass
    return ""


# --------------------------------------------------------------------------- metadata.yaml

class _Dumper(yaml.SafeDumper):
    """Indents block sequences under their key, as yaml-cpp does."""

    def increase_indent(self, flow=False, indentless=False):  # noqa: D401
        return super().increase_indent(flow, False)


def _dump_yaml(doc: Any) -> str:
    return yaml.dump(doc, Dumper=_Dumper, sort_keys=False, default_flow_style=False,
                     allow_unicode=True, width=100000)


def bag_file_name(bag_dir: Union[str, os.PathLike]) -> str:
    """``DIR_0.mcap`` for a bag folder ``DIR``."""
    return f"{Path(bag_dir).resolve().name}_0.mcap"


# custom_data key under which hm440 recorders note the plant's parameter file
# (hm440_sim.config.params_reference: '' = the packaged one); reports read it
PARAMS_FILE_KEY = "hm440.params_file"


def _bag_information(file_name: str, topics: List[Dict[str, Any]], counts: Dict[str, int],
                     start_ns: Optional[int], end_ns: Optional[int],
                     custom_data: Optional[Dict[str, str]] = None) -> Dict[str, Any]:
    total = sum(counts.values())
    start = start_ns if start_ns is not None else 0
    duration = (end_ns - start_ns) if (start_ns is not None and end_ns is not None) else 0
    return {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": int(duration)},
        "starting_time": {"nanoseconds_since_epoch": int(start)},
        "message_count": int(total),
        "topics_with_message_count": [
            {"topic_metadata": dict(t), "message_count": int(counts.get(t["name"], 0))} for t in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [file_name],
        "files": [{
            "path": file_name,
            "starting_time": {"nanoseconds_since_epoch": int(start)},
            "duration": {"nanoseconds": int(duration)},
            "message_count": int(total),
        }],
        "custom_data": dict(custom_data or {}),
        "ros_distro": ROS_DISTRO,
    }


def _write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(path.name + ".tmp")
    with open(tmp, "w", encoding="utf-8") as f:
        f.write(text)
        f.flush()
    os.replace(tmp, path)


def read_metadata(path: Union[str, os.PathLike]) -> Dict[str, Any]:
    """The ``rosbag2_bagfile_information`` mapping of a bag folder (or of the
    ``metadata.yaml`` path itself)."""
    p = Path(path)
    if p.is_dir():
        p = p / METADATA_FILE
    if not p.is_file():
        raise BagError(f"no {METADATA_FILE} at {p}")
    doc = yaml.safe_load(p.read_text(encoding="utf-8")) or {}
    info = doc.get("rosbag2_bagfile_information")
    if not isinstance(info, dict):
        raise BagError(f"{p} has no rosbag2_bagfile_information")
    return info


# --------------------------------------------------------------------------- writer

class _FlushingStream:
    """File wrapper for mcap's Writer: the Writer only writes whole records
    (a finished chunk and its message indexes, metadata, the summary), so
    flushing on every write puts each finished chunk in the OS at once."""

    def __init__(self, f: io.BufferedWriter, fsync: bool):
        self._f = f
        self._fsync = fsync
        self.writes = 0

    def write(self, data) -> int:
        n = self._f.write(data)
        if len(data):
            self._f.flush()
            if self._fsync:
                os.fsync(self._f.fileno())
            self.writes += 1
        return n

    def tell(self) -> int:
        return self._f.tell()

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        self._f.close()


@dataclass
class _Topic:
    name: str
    type_name: str
    channel_id: int
    qos_list: List[Dict[str, Any]]
    type_hash: str
    count: int = 0
    sequence: int = 0
    msg_class: Any = None


def _library_string() -> str:
    try:
        from importlib.metadata import version
        hm = version("hm440")
    except Exception:  # pragma: no cover - not installed
        hm = "0"
    try:
        import mcap
        mc = getattr(mcap, "__version__", None) or __import__("mcap.writer").writer.__version__
    except Exception:  # pragma: no cover
        mc = "?"
    return f"hm440_metrics.bag/{hm} (mcap-python/{mc})"


class BagWriter:
    """Write a rosbag2 (Jazzy, MCAP storage) bag folder.

    >>> with BagWriter("out/run1") as bag:               # doctest: +SKIP
    ...     bag.add_topic("/clock", "rosgraph_msgs/msg/Clock")
    ...     bag.write("/clock", clock_msg, t_ns)

    ``path`` must not exist or be an empty folder (:class:`BagError` otherwise).
    ``chunk_size`` bounds the data lost if the process dies (bytes of
    uncompressed message records per chunk). ``compression``: ``"none"``
    (rosbag2's default), ``"zstd"`` or ``"lz4"`` (needs the Python package).
    ``fsync`` also syncs each chunk to disk (survives power loss, costs time).
    ``metadata_every_chunk`` rewrites metadata.yaml after each chunk so that it
    always describes what is on disk. ``custom_data`` (string keys and values) is
    metadata.yaml's ``custom_data``, as rosbag2 keeps a recorder's own notes.
    """

    def __init__(self, path: Union[str, os.PathLike], chunk_size: int = DEFAULT_CHUNK_SIZE, *,
                 compression: str = "none", fsync: bool = False, metadata_every_chunk: bool = True,
                 custom_data: Optional[Dict[str, str]] = None):
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        if self.path.exists():
            if not self.path.is_dir():
                raise BagError(f"bag path {str(self.path)!r} exists and is not a folder")
            if any(self.path.iterdir()):
                raise BagError(f"bag folder {str(self.path)!r} exists and is not empty; refusing to overwrite")
        if int(chunk_size) <= 0:
            raise BagError(f"chunk_size must be positive, got {chunk_size}")
        comp = {"none": CompressionType.NONE, "": CompressionType.NONE,
                "zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4}.get(str(compression).lower())
        if comp is None:
            raise BagError(f"unknown compression {compression!r} (none, zstd or lz4)")
        self.path.mkdir(parents=True, exist_ok=True)
        self.file_name = bag_file_name(self.path)
        self.mcap_path = self.path / self.file_name
        self.metadata_path = self.path / METADATA_FILE
        self.chunk_size = int(chunk_size)
        self.metadata_every_chunk = metadata_every_chunk
        self.custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        self._lock = threading.RLock()
        self._topics: Dict[str, _Topic] = {}
        self._schemas: Dict[str, int] = {}
        self._start: Optional[int] = None
        self._end: Optional[int] = None
        self._closed = False
        self._serialize = None
        self.chunks_written = 0

        self._file = open(self.mcap_path, "xb")
        self._stream = _FlushingStream(self._file, fsync)
        try:
            self._writer = Writer(self._stream, chunk_size=self.chunk_size, compression=comp)
            self._writer.start(profile=PROFILE, library=_library_string())
            # The metadata record tells rosbag2 which metadata version (and so which
            # QoS string format) this file uses, even if the file never gets a summary.
            self._add_rosbag2_record()
            self._write_metadata_yaml()
        except Exception:
            self._file.close()
            raise

    # -- topics

    def add_topic(self, name: str, type_name: Any, qos_yaml: Union[str, Sequence[Dict[str, Any]], None] = None,
                  *, schema: Optional[str] = None, type_description_hash: Optional[str] = None) -> int:
        """Register a topic; returns its MCAP channel id (the same id again if the
        topic is already registered with the same type).

        ``type_name``: ``pkg/msg/Type`` (``pkg/Type`` accepted) or a message class.
        ``qos_yaml``: the offered QoS profiles, a YAML string as in the MCAP channel
        metadata (see :func:`qos_profile_yaml`) or a list of profile dicts.
        ``schema`` overrides the definition text (default: built from the installed
        ``.msg`` files); ``type_description_hash`` overrides the RIHS01 hash.
        """
        tname = type_name_of(type_name) if isinstance(type_name, type) else normalize_type_name(type_name)
        if not isinstance(name, str) or not name.startswith("/"):
            raise BagError(f"topic name must be an absolute ROS name, got {name!r}")
        with self._lock:
            self._check_open()
            existing = self._topics.get(name)
            if existing is not None:
                if existing.type_name != tname:
                    raise BagError(f"topic {name} already registered as {existing.type_name}, not {tname}")
                return existing.channel_id
            qos_list, qos_str = _parse_qos(qos_yaml)
            thash = type_hash(tname) if type_description_hash is None else type_description_hash
            schema_id = self._schemas.get(tname)
            if schema_id is None:
                text = schema_text(tname) if schema is None else schema
                schema_id = self._writer.register_schema(
                    name=tname, encoding=SCHEMA_ENCODING, data=text.encode("utf-8"))
                self._schemas[tname] = schema_id
            channel_id = self._writer.register_channel(
                topic=name, message_encoding=MESSAGE_ENCODING, schema_id=schema_id,
                metadata={"offered_qos_profiles": qos_str, "topic_type_hash": thash})
            self._topics[name] = _Topic(name, tname, channel_id, qos_list, thash)
            self._write_metadata_yaml()
            return channel_id

    # -- messages

    def write(self, topic: str, msg: Any, t_ns: int) -> None:
        """Write one message: a ROS message object (serialized here with
        rclpy.serialization) or its CDR bytes; ``t_ns`` is the log and publish
        time in integer nanoseconds. A message object on an unregistered topic
        registers the topic with the default QoS."""
        if isinstance(t_ns, bool) or not isinstance(t_ns, int):
            try:
                import numpy as np  # numpy ints are fine
                if isinstance(t_ns, np.integer):
                    t_ns = int(t_ns)
                else:
                    raise TypeError
            except (ImportError, TypeError):
                raise BagError(f"time must be integer nanoseconds, got {t_ns!r}") from None
        if t_ns < 0 or t_ns >= 1 << 64:
            raise BagError(f"time out of range for MCAP (uint64 ns): {t_ns}")
        with self._lock:
            self._check_open()
            info = self._topics.get(topic)
            if isinstance(msg, (bytes, bytearray, memoryview)):
                if info is None:
                    raise BagError(f"topic {topic} is not registered (add_topic) and bytes carry no type")
                data = bytes(msg)
            else:
                if info is None:
                    self.add_topic(topic, type(msg))
                    info = self._topics[topic]
                if info.msg_class is not type(msg):
                    got = type_name_of(msg)
                    if got != info.type_name:
                        raise BagError(f"topic {topic} carries {info.type_name}, got a {got}")
                    info.msg_class = type(msg)
                if self._serialize is None:
                    from rclpy.serialization import serialize_message
                    self._serialize = serialize_message
                data = self._serialize(msg)
            before = self._stream.writes
            self._writer.add_message(channel_id=info.channel_id, log_time=t_ns, data=data,
                                     publish_time=t_ns, sequence=info.sequence)
            info.sequence = (info.sequence + 1) & 0xFFFFFFFF
            info.count += 1
            self._start = t_ns if self._start is None else min(self._start, t_ns)
            self._end = t_ns if self._end is None else max(self._end, t_ns)
            if self._stream.writes != before:
                self._chunk_done()

    def flush(self) -> None:
        """End the chunk in progress now (it is written and flushed) — e.g. at a
        scenario boundary, so that nothing before it can be lost."""
        with self._lock:
            self._check_open()
            if hasattr(self._writer, "flush"):
                before = self._stream.writes
                self._writer.flush()
                if self._stream.writes != before:
                    self._chunk_done()

    def _chunk_done(self) -> None:
        self.chunks_written += 1
        if self.metadata_every_chunk:
            self._write_metadata_yaml()

    # -- state

    @property
    def counts(self) -> Dict[str, int]:
        """Messages written per topic (registered topics with none included)."""
        with self._lock:
            return {name: t.count for name, t in self._topics.items()}

    @property
    def message_count(self) -> int:
        with self._lock:
            return sum(t.count for t in self._topics.values())

    @property
    def topics(self) -> Dict[str, str]:
        """topic -> type name."""
        with self._lock:
            return {name: t.type_name for name, t in self._topics.items()}

    @property
    def closed(self) -> bool:
        return self._closed

    def metadata(self) -> Dict[str, Any]:
        """The ``rosbag2_bagfile_information`` mapping for what has been written."""
        with self._lock:
            topics = [{
                "name": t.name,
                "type": t.type_name,
                "serialization_format": MESSAGE_ENCODING,
                "offered_qos_profiles": t.qos_list,
                "type_description_hash": t.type_hash,
            } for t in self._topics.values()]
            return _bag_information(self.file_name, topics, self.counts, self._start, self._end,
                                    self.custom_data)

    def _write_metadata_yaml(self) -> None:
        _write_text_atomic(self.metadata_path, _dump_yaml({"rosbag2_bagfile_information": self.metadata()}))

    def _add_rosbag2_record(self) -> None:
        self._writer.add_metadata("rosbag2", {"serialized_metadata": _dump_yaml(self.metadata())})

    def _check_open(self) -> None:
        if self._closed:
            raise BagError(f"bag {str(self.path)!r} is closed")

    def close(self) -> None:
        """Finish the MCAP (last chunk, summary, footer) and write metadata.yaml.
        Closing again does nothing."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._add_rosbag2_record()
                self._writer.finish()
                self._file.flush()
            finally:
                self._file.close()
            self._write_metadata_yaml()

    def __enter__(self) -> "BagWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# --------------------------------------------------------------------------- readers

class BagMessage(NamedTuple):
    topic: str
    type_name: str
    t_ns: int
    data: bytes


def _mcap_file(path: Union[str, os.PathLike]) -> Path:
    p = Path(path)
    if p.is_file():
        return p
    if not p.is_dir():
        raise BagError(f"no bag at {str(p)!r}")
    meta = p / METADATA_FILE
    if meta.is_file():
        try:
            rel = read_metadata(p).get("relative_file_paths") or []
            if rel and (p / rel[0]).is_file():
                return p / rel[0]
        except (BagError, yaml.YAMLError):
            pass
    candidates = sorted(p.glob("*.mcap"))
    if not candidates:
        raise BagError(f"no .mcap file in bag folder {str(p)!r}")
    return candidates[0]


def read_bag(path: Union[str, os.PathLike], topics: Optional[Iterable[str]] = None) -> List[BagMessage]:
    """All messages of a bag (folder or .mcap file) as (topic, type_name, t_ns,
    bytes), in log-time order. A file that was not closed (no summary/footer)
    raises :class:`BagError`; use :func:`scan_bag` for it."""
    from mcap.exceptions import McapError
    from mcap.reader import make_reader

    f = _mcap_file(path)
    wanted = list(topics) if topics is not None else None
    out: List[BagMessage] = []
    try:
        with open(f, "rb") as fh:
            reader = make_reader(fh)
            for schema, channel, message in reader.iter_messages(topics=wanted):
                out.append(BagMessage(channel.topic, schema.name if schema else "", message.log_time,
                                      bytes(message.data)))
    except (McapError, struct.error, EOFError) as e:
        raise BagError(f"{f} cannot be read as a complete MCAP file ({e!r}); "
                       f"if its writer died, use scan_bag/recover_bag") from e
    return out


@dataclass
class ScanResult:
    """What a sequential scan of a (possibly truncated) MCAP file found."""
    path: Path
    messages: List[BagMessage] = field(default_factory=list)
    #: topic -> (type name, offered_qos_profiles string, topic_type_hash)
    topics: Dict[str, Tuple[str, str, str]] = field(default_factory=dict)
    #: type name -> schema text
    schemas: Dict[str, str] = field(default_factory=dict)
    complete: bool = False     #: footer found: the file was closed properly
    chunks: int = 0            #: complete chunks
    valid_bytes: int = 0       #: bytes up to the end of the last complete record
    file_bytes: int = 0

    @property
    def counts(self) -> Dict[str, int]:
        c = {t: 0 for t in self.topics}
        for m in self.messages:
            c[m.topic] = c.get(m.topic, 0) + 1
        return c

    @property
    def truncated_bytes(self) -> int:
        """Bytes after the last complete record (a partly written chunk)."""
        return self.file_bytes - self.valid_bytes


def _valid_prefix(data: memoryview) -> Tuple[int, bool, int]:
    """Walk the record framing (opcode u8, length u64) -> (end of the last complete
    record, footer seen, complete chunk count)."""
    n = len(data)
    pos = len(_MCAP_MAGIC)
    chunks = 0
    while pos + 9 <= n:
        op = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        end = pos + 9 + length
        if end > n:
            break
        if op == _OP_CHUNK:
            chunks += 1
        pos = end
        if op == _OP_FOOTER:
            return min(n, pos + len(_MCAP_MAGIC)), True, chunks
    return pos, False, chunks


def scan_bag(path: Union[str, os.PathLike]) -> ScanResult:
    """Read a bag's MCAP sequentially, tolerating a truncated tail (a writer killed
    before close): every message in a complete chunk is returned, in file order.
    Only mcap's own record parser is used on the complete records."""
    from mcap.exceptions import EndOfFile
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    f = _mcap_file(path)
    data = f.read_bytes()
    result = ScanResult(path=f, file_bytes=len(data))
    if data[:len(_MCAP_MAGIC)] != _MCAP_MAGIC:
        raise BagError(f"{f} is not an MCAP file (bad magic)")
    end, complete, chunks = _valid_prefix(memoryview(data))
    result.valid_bytes, result.complete, result.chunks = end, complete, chunks
    body = data[len(_MCAP_MAGIC):] if complete else data[len(_MCAP_MAGIC):end]
    schemas: Dict[int, Schema] = {}
    channels: Dict[int, Channel] = {}
    reader = StreamReader(io.BytesIO(body), skip_magic=True)
    try:
        for rec in reader.records:
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
                result.schemas[rec.name] = rec.data.decode("utf-8")
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
                sname = schemas[rec.schema_id].name if rec.schema_id in schemas else ""
                result.topics[rec.topic] = (sname, rec.metadata.get("offered_qos_profiles", ""),
                                            rec.metadata.get("topic_type_hash", ""))
            elif isinstance(rec, Message):
                ch = channels.get(rec.channel_id)
                if ch is None:
                    raise BagError(f"{f}: message on unknown channel {rec.channel_id}")
                result.messages.append(BagMessage(ch.topic, result.topics[ch.topic][0], rec.log_time,
                                                  bytes(rec.data)))
    except EndOfFile:
        pass  # the valid prefix ends without a footer
    return result


def recover_bag(src: Union[str, os.PathLike], dst: Union[str, os.PathLike],
                chunk_size: int = DEFAULT_CHUNK_SIZE) -> ScanResult:
    """Write a complete bag at ``dst`` (new folder) from everything :func:`scan_bag`
    finds in ``src`` (same topics, schemas, QoS, times and custom_data). Returns the scan."""
    scan = scan_bag(src)
    try:
        custom_data = read_metadata(src).get("custom_data") or {}
    except (BagError, OSError, yaml.YAMLError):
        custom_data = {}            # no readable metadata.yaml: nothing to carry over
    with BagWriter(dst, chunk_size=chunk_size, custom_data=custom_data) as out:
        for topic, (tname, qos, thash) in scan.topics.items():
            out.add_topic(topic, tname, qos or DEFAULT_QOS_YAML, schema=scan.schemas.get(tname),
                          type_description_hash=thash)
        for m in scan.messages:
            out.write(m.topic, m.data, m.t_ns)
    return scan
