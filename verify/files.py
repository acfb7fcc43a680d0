"""Files of results: atomic writes, JSON of numpy data."""

from __future__ import annotations

import contextlib
import json
import os
import tempfile
from pathlib import Path
from typing import Any, Iterator

import numpy as np

__all__ = ["atomic_write_text", "atomic_target", "to_json", "JsonResult", "keyed", "POSE_AXES", "WRENCH_AXES"]


def to_json(data: Any) -> str:
    """JSON text of results (numpy scalars and arrays become plain numbers and lists; NaN and
    infinities become null)."""

    def default(obj: Any) -> Any:
        if isinstance(obj, np.ndarray):
            return obj.tolist()
        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, Path):
            return str(obj)
        raise TypeError(f"not JSON serialisable: {type(obj).__name__}")

    def finite(obj: Any) -> Any:
        # JSON has no NaN or infinity (json.dumps would write the invalid tokens NaN / Infinity): a
        # number that is not finite (an undefined ratio, a step never recovered) is written as null
        if isinstance(obj, float):
            return obj if np.isfinite(obj) else None
        if isinstance(obj, dict):
            return {k: finite(v) for k, v in obj.items()}
        if isinstance(obj, (list, tuple)):
            return [finite(v) for v in obj]
        return obj

    plain = json.loads(json.dumps(data, default=default))
    return json.dumps(finite(plain), indent=2, allow_nan=False) + "\n"


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename."""
    with atomic_target(path) as tmp:
        with open(tmp, "w", encoding="utf-8") as handle:
            handle.write(text)
    return Path(path)


@contextlib.contextmanager
def atomic_target(path: str | Path) -> Iterator[Path]:
    """A temporary path in ``path``'s folder to write to; renamed to ``path`` when the block ends
    without an exception, removed when it raises (``path`` is then untouched).

    For writers that want a file name (pyarrow, matplotlib, a streamed CSV) and for
    :func:`atomic_write_text`: what they leave is either the whole file at ``path`` or nothing.
    """
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    os.close(fd)
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; results are ordinary files
    try:
        yield Path(tmp)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


class JsonResult:
    """Mixin of the typed results: ``to_dict()`` (JSON-ready, units in the keys) and ``to_json()``.

    Each result class names its schema in ``SCHEMA`` (``"hexalign.<kind>/<version>"``); the JSON
    carries it under ``"schema"``, first.
    """

    SCHEMA = "hexalign.result/1"

    def _payload(self) -> dict[str, Any]:
        raise NotImplementedError

    def to_dict(self) -> dict[str, Any]:
        """The result as plain data, ``{"schema": ..., ...}``."""
        return {"schema": self.SCHEMA, **self._payload()}

    def to_json(self) -> str:
        """:meth:`to_dict` as indented JSON text (numpy values become numbers and lists)."""
        return to_json(self.to_dict())


POSE_AXES = ("x", "y", "z", "phi", "theta", "psi")
WRENCH_AXES = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")


def keyed(names: tuple[str, ...], values: Any, scale: float = 1.0) -> dict[str, Any]:
    """``{name: value * scale}`` of a vector, numbers as Python floats (booleans kept)."""
    arr = np.asarray(values)
    if arr.dtype == bool:
        return {n: bool(v) for n, v in zip(names, arr)}
    return {n: float(v) * scale for n, v in zip(names, arr)}
