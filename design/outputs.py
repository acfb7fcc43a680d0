"""Writing results: atomic files, unit conversion for people (mm, degrees)."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from models.errors import HexalignError

__all__ = ["OutputError", "atomic_write_text", "prepare_output_dir", "pose_mm_deg", "pose_si",
           "to_json"]


class OutputError(HexalignError):
    """An output location that cannot be written."""


def pose_mm_deg(pose: np.ndarray) -> list[float]:
    """Pose (6,) in m and rad as a list in mm and degrees."""
    pose = np.asarray(pose, dtype=float)
    return [float(v) for v in np.concatenate([pose[:3] * 1e3, np.rad2deg(pose[3:])])]


def pose_si(pose_mm_deg_values: Any) -> np.ndarray:
    """Pose given in mm and degrees (6,) as m and rad."""
    values = np.asarray(pose_mm_deg_values, dtype=float)
    return np.concatenate([values[:3] * 1e-3, np.deg2rad(values[3:])])


def to_json(data: Any) -> str:
    """JSON text of results (numpy scalars and arrays become plain numbers and lists)."""

    def default(obj: Any) -> Any:
        if isinstance(obj, np.ndarray):
            return obj.tolist()
        if isinstance(obj, np.generic):
            return obj.item()
        if isinstance(obj, Path):
            return str(obj)
        raise TypeError(f"not JSON serialisable: {type(obj).__name__}")

    return json.dumps(data, indent=2, default=default) + "\n"


def prepare_output_dir(path: str | Path) -> Path:
    """Create ``path`` if needed and check that it can be written.

    Raises
    ------
    OutputError
        Naming the folder and the reason, when it cannot be made or written.
    """
    out = Path(path)
    try:
        out.mkdir(parents=True, exist_ok=True)
        with tempfile.NamedTemporaryFile(dir=out, prefix=".hexalign-probe-"):
            pass
    except OSError as exc:
        raise OutputError(f"--out {out}: cannot write there ({exc.strerror or exc}); "
                          "choose a folder you can write to") from None
    return out


def atomic_write_text(path: str | Path, text: str) -> Path:
    """Write ``text`` to ``path`` through a temporary file in the same folder and a rename."""
    path = Path(path)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    umask = os.umask(0)
    os.umask(umask)
    os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; results are ordinary files
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as handle:
            handle.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
