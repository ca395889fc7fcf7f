"""Writing a bag as it is recorded: chunks flushed as they fill (a killed recorder loses
at most the chunk in progress), metadata.yaml rewritten with each.
"""
from __future__ import annotations

import io
import os
import threading
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Sequence, Union

from .format import (
    DEFAULT_CHUNK_SIZE,
    MESSAGE_ENCODING,
    METADATA_FILE,
    PROFILE,
    SCHEMA_ENCODING,
    BagError,
    _bag_information,
    _dump_yaml,
    _parse_qos,
    _write_text_atomic,
    bag_file_name,
    normalize_type_name,
    schema_text,
    type_hash,
    type_name_of,
)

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
    ``serialize`` turns a message object into CDR bytes (the ROS layer passes
    rclpy.serialization.serialize_message); without it only bytes are written.
    """

    def __init__(self, path: Union[str, os.PathLike], chunk_size: int = DEFAULT_CHUNK_SIZE, *,
                 compression: str = "none", fsync: bool = False, metadata_every_chunk: bool = True,
                 custom_data: Optional[Dict[str, str]] = None,
                 serialize: Optional[Callable[[Any], bytes]] = None):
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
        self._serialize = serialize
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
        """Write one message: its CDR bytes, or a ROS message object (with ``serialize``);
        ``t_ns`` is the log and publish time in integer nanoseconds. A message object on
        an unregistered topic registers the topic with the default QoS."""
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
                    raise BagError(f"topic {topic}: a message object needs a writer made with serialize= "
                                   "(rclpy.serialization.serialize_message); this one takes CDR bytes")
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
