"""Stewart kinematics: inverse kinematics, the Jacobian of eq. (3), forward kinematics.

Forward kinematics is solved on CasADi expressions of the leg-length residual
``F(q) = IK(q) - l``: Newton's method with the exact Jacobian dF/dq, and the
inverse Broyden update of eq. (5) seeded with the inverse of dF/dq at the guess.
Both are evaluated as CasADi functions mapped over the batch, so one call advances
every pose of a batch by one iteration.

All quantities are SI: m for positions and lengths, rad for angles.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import casadi as ca
import numpy as np

from .batched import BatchedFunction, default_backend
from .errors import KinematicsError
from .geometry import StewartGeometry, cross, euler_rate_matrix, rotation_zyx
from . import symbolic_kinematics
from .symbolic_kinematics import lengths as symbolic_lengths

__all__ = [
    "FKResult",
    "StrokeReport",
    "inverse_kinematics",
    "jacobian",
    "pose_jacobian",
    "forward_kinematics",
    "stroke_check",
    "require_within_stroke",
    "condition_number",
    "require_well_conditioned",
]


def _leg_vectors(geometry: StewartGeometry, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    pose = np.asarray(pose, dtype=float)
    if pose.shape[-1] != 6:
        raise ValueError(f"pose must have a last axis of length 6, got shape {pose.shape}")
    rot = rotation_zyx(pose[..., 3:])
    arms = np.swapaxes(rot @ geometry.moving_points.T, -1, -2)  # R a_i, (..., 6, 3)
    legs = arms + pose[..., None, :3] - geometry.fixed_points
    return legs, arms


def inverse_kinematics(geometry: StewartGeometry, pose: np.ndarray) -> np.ndarray:
    """Leg lengths of a platform pose (eq. 2).

    Parameters
    ----------
    geometry : StewartGeometry
    pose : ndarray, shape (..., 6)
        ``(x, y, z, phi, theta, psi)`` of {P} in {B}, m and rad, ZYX as eq. (1).

    Returns
    -------
    ndarray, shape (..., 6)
        Leg lengths ``|R a_i + p - b_i|``, m.
    """
    legs, _ = _leg_vectors(geometry, pose)
    return np.linalg.norm(legs, axis=-1)


def jacobian(geometry: StewartGeometry, pose: np.ndarray) -> np.ndarray:
    """Jacobian of eq. (3): leg rates from the platform twist.

    Parameters
    ----------
    geometry : StewartGeometry
    pose : ndarray, shape (..., 6)

    Returns
    -------
    ndarray, shape (..., 6, 6)
        Row i is ``[n_i^T, (R a_i x n_i)^T]``; it maps the twist ``(v, omega)``
        of {P} expressed in {B} (m/s, rad/s) to leg rates (m/s).
    """
    legs, arms = _leg_vectors(geometry, pose)
    unit = legs / np.linalg.norm(legs, axis=-1, keepdims=True)
    return np.concatenate([unit, cross(arms, unit)], axis=-1)


def pose_jacobian(geometry: StewartGeometry, pose: np.ndarray) -> np.ndarray:
    """dl/dq (..., 6, 6): leg rates from pose-coordinate rates ``(x', y', z', phi', theta', psi')``.

    ``J @ blockdiag(I, E)`` with J of eq. (3) and E the Euler-rate matrix.
    """
    pose = np.asarray(pose, dtype=float)
    jac = jacobian(geometry, pose)
    out = jac.copy()
    out[..., 3:] = jac[..., 3:] @ euler_rate_matrix(pose[..., 3:])
    return out


def condition_number(geometry: StewartGeometry, pose: np.ndarray) -> np.ndarray:
    """2-norm condition number of the Jacobian of eq. (3), shape (...)."""
    return np.linalg.cond(jacobian(geometry, pose))


def require_well_conditioned(geometry: StewartGeometry, pose: np.ndarray,
                             max_condition: float = 1.0e3) -> np.ndarray:
    """Condition numbers (...) of the poses; raises near a singularity.

    Raises
    ------
    KinematicsError
        When ``cond(J) > max_condition`` (or J is singular) at any pose; the
        message names the first such pose.
    """
    cond = condition_number(geometry, pose)
    bad = ~(cond <= max_condition)
    if np.any(bad):
        idx = np.argwhere(np.atleast_1d(bad))[0]
        cond_bad = np.atleast_1d(cond)[tuple(idx)]
        raise KinematicsError(
            f"pose {np.atleast_2d(pose)[tuple(idx)].tolist()} is near a singularity: "
            f"cond(J) = {cond_bad:.3g} > {max_condition:.3g}; move the pose away from it "
            "or raise the allowed condition number")
    return cond


@dataclass(frozen=True)
class StrokeReport:
    """Cylinder extensions against the stroke window.

    Attributes
    ----------
    extension : ndarray, shape (..., 6)
        Leg length minus home length, m.
    margin_retract, margin_extend : ndarray, shape (..., 6)
        Room left to the window's lower and upper end, m (negative: outside).
    within : ndarray of bool, shape (...)
        Every leg inside the window.
    """

    extension: np.ndarray
    margin_retract: np.ndarray
    margin_extend: np.ndarray
    within: np.ndarray

    @property
    def min_margin(self) -> np.ndarray:
        """Smallest margin over the legs and both ends, m, shape (...)."""
        return np.minimum(self.margin_retract, self.margin_extend).min(axis=-1)


def stroke_check(geometry: StewartGeometry, lengths: np.ndarray) -> StrokeReport:
    """Per-leg extension and margins of leg lengths (..., 6) in m."""
    extension = np.asarray(lengths, dtype=float) - geometry.home_lengths
    lo = extension - geometry.stroke_min
    hi = geometry.stroke_max - extension
    return StrokeReport(extension, lo, hi, np.all((lo >= 0) & (hi >= 0), axis=-1))


def require_within_stroke(geometry: StewartGeometry, lengths: np.ndarray,
                          what: str = "leg lengths") -> StrokeReport:
    """:func:`stroke_check` that raises, naming the first leg outside the window.

    Raises
    ------
    KinematicsError
        ``what`` and the leg (1-based), its extension and the window, in mm.
    """
    report = stroke_check(geometry, lengths)
    if not np.all(report.within):
        ext = np.atleast_2d(report.extension)
        lo = np.atleast_2d(report.margin_retract)
        hi = np.atleast_2d(report.margin_extend)
        row, leg = np.argwhere((lo < 0) | (hi < 0))[0]
        raise KinematicsError(
            f"{what}: leg {leg + 1} needs an extension of {ext[row, leg] * 1e3:.3f} mm, outside "
            f"the stroke window [{geometry.stroke_min * 1e3:.3f}, {geometry.stroke_max * 1e3:.3f}] "
            "mm; choose a reachable target or widen the window")
    return report


# --------------------------------------------------------------------------- FK


@dataclass(frozen=True)
class FKResult:
    """Result of :func:`forward_kinematics`.

    Attributes
    ----------
    pose : ndarray, shape (6,) or (N, 6)
        Pose of {P} in {B}, m and rad.
    iterations : ndarray of int, shape () or (N,)
        Iterations taken (updates of the pose).
    residual : ndarray, shape () or (N,)
        Max absolute leg-length error of ``pose``, m, recomputed by numpy IK.
    converged : ndarray of bool, shape () or (N,)
        Residual below the tolerance and the pose in the guess's assembly mode.
    method : str
        ``"newton"`` or ``"broyden"``.
    reason : tuple of str
        Empty where converged, else why not, one entry per pose.
    """

    pose: np.ndarray
    iterations: np.ndarray
    residual: np.ndarray
    converged: np.ndarray
    method: str
    reason: tuple[str, ...]

    @property
    def all_converged(self) -> bool:
        return bool(np.all(self.converged))


class _FKFunctions:
    """CasADi functions of one geometry, built once, evaluated batched.

    Each function works on one pose; :class:`~models.batched.BatchedFunction`
    runs it over a batch (compiled C where a compiler is available).
    """

    def __init__(self, geometry: StewartGeometry, backend: str | None = None) -> None:
        # looked up by the geometry and the source of the expressions (this module's and the symbolic
        # kinematics it builds on) before the expressions are built
        key = (geometry.cache_key() + Path(__file__).read_bytes()
               + Path(symbolic_kinematics.__file__).read_bytes())
        self.newton, self.broyden_init, self.broyden, self.det = BatchedFunction.build_cached(
            key, lambda: self._functions(geometry), backend)

    def _functions(self, geometry: StewartGeometry) -> list[ca.Function]:
        q = ca.SX.sym("q", 6)
        lengths = ca.SX.sym("l", 6)
        residual = symbolic_lengths(geometry, q) - lengths
        dfdq = ca.jacobian(residual, q)
        err = ca.mmax(ca.fabs(residual))
        det = ca.det(dfdq)
        # Newton: from q, the next iterate and its error, and the error and det(dF/dq) at q
        q_newton = q - ca.solve(dfdq, residual)
        err_newton = ca.substitute(err, q, q_newton)
        newton = ca.Function("hx_fk_newton", [q, lengths], [q_newton, err_newton, err, det])
        # Inverse Broyden (eq. 5): B approximates (dF/dq)^-1, stored column-major (36)
        b_flat = ca.SX.sym("B", 36)
        f_now = ca.SX.sym("F", 6)
        b_mat = ca.reshape(b_flat, 6, 6)
        broyden_init = ca.Function("hx_fk_broyden_init", [q, lengths],
                                   [ca.reshape(ca.inv(dfdq), 36, 1), residual, err, det])
        q_next = q - ca.mtimes(b_mat, f_now)
        f_next = ca.substitute(residual, q, q_next)
        s = q_next - q
        b_y = ca.mtimes(b_mat, f_next - f_now)
        denom = ca.dot(s, b_y)
        b_next = b_mat + ca.mtimes(s - b_y, ca.mtimes(s.T, b_mat)) / denom
        broyden = ca.Function("hx_fk_broyden", [q, b_flat, f_now, lengths],
                              [q_next, ca.reshape(b_next, 36, 1), f_next,
                               ca.mmax(ca.fabs(f_next)), denom])
        det_fn = ca.Function("hx_fk_det", [q], [det])
        return [newton, broyden_init, broyden, det_fn]

_FK_CACHE: dict[tuple[bytes, str], _FKFunctions] = {}


def _fk_functions(geometry: StewartGeometry, backend: str | None = None) -> _FKFunctions:
    backend = backend or default_backend()
    key = (geometry.cache_key(), backend)
    if key not in _FK_CACHE:
        _FK_CACHE[key] = _FKFunctions(geometry, backend)
    return _FK_CACHE[key]


def _newton(fns: _FKFunctions, q: np.ndarray, lengths: np.ndarray, tol: float,
            max_iter: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Newton iterations in place on q (N, 6); returns q, iterations, det at guess and at q."""
    n = q.shape[0]
    iterations = np.zeros(n, dtype=int)
    active = np.arange(n)
    det_guess = None
    for _ in range(max_iter):
        q_next, err_next, err, det = fns.newton(q[active], lengths[active])
        if det_guess is None:
            det_guess = det[:, 0].copy()
        # poses already converged at q stay there; the others take the step
        step = ~(err[:, 0] <= tol)
        take = active[step]
        q[take] = q_next[step]
        iterations[take] += 1
        active = take[~(err_next[step, 0] <= tol) & np.all(np.isfinite(q_next[step]), axis=1)]
        if active.size == 0:
            break
    (det_final,) = fns.det(q)
    if det_guess is None:  # max_iter == 0
        det_guess = det_final[:, 0]
    return q, iterations, det_guess, det_final[:, 0]


