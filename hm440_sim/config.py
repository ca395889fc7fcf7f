"""Loading and validating the parameter file and scenario files.

Every leaf of the parameter file is ``{value: ..., unit: ..., source: ...}``.
Errors are :class:`ConfigError` with the file and the dotted field name, so the
command line can print one line and exit 2.
"""
from __future__ import annotations

import copy
import dataclasses
import functools
import json
import math
import os
import re
from dataclasses import dataclass
from typing import Any, Iterable, Mapping

import yaml

PACKAGE_DIR = os.path.dirname(os.path.abspath(__file__))
DEFAULT_PARAMS = os.path.join(PACKAGE_DIR, "params", "hm440.yaml")


class ConfigError(ValueError):
    """A bad parameter or scenario file: names the file and the field."""

    def __init__(self, path: str, field: str, message: str):
        self.path, self.field, self.message = path, field, message
        super().__init__(f"{path}: {field}: {message}" if field else f"{path}: {message}")


MAX_YAML_DEPTH = 32                 # nesting levels; a scenario or parameter file needs about 6
MAX_YAML_BYTES = 4 * 1024 * 1024    # far above any real file (hm440.yaml is ~40 kB)


class _Refused(yaml.MarkedYAMLError):
    """What _Loader will not read, with the line it is on."""

    def __init__(self, problem: str, mark):
        super().__init__(problem=problem, problem_mark=mark)


class _Loader(yaml.SafeLoader):
    """SafeLoader that reads 1e6 and 5.4e3 as numbers (YAML 1.2), as people write them, and
    refuses what a hand-written file never needs and an attack does: aliases (a 1 kB alias
    bomb expands to gigabytes), nesting deeper than MAX_YAML_DEPTH (the composer recurses)
    and a key given twice in one mapping (the second would silently win)."""

    def compose_node(self, parent, index):
        if self.check_event(yaml.AliasEvent):
            raise _Refused("aliases (*name) are not allowed", self.peek_event().start_mark)
        self._depth = getattr(self, "_depth", 0) + 1
        try:
            if self._depth > MAX_YAML_DEPTH:
                raise _Refused(f"nested deeper than {MAX_YAML_DEPTH} levels",
                                               self.peek_event().start_mark)
            return super().compose_node(parent, index)
        finally:
            self._depth -= 1

    def construct_mapping(self, node, deep=False):
        _refuse_duplicate_keys(self, node)
        return super().construct_mapping(node, deep)


def _refuse_duplicate_keys(loader, node) -> None:
    """A key given twice in one mapping (the second would silently win)."""
    if isinstance(node, yaml.MappingNode):
        seen = {}
        for key_node, _ in node.value:
            key = loader.construct_object(key_node, deep=True)
            try:
                if key in seen:
                    raise _Refused(f"duplicate key {key!r} (first on line {seen[key] + 1})", key_node.start_mark)
                seen[key] = key_node.start_mark.line
            except TypeError:               # an unhashable key: the constructor says so
                pass


YAML12_FLOAT = re.compile(r"""^(?:[-+]?(?:[0-9][0-9_]*)\.[0-9_]*(?:[eE][-+]?[0-9]+)?
    |[-+]?(?:[0-9][0-9_]*)(?:[eE][-+]?[0-9]+)
    |\.[0-9_]+(?:[eE][-+]?[0-9]+)?
    |[-+]?\.(?:inf|Inf|INF)
    |\.(?:nan|NaN|NAN))$""", re.X)
_Loader.add_implicit_resolver("tag:yaml.org,2002:float", YAML12_FLOAT, list("-+0123456789."))

if getattr(yaml, "__with_libyaml__", False):
    class _FastLoader(yaml.CSafeLoader):
        """_Loader's reading with libyaml's parser and composer (a parameter file in ~10 ms
        instead of ~60): aliases and nesting are refused from the parser's events first
        (_check_events), duplicate keys by the same construct_mapping."""

        def construct_mapping(self, node, deep=False):
            _refuse_duplicate_keys(self, node)
            return super().construct_mapping(node, deep)

    _FastLoader.add_implicit_resolver("tag:yaml.org,2002:float", YAML12_FLOAT, list("-+0123456789."))
