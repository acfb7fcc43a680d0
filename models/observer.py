"""Internal force of the workpiece from the 12 legs' own axial force sensors (paper Sect. 5).

Per control period, from the measured leg extensions, extension rates and axial forces:

1. each platform's pose by FK, its pose rate from the leg rates (``dl/dq``), its pose
   acceleration by a backward difference of the pose rates;
2. the wrench the carried load exerts on each platform at its origin: the actuator forces are
   affine in that wrench, ``tau = tau_0(q, q', q'') - J^-T w`` (virtual work; ``J`` of eq. 3),
   with ``tau_0`` the closed-chain inverse dynamics of platform and legs alone
   (:class:`models.pose_dynamics.PlatformInverseDynamics`, compiled; Pinocchio's
   :meth:`models.dynamics.StewartDynamics.inverse_dynamics` in :func:`load_wrench_from_forces`), so
   ``w = -J^T (tau - tau_0)``:
   the legs' and the platform's own gravity and inertia are removed;
3. both wrenches moved to the workpiece (action and reaction) at the grasp points, world axes,
   and split by :func:`models.coupling.split_wrenches` with the plant's own load distribution
   (the weld carries the synchronized load; see there why not Moore-Penrose): the internal part
   at the secondary grasp, in the bushing frame, is the estimate of F_mea (eq. 18).

The estimate needs no bushing sensor; the resultant (which should equal m (a - g) of the
workpiece) is returned as a consistency check of the sensors and of the load mass.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .coupling import split_wrenches
from .dynamics import Masses, StewartDynamics
from .errors import HexalignError
from .geometry import StewartGeometry, WorkpieceGeometry, euler_rate_matrix, rotation_zyx
from .kinematics import forward_kinematics, jacobian
from .batched import BatchedFunction
from .fingerprint import fingerprint
from .pose_dynamics import PlatformInverseDynamics
from .symbolic_kinematics import FK_TOLERANCE, lengths, rotation, twist_jacobian, warm_newton

__all__ = ["ObserverError", "LegForceObserver", "ObserverEstimate", "LinearObserver", "load_wrench_from_forces",
           "linearise_observer", "observer_function"]


class ObserverError(HexalignError):
    """The observer cannot produce an estimate (FK of the measured legs failed)."""


def load_wrench_from_forces(dynamics: StewartDynamics, pose: np.ndarray, pose_rate: np.ndarray,
                            pose_acc: np.ndarray, axial_forces: np.ndarray) -> np.ndarray:
    """Wrench (6,) the carried load exerts on a platform at its origin, {B} axes (N, N m).

    Parameters
    ----------
    dynamics : StewartDynamics
        The platform-and-legs model whose own dynamics is removed.
    pose, pose_rate, pose_acc : ndarray (6,)
        Platform pose (m, rad), its rate and acceleration in pose coordinates.
    axial_forces : ndarray (6,)
        Measured actuator forces along the legs, N (positive extending).
    """
    tau_0, _ = dynamics.inverse_dynamics(pose, pose_rate, pose_acc)
    return -jacobian(dynamics.geometry, pose).T @ (np.asarray(axial_forces, dtype=float) - tau_0)


@dataclass(frozen=True)
class ObserverEstimate:
    """One sample of the observer (SI).

    Attributes
    ----------
    bushing_wrench : ndarray (6,)
        Estimate of F_mea: the wrench on the secondary platform at its origin, bushing-frame axes.
    resultant : ndarray (6,)
        Sum of both platforms' wrenches on the workpiece about its centre, world axes.
    platform_poses : ndarray (2, 6)
        FK poses of the primary and secondary {P} in their {B}.
    """

    bushing_wrench: np.ndarray
    resultant: np.ndarray
    platform_poses: np.ndarray


class LegForceObserver:
    """Stateful estimator of F_mea from leg sensors, one per simulated run.

    Parameters
    ----------
    geometry : StewartGeometry
        The primary platform's geometry.
    workpiece : WorkpieceGeometry
    masses : Masses
        Platform and leg masses of the model that is removed.
    period : float
        Sample period, s (for the acceleration estimate).
    secondary_geometry : StewartGeometry, optional
        The secondary platform's geometry (default: the primary's).

    Notes
    -----
    The observer reads extensions and adds each platform's own home lengths: a calibration's
    leg-reading offsets are removed from the readings before (they are a sensor offset), so they
    are not a parameter here.
    """

    def __init__(self, geometry: StewartGeometry, workpiece: WorkpieceGeometry, masses: Masses,
                 period: float, secondary_geometry: StewartGeometry | None = None) -> None:
        second = geometry if secondary_geometry is None else secondary_geometry
        self.geometry, self.secondary_geometry = geometry, second
        self.workpiece, self.period = workpiece, period
        self.inverse_dynamics = (PlatformInverseDynamics(geometry, masses),
                                 PlatformInverseDynamics(second, masses))
        self._guess = np.stack([geometry.home_pose, second.home_pose])
        self._home_lengths = np.concatenate([geometry.home_lengths, second.home_lengths])
        self._last_rate: np.ndarray | None = None
        self._compiled = _update_function((geometry, second), workpiece, masses, period)

    def update(self, extensions: np.ndarray, rates: np.ndarray, axial_forces: np.ndarray) -> ObserverEstimate:
        """Estimate from one sample of the 12 legs (primary 0-5, secondary 6-11): one compiled call
        (FK by warm-started Newton, pose rates, inverse dynamics, split); a sample whose FK misses the
        tolerance there is redone by :meth:`update_reference`, which names the failure.

        Parameters
        ----------
        extensions, rates : ndarray (12,)
            Measured cylinder extensions (m) and their rates (m/s).
        axial_forces : ndarray (12,)
            Measured axial forces, N.
        """
        last = np.zeros(12) if self._last_rate is None else self._last_rate.reshape(12)
        poses, residual, same_mode, pose_rate, f_mea, resultant = self._compiled(
            self._guess.reshape(1, 12), np.asarray(extensions, dtype=float).reshape(1, 12),
            np.asarray(rates, dtype=float).reshape(1, 12), np.asarray(axial_forces, dtype=float).reshape(1, 12),
            last[None], np.array([[0.0 if self._last_rate is None else 1.0]]))
        if not (np.all(residual <= FK_TOLERANCE) and np.all(same_mode > 0.5) and np.all(np.isfinite(poses))):
            return self.update_reference(extensions, rates, axial_forces)
        poses = poses.reshape(2, 6)
        poses[:, 3:] = np.pi - np.mod(np.pi - poses[:, 3:], 2.0 * np.pi)   # as forward_kinematics reports them
        self._guess, self._last_rate = poses, pose_rate.reshape(2, 6)
        return ObserverEstimate(f_mea[0], resultant[0], poses)

    def update_reference(self, extensions: np.ndarray, rates: np.ndarray,
                         axial_forces: np.ndarray) -> ObserverEstimate:
        """:meth:`update` in numpy, with its parameters: batched FK to convergence, the pose Jacobians
        and the split of :func:`models.coupling.split_wrenches` (the readable reference)."""
        wp = self.workpiece
        geometries = (self.geometry, self.secondary_geometry)
        lengths = (self._home_lengths + np.asarray(extensions, dtype=float)).reshape(2, 6)
        poses = np.empty((2, 6))
        for i, g in enumerate(geometries):          # each platform with its own legs
            fk = forward_kinematics(g, lengths[i], guess=self._guess[i])
            if not fk.all_converged:
                raise ObserverError(f"observer: FK of the {('primary', 'secondary')[i]}'s measured leg lengths "
                                    f"failed: {fk.reason}")
            poses[i] = fk.pose
        self._guess = poses
        twist_jac = np.stack([jacobian(g, p) for g, p in zip(geometries, poses)])   # eq. (3); dl/dq = J blockdiag(I, E)
        pose_jac = twist_jac.copy()
        pose_jac[..., 3:] = twist_jac[..., 3:] @ euler_rate_matrix(poses[:, 3:])
        pose_rate = np.linalg.solve(pose_jac, np.asarray(rates, dtype=float).reshape(2, 6, 1))[..., 0]
        pose_acc = np.zeros((2, 6)) if self._last_rate is None else (pose_rate - self._last_rate) / self.period
        self._last_rate = pose_rate
        forces = np.asarray(axial_forces, dtype=float).reshape(2, 6)
        # as load_wrench_from_forces, both platforms at once with the compiled inverse dynamics
        tau_0 = np.concatenate([inverse(poses[i], pose_rate[i], pose_acc[i])
                                for i, inverse in enumerate(self.inverse_dynamics)])
        on_platform = -np.einsum("pji,pj->pi", twist_jac, forces - tau_0)
        workpiece_pose = wp.workpiece_pose_from_primary(poses[0])
        origins = np.array([wp.primary_base + poses[0, :3], wp.secondary_base + poses[1, :3]])
        # the platforms' wrenches on the workpiece are the reactions of the load's on them
        resultant, internal = split_wrenches(-on_platform, workpiece_pose[:3], origins, share="plant")
        rot_att = rotation_zyx(workpiece_pose[3:])       # attachment frames are aligned with the workpiece
        f_mea = -internal[1]                             # back to "on the secondary platform"
        f_mea = np.concatenate([rot_att.T @ f_mea[:3], rot_att.T @ f_mea[3:]])
        return ObserverEstimate(f_mea, resultant, poses)


def _update_function(geometries: tuple[StewartGeometry, StewartGeometry], workpiece: WorkpieceGeometry,
                     masses: Masses, period: float) -> BatchedFunction:
    """:func:`observer_function` compiled (batched over samples), built once per set of arguments."""
    key = fingerprint(geometries, workpiece, masses, period)     # every argument, every field
    if key not in _UPDATE_CACHE:
        _UPDATE_CACHE[key] = BatchedFunction.build([observer_function(geometries, workpiece, masses, period)])[0]
    return _UPDATE_CACHE[key]


def observer_function(geometries: tuple[StewartGeometry, StewartGeometry], workpiece: WorkpieceGeometry,
                      masses: Masses, period: float) -> ca.Function:
    """:meth:`LegForceObserver.update` as one CasADi (SX) function of the primary's and the secondary's
    ``geometries``: (previous poses, extensions, rates, forces, previous pose rates (12 each), whether
    there is a previous sample (1)) -> (poses (12), FK residuals (2), same assembly modes (2), pose
    rates (12), F_mea (6), resultant (6)). The expressions of the observer, written once: compiled for
    :class:`LegForceObserver`, called inside the period map by
    :class:`verify.blocks.observer.LegForceObserverBlock`."""
    key = fingerprint(geometries, workpiece, masses, period)     # every argument, every field
    if key in _FUNCTION_CACHE:
        return _FUNCTION_CACHE[key]
    guess, ext, rates, forces, last = (ca.SX.sym(n, 12) for n in ("guess", "ext", "rate", "force", "last"))
    has_last = ca.SX.sym("has_last")
    q_sym = ca.SX.sym("q", 6)
    poses, residual, same_mode, pose_rate, on_platform = [], [], [], [], []
    for i, geometry in enumerate(geometries):
        inverse = PlatformInverseDynamics(geometry, masses)._id.fn
        home = ca.DM(geometry.home_lengths)
        pose_jacobian_fn = ca.Function("dl_dq", [q_sym], [ca.jacobian(lengths(geometry, q_sym), q_sym)])
        part = slice(6 * i, 6 * i + 6)
        q, res, mode = warm_newton(geometry, guess[part], home + ext[part])
        rate = ca.solve(pose_jacobian_fn(q), rates[part])
        acc = has_last * (rate - last[part]) / period
        tau_0 = inverse(q, rate, acc, ca.SX.zeros(6))
        on_platform.append(-ca.mtimes(twist_jacobian(geometry, q).T, forces[part] - tau_0))   # load on platform i
        poses.append(q)
        residual.append(res)
        same_mode.append(mode)
        pose_rate.append(rate)
    p1, p2 = poses
    rot1 = rotation(p1[3:])
    centre = ca.DM(workpiece.primary_base) + p1[:3] - ca.mtimes(rot1, ca.DM(workpiece.primary_attachment))
    resultant = ca.SX.zeros(6)
    for q, base, wrench in zip(poses, (workpiece.primary_base, workpiece.secondary_base), on_platform):
        on_workpiece = -wrench                         # the platform's wrench on the workpiece, at its origin
        arm = ca.DM(base) + q[:3] - centre
        resultant += ca.vertcat(on_workpiece[:3], on_workpiece[3:] + ca.cross(arm, on_workpiece[:3]))
    # the plant's load share (split_wrenches, "plant"): the weld carries the motion, so the internal part
    # at the secondary grasp is the secondary's whole wrench; back to "on the secondary", bushing axes
    f_mea = ca.vertcat(ca.mtimes(rot1.T, on_platform[1][:3]), ca.mtimes(rot1.T, on_platform[1][3:]))
    fn = ca.Function("hx_observer_update", [guess, ext, rates, forces, last, has_last],
                     [ca.vertcat(*poses), ca.vertcat(*residual), ca.vertcat(*same_mode), ca.vertcat(*pose_rate),
                      f_mea, resultant], {"cse": True})
    _FUNCTION_CACHE[key] = fn
    return fn


_UPDATE_CACHE: dict[str, BatchedFunction] = {}
_FUNCTION_CACHE: dict[str, ca.Function] = {}


@dataclass(frozen=True)
class LinearObserver:
    """The observer linearised at rest, for the certificates: the deviation of its bushing-wrench
    estimate (6,), N and N m, is

        extension @ dl_k + rate @ dl'_k + previous_rate @ dl'_(k-1) + force @ df_k

    with dl the 12 measured extensions (m), dl' their rates (m/s; the previous sample's through the
    backward-difference acceleration) and df the measured axial forces (N). Each matrix (6, 12).
    """

    extension: np.ndarray
    rate: np.ndarray
    previous_rate: np.ndarray
    force: np.ndarray


def linearise_observer(geometry: StewartGeometry, workpiece: WorkpieceGeometry, masses: Masses, period: float,
                       extensions: np.ndarray, axial_forces: np.ndarray,
                       secondary_geometry: StewartGeometry | None = None) -> LinearObserver:
    """:class:`LegForceObserver` linearised about rest at ``extensions`` (12,), m, with the axial
    forces ``axial_forces`` (12,), N, there, by central differences (``geometry`` the primary's,
    ``secondary_geometry`` the secondary's, default the primary's).

    The estimate is affine in the forces and in the acceleration; it is quadratic in the rates
    (Coriolis), whose central differences at zero rate are exact; only the extensions (through FK
    and the configuration-dependent maps) carry a truncation error, of order (1e-7 m)^2.
    """
    extensions = np.asarray(extensions, dtype=float)
    axial_forces = np.asarray(axial_forces, dtype=float)
    zero = np.zeros(12)

    obs = LegForceObserver(geometry, workpiece, masses, period, secondary_geometry)
    start = obs._guess.copy()

    def estimate(ext: np.ndarray, rate: np.ndarray, previous: np.ndarray, force: np.ndarray) -> np.ndarray:
        obs._guess, obs._last_rate = start.copy(), None
        obs.update(ext, previous, force)             # sets the previous pose rate
        return obs.update(ext, rate, force).bushing_wrench

    steps = (1e-7, 1e-5, 1e-5, 1.0)                  # m, m/s, m/s, N
    base = (extensions, zero, zero, axial_forces)
    at_base = estimate(*base)
    out = []
    for which, h in enumerate(steps):
        cols = []
        for j in range(12):
            plus, minus = [b.copy() for b in base], [b.copy() for b in base]
            plus[which][j] += h
            minus[which][j] -= h
            if which == 3:                           # affine in the forces: one side is exact
                cols.append((estimate(*plus) - at_base) / h)
            else:
                cols.append((estimate(*plus) - estimate(*minus)) / (2 * h))
        out.append(np.array(cols).T)
    return LinearObserver(*out)
