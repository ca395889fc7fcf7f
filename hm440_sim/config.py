"""Loading and validating the parameter file and scenario files.

Every leaf of the parameter file is ``{value: ..., unit: ..., range: [low, high], source: ...}``;
every number of a file is checked against its leaf's range when the file is loaded (once
per file content), and an override against the range of the leaf it replaces. A user's
leaf without a range takes the packaged file's for the same dotted name. Errors are
:class:`ConfigError` with the file and the dotted field name, so the command line can
print one line and exit 2.
"""
from __future__ import annotations

import copy
import dataclasses
import functools
import json
import math
import os
import re
from dataclasses import dataclass, field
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
    (dotted name, value) pairs applied over the file's values (with_overrides); ``ranges``
    the range of every numeric leaf by dotted name (checked_ranges), None for a tree built
    in code, whose overrides are checked against the packaged file's ranges."""

    path: str
    raw: Mapping[str, Any]
    overrides: tuple = ()
    ranges: Mapping[str, "ParamRange"] | None = field(default=None, compare=False, repr=False)

    def with_overrides(self, overrides: Mapping[str, Any] | Iterable[tuple[str, Any]],
                       source: str = "override") -> "ParamTree":
        """A copy with leaves replaced by dotted name (``friction.mu_a``). The leaf must
        exist, the value have its kind (a finite number for a number, a list for a
        list, ...) and lie in the leaf's range; what a reader asks beyond that (an integer,
        one value below another) is checked where the value is read. Errors name ``source``."""
        pairs = list(overrides.items() if isinstance(overrides, Mapping) else overrides)
        if not pairs:
            return self
        ranges = self.ranges if self.ranges is not None else _packaged_ranges()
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
            if name in ranges:
                ranges[name].check(node["value"], source, name, self.path)
        return ParamTree(self.path, raw, self.overrides + tuple((n, v) for n, v in pairs), self.ranges)

    def value(self, name: str) -> Any:
        """The value of the leaf at a dotted name."""
        return _leaf_at(self.raw, name, self.path, self.path)["value"]

    def range_of(self, name: str) -> "ParamRange | None":
        """The range of the numeric leaf at a dotted name (None: not a numeric leaf)."""
        return (self.ranges if self.ranges is not None else _packaged_ranges()).get(name)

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


RANGE_KEY = "range"
DIMENSIONLESS = ("1", "-")              # a leaf's unit when it has none


def _bound_text(bound: float | None, side: int) -> str:
    return ("-inf", "inf")[side] if bound is None else _number_text(bound)


def _with_unit(text: str, unit: str) -> str:
    """``text`` and its unit, none for a pure number ("1")."""
    return text if unit in DIMENSIONLESS else f"{text} {unit}"


def _number_text(x: float) -> str:
    """``x`` short (%g) where that reads back as ``x``, else in full (a value just past a
    bound must not print as the bound)."""
    short = f"{x:g}"
    return short if float(short) == x else repr(float(x))


@dataclass(frozen=True)
class ParamRange:
    """Where every number of a leaf's value must lie, in the leaf's unit. ``bounds``: one
    (low, high) for a number or each element of a list of numbers, or with ``per_column``
    one per column of a list of rows (an open-loop profile [[t, P], ...], unit "[s, Pa]").
    ``origin``: the file the range was read from."""

    bounds: tuple[tuple[float | None, float | None], ...]      # None (YAML null): unbounded on that side
    units: tuple[str, ...]
    per_column: bool
    origin: str

    def text(self, column: int = 0) -> str:
        """``[0.005, 2] kg*m^2``: the range of one column (of the only one), with its unit."""
        low, high = self.bounds[column]
        return _with_unit(f"[{_bound_text(low, 0)}, {_bound_text(high, 1)}]", self.units[column])

    def check(self, value: Any, source: str, name: str, path: str | None = None) -> None:
        """ConfigError naming ``source`` and ``name`` (with the element's index) unless every
        number of ``value`` lies in this range; ``path``: the file being read (the range's
        origin is named when it is another's)."""
        if self.per_column:
            if not isinstance(value, list):
                raise self._error(source, name, f"expected a list of rows of {len(self.bounds)} numbers, "
                                                f"got {value!r}", path)
            for i, row in enumerate(value):
                if not isinstance(row, list) or len(row) != len(self.bounds):
                    raise self._error(source, f"{name}[{i}]", f"expected a row of {len(self.bounds)} numbers "
                                                              f"({', '.join(self.units)}), got {row!r}", path)
                for j, x in enumerate(row):
                    self._check_number(x, j, source, f"{name}[{i}][{j}]", path)
        elif isinstance(value, list):
            for i, x in enumerate(value):
                self.check(x, source, f"{name}[{i}]", path)
        else:
            self._check_number(value, 0, source, name, path)

    def _check_number(self, x: Any, column: int, source: str, name: str, path: str | None) -> None:
        if not _is_number(x) or not math.isfinite(x):
            raise self._error(source, name, f"expected a finite number within its range {self.text(column)}, "
                                            f"got {x!r}", path)
        low, high = self.bounds[column]
        if (low is not None and x < low) or (high is not None and x > high):
            raise self._error(source, name, f"{_with_unit(_number_text(x), self.units[column])} is outside its "
                                            f"range {self.text(column)}", path)

    def _error(self, source: str, name: str, message: str, path: str | None) -> ConfigError:
        if path is not None and os.path.abspath(path) != os.path.abspath(self.origin):
            message += f" (the range of {self.origin})"
        return ConfigError(source, name, message)