def _broyden(fns: _FKFunctions, q: np.ndarray, lengths: np.ndarray, tol: float,
             max_iter: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Inverse Broyden iterations (eq. 5) in place on q (N, 6); returns like :func:`_newton`."""
    n = q.shape[0]
    iterations = np.zeros(n, dtype=int)
    b_mat, f_now, err, det_guess = fns.broyden_init(q, lengths)
    active = np.flatnonzero(~(err[:, 0] <= tol) & np.isfinite(err[:, 0]))
    for _ in range(max_iter):
        if active.size == 0:
            break
        q_next, b_next, f_next, err, denom = fns.broyden(
            q[active], b_mat[active], f_now[active], lengths[active])
        err, denom = err[:, 0], denom[:, 0]
        # a breakdown (s^T B y = 0, or a non-finite step) keeps the last finite iterate
        ok = np.isfinite(err) & (denom != 0) & np.all(np.isfinite(q_next), axis=1)
        idx = active[ok]
        q[idx] = q_next[ok]
        b_mat[idx] = b_next[ok]
        f_now[idx] = f_next[ok]
        iterations[idx] += 1
        active = active[ok & ~(err <= tol)]
    (det_final,) = fns.det(q)
    return q, iterations, det_guess[:, 0], det_final[:, 0]


def forward_kinematics(geometry: StewartGeometry, lengths: np.ndarray,
                       guess: np.ndarray | None = None,
                       method: Literal["newton", "broyden"] = "newton",
                       tol: float = 1.0e-12, max_iter: int = 50,
                       backend: str | None = None) -> FKResult:
    """Pose from leg lengths by Newton or inverse Broyden (eq. 5) iterations.

    Parameters
    ----------
    geometry : StewartGeometry
    lengths : ndarray, shape (6,) or (N, 6)
        Leg lengths, m.
    guess : ndarray, shape (6,) or (N, 6), optional
        Starting pose(s), m and rad; the home pose when omitted. The solution is
        accepted only in the guess's assembly mode.
    method : {"newton", "broyden"}
    tol : float
        Max leg-length error accepted, m.
    max_iter : int
        Iterations allowed per pose.
    backend : {"auto", "compiled", "vm"}, optional
        How the CasADi functions run (see :mod:`models.batched`); default
        ``$HEXALIGN_CASADI_BACKEND`` or ``auto``.

    Returns
    -------
    FKResult
        Batched like ``lengths``. A pose that did not converge, or that landed
        in another assembly mode (``det(dF/dq)`` changed sign from the guess), has
        ``converged=False`` and a reason; nothing is raised for it.
    """
    if method not in ("newton", "broyden"):
        raise ValueError(f"method must be 'newton' or 'broyden', got {method!r}")
    lengths = np.asarray(lengths, dtype=float)
    single = lengths.ndim == 1
    lengths2 = np.atleast_2d(lengths)
    if lengths2.ndim != 2 or lengths2.shape[1] != 6:
        raise ValueError(f"lengths must have shape (6,) or (N, 6), got {lengths.shape}")
    n = lengths2.shape[0]
    if guess is None:
        guess2 = np.broadcast_to(geometry.home_pose, (n, 6))
    else:
        guess2 = np.broadcast_to(np.asarray(guess, dtype=float), (n, 6))
    fns = _fk_functions(geometry, backend)
    q = np.array(guess2, dtype=float, order="C")
    solver = _newton if method == "newton" else _broyden
    # iterate to half the tolerance: the CasADi residual and the numpy one checked below round
    # differently, and an iterate that lands within an ulp of tol would pass one and fail the other
    pose, iterations, det_guess, det_pose = solver(fns, q, np.ascontiguousarray(lengths2), 0.5 * tol,
                                                   max_iter)

    # an angle and the same angle plus 2 pi give the same legs: report the one in (-pi, pi]
    pose[:, 3:] = np.pi - np.mod(np.pi - pose[:, 3:], 2.0 * np.pi)
    with np.errstate(over="ignore", invalid="ignore"):
        residual = np.max(np.abs(inverse_kinematics(geometry, pose) - lengths2), axis=-1)
    finite = np.all(np.isfinite(pose), axis=-1) & np.isfinite(residual)
    same_mode = np.sign(det_guess) == np.sign(det_pose)
    converged = (residual <= tol) & same_mode & finite
    reasons = [""] * n
    for i in np.flatnonzero(~converged):
        reasons[i] = _failure_reason(finite[i], same_mode[i], residual[i], tol, max_iter)
    reasons = tuple(reasons)
    if single:
        return FKResult(pose[0], iterations[0], residual[0], converged[0], method, reasons)
    return FKResult(pose, iterations, residual, converged, method, reasons)


def _failure_reason(finite: bool, same_mode: bool, residual: float, tol: float,
                    max_iter: int) -> str:
    if not finite:
        return "iterate is not finite (the leg lengths may not be assemblable)"
    if residual > tol:
        return (f"no convergence in {max_iter} iterations: residual {residual:.3e} m > tol "
                f"{tol:.1e} m (the leg lengths may not be assemblable, or the guess is too far)")
    return ("solution is in another assembly mode than the guess (det dF/dq changed sign); "
            "give a guess nearer the expected pose")
