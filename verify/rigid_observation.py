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
from ..models.dynamics import Masses
from ..models.geometry import StewartGeometry, WorkpieceGeometry
from ..models.pose_dynamics import PlatformInverseDynamics
from ..models.symbolic_kinematics import (FK_TOLERANCE, euler_rate, lengths, rotation, rotation_vector, twist_jacobian,
                                          warm_newton)

__all__ = ["RigidObservation", "observation_function", "leg_forces_function", "FK_TOLERANCE"]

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
                         secondary_geometry: StewartGeometry | None = None, parametric: bool = False) -> ca.Function:
    """The observation of one run as a CasADi (SX) function: (previous poses (12), extensions (12),
    rates (12), carried masses (2)) -> (poses (12), FK residuals (2), same assembly mode (2),
    workpiece pose (6), F_mea (6), quasi-static leg forces (12)); see :class:`RigidObservation`.
    ``geometry``: the primary's; ``secondary_geometry``: the secondary's (default: the primary's). With
    ``parametric`` the clearance (1, m) and the bushing's stiffness and damping (6 each) are three more
    inputs of the function (after the masses; ``clearance``, ``k_b``, ``d_b`` unused), not constants."""
    geometries = (geometry, geometry if secondary_geometry is None else secondary_geometry)
    guess, ext, rate, mass = ca.SX.sym("guess", 12), ca.SX.sym("ext", 12), ca.SX.sym("rate", 12), ca.SX.sym("m", 2)
    extra = [ca.SX.sym("clearance"), ca.SX.sym("k_b", 6), ca.SX.sym("d_b", 6)] if parametric else []
    if parametric:
        clearance, k_b, d_b = extra
    else:
        k_b, d_b = ca.DM(k_b), ca.DM(d_b)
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
    wrench = -k_b * delta - d_b * twist
    return ca.Function("hx_rigid_observe", [guess, ext, rate, mass, *extra],
                       [ca.vertcat(p1, p2), ca.vertcat(*residual), ca.vertcat(*same_mode),
                        ca.vertcat(centre, p1[3:]), wrench, force], {"cse": True})


def _along(matrix: ca.Function, q: ca.SX, rate: ca.SX) -> ca.SX:
    """``(d/dt matrix(q)) rate`` for q moving at ``rate``: sum_k d matrix / d q_k rate_k, times ``rate``."""
    x, v = ca.SX.sym("x", q.shape[0]), ca.SX.sym("v", q.shape[0])
    term = ca.Function("along", [x, v], [ca.mtimes(ca.jacobian(ca.mtimes(matrix(x), v), x), v)])
    return term(q, rate)


def leg_forces_function(geometry: StewartGeometry, workpiece: WorkpieceGeometry, masses: Masses, period: float,
                        secondary_geometry: StewartGeometry | None = None) -> ca.Function:
    """The rigid-drive plant's axial leg forces of one run as a CasADi (SX) function, what its legs' force
    sensors read (the symbolic form of :meth:`verify.plants.RigidDrivePlant.axial_forces`, its reference):
    (poses (12: p1, p2), leg rates (12), m/s, the leg rates a period before (12), F_mea (6: the bushing's
    wrench on the secondary, bushing axes), the workpiece's mass (1), kg) -> forces (12), N.

    Each platform with its legs is moved as the cylinders move it, the accelerations the period means
    ``(v_k - v_(k-1)) / T`` (a sensor channel that averages over the period); the secondary is loaded by
    F_mea, the primary by the welded workpiece (its weight and inertia) and the bushing's reaction.
    """
    geometries = (geometry, geometry if secondary_geometry is None else secondary_geometry)
    q1, q2 = ca.SX.sym("q1", 6), ca.SX.sym("q2", 6)
    rate, before, f_mea, load = ca.SX.sym("rate", 12), ca.SX.sym("before", 12), ca.SX.sym("f", 6), ca.SX.sym("m")
    leg_acc = (rate - before) / period
    q_rate, q_acc = [], []
    for i, (g, q) in enumerate(zip(geometries, (q1, q2))):
        x = ca.SX.sym("x", 6)
        dl_dq = ca.Function("dl_dq", [x], [ca.jacobian(lengths(g, x), x)])
        jp = dl_dq(q)
        qd = ca.solve(jp, rate[6 * i:6 * i + 6])
        q_rate.append(qd)
        q_acc.append(ca.solve(jp, leg_acc[6 * i:6 * i + 6] - _along(dl_dq, q, qd)))
    rot = rotation(q1[3:])                    # the workpiece's axes (and the attachment frames') are the primary's
    centre = ca.DM(workpiece.primary_base) + q1[:3] - ca.mtimes(rot, ca.DM(workpiece.primary_attachment))
    on_secondary = ca.vertcat(ca.mtimes(rot, f_mea[:3]), ca.mtimes(rot, f_mea[3:]))    # world axes
    a = ca.SX.sym("a", 3)
    e_fn = ca.Function("euler_rate", [a], [euler_rate(a)])
    omega = ca.mtimes(euler_rate(q1[3:]), q_rate[0][3:])
    alpha = ca.mtimes(euler_rate(q1[3:]), q_acc[0][3:]) + _along(e_fn, q1[3:], q_rate[0][3:])
    o1 = ca.DM(workpiece.primary_base) + q1[:3]
    o2 = ca.DM(workpiece.secondary_base) + q2[:3]
    arm = centre - o1
    acc_c = q_acc[0][:3] + ca.cross(alpha, arm) + ca.cross(omega, ca.cross(omega, arm))
    sx, sy, sz = (float(v) for v in workpiece.size)
    inertia = ca.mtimes(ca.mtimes(rot, ca.diag(load / 12 * ca.DM([sy**2 + sz**2, sx**2 + sz**2, sx**2 + sy**2]))),
                        rot.T)
    # the bushing's reaction on the workpiece about its centre, and what the primary must apply to it
    reaction = ca.vertcat(-on_secondary[:3], -on_secondary[3:] + ca.cross(o2 - centre, -on_secondary[:3]))
    by_primary = ca.vertcat(load * (acc_c - ca.DM([0.0, 0.0, -STANDARD_GRAVITY])) - reaction[:3],
                            ca.mtimes(inertia, alpha) + ca.cross(omega, ca.mtimes(inertia, omega)) - reaction[3:])
    on_primary = -ca.vertcat(by_primary[:3], by_primary[3:] + ca.cross(centre - o1, by_primary[:3]))
    forces = [PlatformInverseDynamics(g, masses)._id.fn(q, qd, qdd, w)
              for g, q, qd, qdd, w in zip(geometries, (q1, q2), q_rate, q_acc, (on_primary, on_secondary))]
    return ca.Function("hx_rigid_leg_forces", [ca.vertcat(q1, q2), rate, before, f_mea, load], [ca.vertcat(*forces)],
                       {"cse": True})
