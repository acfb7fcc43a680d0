"""The plant as a controller on the machine sees it: only what is measured.

:class:`MeasuredPlantBlock` stands where a plant block stands in the period map
(:func:`verify.period.loop_map`) when the map is the controller alone (the exported controller,
:mod:`hexalign.export`): its outputs are the readings the controller is handed each sample, the twelve
leg lengths and the bushing wrench, and the secondary's pose it works out from its own legs (forward
kinematics warm-started at the last sample's pose, as the rigid-drive plant's observation does). The
simulated plants show the loop the secondary's pose directly; this block computes it from the legs,
which agrees with the pose to the forward kinematics' tolerance
(:data:`models.symbolic_kinematics.FK_TOLERANCE`, 1e-12 m in the legs).
"""

from __future__ import annotations

from typing import Any

import casadi as ca

from ...models.geometry import StewartGeometry
from ...models.symbolic_kinematics import warm_newton
from .base import Block

__all__ = ["MeasuredPlantBlock"]


class MeasuredPlantBlock(Block):
    """The controller's readings as the plant block of the period map (module docstring).

    Inputs: the servo commands ``u`` (12, m; what the controllers send: the block does not use it),
    the measured leg ``lengths`` (12, m: primary 1-6, secondary 1-6) and the bushing ``wrench`` (6, N and
    N m). Outputs: the drives' ``actual`` extensions (lengths - home lengths, 12, m), ``f_mea`` (the
    wrench, 6), the secondary's pose ``p2`` (6, m and rad) and ``residual`` (1: the forward kinematics'
    largest leg-length residual, m). State: ``guess`` (6), the last sample's secondary pose.
    """

    name = "plant"
    states = (("guess", 6),)
    inputs = (("u", 12), ("lengths", 12), ("wrench", 6))
    outputs = (("actual", 12), ("f_mea", 6), ("p2", 6), ("residual", 1))
    feedthrough = frozenset({"lengths", "wrench"})

    def __init__(self, primary: StewartGeometry, secondary: StewartGeometry) -> None:
        self.primary, self.secondary = primary, secondary

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        home = ca.DM(list(self.primary.home_lengths) + list(self.secondary.home_lengths))
        p2, residual, _ = warm_newton(self.secondary, x["guess"], u["lengths"][6:])
        return {"actual": u["lengths"] - home, "f_mea": u["wrench"], "p2": p2, "residual": residual}

    def update(self, x: dict[str, Any], u: dict[str, Any], y: dict[str, Any]) -> dict[str, Any]:
        return {"guess": y["p2"]}
