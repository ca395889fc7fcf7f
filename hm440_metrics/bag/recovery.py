"""Reading what a bag whose recorder was killed holds, and rewriting it complete.
"""
from __future__ import annotations

import io
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Tuple, Union

import yaml

from .format import _MCAP_MAGIC, _OP_CHUNK, _OP_FOOTER, DEFAULT_CHUNK_SIZE, DEFAULT_QOS_YAML, BagError, read_metadata
from .reader import BagMessage, _mcap_file
from .writer import BagWriter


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
    #: (file offset, reason) of every chunk whose CRC or compression failed: its messages are lost
    corrupt_chunks: List[Tuple[int, str]] = field(default_factory=list)
    valid_bytes: int = 0       #: bytes up to the end of the last complete record
    file_bytes: int = 0

    @property
    def counts(self) -> Dict[str, int]:
        c = {t: 0 for t in self.topics}
        for m in self.messages:
            c[m.topic] = c.get(m.topic, 0) + 1
        return c

    @property
    def intact(self) -> bool:
        """Closed, and every chunk read back as written."""
        return self.complete and not self.corrupt_chunks

    @property
    def truncated_bytes(self) -> int:
        """Bytes after the last complete record (a partly written chunk)."""
        return self.file_bytes - self.valid_bytes


def _records(data: memoryview):
    """Walk the record framing (opcode u8, length u64): (opcode, start, end) of every complete
    record after the magic, up to the footer or the first record that does not fit."""
    n, pos = len(data), len(_MCAP_MAGIC)
    while pos + 9 <= n:
        op = data[pos]
        (length,) = struct.unpack_from("<Q", data, pos + 1)
        end = pos + 9 + length
        if end > n:
            return
        yield op, pos, end
        pos = end
        if op == _OP_FOOTER:
            return


def _parse(reader) -> list:
    """Every record a StreamReader yields from one top-level record (its end is an EndOfFile)."""
    from mcap.exceptions import EndOfFile
    out = []
    try:
        for rec in reader.records:
            out.append(rec)
    except EndOfFile:
        pass
    return out


def scan_bag(path: Union[str, os.PathLike]) -> ScanResult:
    """Read a bag's MCAP sequentially, tolerating a truncated tail (a writer killed before
    close) and damaged chunks: every message of every complete chunk whose CRC and
    compression check out is returned, in file order; a chunk that fails is listed in
    ``corrupt_chunks`` (never skipped silently). mcap's own parser reads each record."""
    from mcap.records import Channel, Message, Schema
    from mcap.stream_reader import StreamReader

    f = _mcap_file(path)
    data = f.read_bytes()
    result = ScanResult(path=f, file_bytes=len(data))
    if data[:len(_MCAP_MAGIC)] != _MCAP_MAGIC:
        raise BagError(f"{f} is not an MCAP file (bad magic)")
    schemas: Dict[int, Schema] = {}
    channels: Dict[int, Channel] = {}
    view = memoryview(data)
    result.valid_bytes = len(_MCAP_MAGIC)
    for op, start, end in _records(view):
        result.valid_bytes = end
        if op == _OP_FOOTER:
            result.complete = True
            result.valid_bytes = min(len(data), end + len(_MCAP_MAGIC))
        if op == _OP_CHUNK:
            result.chunks += 1
        try:
            records = _parse(StreamReader(io.BytesIO(bytes(view[start:end])), skip_magic=True, validate_crcs=True))
        except Exception as exc:           # noqa: BLE001 -- CRC, decompression, framing: all say "damaged"
            if op != _OP_CHUNK:
                raise BagError(f"{f}: damaged record at byte {start} ({type(exc).__name__}: {exc})") from None
            result.corrupt_chunks.append((start, f"{type(exc).__name__}: {exc}"[:200]))
            continue
        for rec in records:
            if isinstance(rec, Schema):
                schemas[rec.id] = rec
                result.schemas[rec.name] = rec.data.decode("utf-8", errors="replace")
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
