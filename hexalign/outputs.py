"""Writing results: atomic files, unit conversion for people (mm, degrees)."""

from __future__ import annotations

import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from .models.errors import HexalignError
from .verify.files import atomic_write_text, to_json

__all__ = ["OutputError", "atomic_write_text", "prepare_output_dir", "pose_mm_deg", "pose_keyed", "pose_si",
           "to_json"]


class OutputError(HexalignError):
    """An output location that cannot be written."""


def pose_mm_deg(pose: np.ndarray) -> list[float]:
    """Pose (6,) in m and rad as a list in mm and degrees."""
    pose = np.asarray(pose, dtype=float)
    return [float(v) for v in np.concatenate([pose[:3] * 1e3, np.rad2deg(pose[3:])])]


def pose_keyed(pose: np.ndarray, prefix: str = "") -> dict[str, dict[str, float]]:
    """Pose (6,) in m and rad as ``{prefix}position_mm: {x, y, z}`` and
    ``{prefix}orientation_deg: {phi, theta, psi}`` (the keys of every hexalign JSON)."""
    mm_deg = pose_mm_deg(pose)
    return {f"{prefix}position_mm": dict(zip(("x", "y", "z"), mm_deg[:3])),
            f"{prefix}orientation_deg": dict(zip(("phi", "theta", "psi"), mm_deg[3:]))}


def pose_si(pose_mm_deg_values: Any) -> np.ndarray:
    """Pose given in mm and degrees (6,) as m and rad."""
    values = np.asarray(pose_mm_deg_values, dtype=float)
    return np.concatenate([values[:3] * 1e-3, np.deg2rad(values[3:])])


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
