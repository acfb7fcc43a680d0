"""Variants of a design file: key paths checked against the schema, values typed, the variant built.

A key path names one key of a design file as it is written there: tables joined by dots, then the
key with its unit (``bushing.stiffness_translation_N_per_mm``, ``loads.heavy.mass_kg``,
``actuator.a1_per_s``, ``sensors.bushing.delay_samples``). A list key takes one value for every
element, or ``[i]`` (0-based: ``[2]`` is the third, z) sets one element. Named tables
(``[loads.<name>]``, ``[targets.<name>]``) take a name the file defines. Arrays of tables
(``[[conditions]]``, ``[[faults]]``) cannot be varied.

Everything here is checked before a sweep runs: the path against :data:`design.spec.SCHEMA` (an
unknown key names the table's known keys and the closest one), each value against the key's type
and bound (the schema's own check, :func:`design.schema._read_field`). What only the whole design
shows (a target out of reach, a stroke window inverted) is the variant's to report.
"""

from __future__ import annotations

import copy
import difflib
import hashlib
import json
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .schema import DesignError, Field, NamedTables, Table, TableArray, _Context, _read_field
from .spec import SCHEMA, Design, design_from_parsed

__all__ = ["VaryError", "KeyPath", "resolve_key", "parse_values", "apply_overrides", "variant_design",
           "overrides_sha256"]

_PATH = re.compile(r"^([A-Za-z0-9_]+(?:\.[A-Za-z0-9_]+)*)(?:\[(\d+)\])?$")


class VaryError(DesignError):
    """A ``--vary`` that cannot be applied: unknown key, wrong type, a value the schema refuses."""


@dataclass(frozen=True)
class KeyPath:
    """One key of a design file (file units).

    Attributes
    ----------
    text : str
        The canonical spelling, ``table.sub.key`` or ``table.key[i]``.
    tables : tuple of str
        The tables above the key (``("loads", "heavy")``).
    key : str
        The key with its unit suffix.
    index : int or None
        The element of a list key, None for the whole key.
    field : Field
        The schema's entry of the key.
    """

    text: str
    tables: tuple[str, ...]
    key: str
    index: int | None
    field: Field

    @property
    def numeric(self) -> bool:
        """Whether the key takes numbers (floats or integers)."""
        return self.field.kind in ("float", "int", "vec", "coeffs")

    @property
    def integer(self) -> bool:
        """Whether the key takes integers."""
        return self.field.kind == "int"


def _fail(text: str, problem: str) -> VaryError:
    return VaryError(f"--vary {text}: {problem}")


def _known(entries: dict[str, Any]) -> str:
    return ", ".join(sorted(entries))


def resolve_key(text: str, raw: dict[str, Any]) -> KeyPath:
    """Check the key path ``text`` against the schema and the parsed file ``raw``.

    Raises
    ------
    VaryError
        Naming the path, the table where it went wrong, the known keys there and the closest one.
    """
    m = _PATH.fullmatch(text.strip())
    if not m:
        raise _fail(text, "is not a key path: write table.key_unit or table.key_unit[i] "
                          "(e.g. bushing.stiffness_translation_N_per_mm)")
    parts, index = m.group(1).split("."), (None if m.group(2) is None else int(m.group(2)))
    schema: Any = SCHEMA
    here: Any = raw
    trail: list[str] = []
    for k, part in enumerate(parts):
        last = k == len(parts) - 1
        where = f"[{'.'.join(trail)}]" if trail else "the top level"
        if isinstance(schema, NamedTables):
            names = sorted(here) if isinstance(here, dict) else []
            if part not in names:
                raise _fail(text, f"{where} has no table '{part}' in the design file (it has {', '.join(names)})")
            schema, here = schema.schema, here[part]
            trail.append(part)
            if last:
                raise _fail(text, f"[{'.'.join(trail)}] is a table: name one of its keys ({_known(schema.entries())})")
            continue
        if isinstance(schema, TableArray):
            raise _fail(text, f"{where} is an array of tables ([[{trail[-1]}]]): its entries cannot be varied")
        entries = schema.entries()
        if part not in entries:
            close = difflib.get_close_matches(part, list(entries), n=1)
            hint = f"; did you mean '{close[0]}'?" if close else ""
            raise _fail(text, f"{where} has no key '{part}'{hint} (known there: {_known(entries)})")
        entry = entries[part]
        if isinstance(entry, Field):
            if not last:
                raise _fail(text, f"'{part}' in {where} is a key, not a table")
            if index is not None and entry.kind not in ("vec", "coeffs"):
                raise _fail(text, f"'{part}' is not a list: drop the [{index}]")
            if entry.kind == "points":
                raise _fail(text, f"'{part}' is a list of points: it cannot be varied")
            if index is not None and entry.kind == "vec" and index >= entry.size:
                raise _fail(text, f"'{part}' has {entry.size} elements: the index must be 0 .. {entry.size - 1}")
            canonical = ".".join(parts) + ("" if index is None else f"[{index}]")
            return KeyPath(canonical, tuple(parts[:-1]), part, index, entry)
        schema = entry[1]
        here = here.get(part, {}) if isinstance(here, dict) else {}
        trail.append(part)
        if last:
            inner = schema.schema if isinstance(schema, (NamedTables, TableArray)) else schema
            raise _fail(text, f"[{'.'.join(trail)}] is a table: name one of its keys "
                              f"({_known(inner.entries()) if isinstance(schema, Table) else 'name a table first'})")
    raise AssertionError("unreachable")


