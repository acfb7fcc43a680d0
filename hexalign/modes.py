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
from typing import Any, Callable

import numpy as np

from .certification import certify, delay_margin
from .design.spec import Design
from .simulation import campaign as run_campaign
from .verify.campaign import CampaignSummary

__all__ = ["MODE_TWINS", "mode_twin", "mode_study", "comparison_verdict"]

MODE_TWINS = {"primary-secondary": ("primary-secondary", "none"), "shared": ("shared", "wrench-prediction")}
"""Twin name -> ([admittance] mode, delay_compensation)."""


def mode_twin(design: Design, mode: str, compensation: str) -> Design:
    """``design`` with its admittance mode and delay compensation replaced."""
    return dataclasses.replace(design, admittance=dataclasses.replace(design.admittance, mode=mode,
                                                                      delay_compensation=compensation))


def _campaign_entry(summary: CampaignSummary) -> dict[str, Any]:
    """Worst-seed suppression (conditions, 6) in %, the worst final pose error (mm, deg) and the verdicts."""
    worst = summary.suppression_cells(worst=True) * 100
    pose = np.array([c.final_error_worst for c in summary.conditions])
    return {"conditions": [c.id for c in summary.conditions],
            "suppression_worst_percent": worst.tolist(),
            "suppression_worst_min_percent": float(worst.min()),
            "final_position_error_worst_mm": float(np.abs(pose[:, :3]).max() * 1e3),
            "final_orientation_error_worst_deg": float(np.rad2deg(np.abs(pose[:, 3:]).max())),
            "conditions_accepted": sum(c.accepted for c in summary.conditions),
            "accepted": summary.accepted, "runs": summary.runs, "wall_s": summary.wall}


def comparison_verdict(ps_margin: int, ps_limit: int, shared_margin: int, shared_limit: int,
                       ps_suppression: Any, shared_suppression: Any, certified: bool) -> dict[str, Any]:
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
    dict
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
    return {"margin_ratio": shared_margin / ps_margin if ps_margin > 0 else None,
            "shared_search_limit": shared_limit, "shared_at_limit": shared_margin >= shared_limit,
            "primary_secondary_at_limit": ps_margin >= ps_limit,
            "suppression_min_shared_percent": float(sh_sup.min()),
            "suppression_min_primary_secondary_percent": float(ps_sup.min()),
            "cells_below_primary_secondary": int(np.sum(sh_sup < ps_sup)), "met": met}


def mode_study(design: Design, controller: Any, seeds: int | None = None, workers: int = 2,
               base: tuple[CampaignSummary, Any] | None = None, along: int = 3, delay_limit: int = 40,
               say: Callable[[str], None] = lambda _m: None) -> dict[str, Any]:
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

    Returns
    -------
    dict
        ``available`` False with a ``reason`` when the design has no ``[admittance.shared]``; else one
        entry per twin (campaign metrics, certificate, delay margin), the shared mode's margin without
        the prediction (``shared_without_prediction``), the primary-secondary one with it
        (``primary_secondary_with_prediction``), and the ``acceptance`` verdict of the comparison
        (:func:`comparison_verdict`, with ``shared_within_table1``).
    """
    if design.admittance.primary is None:
        return {"available": False,
                "reason": f"{design.source} has no [admittance.shared] table (the primary's gains), so there is no "
                          "shared twin to compare"}
    start = time.perf_counter()
    out: dict[str, Any] = {"available": True, "seeds": seeds or design.simulation.seeds,
                           "fidelity": design.simulation.fidelity,
                           "prediction_horizon_samples": design.admittance.prediction_horizon}
    own = (design.admittance.mode, design.admittance.delay_compensation)
    for name, (mode, compensation) in MODE_TWINS.items():
        twin = mode_twin(design, mode, compensation)
        if base is not None and own == (mode, compensation):
            summary, cert = base
        else:
            say(f"  modes: nine-condition campaign, {name}")
            summary = run_campaign(twin, seeds=seeds, workers=workers, controller=controller)
            say(f"  modes: multibody certificates, {name}")
            cert = certify(twin, controller, along=along, max_drift=False)
        out[name] = {"mode": mode, "delay_compensation": compensation, **_campaign_entry(summary),
                     "certified": cert.certified, "certificate_reason": cert.reason,
                     "decay_rate": cert.decay_rate}
    say("  modes: delay margins on the multibody linearisation")
    ps = delay_margin(mode_twin(design, *MODE_TWINS["primary-secondary"]), controller, delay_limit, workers)
    limit = max(2 * ps["certified_samples"], 1)
    out["primary-secondary"]["delay_margin"] = ps
    out["shared"]["delay_margin"] = delay_margin(mode_twin(design, *MODE_TWINS["shared"]), controller, limit, workers)
    out["shared_without_prediction"] = {"delay_margin": delay_margin(mode_twin(design, "shared", "none"),
                                                                     controller, delay_limit, workers)}
    say("  modes: the prediction alone, on the primary-secondary mode")
    out["primary_secondary_with_prediction"] = {"delay_margin": delay_margin(
        mode_twin(design, "primary-secondary", "wrench-prediction"), controller, limit, workers)}
    sh, pm = out["shared"], out["primary-secondary"]
    out["acceptance"] = comparison_verdict(
        pm["delay_margin"]["certified_samples"], delay_limit, sh["delay_margin"]["certified_samples"], limit,
        pm["suppression_worst_percent"], sh["suppression_worst_percent"], pm["certified"] and sh["certified"])
    out["acceptance"]["shared_within_table1"] = sh["accepted"]
    out["wall_s"] = time.perf_counter() - start
    return out
