"""``hm440 bag info`` and ``hm440 bag reindex``: inspect and repair rosbag2 MCAP bags.

Both read the MCAP file itself (sequentially, tolerating a truncated tail), so
they work on a bag whose recorder was killed: ``info`` says what is there and
how many bytes of a partly written chunk were lost; ``reindex`` rewrites the
bag in place as a complete MCAP (summary, footer) with a ``metadata.yaml``
that agrees with it.
"""
from __future__ import annotations

import json
import os
import shutil

import yaml
import tempfile
from pathlib import Path

from .bag import METADATA_FILE, SENT_KEY, BagError, bag_file_name, read_metadata, recover_bag, scan_bag
from .bag.format import write_metadata

NS = 1e9


def _bag_folder(path: str) -> Path:
    p = Path(path)
    if not p.exists():
        raise BagError(f"{path}: no such bag folder")
    if not p.is_dir():
        raise BagError(f"{path}: not a bag folder (expected a folder with {METADATA_FILE} and an .mcap file)")
    if not any(p.glob("*.mcap")):
        raise BagError(f"{path}: no .mcap file in this folder, not a bag")
    return p


def bag_info(path: str) -> dict:
    """Files, size, duration, start and end, message count, and per topic its type,
    count and rate -- like ``ros2 bag info``; plus whether the file is complete."""
    folder = _bag_folder(path)
    scan = scan_bag(folder)
    times = [m.t_ns for m in scan.messages]
    start, end = (min(times), max(times)) if times else (0, 0)
    duration = (end - start) / NS
    topics = {}
    spans: dict[str, list[int]] = {}
    for m in scan.messages:
        span = spans.setdefault(m.topic, [m.t_ns, m.t_ns])
        span[0], span[1] = min(span[0], m.t_ns), max(span[1], m.t_ns)
    for name, count in sorted(scan.counts.items()):
        first, last = spans.get(name, (0, 0))
        topics[name] = {"type": scan.topics[name][0], "count": count,
                        "rate_hz": (count - 1) / ((last - first) / NS) if count > 1 and last > first else 0.0}
    files = sorted(str(p) for p in folder.glob("*.mcap"))
    sent = sent_counts(folder)
    return {
        "path": str(folder), "files": files, "size_bytes": sum(os.path.getsize(f) for f in files),
        "storage": "mcap", "complete": scan.complete, "intact": scan.intact, "chunks": scan.chunks,
        "corrupt_chunks": [{"offset": offset, "reason": reason} for offset, reason in scan.corrupt_chunks],
        "truncated_bytes": scan.truncated_bytes,
        "start_ns": start, "end_ns": end, "duration_s": duration,
        "message_count": len(scan.messages), "topics": topics,
        "sent": sent, "missing": missing_messages(sent, scan.counts),
    }


def sent_counts(folder) -> dict:
    """{topic: messages its publishers said they sent} as the recorder noted them (SENT_KEY);
    {} for a bag without the note (older, or another recorder's)."""
    try:
        text = (read_metadata(folder).get("custom_data") or {}).get(SENT_KEY, "")
        value = json.loads(text) if text else {}
    except (BagError, ValueError, AttributeError):
        return {}
    return {str(k): int(v) for k, v in value.items() if isinstance(v, int)} if isinstance(value, dict) else {}


def note_sent(folder, counts: dict):
    """Add what a node says it sent (from its own outputs: the plant's summary.json) to a
    closed bag's note, keeping the larger count per topic: a recorder short of CPU can miss
    the node's last status, never its own files."""
    folder = _bag_folder(folder)
    path = folder / METADATA_FILE
    doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    info = doc["rosbag2_bagfile_information"]
    custom = info.setdefault("custom_data", {}) or {}
    merged = sent_counts(folder)
    for topic, n in counts.items():
        merged[topic] = max(int(n), merged.get(topic, 0))
    custom[SENT_KEY] = json.dumps(merged, sort_keys=True)
    info["custom_data"] = custom
    write_metadata(path, doc)


def missing_messages(sent: dict, recorded: dict) -> dict:
    """{topic: sent - recorded} for every topic that holds fewer messages than were sent."""
    return {topic: n - recorded.get(topic, 0) for topic, n in sorted(sent.items()) if n > recorded.get(topic, 0)}


def format_info(info: dict) -> str:
    lines = [
        f"Files:             {', '.join(os.path.basename(f) for f in info['files'])}",
        f"Bag size:          {info['size_bytes'] / 1024:.1f} KiB",
        f"Storage id:        {info['storage']}" + ("" if info["complete"] else
                                                   f"  (NOT CLOSED: {info['truncated_bytes']} bytes of a partial "
                                                   "chunk unreadable; run hm440 bag reindex)"),
    ] + ([f"DAMAGED:           {len(info['corrupt_chunks'])} of {info['chunks']} chunks fail their CRC or "
          "decompression; their messages are missing below (hm440 bag reindex keeps the rest)"]
         if info["corrupt_chunks"] else []) + [
    ] + [f"MISSING:           {topic}: {n} of the {info['sent'][topic]} messages sent are not in the bag"
         for topic, n in info["missing"].items()] + [
        f"Duration:          {info['duration_s']:.3f} s",
        f"Start:             {info['start_ns'] / NS:.9f} s",
        f"End:               {info['end_ns'] / NS:.9f} s",
        f"Messages:          {info['message_count']}",
        "Topic information:",
    ]
    width = max((len(t) for t in info["topics"]), default=0)
    for name, t in info["topics"].items():
        lines.append(f"  {name:<{width}}  {t['type']:<38} {t['count']:>8} msgs  {t['rate_hz']:9.1f} Hz")
    return "\n".join(lines)


def reindex(path: str) -> dict:
    """Rewrite a bag as a complete MCAP with a matching metadata.yaml; returns what it kept."""
    folder = _bag_folder(path)
    with tempfile.TemporaryDirectory(dir=folder.parent) as tmp:
        staging = Path(tmp) / folder.name
        scan = recover_bag(folder, staging)
        for f in folder.glob("*.mcap"):
            f.unlink()
        shutil.move(str(staging / bag_file_name(staging)), str(folder / bag_file_name(folder)))
        shutil.move(str(staging / METADATA_FILE), str(folder / METADATA_FILE))
    return {"path": str(folder), "messages": len(scan.messages), "was_complete": scan.complete,
            "truncated_bytes_dropped": scan.truncated_bytes, "corrupt_chunks_dropped": len(scan.corrupt_chunks)}
