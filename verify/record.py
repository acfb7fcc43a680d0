"""The time series one simulated run leaves (the record every loop engine fills)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["RunRecord"]


@dataclass
class RunRecord:
    """Time series of one run (SI). Shapes (N, k)."""

    label: str
    time: np.ndarray
    workpiece_pose: np.ndarray
    workpiece_target: np.ndarray
    leg_error: np.ndarray            # commanded - actual extension, primary 0-5, secondary 6-11
    bushing_wrench: np.ndarray       # F_mea in the bushing frame (N, N m)
    internal_force: np.ndarray       # F_in = F_mea - F_sync (N, N m)
    compensation: np.ndarray         # q_c (m, rad)
    leg_force: np.ndarray            # quasi-static axial forces (N), 12 legs
    wall_time: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)
    internal_force_estimate: np.ndarray | None = None   # the observer's F_in (legs source only)
    resultant_estimate: np.ndarray | None = None        # the observer's resultant on the workpiece
    secondary_pose: np.ndarray | None = None            # the secondary's {P} in its {B} (m, rad)
