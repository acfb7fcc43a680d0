"""The result of :func:`hexalign.reproduce` (its own module: the pipeline makes it, the report reads it)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .certification import CertificationResult
from .modes import ModeStudy
from .stability import StabilityMap
from .studies import CylinderIdentification, DelayStudy, FigureRunsSummary, KinematicStudy, ObserverStudy, PidStudy
from .position import SynthesisResult
from .tuning import TuneResult
from .verify.campaign import CampaignSummary
from .verify.files import JsonResult

__all__ = ["ReproduceResult"]


@dataclass(frozen=True)
class ReproduceResult(JsonResult):
    """Everything :func:`reproduce` computed, and the files it wrote.

    ``kinematics``, ``identification``, ``observer``, ``delay``, ``figure_runs`` and ``structured`` are
    the typed parts of :mod:`hexalign.studies`; the rest are the typed results of the public API. Each
    gives its part of ``results.json`` by ``to_dict()``.
    """

    SCHEMA = "hexalign.reproduce/1"
    design: dict[str, str]
    versions: dict[str, str]
    kinematics: KinematicStudy
    identification: CylinderIdentification
    position: SynthesisResult
    certification: CertificationResult
    campaign: CampaignSummary
    observer: ObserverStudy
    tuning: TuneResult
    delay: DelayStudy
    figure_runs: FigureRunsSummary
    wall: float
    out_dir: Path | None = None
    files: tuple[Path, ...] = ()
    rigid_certification: CertificationResult | None = None
    stability_map: StabilityMap | None = None
    structured: PidStudy | None = None
    multibody_campaign: CampaignSummary | None = None
    modes: ModeStudy | None = None

    @property
    def accepted(self) -> bool:
        """Certified, and every cell of the campaign (of both campaigns when the multibody one ran)
        within Table 1 in the worst seed."""
        both = self.multibody_campaign is None or self.multibody_campaign.accepted
        return self.certification.certified and self.campaign.accepted and both

    def _payload(self) -> dict[str, Any]:
        return {"design": self.design, "versions": self.versions, "kinematics": self.kinematics.to_dict(),
                "actuator_identification": self.identification.to_dict(),
                "position_controller": self.position.to_dict(),
                "certificates": self.certification.to_dict(),
                "certificates_rigid_drive": self.rigid_certification.to_dict() if self.rigid_certification else None,
                "stability_map": self.stability_map.to_dict() if self.stability_map else None,
                "campaign": self.campaign.to_dict(),
                "campaign_multibody": self.multibody_campaign.to_dict() if self.multibody_campaign else None,
                "extensions": {"observer": self.observer.to_dict(), "tuning": self.tuning.to_dict(),
                               "delay": self.delay.to_dict(),
                               "structured_pid": self.structured.to_dict() if self.structured is not None else None,
                               "admittance_modes": self.modes.to_dict() if self.modes is not None else None},
                "figure_runs": self.figure_runs.to_dict(), "wall_s": self.wall}
