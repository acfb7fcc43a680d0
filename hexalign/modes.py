"""The two admittance modes side by side (the report's comparison, docs/readings.md §29).

A design that declares ``[admittance.shared]`` (the primary's gains) is compared with its twin:

- **primary-secondary**: the paper's mode, the secondary alone complies, no delay compensation;
- **shared**: both platforms comply (the primary, stiffer, on the bushing's axes), and the
  admittances read the wrench predicted over the channel's delay.

Each twin runs the nine conditions over the seeds on the design's fidelity and is certified on the
multibody linearisation (every load, nominal and robust at home, nominal along the motions); its
delay margin is the multibody one (:func:`hexalign.certification.delay_margin`). The shared mode's
margin is also found without the prediction, and the primary-secondary one with it: together they say
how much of the margin the sharing itself gives and how much the prediction. The shared searches stop
at twice the primary-secondary margin: the acceptance asks for that much.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from .certification import DelayMargin, certify, delay_margin
from .design.cell import Cell, build_cell, cell_of
from .design.spec import Design
from .simulation import campaign as run_campaign
from .verify.campaign import CampaignSummary

__all__ = ["MODE_TWINS", "mode_twin", "mode_study", "comparison_verdict", "ModeStudy", "TwinStudy", "ModeComparison"]

MODE_TWINS = {"primary-secondary": ("primary-secondary", "none"), "shared": ("shared", "wrench-prediction")}
"""Twin name -> ([admittance] mode, delay_compensation)."""


def mode_twin(design: Design, mode: str, compensation: str) -> Design:
    """``design`` with its admittance mode and delay compensation replaced."""
    return dataclasses.replace(design, admittance=dataclasses.replace(design.admittance, mode=mode,
                                                                      delay_compensation=compensation))


@dataclass(frozen=True)
class TwinStudy:
    """One twin of the comparison: its campaign's worst seeds, its certificate and its delay margin.

    Attributes
    ----------
    mode, delay_compensation : str
        The twin's ``[admittance]`` mode and delay compensation.
    conditions : list of int
    suppression_worst_percent : list of list of float
        Worst-seed suppression (conditions, 6: Fx Fy Fz Mx My Mz), %.
    suppression_worst_min_percent : float
    final_position_error_worst_mm, final_orientation_error_worst_deg : float
    conditions_accepted : int
        Conditions within Table 1 in their worst seed.
    accepted : bool
    runs : int
    wall_s : float
        s of its campaign.
    certified : bool
        Its multibody certificate holds.
    certificate_reason : str
    decay_rate : float
    delay_margin : DelayMargin or None
        None until the margins are searched.
    """

    mode: str
    delay_compensation: str
    conditions: list[int]
    suppression_worst_percent: list[list[float]]
    suppression_worst_min_percent: float
    final_position_error_worst_mm: float
    final_orientation_error_worst_deg: float
    conditions_accepted: int
    accepted: bool
    runs: int
    wall_s: float
    certified: bool
    certificate_reason: str
    decay_rate: float
    delay_margin: DelayMargin | None = None

    def to_dict(self) -> dict[str, Any]:
        out = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        out["delay_margin"] = None if self.delay_margin is None else self.delay_margin.to_dict()
        return out


@dataclass(frozen=True)
class ModeComparison:
    """The acceptance of the comparison (:func:`comparison_verdict`).

    Attributes
    ----------
    margin_ratio : float or None
        Shared over primary-secondary certified delay margin (None without a positive primary-secondary one).
    shared_search_limit : int
    shared_at_limit, primary_secondary_at_limit : bool
        The search ended at its limit (the margin is a lower bound).
    suppression_min_shared_percent, suppression_min_primary_secondary_percent : float
    cells_below_primary_secondary : int
    met : bool or None
        None when it cannot be judged.
    shared_within_table1 : bool or None
        The shared twin's worst seeds within Table 1 in every condition (None: not asked).
    """

    margin_ratio: float | None
    shared_search_limit: int
    shared_at_limit: bool
    primary_secondary_at_limit: bool
    suppression_min_shared_percent: float
    suppression_min_primary_secondary_percent: float
    cells_below_primary_secondary: int
    met: bool | None
    shared_within_table1: bool | None = None

    def to_dict(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        if self.shared_within_table1 is None:
            del out["shared_within_table1"]
        return out


@dataclass(frozen=True)
class ModeStudy:
    """The two admittance modes of a design side by side (:func:`mode_study`).

    Attributes
    ----------
    available : bool
        False when the design has no ``[admittance.shared]`` (``reason`` says so; nothing else is set).
    reason : str
    seeds : int
    fidelity : str
    prediction_horizon_samples : int or None
    primary_secondary, shared : TwinStudy
    shared_without_prediction, primary_secondary_with_prediction : DelayMargin
        The shared mode's margin without the prediction, the primary-secondary one with it.
    acceptance : ModeComparison
    wall_s : float
    """

    available: bool
    reason: str = ""
    seeds: int = 0
    fidelity: str = ""
    prediction_horizon_samples: int | None = None
    primary_secondary: TwinStudy | None = None
    shared: TwinStudy | None = None
    shared_without_prediction: DelayMargin | None = None
    primary_secondary_with_prediction: DelayMargin | None = None
    acceptance: ModeComparison | None = None
    wall_s: float = 0.0

    def twin(self, name: str) -> TwinStudy:
        """The twin named as in :data:`MODE_TWINS` (``primary-secondary`` or ``shared``)."""
        return {"primary-secondary": self.primary_secondary, "shared": self.shared}[name]

    def to_dict(self) -> dict[str, Any]:
        """The JSON of the comparison (``reproduce``'s ``admittance_modes``)."""
        if not self.available:
            return {"available": False, "reason": self.reason}
        return {"available": True, "seeds": self.seeds, "fidelity": self.fidelity,
                "prediction_horizon_samples": self.prediction_horizon_samples,
                "primary-secondary": self.primary_secondary.to_dict(), "shared": self.shared.to_dict(),
                "shared_without_prediction": {"delay_margin": self.shared_without_prediction.to_dict()},
                "primary_secondary_with_prediction": {"delay_margin": self.primary_secondary_with_prediction.to_dict()},
                "acceptance": self.acceptance.to_dict(), "wall_s": self.wall_s}


def _twin_study(mode: str, compensation: str, summary: CampaignSummary, cert: Any) -> TwinStudy:
    """Worst-seed suppression (conditions, 6) in %, the worst final pose error (mm, deg), the verdicts and
    the certificate of one twin."""
    worst = summary.suppression_cells(worst=True) * 100
    pose = np.array([c.final_error_worst for c in summary.conditions])
    return TwinStudy(mode, compensation, [c.id for c in summary.conditions], worst.tolist(), float(worst.min()),
                     float(np.abs(pose[:, :3]).max() * 1e3), float(np.rad2deg(np.abs(pose[:, 3:]).max())),
                     sum(c.accepted for c in summary.conditions), summary.accepted, summary.runs, summary.wall,
                     cert.certified, cert.reason, cert.decay_rate)


def comparison_verdict(ps_margin: int, ps_limit: int, shared_margin: int, shared_limit: int,
                       ps_suppression: Any, shared_suppression: Any, certified: bool) -> ModeComparison:
    """The acceptance of the comparison: the shared mode's certified delay margin at least twice the
    primary-secondary one, at equal or better worst-seed suppression, both twins certified.

    Parameters
    ----------
    ps_margin, shared_margin : int
        Certified delay margins, samples.
    ps_limit, shared_limit : int
        Where their searches stopped (a margin at its limit is a lower bound).
    ps_suppression, shared_suppression : array_like (conditions, 6)
        Worst-seed suppression, %.
    certified : bool
        Both twins' multibody certificates hold.

    Returns
    -------
    ModeComparison
        ``margin_ratio`` (None without a positive primary-secondary margin), ``shared_at_limit`` (the ratio
        is then a lower bound), ``primary_secondary_at_limit``, the lowest suppressions, the cells lower in
        shared, and ``met``: True or False, or None when it cannot be judged (the primary-secondary margin is
        0 or unmeasured because its search ended at its limit).
    """
    ps_sup, sh_sup = np.asarray(ps_suppression, dtype=float), np.asarray(shared_suppression, dtype=float)
    judged = 0 < ps_margin < ps_limit
    met = None
    if judged:
        met = bool(certified and shared_margin >= 2 * ps_margin and sh_sup.min() >= ps_sup.min())
    return ModeComparison(shared_margin / ps_margin if ps_margin > 0 else None, shared_limit,
                          shared_margin >= shared_limit, ps_margin >= ps_limit, float(sh_sup.min()),
                          float(ps_sup.min()), int(np.sum(sh_sup < ps_sup)), met)


def mode_study(design: Design, controller: Any, seeds: int | None = None, workers: int = 2,
               base: tuple[CampaignSummary, Any] | None = None, along: int = 3, delay_limit: int = 40,
               say: Callable[[str], None] = lambda _m: None, cell: Cell | None = None) -> ModeStudy:
    """Compare the two admittance modes of ``design`` (needs ``[admittance.shared]``).

    Parameters
    ----------
    design : Design
    controller : control.StateSpace
        The discrete per-leg position controller.
    seeds : int, optional
        Disturbance draws (default: the design's).
    workers : int
        Local processes (the campaigns, and the loads of a delay-margin search).
    base : (CampaignSummary, CertificationResult), optional
        The campaign and certificate of ``design`` itself, reused for the twin it already is.
    along : int
        Poses per target motion of the multibody certificates of the twins run here (a reused certificate
        keeps its own, ``reproduce``'s 5 and its drift search: only stricter).
    delay_limit : int
        Where the primary-secondary delay-margin search stops (samples); the shared ones stop at twice
        the primary-secondary margin.
    cell : Cell, optional
        The cell of ``design`` as the calling command built it (built when omitted); each other twin's
        cell is built once here and handed to its campaign, certificate and delay margin.

    Returns
    -------
    ModeStudy
        ``available`` False with a ``reason`` when the design has no ``[admittance.shared]``; else each
        twin (campaign metrics, certificate, delay margin), the shared mode's margin without the
        prediction, the primary-secondary one with it, and the ``acceptance`` verdict of the comparison
        (:func:`comparison_verdict`, with ``shared_within_table1``).
    """
    if design.admittance.primary is None:
        return ModeStudy(False, f"{design.source} has no [admittance.shared] table (the primary's gains), so there "
                                "is no shared twin to compare")
    start = time.perf_counter()
    own = (design.admittance.mode, design.admittance.delay_compensation)
    cells = {own: cell_of(design, cell)}

    def twin_of(mode: str, compensation: str) -> tuple[Design, Cell]:
        """The twin design and its cell, built once."""
        twin = mode_twin(design, mode, compensation)
        if (mode, compensation) not in cells:
            cells[mode, compensation] = build_cell(twin)
        return twin, cells[mode, compensation]

    def margin(mode: str, compensation: str, limit: int) -> DelayMargin:
        twin, twin_cell = twin_of(mode, compensation)
        return delay_margin(twin, controller, limit, workers, cell=twin_cell)

    twins: dict[str, TwinStudy] = {}
    for name, (mode, compensation) in MODE_TWINS.items():
        twin, twin_cell = twin_of(mode, compensation)
        if base is not None and own == (mode, compensation):
            summary, cert = base
        else:
            say(f"  modes: nine-condition campaign, {name}")
            summary = run_campaign(twin, seeds=seeds, workers=workers, controller=controller, cell=twin_cell)
            say(f"  modes: multibody certificates, {name}")
            cert = certify(twin, controller, along=along, max_drift=False, cell=twin_cell)
        twins[name] = _twin_study(mode, compensation, summary, cert)
    say("  modes: delay margins on the multibody linearisation")
    ps_margin = margin(*MODE_TWINS["primary-secondary"], delay_limit)
    limit = max(2 * ps_margin.certified_samples, 1)
    ps = dataclasses.replace(twins["primary-secondary"], delay_margin=ps_margin)
    sh = dataclasses.replace(twins["shared"], delay_margin=margin(*MODE_TWINS["shared"], limit))
    bare = margin("shared", "none", delay_limit)
    say("  modes: the prediction alone, on the primary-secondary mode")
    alone = margin("primary-secondary", "wrench-prediction", limit)
    acceptance = dataclasses.replace(comparison_verdict(
        ps_margin.certified_samples, delay_limit, sh.delay_margin.certified_samples, limit,
        ps.suppression_worst_percent, sh.suppression_worst_percent, ps.certified and sh.certified),
        shared_within_table1=sh.accepted)
    return ModeStudy(True, "", seeds or design.simulation.seeds, design.simulation.fidelity,
                     design.admittance.prediction_horizon, ps, sh, bare, alone, acceptance, time.perf_counter() - start)
