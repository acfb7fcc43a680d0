"""Metrics of a run against the Table 1 specs: pose error (Table 3), leg error (Fig. 7),
internal force and its suppression (Table 4)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .files import POSE_AXES, WRENCH_AXES, keyed
from .loop import RunRecord

__all__ = ["final_pose_error", "final_leg_error", "mean_abs_internal", "suppression", "Acceptance",
           "acceptance", "tracking_error"]

COMPONENTS = WRENCH_AXES


def final_pose_error(record: RunRecord) -> np.ndarray:
    """Workpiece pose at the end minus the target (6,), m and rad."""
    return record.workpiece_pose[-1] - record.workpiece_target[-1]


def final_leg_error(record: RunRecord) -> np.ndarray:
    """Commanded minus actual extension of the 12 legs at the end (12,), m."""
    return record.leg_error[-1]


def mean_abs_internal(record: RunRecord) -> np.ndarray:
    """Mean absolute internal force and moment over the run (6,), N and N m."""
    return np.mean(np.abs(record.internal_force), axis=0)


def suppression(with_admittance: np.ndarray, without: np.ndarray) -> np.ndarray:
    """Suppression rate 1 - mean|F_in| with / without admittance, per component (fraction)."""
    return 1.0 - np.asarray(with_admittance) / np.asarray(without)


def tracking_error(estimate: np.ndarray, truth: np.ndarray, period: float,
                   band: float | None = None) -> np.ndarray:
    """RMS(estimate - truth) / RMS(truth) per component (6,) of two series (N, 6).

    ``band`` (Hz): both series are first low-passed, zero phase (2nd-order Butterworth, forward
    and backward), to compare only the content below it (the admittance responds below a few Hz).
    """
    estimate, truth = np.asarray(estimate, dtype=float), np.asarray(truth, dtype=float)
    if band is not None:
        from scipy import signal  # noqa: PLC0415

        b, a = signal.butter(2, band, fs=1.0 / period)
        estimate, truth = signal.filtfilt(b, a, estimate, axis=0), signal.filtfilt(b, a, truth, axis=0)
    return np.sqrt(np.mean((estimate - truth) ** 2, axis=0)) / np.sqrt(np.mean(truth ** 2, axis=0))


@dataclass(frozen=True)
class Acceptance:
    """Per-cell verdicts against Table 1 (True = within spec)."""

    position: np.ndarray
    orientation: np.ndarray
    leg_length: np.ndarray
    suppression: np.ndarray

    @property
    def all(self) -> bool:
        return bool(all(np.all(v) for v in (self.position, self.orientation, self.leg_length,
                                            self.suppression)))

    def to_dict(self) -> dict[str, Any]:
        """Verdicts keyed by component (x, y, z; phi, theta, psi; legs 1-6; Fx..Mz), and ``all``.

        ``suppression`` is empty when it was not judged (no runs without admittance to compare)."""
        return {"position": keyed(POSE_AXES[:3], self.position), "orientation": keyed(POSE_AXES[3:], self.orientation),
                "leg_length": [bool(v) for v in self.leg_length],
                "suppression": keyed(WRENCH_AXES, self.suppression), "all": self.all}


def acceptance(spec: Any, pose_error: np.ndarray, leg_error: np.ndarray,
               suppression_rate: np.ndarray) -> Acceptance:
    """Verdicts of the cells against an acceptance spec (``position``, ``orientation``,
    ``leg_length`` in m/rad, ``suppression`` as a fraction)."""
    return Acceptance(np.abs(pose_error[:3]) <= spec.position, np.abs(pose_error[3:]) <= spec.orientation,
                      np.abs(leg_error) <= spec.leg_length, np.asarray(suppression_rate) >= spec.suppression)
