"""The campaign plan of a design: its conditions, timing, disturbances, force source and specs as
:class:`verify.campaign.CampaignPlan` (what the campaigns, the Monte-Carlo runs and the tuning
validation run)."""

from __future__ import annotations

import numpy as np

from .design.spec import Design
from .verify.campaign import CampaignPlan, ConditionSpec

__all__ = ["build_plan"]


def build_plan(design: Design) -> CampaignPlan:
    """The campaign plan of ``design``: its conditions, timing, disturbances, force source and specs."""
    sim, dist, ad = design.simulation, design.disturbances, design.admittance
    conditions = tuple(ConditionSpec(c.id, c.load, c.mass, c.target.name, np.asarray(c.target.pose))
                       for c in design.conditions)
    return CampaignPlan(conditions, np.concatenate([design.workpiece.home_centre, np.zeros(3)]),
                        sim.control_period, sim.duration, sim.motion_time, dist.asynchrony, dist.drift, dist.step,
                        design.acceptance, ad.force_source, ad.leg_force_noise_fraction, ad.leg_force_noise_seed,
                        sim.seeds, sim.fidelity)
