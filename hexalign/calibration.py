"""``hexalign calibrate``: one platform's 42 kinematic parameters from a measurement file, written
into a calibrated design file, with the identifiability report and suggested measurement poses.

The measurement file is CSV, one row per measurement, the columns ``L1_mm, ..., L6_mm`` (the legs'
length readings) and ``x_mm, y_mm, z_mm, phi_deg, theta_deg, psi_deg`` (the pose of {P} in {B} from
a tracker, ZYX as eq. 1); other columns are ignored. The model and the solver are
:mod:`models.calibration`'s.
"""

from __future__ import annotations

import csv
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .design.spec import Design, DesignError, load_design, platform_geometry, stewart_geometry
from .models.calibration import (PARAMETER_NAMES, CalibrationResult, LegParameters, calibrate, identification_jacobian,
                                 predict_readings, suggest_poses)
from .models.errors import HexalignError
from .models.kinematics import inverse_kinematics
from .outputs import atomic_write_text
from .verify.files import JsonResult

__all__ = ["COLUMNS", "MIN_MEASUREMENTS", "read_measurements", "write_poses", "calibrate_design",
           "CalibrateResult", "observability"]

LENGTH_COLUMNS = tuple(f"L{i}_mm" for i in range(1, 7))
POSE_COLUMNS = ("x_mm", "y_mm", "z_mm", "phi_deg", "theta_deg", "psi_deg")
COLUMNS = LENGTH_COLUMNS + POSE_COLUMNS
MIN_MEASUREMENTS = 10
"""Fewest measurements accepted: 7 parameters per leg, and some left over to see the noise."""
WORKSPACE_MARGIN = 2e-3
"""How far (m) a measured pose's nominal leg extensions may lie outside the stroke window."""


def _pose_si(values: np.ndarray) -> np.ndarray:
    return np.concatenate([values[..., :3] * 1e-3, np.deg2rad(values[..., 3:])], axis=-1)


def read_measurements(path: str | Path, design: Design, platform: str) -> tuple[np.ndarray, np.ndarray]:
    """Poses (M, 6) (m, rad) and readings (M, 6) (m) of a measurement file.

    Raises
    ------
    HexalignError
        A file that cannot be read, a missing column, a cell that is not a finite number (row and
        column named), fewer than :data:`MIN_MEASUREMENTS` rows, or a pose outside the workspace.
    """
    path = Path(path)
    try:
        with path.open(newline="", encoding="utf-8-sig") as handle:     # a spreadsheet's BOM is not a column
            reader = csv.DictReader(handle)
            header = [c.strip() for c in (reader.fieldnames or [])]
            missing = [c for c in COLUMNS if c not in header]
            if missing:
                raise HexalignError(f"--measurements {path}: missing column(s) {', '.join(missing)}; the file needs "
                                    f"the columns {', '.join(COLUMNS)}")
            rows, lines = [], []
            for row in reader:
                number = reader.line_num                           # the file's own line (blank lines skipped)
                row = {(k or "").strip(): v for k, v in row.items()}
                values = []
                for column in COLUMNS:
                    text = (row.get(column) or "").strip()
                    try:
                        value = float(text)
                    except ValueError:
                        value = float("nan")
                    if not np.isfinite(value):
                        raise HexalignError(f"--measurements {path}: row {number}, column {column}: {text!r} is not a "
                                            "finite number; fix or remove the row")
                    values.append(value)
                rows.append(values)
                lines.append(number)
    except OSError as exc:
        raise HexalignError(f"--measurements {path}: cannot read it ({exc.strerror or exc})") from None
    except csv.Error as exc:
        raise HexalignError(f"--measurements {path}: not a CSV file ({exc})") from None
    if len(rows) < MIN_MEASUREMENTS:
        raise HexalignError(f"--measurements {path}: {len(rows)} measurement rows; calibration needs at least "
                            f"{MIN_MEASUREMENTS} (7 parameters per leg; 50 spread poses are a good number, "
                            "see --suggest)")
    data = np.array(rows)
    readings, poses = data[:, :6] * 1e-3, _pose_si(data[:, 6:])
    nominal = stewart_geometry(design)                        # the symmetric layout: the workspace check
    ext = inverse_kinematics(nominal, poses) - nominal.home_lengths
    outside = (ext < nominal.stroke_min - WORKSPACE_MARGIN) | (ext > nominal.stroke_max + WORKSPACE_MARGIN)
    if np.any(outside):
        r, leg = np.argwhere(outside)[0]
        raise HexalignError(f"--measurements {path}: row {lines[r]}: the pose puts leg {leg + 1} at "
                            f"{ext[r, leg] * 1e3:.1f} mm extension, outside the {platform}'s workspace (stroke "
                            f"window [{nominal.stroke_min * 1e3:g}, {nominal.stroke_max * 1e3:g}] mm); check the "
                            "pose's units (mm, deg) and its frame ({P} in {B})")
    return poses, readings


