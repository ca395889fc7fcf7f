"""Reading a complete bag.
"""
from __future__ import annotations

import os
from pathlib import Path
from typing import Iterable, List, NamedTuple, Optional, Union

import yaml

from .format import METADATA_FILE, BagError, read_metadata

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
    bytes), in log-time order, every chunk's CRC checked. A file that was not closed
    (no summary/footer) or is damaged raises :class:`BagError`; scan_bag reads what
    can be read of it."""
    from mcap.reader import make_reader

    f = _mcap_file(path)
    wanted = list(topics) if topics is not None else None
    out: List[BagMessage] = []
    try:
        with open(f, "rb") as fh:
            reader = make_reader(fh, validate_crcs=True)
            for schema, channel, message in reader.iter_messages(topics=wanted):
                out.append(BagMessage(channel.topic, schema.name if schema else "", message.log_time,
                                      bytes(message.data)))
    except Exception as e:         # noqa: BLE001 -- mcap, zstd, struct: a damaged or unclosed file
        raise BagError(f"{f} cannot be read as a complete, undamaged MCAP file ({type(e).__name__}: "
                       f"{str(e)[:200]}); hm440 bag info shows what can be read, hm440 bag reindex "
                       "rewrites it") from None
    return out