else:                                   # a PyYAML without libyaml: the pure-Python reader
    _FastLoader = None


def _check_events(text: str) -> None:
    """What _Loader.compose_node refuses, from libyaml's event stream: an alias, or
    collections nested deeper than MAX_YAML_DEPTH."""
    depth = 0
    try:
        for event in yaml.parse(text, Loader=yaml.CSafeLoader):
            if isinstance(event, yaml.AliasEvent):
                raise _Refused("aliases (*name) are not allowed", event.start_mark)
            if isinstance(event, (yaml.SequenceStartEvent, yaml.MappingStartEvent)):
                depth += 1
                if depth >= MAX_YAML_DEPTH:
                    raise _Refused(f"nested deeper than {MAX_YAML_DEPTH} levels", event.start_mark)
            elif isinstance(event, (yaml.SequenceEndEvent, yaml.MappingEndEvent)):
                depth -= 1
    except _Refused:
        raise
    except yaml.YAMLError as exc:       # libyaml's own limit (its parser stops deeper still)
        if "nesting depth" in str(getattr(exc, "problem", "")):
            raise _Refused(f"nested deeper than {MAX_YAML_DEPTH} levels", exc.problem_mark) from None
        raise


def _load_text(text: str) -> Any:
    if _FastLoader is None:
        return yaml.load(text, Loader=_Loader)
    _check_events(text)
    return yaml.load(text, Loader=_FastLoader)


def load_yaml(path: str) -> Any:
    """The YAML file's data."""
    return parse_yaml(path, read_yaml_bytes(path))


def read_yaml_bytes(path: str) -> bytes:
    """A YAML file's bytes, at most MAX_YAML_BYTES (ConfigError naming the file otherwise)."""
    try:
        with open(path, "rb") as handle:
            data = handle.read(MAX_YAML_BYTES + 1)      # the one size check: a device or a pipe has no size
    except FileNotFoundError:
        raise ConfigError(path, "", "file not found") from None
    except IsADirectoryError:
        raise ConfigError(path, "", "is a directory, expected a YAML file") from None
    if len(data) > MAX_YAML_BYTES:
        raise ConfigError(path, "", f"larger than {MAX_YAML_BYTES // 1024} kB: not a scenario or parameter file")
    return data


def parse_yaml(path: str, data: bytes) -> Any:
    """The data of the YAML text ``data`` read from ``path`` (ConfigError naming the file and line)."""
    try:
        return _load_text(data.decode("utf-8"))
    except UnicodeDecodeError:
        raise ConfigError(path, "", "not a text file") from None
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}" if mark is not None else ""
        problem = getattr(exc, "problem", None) or "invalid YAML"
        raise ConfigError(path, where, f"invalid YAML: {problem}") from None


@dataclass(frozen=True)
class ParamTree:
    """Read access to a validated parameter file, by dotted path; ``overrides`` are the
    (dotted name, value) pairs applied over the file's values (with_overrides)."""

    path: str
    raw: Mapping[str, Any]
    overrides: tuple = ()

    def with_overrides(self, overrides: Mapping[str, Any] | Iterable[tuple[str, Any]],
                       source: str = "override") -> "ParamTree":
        """A copy with leaves replaced by dotted name (``friction.mu_a``). The leaf must
        exist and the value have its kind (a finite number for a number, a list for a
        list, ...); ranges are checked where the value is read. Errors name ``source``."""
        pairs = list(overrides.items() if isinstance(overrides, Mapping) else overrides)
        if not pairs:
            return self
        # copy-on-write: the mappings on the way to each replaced leaf are copied, the rest
        # is shared with this tree (neither is ever changed in place)
        raw = dict(self.raw)
        copied = {id(raw)}
        for name, value in pairs:
            _leaf_at(raw, name, source, self.path)          # the path exists and ends in a leaf
            node = raw
            for part in name.split("."):
                child = node[part]
                if id(child) not in copied:
                    child = dict(child)
                    node[part] = child
                    copied.add(id(child))
                node = child
            node["value"] = _same_kind(node["value"], value, source, name)
        return ParamTree(self.path, raw, self.overrides + tuple((n, v) for n, v in pairs))

    def value(self, name: str) -> Any:
        """The value of the leaf at a dotted name."""
        return _leaf_at(self.raw, name, self.path, self.path)["value"]

    @property
    def overrides_json(self) -> str:
        """The overrides as a JSON object ('{}' for none), as runs record them."""
        return json.dumps(dict(self.overrides), sort_keys=True)

    def section(self, name: str) -> "ParamSection":
        node = self.raw.get(name)
        if not isinstance(node, Mapping):
            raise ConfigError(self.path, name, "missing section")
        return ParamSection(self.path, name, node)


