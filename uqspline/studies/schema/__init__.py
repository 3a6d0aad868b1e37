"""The declarative schema of study files: every table, key, type, default and bound in one place.

A study file is read in one pass, before anything runs or is written
(:func:`uqspline.studies.spec.parse_study`): the common tables (:mod:`.common`) and the kind's own
tables, declared here as :class:`Table` objects of :class:`Field` entries and registered with the
kind (:mod:`uqspline.studies.registry`). :meth:`Table.read` checks unknown keys, types, choices and
bounds and returns the table with its defaults filled in; cross-field rules that need the rig or
other tables stay in the kind's ``validate`` step, which receives the already-read tables.

Every problem is a :class:`SchemaError` at a dotted key path (``risk.maps.torque.levels``); the
study loader turns it into ``FILE:LINE: key.path: what is wrong`` (:func:`line_of`).
"""
from __future__ import annotations

import math
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["REQUIRED", "Field", "SchemaError", "Table", "is_number", "join", "line_of"]


class _Required:
    def __repr__(self) -> str:
        return "REQUIRED"


#: Default of a field that must be given.
REQUIRED: Any = _Required()


class SchemaError(Exception):
    """A problem at a dotted key path of a study file (``path``), with its ``message``."""

    def __init__(self, path: str, message: str) -> None:
        super().__init__(path, message)
        self.path, self.message = path, message

    def __str__(self) -> str:
        return f"{self.path}: {self.message}"


