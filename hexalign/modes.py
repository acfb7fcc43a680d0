"""The two admittance modes side by side (the report's comparison, docs/readings.md §29).

A design that declares ``[admittance.shared]`` (the primary's gains) is compared with its twin:

- **primary-secondary**: the paper's mode, the secondary alone complies, no delay compensation;
- **shared**: both platforms comply (the primary, stiffer, on the bushing's axes), and the
  admittances read the wrench predicted over the channel's delay.

Each twin runs the nine conditions over the seeds on the design's fidelity and is certified on the
multibody linearisation (every load, nominal and robust at home, nominal along the motions); its
delay margin is the multibody one (:func:`hexalign.certification.delay_margin`). The shared mode's
margin is also found without the prediction, which says how much of it the sharing itself gives.
The shared search stops at twice the primary-secondary margin: the acceptance asks for that much.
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

__all__ = ["MODE_TWINS", "mode_twin", "mode_study"]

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
        Poses per target motion of the twins' multibody certificates.
    delay_limit : int
        Where the primary-secondary delay-margin search stops (samples); the shared ones stop at twice
        the primary-secondary margin.

    Returns
    -------
    dict
        ``available`` False with a ``reason`` when the design has no ``[admittance.shared]``; else one
        entry per twin (campaign metrics, certificate, delay margin), the shared mode's margin without
        the prediction, and the ``acceptance`` verdict of the comparison.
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
    sh, pm = out["shared"], out["primary-secondary"]
    ratio = (sh["delay_margin"]["certified_samples"] / pm["delay_margin"]["certified_samples"]
             if pm["delay_margin"]["certified_samples"] > 0 else float("inf"))
    below = int(np.sum(np.array(sh["suppression_worst_percent"]) < np.array(pm["suppression_worst_percent"])))
    out["acceptance"] = {
        "margin_ratio": ratio, "shared_search_limit": limit,
        "shared_at_limit": sh["delay_margin"]["certified_samples"] >= limit,   # the ratio is then a lower bound
        "suppression_min_shared_percent": sh["suppression_worst_min_percent"],
        "suppression_min_primary_secondary_percent": pm["suppression_worst_min_percent"],
        "cells_below_primary_secondary": below,
        # the primary-secondary search ending at its limit leaves its margin, and so the ratio, unmeasured
        "primary_secondary_at_limit": pm["delay_margin"]["certified_samples"] >= delay_limit,
        "met": None if pm["delay_margin"]["certified_samples"] >= delay_limit else bool(
            ratio >= 2 and sh["certified"] and pm["certified"]
            and sh["suppression_worst_min_percent"] >= pm["suppression_worst_min_percent"]),
    }
    out["wall_s"] = time.perf_counter() - start
    return out