@dataclass(frozen=True)
class ParamSection:
    path: str
    prefix: str
    node: Mapping[str, Any]

    def _leaf(self, name: str) -> Mapping[str, Any]:
        leaf = self.node.get(name)
        field = f"{self.prefix}.{name}"
        if leaf is None:
            raise ConfigError(self.path, field, "missing parameter")
        if not (type(leaf) is dict or isinstance(leaf, Mapping)) or "value" not in leaf:
            raise ConfigError(self.path, field, "expected {value, unit, source}")
        for key in ("unit", "source"):
            text = leaf.get(key)
            if not isinstance(text, str) or not text:
                raise ConfigError(self.path, field, f"missing '{key}'")
        return leaf

    def number(self, name: str, minimum: float | None = None, maximum: float | None = None,
               positive: bool = False) -> float:
        value = self._leaf(name)["value"]
        field = f"{self.prefix}.{name}"
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(self.path, field, f"expected a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise ConfigError(self.path, field, f"must be finite, got {value}")
        if positive and value <= 0.0:
            raise ConfigError(self.path, field, f"must be > 0, got {value}")
        if minimum is not None and value < minimum:
            raise ConfigError(self.path, field, f"must be >= {minimum}, got {value}")
        if maximum is not None and value > maximum:
            raise ConfigError(self.path, field, f"must be <= {maximum}, got {value}")
        return value

    def integer(self, name: str, minimum: int = 1) -> int:
        value = self.number(name, minimum=minimum)
        if value != int(value):
            raise ConfigError(self.path, f"{self.prefix}.{name}", f"expected an integer, got {value}")
        return int(value)

    def choice(self, name: str, options: tuple[str, ...]) -> str:
        value = self._leaf(name)["value"]
        if value not in options:
            raise ConfigError(self.path, f"{self.prefix}.{name}",
                              f"expected one of {', '.join(options)}, got {value!r}")
        return value

    def sub(self, name: str) -> "ParamSection":
        node = self.node.get(name)
        if not isinstance(node, Mapping):
            raise ConfigError(self.path, f"{self.prefix}.{name}", "missing section")
        return ParamSection(self.path, f"{self.prefix}.{name}", node)


def _leaf_at(raw: Mapping, name: str, source: str, path: str) -> dict:
    node: Any = raw
    parts = name.split(".") if isinstance(name, str) else []
    for i, part in enumerate(parts):
        if not isinstance(node, Mapping) or part not in node:
            raise ConfigError(source, name, f"no such parameter in {path}"
                              + (f" (no {'.'.join(parts[:i + 1])})" if i < len(parts) - 1 else ""))
        node = node[part]
    if not parts or not isinstance(node, dict) or "value" not in node:
        raise ConfigError(source, str(name), f"not a parameter of {path} (a {{value, unit, source}} leaf)")
    return node


def _is_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool)


def _same_kind(old: Any, new: Any, source: str, name: str) -> Any:
    if _is_number(old):
        if not _is_number(new) or not math.isfinite(new):
            raise ConfigError(source, name, f"expected a finite number, got {new!r}")
        return new
    for kind in (bool, list, str):
        if isinstance(old, kind):
            if not isinstance(new, kind):
                raise ConfigError(source, name, f"expected a {kind.__name__} like the file's {old!r}, got {new!r}")
            return copy.deepcopy(new)
    raise ConfigError(source, name, f"cannot override a value of type {type(old).__name__}")


