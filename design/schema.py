"""A small declarative schema for design files: keys, types, units, bounds.

A design file is TOML. Each key names its unit (``radius_mm``, ``angle_deg``);
:func:`read_table` checks a parsed table against a :class:`Table` schema and
returns plain values already converted to SI. Every problem raises
:class:`DesignError` with the file, the key and what would fix it.
"""

from __future__ import annotations

import difflib
import math
import re
from dataclasses import dataclass, field
from typing import Any

from ..models.errors import HexalignError

__all__ = ["DesignError", "Field", "Table", "NamedTables", "TableArray", "read_table", "UNITS"]

# SI factor of each unit suffix a key may carry
UNITS: dict[str, float] = {
    "mm": 1e-3,
    "m": 1.0,
    "deg": math.pi / 180.0,
    "rad": 1.0,
    "kg": 1.0,
    "s": 1.0,
    "mm_per_s": 1e-3,
    "per_s": 1.0,
    "per_s2": 1.0,
    "N": 1.0,
    "N_mm": 1e-3,
    "N_per_mm": 1e3,
    "N_s_per_mm": 1e3,
    "N_s2_per_mm": 1e3,
    "N_mm_per_rad": 1e-3,
    "N_mm_s_per_rad": 1e-3,
    "N_mm_s2_per_rad": 1e-3,
    "N_mm_per_deg": 1e-3 * 180.0 / math.pi,
    "N_mm_s_per_deg": 1e-3 * 180.0 / math.pi,
    "percent": 1e-2,
    "Hz": 1.0,
    "coeffs": 1.0,  # transfer-function coefficients, descending powers of s in rad/s
}


class DesignError(HexalignError):
    """A design file that cannot be used; the message names the file, the key and the fix."""


@dataclass(frozen=True)
class Field:
    """One key of a design table.

    Parameters
    ----------
    stem : str
        Key name without its unit.
    unit : str or None
        Unit suffix (a key of :data:`UNITS`), None for dimensionless keys.
    kind : str
        ``float``, ``int``, ``str``, ``vec`` (fixed length ``size``), ``points`` (``size`` lists
        ``[x, y, z]``) or ``coeffs`` (a non-empty list of numbers).
    bound : str
        ``any``, ``positive``, ``nonneg`` or ``open_0_120`` (angles of a pair layout); of a ``str``
        key ``sha256`` (64 lower-case hex digits).
    choices : tuple of str
        Allowed values of a ``str`` key (empty: any string).
    required : bool
    """

    stem: str
    unit: str | None = None
    kind: str = "float"
    bound: str = "any"
    size: int = 3
    choices: tuple[str, ...] = ()
    required: bool = True
    help: str = ""

    @property
    def key(self) -> str:
        return f"{self.stem}_{self.unit}" if self.unit else self.stem


@dataclass(frozen=True)
class Table:
    """A TOML table with fixed keys (fields and sub-tables)."""

    fields: tuple[Any, ...]
    required: bool = True

    def entries(self) -> dict[str, Any]:
        return {(f.key if isinstance(f, Field) else f[0]): f for f in self.fields}


@dataclass(frozen=True)
class NamedTables:
    """A table whose keys are user-chosen names, each a table of ``schema``."""

    schema: Table
    required: bool = True


@dataclass(frozen=True)
class TableArray:
    """An array of tables (``[[name]]``), each of ``schema``."""

    schema: Table
    required: bool = True


@dataclass
class _Context:
    path: str
    trail: list[str] = field(default_factory=list)

    def where(self, key: str | None = None) -> str:
        section = ".".join(self.trail)
        loc = f"[{section}]" if section else "(top level)"
        return f"{self.path}: {loc} {key}" if key else f"{self.path}: {loc}"

    def fail(self, key: str | None, problem: str) -> DesignError:
        return DesignError(f"{self.where(key)} {problem}")


_TYPE_NAMES = {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
               list: "a list", dict: "a table"}


def _type_name(value: Any) -> str:
    return _TYPE_NAMES.get(type(value), type(value).__name__)


