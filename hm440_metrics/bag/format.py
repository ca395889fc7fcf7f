"""The rosbag2 (Jazzy, MCAP storage) bag format: names, schemas, QoS strings, metadata.yaml.

See the package docstring (hm440_metrics.bag) for the layout.
"""
from __future__ import annotations

import json
import os
import re
import sys
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple, Union

import yaml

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
# ... and the overrides applied over it (hm440_sim.config.ParamTree.overrides_json)
PARAMS_OVERRIDES_KEY = "hm440.params_overrides"
# ... and the arithmetic platform of the run (hm440_sim.jit.arithmetic_platform): a bag
# re-simulates to the bit only on the platform it was recorded on
PLATFORM_KEY = "hm440.platform"
# the log time of messages without a stamp: "simulated" (the latest /clock) or "wall"
TIME_BASE_KEY = "hm440.time_base"
# JSON {topic: messages its publishers said they sent} (their last /diagnostics "sent:<topic>"):
# against the counts the bag holds, what was lost on the way
SENT_KEY = "hm440.sent"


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


def write_metadata(path: Union[str, os.PathLike], doc: Dict[str, Any]) -> None:
    """Write a metadata.yaml document (``{"rosbag2_bagfile_information": ...}``) atomically."""
    _write_text_atomic(Path(path), _dump_yaml(doc))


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
    try:
        doc = yaml.safe_load(p.read_text(encoding="utf-8")) or {}
    except (yaml.YAMLError, UnicodeDecodeError, OSError) as exc:
        raise BagError(f"{p} is not readable YAML ({type(exc).__name__})") from None
    info = doc.get("rosbag2_bagfile_information") if isinstance(doc, dict) else None
    if not isinstance(info, dict):
        raise BagError(f"{p} has no rosbag2_bagfile_information")
    return info