def write_poses(path: str | Path, poses: np.ndarray, readings: np.ndarray | None = None) -> Path:
    """A measurement plan (or, with ``readings``, a measurement file) in the CSV layout, mm and deg."""
    rows = [",".join(COLUMNS if readings is not None else POSE_COLUMNS)]
    for i, pose in enumerate(np.atleast_2d(poses)):
        values = list(pose[:3] * 1e3) + list(np.rad2deg(pose[3:]))
        if readings is not None:
            values = list(readings[i] * 1e3) + values
        rows.append(",".join(f"{v:.9f}" for v in values))
    return atomic_write_text(Path(path), "\n".join(rows) + "\n")


def observability(params: LegParameters, poses: np.ndarray) -> float:
    """The worst leg's observability index O1 = (prod sigma)^(1/7) / sqrt(M) of a set of poses."""
    jac = identification_jacobian(params, poses)
    sigma = np.linalg.svd(jac, compute_uv=False)
    return float(np.min(np.prod(sigma, axis=1) ** (1 / 7)) / np.sqrt(poses.shape[0]))


@dataclass(frozen=True)
class CalibrateResult(JsonResult):
    """What ``hexalign calibrate`` found and wrote (lengths in mm in the JSON)."""

    SCHEMA = "hexalign.calibrate/1"
    platform: str
    result: CalibrationResult | None
    measured_observability: float | None
    suggested: np.ndarray | None
    suggested_observability: float | None
    written: tuple[str, ...]

    def _payload(self) -> dict[str, Any]:
        out: dict[str, Any] = {"platform": self.platform, "written": list(self.written)}
        r = self.result
        if r is not None:
            change = (np.array([r.params.leg(i) for i in range(6)]) - np.array([r.nominal.leg(i) for i in range(6)]))
            out.update({
                "measurements": r.measurements, "iterations": r.iterations,
                "fixed_points_mm": (r.params.fixed_points * 1e3).tolist(),
                "moving_points_mm": (r.params.moving_points * 1e3).tolist(),
                "length_offsets_mm": (r.params.offsets * 1e3).tolist(),
                "change_from_nominal_mm": [{k: float(v * 1e3) for k, v in zip(PARAMETER_NAMES, row)} for row in change],
                "residual_rms_mm": (r.residual_rms * 1e3).tolist(), "residual_max_mm": (r.residual_max * 1e3).tolist(),
                "identifiability": {
                    "singular_values": r.singular_values.tolist(),
                    "condition": (r.singular_values[:, 0] / r.singular_values[:, -1]).tolist(),
                    "observability_index": r.observability.tolist(),
                    "cannot_tell_apart": [{"leg": leg, "combination": c} for leg, c in r.unidentifiable]},
                "observability_index_measured": self.measured_observability})
        if self.suggested is not None:
            out["suggested_poses"] = [dict(zip(POSE_COLUMNS, [*(p[:3] * 1e3), *np.rad2deg(p[3:])]))
                                      for p in self.suggested]
            out["observability_index_suggested"] = self.suggested_observability
        return out


