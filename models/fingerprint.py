"""Fingerprints of plain data: the bytes that identify a value for a cache or a store.

:func:`fingerprint` walks a value — dataclasses through *every* field (``dataclasses.fields``),
numpy arrays by dtype, shape and bytes, mappings, sequences and scalars — and hashes it with
SHA-256. A field added to a dataclass is in the fingerprint by construction; a value of a type it
does not know raises ``TypeError`` instead of being left out silently.
"""

from __future__ import annotations

import dataclasses
import enum
import hashlib
from pathlib import PurePath
from typing import Any

import numpy as np

__all__ = ["fingerprint"]


def _feed(h: "hashlib._Hash", value: Any) -> None:
    """Feed ``value`` into ``h``, each part tagged with its type so that different values never
    give the same byte stream (1 and 1.0 and "1" differ; a tuple's length is part of it)."""
    if value is None or isinstance(value, (bool, int, float, complex, str, bytes, np.generic)):
        if isinstance(value, np.generic):
            value = value.item()
        h.update(f"{type(value).__name__}:{value!r};".encode())
    elif isinstance(value, np.ndarray):
        h.update(f"ndarray:{value.dtype.str}:{value.shape};".encode())
        h.update(np.ascontiguousarray(value).tobytes())
    elif dataclasses.is_dataclass(value) and not isinstance(value, type):
        fields = dataclasses.fields(value)
        h.update(f"{type(value).__module__}.{type(value).__qualname__}({len(fields)});".encode())
        for f in fields:
            h.update(f"{f.name}=".encode())
            _feed(h, getattr(value, f.name))
    elif isinstance(value, enum.Enum):
        h.update(f"{type(value).__qualname__}.{value.name};".encode())
    elif isinstance(value, PurePath):
        h.update(f"path:{value};".encode())
    elif isinstance(value, dict):
        h.update(f"dict({len(value)});".encode())
        for key in sorted(value, key=repr):
            _feed(h, key)
            _feed(h, value[key])
    elif isinstance(value, (tuple, list, frozenset, set)):
        items = sorted(value, key=repr) if isinstance(value, (set, frozenset)) else value
        h.update(f"{type(value).__name__}({len(items)});".encode())
        for item in items:
            _feed(h, item)
    else:
        raise TypeError(f"fingerprint: no rule for a {type(value).__module__}.{type(value).__qualname__}; "
                        "give it one in models/fingerprint.py (or pass plain data)")


def fingerprint(*values: Any) -> str:
    """SHA-256 (64 hex digits) of ``values``: every field of every dataclass among them, recursively.

    Parameters
    ----------
    *values
        Dataclasses, numpy arrays (any shape), mappings, sequences, numbers, strings, bytes, None.

    Returns
    -------
    str
        The hex digest; equal values give equal digests in every process and on every run.

    Raises
    ------
    TypeError
        A value (or a field's value) of a type without a rule here.
    """
    h = hashlib.sha256()
    _feed(h, values)
    return h.hexdigest()
