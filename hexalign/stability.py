"""The stability map: the multibody certificate over servo-screw stiffness and load.

For each stiffness and each load of the design, the nominal multibody certificate at home and at
``along`` poses of every target motion (:func:`hexalign.certify`'s multibody route, one load at a
time). It tells a cell builder how stiff the drives must be for the design's loop to be
certified, and where it is not, which mode fails.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import control as ct

from .certification import loads_used, MultibodyCell
from .design.spec import Design
from .position import discrete_controller
from .design.cell import Cell, cell_of
from .synthesis.certificate import blend_from_home
from .synthesis.multibody_certificate import certify_multibody
from .verify.files import JsonResult

__all__ = ["MapPoint", "StabilityMap", "stability_map", "DEFAULT_STIFFNESSES"]

# servo-screw stiffnesses of the map, N/m (1e5 to 1e7 N/mm)
DEFAULT_STIFFNESSES = (1e8, 2e8, 6e8, 2e9, 4e9, 1e10)


@dataclass(frozen=True)
class MapPoint:
    """The verdict at one stiffness (N/m) and load: certified at every pose checked, the largest
    spectral radius met and, when refused, the first reason."""

    stiffness: float
    load: str
    mass: float
    certified: bool
    spectral_radius: float
    reason: str

    def to_dict(self) -> dict[str, Any]:
        return {"servo_stiffness_N_per_mm": self.stiffness / 1e3, "load": self.load, "mass_kg": self.mass,
                "certified": self.certified, "spectral_radius": self.spectral_radius, "reason": self.reason}


@dataclass(frozen=True)
class StabilityMap(JsonResult):
    """The map's points (stiffness-major) and how many poses each checked."""

    SCHEMA = "hexalign.stability_map/1"
    points: tuple[MapPoint, ...]
    poses_per_point: int

    def _payload(self) -> dict[str, Any]:
        return {"poses_per_point": self.poses_per_point, "points": [p.to_dict() for p in self.points]}


def stability_map(design: Design, stiffnesses: tuple[float, ...] = DEFAULT_STIFFNESSES,
                  controller: ct.StateSpace | None = None, along: int = 2, cell: Cell | None = None) -> StabilityMap:
    """The nominal multibody certificate of ``design`` at each servo-screw stiffness (N/m) and load.

    Poses: home and ``along`` samples (>= 1, home included) of each target motion. ``controller`` and
    ``cell``: the design's, as the calling command made them (synthesised and built when omitted).
    """
    controller = discrete_controller(design) if controller is None else controller
    cell = cell_of(design, cell)
    points: list[MapPoint] = []
    poses = 0
    for stiffness in stiffnesses:
        varied = dataclasses.replace(design, actuator=dataclasses.replace(design.actuator,
                                                                          servo_stiffness=float(stiffness)))
        mb = MultibodyCell(varied, controller, cell=dataclasses.replace(cell, actuator=varied.actuator))
        wp = mb.cell.workpiece
        path = [wp.home_pose] + [pose for t in design.targets.values()
                                 for pose in blend_from_home(wp, t.pose, along)[1:]]
        poses = len(path)
        for load, mass in loads_used(varied).items():
            radius, reason = 0.0, ""
            for k, pose in enumerate(path):
                parts, describe = mb.parts(load, pose, f"map pose {k}")
                cert = certify_multibody(parts, 0.0, describe=describe, steps=0)
                radius = max(radius, max(cert.vertex_spectral_radii))
                if not cert.certified and not reason:
                    reason = f"pose {k}: {cert.reason}"
            points.append(MapPoint(float(stiffness), load, mass, not reason, radius, reason))
    return StabilityMap(tuple(points), poses)
