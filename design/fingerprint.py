"""The fingerprint of a design's content, which a ``[reference]`` section records as ``design_sha256``.

A design file's own sha256 (:attr:`Design.sha256`) covers its bytes, comments and ``[reference]``
section included, so a reference cannot name the file it sits in. The fingerprint covers what the
numbers are computed from and nothing else.
"""

from __future__ import annotations

import datetime
import hashlib
import json
from typing import Any

__all__ = ["design_sha256", "UNHASHED"]

# top-level tables left out of the fingerprint: labels ([meta]: name, description, the paper's doi) and
# the published results themselves ([reference])
UNHASHED = ("meta", "reference")


def _plain(value: Any) -> Any:
    """TOML dates and times as ISO strings (JSON has no such type); everything else as it is."""
    if isinstance(value, (datetime.date, datetime.time)):
        return value.isoformat()
    raise TypeError(f"design_sha256: a TOML value of type {type(value).__name__} has no canonical JSON form")


def design_sha256(parsed: dict[str, Any]) -> str:
    """The sha256 of a parsed design file without its labels and published results.

    Exactly: the parsed TOML (``tomllib.loads`` of the file; comments and layout are gone) with the
    top-level tables ``[meta]`` and ``[reference]`` removed, written as canonical JSON (keys sorted at
    every level, separators ``","`` and ``":"``, non-ASCII kept, UTF-8), and hashed with sha256. Keys
    that start with ``__`` (the loader's own annotations) are left out too.

    Two files with the same keys and values therefore have the same fingerprint whatever their
    comments, key order, number spelling (``1.0e7`` and ``10000000.0``) or ``[meta]`` labels; an
    integer and a float of equal value (``1`` and ``1.0``) are different values to it, as they are to
    TOML.

    Parameters
    ----------
    parsed : dict
        The design file as ``tomllib`` parsed it.

    Returns
    -------
    str
        64 lower-case hex digits.
    """
    content = {k: v for k, v in parsed.items() if k not in UNHASHED and not k.startswith("__")}
    text = json.dumps(content, sort_keys=True, separators=(",", ":"), ensure_ascii=False, default=_plain,
                      allow_nan=True)
    return hashlib.sha256(text.encode("utf-8")).hexdigest()
