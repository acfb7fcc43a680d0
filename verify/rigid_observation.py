"""What the rigid-drive plant observes each period, as one compiled call for all runs.

From the cylinders' extensions and rates and the previous poses: the legs' quasi-static forces
(gravity through J^-T, for the U-joint clearance), the leg lengths with the clearance, both
platforms' poses by Newton's method warm-started from the previous poses (a fixed number of
iterations, then the residual and the assembly mode checked), the workpiece pose, and the bushing
wrench from the relative pose and twist of the secondary and the workpiece's attachment frame.

:meth:`verify.plants.RigidDrivePlant.observe_reference` is the same computation in numpy (batched FK
to convergence, :func:`verify.plants.relative_pose`, ...), the readable reference this one is tested
against (tests/verify/test_rigid_observation.py). A period whose compiled FK does not meet the
tolerance falls back to it, so a failure is reported with the FK's own reason.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from ..models.batched import BatchedFunction
from ..models.dynamics import STANDARD_GRAVITY
from ..models.fingerprint import fingerprint
from ..models.geometry import StewartGeometry, WorkpieceGeometry
from ..models.symbolic_kinematics import FK_TOLERANCE, rotation, rotation_vector, twist_jacobian, warm_newton

__all__ = ["RigidObservation", "observation_function", "FK_TOLERANCE"]

_CACHE: dict[str, BatchedFunction] = {}


class RigidObservation:
    """The compiled observation of the rigid-drive plant (see the module docstring).

    Call with, per run (R rows): the previous poses (R, 12) = (p1, p2), the extensions and rates
    (R, 12), the two platforms' carried masses (R, 2), kg. Returns poses (R, 12), the FK residual
    (R, 2), m, whether each platform stayed in its assembly mode (R, 2; 1.0 or 0.0), the workpiece
    pose (R, 6), the bushing wrench F_mea (R, 6) and the quasi-static leg forces (R, 12), N.
    ``geometry`` is the primary's, ``secondary_geometry`` the secondary's (default: the primary's).
    """

    def __init__(self, geometry: StewartGeometry, workpiece: WorkpieceGeometry, clearance: float,
                 bushing_stiffness: np.ndarray, bushing_damping: np.ndarray, backend: str | None = None,
                 secondary_geometry: StewartGeometry | None = None) -> None:
        k_b, d_b = np.asarray(bushing_stiffness, dtype=float), np.asarray(bushing_damping, dtype=float)
        second = geometry if secondary_geometry is None else secondary_geometry
        key = fingerprint(geometry, second, workpiece, float(clearance), k_b, d_b, backend)   # every argument
        if key not in _CACHE:
            _CACHE[key] = BatchedFunction.build([observation_function(geometry, workpiece, float(clearance), k_b, d_b,
                                                                      second)], backend)[0]
        self._fn = _CACHE[key]

    def __call__(self, guess: np.ndarray, ext: np.ndarray, rate: np.ndarray,
                 mass: np.ndarray) -> tuple[np.ndarray, ...]:
        return self._fn(guess, ext, rate, mass)


def observation_function(geometry: StewartGeometry, workpiece: WorkpieceGeometry, clearance: float,
                         k_b: np.ndarray, d_b: np.ndarray,
                         secondary_geometry: StewartGeometry | None = None) -> ca.Function:
    """The observation of one run as a CasADi (SX) function: (previous poses (12), extensions (12),
    rates (12), carried masses (2)) -> (poses (12), FK residuals (2), same assembly mode (2),
    workpiece pose (6), F_mea (6), quasi-static leg forces (12)); see :class:`RigidObservation`.
    ``geometry``: the primary's; ``secondary_geometry``: the secondary's (default: the primary's)."""
    geometries = (geometry, geometry if secondary_geometry is None else secondary_geometry)
    guess, ext, rate, mass = ca.SX.sym("guess", 12), ca.SX.sym("ext", 12), ca.SX.sym("rate", 12), ca.SX.sym("m", 2)
    home = ca.DM(np.concatenate([g.home_lengths for g in geometries]))
    poses, residual, same_mode, force = [], [], [], []
    weight = [ca.vertcat(0, 0, mass[i] * STANDARD_GRAVITY, 0, 0, 0) for i in range(2)]
    for i, g in enumerate(geometries):
        force.append(ca.solve(twist_jacobian(g, guess[6 * i:6 * i + 6]).T, weight[i]))
    force = ca.vertcat(*force)
    leg_lengths = home + ext + 2.0 * clearance * ca.tanh(force / 10.0)    # verify.disturbance.clearance_offset
    for i, g in enumerate(geometries):
        q, res, mode = warm_newton(g, guess[6 * i:6 * i + 6], leg_lengths[6 * i:6 * i + 6])
        poses.append(q)
        residual.append(res)
        same_mode.append(mode)
    p1, p2 = poses
    rot1, rot2 = rotation(p1[3:]), rotation(p2[3:])
    base1, base2 = ca.DM(workpiece.primary_base), ca.DM(workpiece.secondary_base)
    centre = base1 + p1[:3] - ca.mtimes(rot1, ca.DM(workpiece.primary_attachment))   # {W}
    attachment = centre + ca.mtimes(rot1, ca.DM(workpiece.secondary_attachment)) - base2   # in {B2}
    delta = ca.vertcat(ca.mtimes(rot1.T, p2[:3] - attachment), rotation_vector(ca.mtimes(rot1.T, rot2)))
    tw1 = ca.solve(twist_jacobian(geometries[0], p1), rate[:6])
    tw2 = ca.solve(twist_jacobian(geometries[1], p2), rate[6:])
    arm = attachment + base2 - (p1[:3] + base1)
    v_att = tw1[:3] + ca.cross(tw1[3:], arm)
    dv = tw2[:3] - v_att - ca.cross(tw1[3:], p2[:3] - attachment)
    twist = ca.vertcat(ca.mtimes(rot1.T, dv), ca.mtimes(rot1.T, tw2[3:] - tw1[3:]))
    wrench = -ca.DM(k_b) * delta - ca.DM(d_b) * twist
    return ca.Function("hx_rigid_observe", [guess, ext, rate, mass],
                       [ca.vertcat(p1, p2), ca.vertcat(*residual), ca.vertcat(*same_mode),
                        ca.vertcat(centre, p1[3:]), wrench, force], {"cse": True})