def _current(raw: dict[str, Any], kp: KeyPath) -> Any:
    here: Any = raw
    for part in kp.tables:
        here = here.get(part, {}) if isinstance(here, dict) else {}
    return here.get(kp.key) if isinstance(here, dict) else None


def _typed(kp: KeyPath, text: str) -> Any:
    """One value of ``kp`` from its command-line text (file units), typed as the file would hold it."""
    text = text.strip()
    kind = kp.field.kind
    if kind == "str":
        return text
    try:
        if kind == "int":
            return int(text)
        return float(text)
    except ValueError:
        need = "an integer" if kind == "int" else "a number"
        raise _fail(kp.text, f"value {text!r} is not {need} ('{kp.key}' takes {need}"
                             f"{' in ' + kp.field.unit if kp.field.unit else ''})") from None


def _whole(raw: dict[str, Any], kp: KeyPath, value: Any) -> Any:
    """The key's full new value in the file: a list key's elements with ``value`` set (one or all)."""
    if kp.field.kind not in ("vec", "coeffs"):
        return value
    base = _current(raw, kp)
    if kp.index is None:
        size = kp.field.size if kp.field.kind == "vec" else (len(base) if isinstance(base, list) else 0)
        if size == 0:
            raise _fail(kp.text, f"the design file has no '{kp.key}' whose length a single value could fill")
        return [value] * size
    if not isinstance(base, list) or kp.index >= len(base):
        raise _fail(kp.text, f"the design file's '{kp.key}' has no element {kp.index}")
    out = list(base)
    out[kp.index] = value
    return out


def parse_values(kp: KeyPath, values: list[str], raw: dict[str, Any], source: str | Path) -> tuple[Any, ...]:
    """The values of a ``--vary`` (file units), each checked by the schema's own rule for the key.

    Raises
    ------
    VaryError
        A value of the wrong type, or one the schema refuses (its message, prefixed by the path).
    """
    if not values or any(not v.strip() for v in values):
        raise _fail(kp.text, f"give comma-separated values, e.g. {kp.text}=1,2,3; got {','.join(values)!r}")
    out = []
    for text in values:
        value = _typed(kp, text)
        ctx = _Context(str(source), list(kp.tables))
        try:
            _read_field(ctx, kp.field, _whole(raw, kp, value))
        except VaryError:
            raise
        except DesignError as exc:
            raise _fail(kp.text, f"value {text!r} is refused: {exc}") from None
        out.append(value)
    return tuple(out)


def apply_overrides(raw: dict[str, Any], overrides: dict[KeyPath, Any]) -> dict[str, Any]:
    """A deep copy of the parsed file ``raw`` with each key path set to its value (file units)."""
    out = copy.deepcopy(raw)
    for kp, value in overrides.items():
        here = out
        for part in kp.tables:
            here = here.setdefault(part, {})
        here[kp.key] = _whole(out, kp, value)
    return out


def overrides_sha256(base_sha256: str, overrides: dict[str, Any]) -> str:
    """The SHA-256 naming a variant: its base file's and its overrides' (path text -> value), canonical JSON."""
    text = json.dumps({"base": base_sha256, "overrides": overrides}, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


def variant_design(raw: dict[str, Any], source: str | Path, base_sha256: str,
                   overrides: dict[KeyPath, Any]) -> Design:
    """The validated :class:`Design` of ``raw`` with ``overrides``.

    Its ``source`` is the base file; its ``sha256`` is :func:`overrides_sha256` (no file holds the
    variant's bytes), its ``design_sha256`` the fingerprint of its content, as for a file.

    Raises
    ------
    DesignError
        Whatever :func:`design.spec.load_design` would refuse of the variant written as a file.
    """
    sha = overrides_sha256(base_sha256, {kp.text: v for kp, v in overrides.items()})
    return design_from_parsed(apply_overrides(raw, overrides), Path(source), sha)