def _parse_bounds(spec: Any, path: str, where: str) -> tuple[float | None, float | None]:
    if not isinstance(spec, list) or len(spec) != 2 or not all(b is None or _is_number(b) for b in spec):
        raise ConfigError(path, where, f"expected [low, high] (numbers, or null for unbounded), got {spec!r}")
    low, high = (None if b is None else float(b) for b in spec)
    if any(b is not None and not math.isfinite(b) for b in (low, high)):
        raise ConfigError(path, where, f"a bound must be finite (null: unbounded), got {spec!r}")
    if low is not None and high is not None and not low < high:
        raise ConfigError(path, where, f"low must be below high, got {spec!r}")
    return low, high


def _parse_range(spec: Any, unit: str, path: str, where: str) -> ParamRange:
    """A leaf's ``range``: [low, high], or [[low, high], ...] one per column of a list of rows
    (the unit then "[u1, u2, ...]", one per column)."""
    if isinstance(spec, list) and spec and all(isinstance(c, list) for c in spec):
        bounds = tuple(_parse_bounds(c, path, where) for c in spec)
        units = _column_units(unit)
        if len(units) != len(bounds):
            raise ConfigError(path, where, f"one [low, high] per column needs a unit per column "
                                           f"(\"[s, Pa]\"), got {unit!r} for {len(bounds)} columns")
        return ParamRange(bounds, units, True, path)
    return ParamRange((_parse_bounds(spec, path, where),), (unit,), False, path)


def _column_units(unit: str) -> tuple[str, ...]:
    """"[s, Pa]" -> ("s", "Pa"); any other unit is one column's."""
    text = unit.strip()
    if text.startswith("[") and text.endswith("]"):
        return tuple(u.strip() for u in text[1:-1].split(","))
    return (unit,)


def _is_numeric(value: Any) -> bool:
    """A number, or a non-empty list (of lists) of numbers: what a range bounds."""
    return _is_number(value) or isinstance(value, list) and bool(value) and all(_is_numeric(v) for v in value)


def _leaves(node: Any, prefix: str = ""):
    """(dotted name, leaf) for every {value: ...} mapping under ``node``."""
    if not isinstance(node, Mapping):
        return
    for key, child in node.items():
        name = f"{prefix}{key}"
        if isinstance(child, Mapping) and "value" in child:
            yield name, child
        else:
            yield from _leaves(child, name + ".")


def checked_ranges(raw: Mapping[str, Any], path: str) -> dict[str, ParamRange]:
    """The range of every numeric leaf of the file ``path`` (its ``raw`` data), each value
    checked against it. A leaf of the packaged file must give its range; a user's leaf
    without one takes the packaged file's for its dotted name, if the unit is the same."""
    packaged = os.path.abspath(path) == os.path.abspath(DEFAULT_PARAMS)
    out = {}
    for name, leaf in _leaves(raw):
        value, unit = leaf["value"], leaf.get("unit")
        inherited = None if packaged or RANGE_KEY in leaf else _packaged_ranges().get(name)
        if RANGE_KEY not in leaf and inherited is None:
            if not _is_numeric(value):
                continue                # a name, a list of names: no range
            raise ConfigError(path, name, "no range: every number of the packaged file must have range: [low, high]"
                              if packaged else f"no range, and {DEFAULT_PARAMS} has no number by this name to "
                                               f"take one from: give it range: [low, high] in its unit")
        if not isinstance(unit, str) or not unit:
            raise ConfigError(path, name, "missing 'unit'")
        if RANGE_KEY in leaf:
            rng = _parse_range(leaf[RANGE_KEY], unit, path, f"{name}.{RANGE_KEY}")
        elif inherited.units != (_column_units(unit) if inherited.per_column else (unit,)):
            raise ConfigError(path, name, f"no range, and the packaged one, {inherited.text()}, is in another unit "
                                          f"than {unit}: give it range: [low, high] in {unit}")
        else:
            rng = inherited
        rng.check(value, path, name, path)
        out[name] = rng
    return out


def _packaged_ranges() -> Mapping[str, ParamRange]:
    """The packaged file's ranges (its tree is cached by content)."""
    return _file_tree(DEFAULT_PARAMS, read_yaml_bytes(DEFAULT_PARAMS)).ranges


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
    families) is built once, and every number is checked against its range once. Trees
    are never changed in place (with_overrides copies)."""
    raw = parse_yaml(path, data)
    if not isinstance(raw, Mapping):
        raise ConfigError(path, "", "expected a mapping of sections at the top level")
    return ParamTree(path, raw, ranges=checked_ranges(raw, path))


@functools.lru_cache(maxsize=None)
def recorded_params(path: str | None, overrides_json: str = "") -> ParamTree:
    """The tree a run was made with, from what it recorded: its file (config.params_reference,
    '' = packaged) and its overrides (ParamTree.overrides_json); cached."""
    return load_params(path or None, overrides_from_json(overrides_json, f"overrides of {path or DEFAULT_PARAMS}"))


def settings_from_section(cls, sec: ParamSection, minimum: float = 0.0):
    """A dataclass whose every field is a number of ``sec`` by the same name (>= minimum)."""
    return cls(**{f.name: sec.number(f.name, minimum=minimum) for f in dataclasses.fields(cls)})