def _section(platform: str, result: CalibrationResult, source: str) -> str:
    def points(values: np.ndarray) -> str:
        return "[" + ", ".join("[" + ", ".join(f"{v * 1e3:.6f}" for v in p) + "]" for p in values) + "]"

    offsets = ", ".join(f"{v * 1e3:.6f}" for v in result.params.offsets)
    return (f"\n[calibration.{platform}]                  # hexalign calibrate: {result.measurements} measured poses, "
            f"fit rms {np.max(result.residual_rms) * 1e3:.4f} mm\n"
            f"fixed_points_mm = {points(result.params.fixed_points)}   # b_i in {{B}}\n"
            f"moving_points_mm = {points(result.params.moving_points)}   # a_i in {{P}}\n"
            f"length_offsets_mm = [{offsets}]   # reading = length + offset\n"
            f"measurements = {result.measurements}\n"
            f"source = {source!r}\n")


def calibrate_design(design: Design, platform: str, measurements: str | Path | None = None,
                     out: str | Path | None = None, suggest: int = 0, poses_out: str | Path | None = None,
                     seed: int = 0) -> CalibrateResult:
    """Calibrate ``platform`` of ``design`` from ``measurements`` and write ``out`` (the design file with
    a ``[calibration.<platform>]`` section); and/or suggest ``suggest`` measurement poses (to
    ``poses_out``). Nothing is written unless every step succeeded.

    Raises
    ------
    HexalignError
        Bad arguments, a bad measurement file (see :func:`read_measurements`), a design already
        calibrated for this platform, or measurements that do not calibrate it.
    """
    if platform not in ("primary", "secondary"):
        raise HexalignError(f"calibrate: --platform must be 'primary' or 'secondary', got {platform!r}")
    if measurements is None and not suggest:
        raise HexalignError("calibrate: give --measurements FILE.csv (and --out), or --suggest N to plan them")
    if measurements is not None and out is None:
        raise HexalignError("calibrate: --measurements needs --out CALIBRATED.toml, the design file to write")
    if suggest and poses_out is None:
        raise HexalignError("calibrate: --suggest needs --poses-out FILE.csv, where the poses go")
    if suggest < 0:
        raise HexalignError(f"calibrate: --suggest must be >= 0, got {suggest}")
    geometry, offsets = platform_geometry(design, platform)
    start = LegParameters(geometry.fixed_points, geometry.moving_points, offsets)
    result = measured_index = suggested = suggested_index = None
    text = None
    if measurements is not None:
        if platform in design.calibration:
            raise HexalignError(f"calibrate: {design.source} already has [calibration.{platform}]; calibrate the "
                                "design without it (the fit starts from the symmetric layout)")
        poses, readings = read_measurements(measurements, design, platform)
        result = calibrate(start, poses, readings)
        measured_index = observability(result.params, poses)
        source = Path(design.source).read_text()
        text = source.rstrip("\n") + "\n" + _section(platform, result, Path(measurements).name)
    if suggest:
        suggested = suggest_poses(stewart_geometry(design), suggest, seed=seed)
        suggested_index = observability(LegParameters.nominal(stewart_geometry(design)), suggested)
    written = []
    if text is not None:
        with tempfile.TemporaryDirectory() as scratch:          # the design to be written must load
            check = Path(scratch, Path(out).name)
            check.write_text(text)
            try:
                load_design(check)
            except DesignError as exc:
                shown = str(exc).replace(str(check), str(out))
                raise HexalignError(f"calibrate: the calibrated design would not load: {shown}") from None
    # both outputs are ready: each written to a temporary name and renamed
    if suggested is not None:
        written.append(str(write_poses(poses_out, suggested)))
    if text is not None:
        written.insert(0, str(atomic_write_text(Path(out), text)))
    return CalibrateResult(platform, result, measured_index, suggested, suggested_index, tuple(written))


def predicted_readings(design: Design, platform: str, poses: np.ndarray) -> np.ndarray:
    """The legs' readings (M, 6), m, that ``design`` predicts for ``platform`` at the poses (M, 6)."""
    geometry, offsets = platform_geometry(design, platform)
    return predict_readings(LegParameters(geometry.fixed_points, geometry.moving_points, offsets), poses)