def _is_number(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def _check_bound(ctx: _Context, f: Field, value: float, shown: Any) -> None:
    if not math.isfinite(value):
        raise ctx.fail(f.key, f"must be a finite number, got {shown}")
    if f.bound == "positive" and not value > 0:
        raise ctx.fail(f.key, f"must be > 0, got {shown}; give a positive value")
    if f.bound == "nonneg" and not value >= 0:
        raise ctx.fail(f.key, f"must be >= 0, got {shown}; give a non-negative value")
    if f.bound == "open_0_120" and not 0 < value < 120:
        raise ctx.fail(f.key, f"must lie strictly between 0 and 120 degrees, got {shown}")


def _read_field(ctx: _Context, f: Field, raw: Any) -> Any:
    scale = UNITS[f.unit] if f.unit else 1.0
    if f.kind == "str":
        if not isinstance(raw, str):
            raise ctx.fail(f.key, f"must be a string, got {_type_name(raw)} ({raw!r})")
        if f.bound == "sha256" and not re.fullmatch(r"[0-9a-f]{64}", raw):
            raise ctx.fail(f.key, f"must be a sha256 (64 lower-case hex digits), got {raw!r}; "
                                  "hexalign check --json prints the design's own as design_sha256")
        if f.choices and raw not in f.choices:
            raise ctx.fail(f.key, f"must be one of {', '.join(repr(c) for c in f.choices)}, "
                                  f"got {raw!r}")
        return raw
    if f.kind == "int":
        if not isinstance(raw, int) or isinstance(raw, bool):
            raise ctx.fail(f.key, f"must be an integer, got {_type_name(raw)} ({raw!r})")
        _check_bound(ctx, f, float(raw), raw)
        return raw
    if f.kind == "float":
        if not _is_number(raw):
            raise ctx.fail(f.key, f"must be a number, got {_type_name(raw)} ({raw!r})")
        _check_bound(ctx, f, float(raw), raw)
        return float(raw) * scale
    if f.kind == "points":                   # ``size`` points of 3 coordinates: [[x, y, z], ...]
        if (not isinstance(raw, list) or len(raw) != f.size
                or not all(isinstance(p, list) and len(p) == 3 and all(_is_number(v) for v in p) for p in raw)):
            raise ctx.fail(f.key, f"must be a list of {f.size} points [x, y, z] (numbers), got {raw!r}")
        for point in raw:
            for v in point:
                _check_bound(ctx, f, float(v), raw)
        return tuple(tuple(float(v) * scale for v in point) for point in raw)
    if f.kind in ("vec", "coeffs"):
        if not isinstance(raw, list) or not all(_is_number(v) for v in raw):
            raise ctx.fail(f.key, f"must be a list of numbers, got {raw!r}")
        if f.kind == "vec" and len(raw) != f.size:
            raise ctx.fail(f.key, f"must have {f.size} entries, got {len(raw)}")
        if f.kind == "coeffs" and len(raw) == 0:
            raise ctx.fail(f.key, "must have at least one coefficient")
        for v in raw:
            _check_bound(ctx, f, float(v), raw)
        return tuple(float(v) * scale for v in raw)
    raise AssertionError(f"unknown field kind {f.kind}")


def _unknown_key(ctx: _Context, key: str, entries: dict[str, Any]) -> DesignError:
    for f in entries.values():
        if isinstance(f, Field) and f.unit:
            if key == f.stem:
                return ctx.fail(key, f"has no unit: write it as '{f.key}' (value in {f.unit})")
            if key.startswith(f.stem + "_") and key[len(f.stem) + 1:] in UNITS:
                return ctx.fail(key, f"is in the wrong unit: write it as '{f.key}' "
                                     f"(value in {f.unit})")
    close = difflib.get_close_matches(key, list(entries), n=1)
    hint = f"; did you mean '{close[0]}'?" if close else ""
    known = ", ".join(sorted(entries))
    return ctx.fail(key, f"is not a known key{hint} (known here: {known})")


def read_table(ctx: _Context, schema: Table, raw: Any) -> dict[str, Any]:
    """Check ``raw`` against ``schema``; return its values in SI, keyed by stem."""
    if not isinstance(raw, dict):
        raise ctx.fail(None, f"must be a table, got {_type_name(raw)}")
    entries = schema.entries()
    for key in raw:
        if key not in entries:
            raise _unknown_key(ctx, key, entries)
    out: dict[str, Any] = {}
    for key, entry in entries.items():
        if key not in raw:
            required = entry.required if not isinstance(entry, tuple) else entry[1].required
            if required:
                what = "key" if isinstance(entry, Field) else "table"
                raise ctx.fail(key, f"is missing: this {what} is required"
                               + (f" ({entry.help})" if isinstance(entry, Field) and entry.help else ""))
            out[entry.stem if isinstance(entry, Field) else key] = None
            continue
        if isinstance(entry, Field):
            out[entry.stem] = _read_field(ctx, entry, raw[key])
            continue
        name, sub = entry
        ctx.trail.append(name)
        try:
            out[name] = _read_sub(ctx, sub, raw[key])
        finally:
            ctx.trail.pop()
    return out


def _read_sub(ctx: _Context, sub: Any, raw: Any) -> Any:
    if isinstance(sub, Table):
        return read_table(ctx, sub, raw)
    if isinstance(sub, NamedTables):
        if not isinstance(raw, dict) or not raw:
            raise ctx.fail(None, "must hold at least one named table, e.g. [section.name]")
        result = {}
        for name, value in raw.items():
            ctx.trail.append(name)
            try:
                result[name] = read_table(ctx, sub.schema, value)
            finally:
                ctx.trail.pop()
        return result
    if isinstance(sub, TableArray):
        if not isinstance(raw, list) or not raw:
            raise ctx.fail(None, "must be a non-empty array of tables, written [[name]]")
        result = []
        for i, value in enumerate(raw):
            ctx.trail[-1] = f"{ctx.trail[-1].split('#')[0]}#{i + 1}"
            result.append(read_table(ctx, sub.schema, value))
        return result
    raise AssertionError(f"unknown schema entry {sub!r}")