def is_number(value: Any) -> bool:
    """A TOML number (int or float), not a bool."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def join(*parts: Any) -> str:
    """Dotted key path: ``join("risk", "maps", "t")`` → ``risk.maps.t``; ints become ``[i]``."""
    out = ""
    for part in parts:
        if isinstance(part, int):
            out += f"[{part}]"
        elif part is not None and part != "":
            out = f"{out}.{part}" if out else str(part)
    return out


@dataclass(frozen=True)
class Field:
    """One key of a table.

    Attributes
    ----------
    kind : str
        ``str``, ``bool``, ``int``, ``number`` (finite, returned as float), ``numbers`` (a
        non-empty list of finite numbers), ``range`` (``[low, high]`` with low < high), ``strings``
        (a list of strings), ``table`` (a nested :class:`Table` in ``table``), ``tables``
        (``NAME → table``, each read with ``table``), ``mapping`` (free keys, values as given) or
        ``any`` (read as given; the kind's validation checks it).
    default : any
        Value when the key is absent; :data:`REQUIRED` if it must be given. None means absent.
    choices : tuple of str, optional
        Allowed values of a ``str``.
    low, high : float, optional
        Bounds of an ``int``/``number`` (and of each element of ``numbers``/``range``);
        ``open_low``/``open_high`` exclude the bound itself.
    table : Table, optional
        The schema of a ``table`` or of each entry of ``tables``.
    doc : str
        What the key means, with its unit.
    """

    kind: str
    default: Any = None
    choices: tuple[str, ...] | None = None
    low: float | None = None
    high: float | None = None
    open_low: bool = False
    open_high: bool = False
    table: "Table | None" = None
    doc: str = ""

    def read(self, value: Any, where: str) -> Any:
        """Check ``value`` found at ``where``; return it normalised (numbers as float)."""
        reader = _READERS.get(self.kind)
        if reader is None:
            raise ValueError(f"unknown field kind {self.kind!r}")
        return reader(self, value, where)

    def bounded(self, value: float, where: str) -> float:
        """``value`` checked against ``low``/``high``."""
        if self.low is not None and (value < self.low or (self.open_low and value == self.low)):
            raise SchemaError(where, f"must be {'>' if self.open_low else '>='} {self.low:g}, got {value!r}")
        if self.high is not None and (value > self.high or (self.open_high and value == self.high)):
            raise SchemaError(where, f"must be {'<' if self.open_high else '<='} {self.high:g}, got {value!r}")
        return value


def _read_str(f: Field, value: Any, where: str) -> str:
    if not isinstance(value, str):
        raise SchemaError(where, f"must be a string, got {value!r}")
    if f.choices is not None and value not in f.choices:
        raise SchemaError(where, f"must be one of {', '.join(map(repr, f.choices))}, got {value!r}")
    return value


def _read_bool(f: Field, value: Any, where: str) -> bool:
    if not isinstance(value, bool):
        raise SchemaError(where, f"must be true or false, got {value!r}")
    return value


def _read_int(f: Field, value: Any, where: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int):
        raise SchemaError(where, f"must be an integer, got {value!r}")
    return int(f.bounded(value, where))


def _finite(value: Any, where: str, what: str = "a finite number") -> float:
    if not is_number(value) or not math.isfinite(value):
        raise SchemaError(where, f"must be {what}, got {value!r}")
    return float(value)


def _read_number(f: Field, value: Any, where: str) -> float:
    return f.bounded(_finite(value, where), where)


def _read_numbers(f: Field, value: Any, where: str) -> tuple[float, ...]:
    if not isinstance(value, list) or not value:
        raise SchemaError(where, f"must be a non-empty list of numbers, got {value!r}")
    return tuple(f.bounded(_finite(v, where, "a list of finite numbers"), where) for v in value)


def _read_range(f: Field, value: Any, where: str) -> tuple[float, float]:
    if not (isinstance(value, list) and len(value) == 2 and all(is_number(v) and math.isfinite(v) for v in value)):
        raise SchemaError(where, f"must be [low, high], got {value!r}")
    low, high = (f.bounded(float(v), where) for v in value)
    if not low < high:
        raise SchemaError(where, f"must be [low, high] with low < high, got {value!r}")
    return low, high


def _read_strings(f: Field, value: Any, where: str) -> tuple[str, ...]:
    if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
        raise SchemaError(where, f"must be a list of strings, got {value!r}")
    return tuple(_read_str(f, v, where) for v in value)


def _read_table(f: Field, value: Any, where: str) -> dict[str, Any]:
    return f.table.read(value, where)


def _read_tables(f: Field, value: Any, where: str) -> dict[str, dict[str, Any]]:
    if not isinstance(value, Mapping):
        raise SchemaError(where, f"must hold [{where}.NAME] tables, got {value!r}")
    return {str(name): f.table.read(entry, join(where, name)) for name, entry in value.items()}


def _read_mapping(f: Field, value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, Mapping):
        raise SchemaError(where, f"must be a table, got {value!r}")
    return dict(value)


_READERS: dict[str, Callable[[Field, Any, str], Any]] = {
    "str": _read_str, "bool": _read_bool, "int": _read_int, "number": _read_number, "numbers": _read_numbers,
    "range": _read_range, "strings": _read_strings, "table": _read_table, "tables": _read_tables,
    "mapping": _read_mapping, "any": lambda f, value, where: value,
}


@dataclass(frozen=True)
class Table:
    """A table of a study file: its keys (:class:`Field`) and what it is for.

    ``read(raw, path)`` refuses unknown keys (naming the known ones; ``extra`` reads keys the
    table does not list, for tables keyed by name), reads every given key and fills in the
    defaults (a key whose default is None stays absent); a missing :data:`REQUIRED` key is an
    error. ``required`` tables must
    appear in the file (checked by the study loader).
    """

    fields: Mapping[str, Field]
    doc: str = ""
    required: bool = False
    extra: Field | None = field(default=None)

    def read(self, raw: Any, path: str) -> dict[str, Any]:
        raw = {} if raw is None else raw
        if not isinstance(raw, Mapping):
            raise SchemaError(path, f"must be a table, got {raw!r}")
        out: dict[str, Any] = {}
        for key, value in raw.items():
            spec = self.fields.get(key, self.extra)
            if spec is None:
                raise SchemaError(join(path, key), f"unknown key (known in [{path}]: {', '.join(self.fields)})")
            out[key] = spec.read(value, join(path, key))
        for key, spec in self.fields.items():
            if key in out:
                continue
            if spec.default is REQUIRED:
                raise SchemaError(join(path, key), "is missing")
            if spec.kind == "table":
                out[key] = spec.table.read({}, join(path, key))
            elif spec.default is not None:
                out[key] = spec.default
        return out


# ----------------------------------------------------------------------------------------------
# Locating keys in the file (for line numbers in messages)
# ----------------------------------------------------------------------------------------------
_BARE = r"[A-Za-z0-9_\-]+"
_KEY_PART = rf'(?:"(?:[^"\\]|\\.)*"|\'[^\']*\'|{_BARE})'
_KEY_RE = re.compile(rf"^\s*({_KEY_PART}(?:\s*\.\s*{_KEY_PART})*)\s*=")
_HEADER_RE = re.compile(rf"^\s*(\[\[?)\s*({_KEY_PART}(?:\s*\.\s*{_KEY_PART})*)\s*\]\]?\s*(?:#.*)?$")


def _split_key(text: str) -> list[str]:
    return [p[1:-1] if p[:1] in "\"'" else p for p in re.findall(_KEY_PART, text)]


def _bracket_depth(text: str) -> int:
    """Net open brackets/braces of a value, ignoring strings and comments (roughly)."""
    depth, quote = 0, ""
    for ch in text:
        if quote:
            if ch == quote:
                quote = ""
        elif ch in "\"'":
            quote = ch
        elif ch == "#":
            break
        elif ch in "[{":
            depth += 1
        elif ch in "]}":
            depth -= 1
    return depth


def _key_lines(text: str) -> dict[str, int]:
    """Dotted path of every table and key of a TOML text → its first line (1-based)."""
    index: dict[str, int] = {}
    current, counts, depth = "", {}, 0
    for lineno, line in enumerate(text.splitlines(), 1):
        if depth > 0:
            depth += _bracket_depth(line)
            continue
        stripped = line.strip()
        if not stripped or stripped.startswith("#"):
            continue
        header = _HEADER_RE.match(line)
        if header:
            parts = _split_key(header.group(2))
            name = ".".join(parts)
            for i in range(1, len(parts) + 1):
                index.setdefault(".".join(parts[:i]), lineno)
            if header.group(1) == "[[":
                k = counts.get(name, 0)
                counts[name] = k + 1
                name = f"{name}[{k}]"
                index.setdefault(name, lineno)
            current = name
            continue
        key = _KEY_RE.match(line)
        if key:
            parts = _split_key(key.group(1))
            for i in range(1, len(parts) + 1):
                index.setdefault(".".join(filter(None, [current, *parts[:i]])), lineno)
            depth = _bracket_depth(line[key.end():])
    return index


def line_of(text: str, path: str) -> int | None:
    """Line of ``path`` (or of its nearest enclosing key) in the TOML ``text``, or None."""
    index = _key_lines(text)
    candidate = path.replace('"', "")  # index keys are unquoted: inputs."a.b" is inputs.a.b
    while candidate:
        if candidate in index:
            return index[candidate]
        candidate = re.sub(r"(\.[^.]*|\[\d+\])$", "", candidate) if re.search(r"(\.|\[)", candidate) else ""
    return None
