"""Design regression: a run's key numbers against a stored baseline, under stated tolerances.

Key numbers: the design's admittance gains, the synthesized gamma (LMI and Riccati), the
certificates' decay rates (nominal, robust at the design's drift), and every cell of Tables 6 (final
pose error) and 7 (suppression) of a reduced campaign on both plants (rigid drives; multibody, keys
``.../multibody/c<id>/...``). The gains are judged within the tolerance a re-tune may move them on
another machine (:data:`synthesis.tuning.TUNED_GAIN_RTOL`): a tuned design written again by
``hexalign tune`` or ``reproduce`` on another CPU passes against the shipped tuned baseline when it
has the same properties, and is refused when its gains or key numbers moved further. A baseline stores the numbers, the reduced run that made them (seeds,
conditions) and the design's hash; ``--update`` rewrites it and says so.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .outputs import atomic_write_text, to_json
from .verify.files import WRENCH_AXES
from .design.spec import Design
from .models.errors import HexalignError
from .synthesis.tuning import AXES, TUNED_GAIN_RTOL
from .synthesis.certificate import cell_loop_parts

__all__ = ["TOLERANCES", "key_numbers", "compare", "Moved", "load_baseline", "write_baseline", "RegressionError"]

# absolute tolerance per family of key numbers (gamma and the admittance gains: relative)
RELATIVE = ("gamma", "admittance_gain")
TOLERANCES = {"admittance_gain": TUNED_GAIN_RTOL, "gamma": 1e-4, "decay_rate": 1e-6, "final_error_mm": 2e-4, "final_error_deg": 2e-4,
              "suppression_percent": 0.5}


class RegressionError(HexalignError):
    """A baseline that cannot be used (missing, unreadable, for another reduced run)."""


@dataclass(frozen=True)
class Moved:
    """A key number outside its tolerance: ``name``, baseline and fresh values, tolerance."""

    name: str
    baseline: float
    fresh: float
    tolerance: float

    def __str__(self) -> str:
        return (f"{self.name}: {self.baseline:.6g} -> {self.fresh:.6g} "
                f"(moved {self.fresh - self.baseline:+.3g}, tolerance {self.tolerance:g})")


def key_numbers(design: Design, seeds: int = 1, conditions: list[int] | None = None,
                workers: int = 1) -> dict[str, float]:
    """The key numbers of a reduced run of ``design`` (flat name -> value)."""
    from .design.cell import build_cell  # noqa: PLC0415
    from .position import synthesize  # noqa: PLC0415
    from .simulation import campaign  # noqa: PLC0415
    from .synthesis.certificate import certify  # noqa: PLC0415
    from .verify.files import POSE_AXES  # noqa: PLC0415

    out: dict[str, float] = {}
    for attr in ("mass", "damping", "stiffness"):
        for axis, value in zip(AXES, getattr(design.admittance, attr)):
            out[f"admittance_gain/{attr}/{axis}"] = float(value)
    position = synthesize(design)
    out["gamma/lmi"] = position.gamma_opt
    if position.cross_check is not None:
        out["gamma/riccati"] = position.cross_check.gamma_opt
    controller = position.discrete
    cell = build_cell(design)                # built once: the certificate's loop and both campaigns
    parts = cell_loop_parts(cell, controller)
    for kind, drift in (("nominal", 0.0), ("robust", design.disturbances.drift.fraction)):
        cert = certify(parts, drift, grid=1)
        out[f"decay_rate/{kind}"] = cert.decay_rate if cert.certified else float("nan")
    for fidelity, tag in (("rigid-drive", ""), ("multibody", "multibody/")):
        camp = campaign(design, conditions, seeds=seeds, fidelity=fidelity, workers=workers, controller=controller,
                        cell=cell)
        for c in camp.conditions:
            for axis, value in zip(POSE_AXES[:3], c.final_error[:3] * 1e3):
                out[f"final_error_mm/{tag}c{c.id}/{axis}"] = float(value)
            for axis, value in zip(POSE_AXES[3:], np.rad2deg(c.final_error[3:])):
                out[f"final_error_deg/{tag}c{c.id}/{axis}"] = float(value)
            for comp, value in zip(WRENCH_AXES, c.suppression * 100):
                out[f"suppression_percent/{tag}c{c.id}/{comp}"] = float(value)
    return out


def _tolerance(name: str, value: float) -> float:
    family = name.split("/")[0]
    tol = TOLERANCES[family]
    return tol * abs(value) if family in RELATIVE else tol


def compare(baseline: dict[str, float], fresh: dict[str, float]) -> list[Moved]:
    """Every key number that moved beyond its tolerance (missing on either side counts as moved)."""
    moved = []
    for name in sorted(set(baseline) | set(fresh)):
        b, f = baseline.get(name, float("nan")), fresh.get(name, float("nan"))
        tol = _tolerance(name, b if np.isfinite(b) else f)
        if not (np.isfinite(b) and np.isfinite(f)) or abs(f - b) > tol:
            if np.isnan(b) and np.isnan(f):
                continue
            moved.append(Moved(name, b, f, tol))
    return moved


def load_baseline(path: str | Path) -> dict[str, Any]:
    path = Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise RegressionError(f"--baseline {path}: no such file; create it with --update") from None
    except (OSError, json.JSONDecodeError) as exc:
        raise RegressionError(f"--baseline {path}: not a readable baseline ({exc}); recreate it with "
                              "--update") from None
    if not isinstance(data, dict) or not isinstance(data.get("values"), dict):
        raise RegressionError(f"--baseline {path}: no 'values' table; recreate it with --update")
    return data


def write_baseline(path: str | Path, design: Design, values: dict[str, float], seeds: int,
                   conditions: list[int] | None) -> Path:
    data = {"design": design.name, "design_sha256": design.sha256, "seeds": seeds,
            "conditions": conditions, "tolerances": TOLERANCES, "values": values}
    return atomic_write_text(Path(path), to_json(data))