def parse_assignments(texts: Iterable[str], source: str) -> list[tuple[str, Any]]:
    """``["friction.mu_a=0.07", ...]`` -> [("friction.mu_a", 0.07), ...]; each value is
    YAML (numbers, lists, strings); empty strings are skipped."""
    out = []
    for text in texts:
        if not text:
            continue
        name, sep, value = str(text).partition("=")
        if not sep or not name.strip():
            raise ConfigError(source, str(text), "expected NAME=VALUE (a dotted parameter name, e.g. "
                                                 "friction.mu_a=0.07)")
        try:
            parsed = yaml.load(value, Loader=_Loader)
        except yaml.YAMLError:
            raise ConfigError(source, name.strip(), f"cannot read the value {value!r}") from None
        out.append((name.strip(), parsed))
    return out


def overrides_from_json(text: str, source: str) -> list[tuple[str, Any]]:
    """The inverse of ParamTree.overrides_json ('' or '{}': none)."""
    if not text:
        return []
    try:
        value = json.loads(text)
    except ValueError:
        raise ConfigError(source, "", f"overrides are not a JSON object: {text[:80]!r}") from None
    if not isinstance(value, dict):
        raise ConfigError(source, "", f"overrides are not a JSON object: {text[:80]!r}")
    return sorted(value.items())


def params_reference(path: str | None) -> str:
    """How a run records its parameter file: '' for the packaged one (so the record
    holds on any machine), else the file's absolute path."""
    if not path or os.path.abspath(path) == os.path.abspath(DEFAULT_PARAMS):
        return ""
    return os.path.abspath(path)


def named_files(folder: str) -> list[str]:
    """The names of the YAML files in a packaged folder (scenarios, studies)."""
    return sorted(f[:-5] for f in os.listdir(folder) if f.endswith(".yaml"))


def resolve_named(name_or_path: str, folder: str, kind: str, kinds: str | None = None) -> str:
    """A file's path, or the packaged ``kind`` file of that name in ``folder`` (``kinds``:
    the plural, default kind + "s")."""
    if os.path.isfile(name_or_path):
        return name_or_path
    candidate = os.path.join(folder, f"{name_or_path}.yaml")
    if os.path.isfile(candidate):
        return candidate
    raise ConfigError(name_or_path, "", f"no such {kind} file or name (named {kinds or kind + 's'}: "
                                        f"{', '.join(named_files(folder))})")


def load_params(path: str | None = None, overrides: Mapping[str, Any] | Iterable[tuple[str, Any]] = (),
                source: str = "override") -> ParamTree:
    """The parameter file (None or '': the packaged one) with ``overrides`` applied."""
    path = path or DEFAULT_PARAMS
    return _file_tree(path, read_yaml_bytes(path)).with_overrides(overrides, source)


@functools.lru_cache(maxsize=16)
def _file_tree(path: str, data: bytes) -> ParamTree:
    """The tree of ``path`` as it reads now (``data``, its bytes: a changed file is read again);
    one object per file content, so what is built on a tree (kinematics, shift-law
    families) is built once. Trees are never changed in place (with_overrides copies)."""
    raw = parse_yaml(path, data)
    if not isinstance(raw, Mapping):
        raise ConfigError(path, "", "expected a mapping of sections at the top level")
    return ParamTree(path, raw)


@functools.lru_cache(maxsize=None)
def recorded_params(path: str | None, overrides_json: str = "") -> ParamTree:
    """The tree a run was made with, from what it recorded: its file (config.params_reference,
    '' = packaged) and its overrides (ParamTree.overrides_json); cached."""
    return load_params(path or None, overrides_from_json(overrides_json, f"overrides of {path or DEFAULT_PARAMS}"))


def settings_from_section(cls, sec: ParamSection, minimum: float = 0.0):
    """A dataclass whose every field is a number of ``sec`` by the same name (>= minimum)."""
    return cls(**{f.name: sec.number(f.name, minimum=minimum) for f in dataclasses.fields(cls)})
