"""Stability certificates of a design's compensation loop (``hexalign.certify``).

The LMIs and their numpy re-checks live in :mod:`hexalign.synthesis.certificate`; this module
applies them to a design: at the secondary's home pose (nominal, robust to the design's drift,
passivity), along every target motion, the largest certified drift and, on request, the delay
margin. The verdict states which plant it covers.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import control as ct
import numpy as np

from .design.cell import build_cell
from .design.spec import Design
from .position import discrete_controller
from .synthesis.admittance import AdmittanceGains
from .synthesis.certificate import (Certificate, certify as certify_loop, certify_passivity, max_certified_delay,
                                    max_certified_drift, secondary_poses_along)
from .models.errors import HexalignError
from .verify.files import POSE_AXES, JsonResult, keyed

__all__ = ["CertificationResult", "PoseVerdict", "certify", "CertificationError", "COVERS"]

# what the certificates model, said in every verdict
COVERS = ("rigid-drive: the secondary's compensation loop linearised at each pose, legs rigid and drives "
          "irreversible (the H-infinity controller and ZOH cylinder per leg, the bushing, the admittance); "
          "the multibody plant's leg and servo-screw modes are not in it")


class CertificationError(HexalignError):
    """A certification request with an argument out of range."""


@dataclass(frozen=True)
class PoseVerdict:
    """The robust certificate at one pose along a target motion (pose in m and rad)."""

    target: str
    sample: int
    secondary_pose: np.ndarray
    certified: bool
    decay_rate: float | None
    reason: str

    def to_dict(self) -> dict[str, Any]:
        return {"target": self.target, "sample": self.sample,
                "secondary_position_mm": keyed(POSE_AXES[:3], self.secondary_pose[:3], 1e3),
                "secondary_orientation_deg": keyed(POSE_AXES[3:], np.rad2deg(self.secondary_pose[3:])),
                "certified": self.certified, "decay_rate": self.decay_rate, "reason": self.reason}


@dataclass(frozen=True)
class CertificationResult(JsonResult):
    """The certificates of a design's compensation loop.

    Attributes
    ----------
    certified : bool
        Nominal, robust, passivity and every pose along the motions certified.
    decay_rate : float or None
        Of the robust certificate at home (rho: ||x_k|| <= c rho^k).
    reason : str
        Why not, when not ("" when certified).
    drift : float
        The drift delta the robust certificates hold for.
    max_drift : float or None
        The largest drift certified at home (None when not searched).
    max_delay_samples : int or None
        Extra samples of wrench delay certified, nominal gains (None when not searched).
    nominal, robust, passivity : Certificate
    along_motion : tuple of PoseVerdict
    covers : str
        The plant the certificates model.
    """

    SCHEMA = "hexalign.certificate/1"
    certified: bool
    decay_rate: float | None
    reason: str
    drift: float
    max_drift: float | None
    max_delay_samples: int | None
    nominal: Certificate
    robust: Certificate
    passivity: Certificate
    along_motion: tuple[PoseVerdict, ...]
    covers: str = COVERS

    def _payload(self) -> dict[str, Any]:
        return {"certified": self.certified, "decay_rate": self.decay_rate, "reason": self.reason,
                "covers": self.covers, "drift": self.drift, "max_drift": self.max_drift,
                "max_delay_samples": self.max_delay_samples,
                "nominal": asdict(self.nominal), "robust": asdict(self.robust), "passivity": asdict(self.passivity),
                "along_motion": [a.to_dict() for a in self.along_motion]}


def certify(design: Design, controller: ct.StateSpace | None = None, drift: float | None = None,
            along: int = 5, max_drift: bool = True, delay: bool = False,
            gains: AdmittanceGains | None = None) -> CertificationResult:
    """Certificates of the secondary's compensation loop of ``design``.

    Parameters
    ----------
    design : Design
    controller : control.StateSpace, optional
        Discrete per-leg position controller (``dt`` = control period); synthesized from the design
        when omitted.
    drift : float, optional
        Drift delta of M, D, K for the robust certificates, in [0, 1); default the design's
        ``[disturbances.drift]`` fraction.
    along : int
        Poses per target motion (home to target) at which the robust certificate is repeated (>= 1).
    max_drift : bool
        Also search the largest certified drift at home.
    delay : bool
        Also find the delay margin: the most extra samples of wrench delay for which the nominal
        certificate holds at every delay up to it (tens of seconds).
    gains : AdmittanceGains, optional
        Admittance gains to certify instead of the design's (SI).

    Raises
    ------
    CertificationError
        On an argument out of range.
    """
    if drift is not None and not 0 <= drift < 1:
        raise CertificationError(f"certify: drift must be in [0, 1), got {drift}")
    if along < 1:
        raise CertificationError(f"certify: along must be >= 1, got {along}")
    controller = discrete_controller(design, controller)
    drift = design.disturbances.drift.fraction if drift is None else drift
    cell = build_cell(design, gains)
    gains = cell.gains
    parts = cell.loop_parts(controller)
    nominal = certify_loop(parts, 0.0)
    robust = certify_loop(parts, drift)
    passivity = certify_passivity(gains, drift)
    verdicts: list[PoseVerdict] = []
    failed_at = ""
    for name, target in design.targets.items():
        for k, pose in enumerate(secondary_poses_along(cell.workpiece, target.pose, along)):
            cert = certify_loop(cell.loop_parts(controller, pose), drift, grid=1)
            verdicts.append(PoseVerdict(name, k, np.asarray(pose), cert.certified, cert.decay_rate, cert.reason))
            if not cert.certified and not failed_at:
                failed_at = f"along the motion to '{name}', sample {k}: {cert.reason}"
    found_drift = max_certified_drift(parts) if max_drift else None
    found_delay = max_certified_delay(parts, 0.0)[0] if delay else None
    reasons = [f"{c.kind}: {c.reason}" for c in (nominal, robust, passivity) if not c.certified]
    reasons += [failed_at] if failed_at else []
    return CertificationResult(not reasons, robust.decay_rate, "; ".join(reasons), drift, found_drift, found_delay,
                               nominal, robust, passivity, tuple(verdicts))
