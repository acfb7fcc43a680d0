"""Kinematic calibration of one Stewart platform from measured poses and the legs' own readings.

The model of leg i (42 parameters for the platform, 7 per leg): its base point ``b_i`` in {B} and its
platform point ``a_i`` in {P} (m), and the offset ``d_i`` of its length reading (m), so that at the pose
``q`` of {P} in {B} (eq. 1) the leg reads

    L_i = || R(q) a_i + p(q) - b_i || + d_i.

A laser tracker gives the poses, the legs give the readings; each leg's 7 parameters are then a
nonlinear least-squares problem of their own (the legs share only the poses). It is solved by
Gauss-Newton on the residual and Jacobian written in CasADi, from the nominal layout.

Identifiability: per leg the singular values of the identification Jacobian (the readings' sensitivity
to the 7 parameters over the measured poses, all in m per m); a singular value that vanishes next to the
largest names a combination of parameters the poses cannot tell apart (its right singular vector), and
the observability index O1 = (prod sigma)^(1/7) / sqrt(M) (Borm and Menq) sums up how well the poses
excite the leg. :func:`suggest_poses` picks measurement poses that maximise the sum over the legs of
log det(J^T J) (D-optimal, greedy) from seeded random candidates inside the stroke window.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .errors import HexalignError
from .geometry import StewartGeometry, rotation_zyx
from .symbolic_kinematics import rotation

__all__ = ["LegParameters", "CalibrationResult", "CalibrationError", "predict_readings", "calibrate",
           "identification_jacobian", "suggest_poses", "PARAMETER_NAMES"]

PARAMETER_NAMES = ("bx", "by", "bz", "ax", "ay", "az", "offset")
"""The 7 parameters of one leg: base point in {B}, platform point in {P}, reading offset."""


class CalibrationError(HexalignError):
    """Measurements that cannot calibrate the platform (the message says why)."""


@dataclass(frozen=True)
class LegParameters:
    """The 42 kinematic parameters of one platform.

    Attributes
    ----------
    fixed_points : ndarray (6, 3)
        Base points b_i in {B}, m.
    moving_points : ndarray (6, 3)
        Platform points a_i in {P}, m.
    offsets : ndarray (6,)
        Reading offsets d_i, m (reading = true length + offset).
    """

    fixed_points: np.ndarray
    moving_points: np.ndarray
    offsets: np.ndarray

    @classmethod
    def nominal(cls, geometry: StewartGeometry) -> "LegParameters":
        """The design's symmetric layout, zero offsets."""
        return cls(np.array(geometry.fixed_points, dtype=float), np.array(geometry.moving_points, dtype=float),
                   np.zeros(6))

    def leg(self, i: int) -> np.ndarray:
        """Leg i's 7 parameters (b, a, d), m."""
        return np.concatenate([self.fixed_points[i], self.moving_points[i], [self.offsets[i]]])

    @classmethod
    def from_legs(cls, legs: np.ndarray) -> "LegParameters":
        """From (6, 7) rows (b, a, d)."""
        legs = np.asarray(legs, dtype=float)
        return cls(legs[:, :3].copy(), legs[:, 3:6].copy(), legs[:, 6].copy())


def predict_readings(params: LegParameters, poses: np.ndarray) -> np.ndarray:
    """The legs' length readings (M, 6), m, at the poses (M, 6) (m, rad) of {P} in {B}."""
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    rot = rotation_zyx(poses[:, 3:])
    points = np.einsum("mij,lj->mli", rot, params.moving_points) + poses[:, None, :3]
    return np.linalg.norm(points - params.fixed_points, axis=-1) + params.offsets


def _leg_function() -> ca.Function:
    """(theta (7), pose (6), reading) -> (residual, d residual / d theta (1 x 7)) for one leg."""
    theta, pose, reading = ca.SX.sym("theta", 7), ca.SX.sym("pose", 6), ca.SX.sym("reading")
    rot = rotation(pose[3:])
    residual = ca.norm_2(ca.mtimes(rot, theta[3:6]) + pose[:3] - theta[:3]) + theta[6] - reading
    return ca.Function("hx_calibration_leg", [theta, pose, reading], [residual, ca.jacobian(residual, theta)])


_LEG = _leg_function()


def _evaluate(theta: np.ndarray, poses: np.ndarray, readings: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Residuals (M,) and Jacobian (M, 7) of one leg."""
    m = poses.shape[0]
    mapped = _LEG.map(m)
    r, j = mapped(np.tile(theta[:, None], (1, m)), poses.T, readings[None, :])
    return np.asarray(r).ravel(), np.asarray(j).reshape(m, 7) if m == 1 else np.asarray(j).T.reshape(m, 7)


def identification_jacobian(params: LegParameters, poses: np.ndarray) -> np.ndarray:
    """The identification Jacobian (6, M, 7): leg i's readings' sensitivity to its 7 parameters at the poses."""
    poses = np.atleast_2d(np.asarray(poses, dtype=float))
    return np.stack([_evaluate(params.leg(i), poses, np.zeros(poses.shape[0]))[1] for i in range(6)])


@dataclass(frozen=True)
class CalibrationResult:
    """What :func:`calibrate` found.

    Attributes
    ----------
    params : LegParameters
        The identified 42 parameters.
    nominal : LegParameters
        Where the search started.
    residual_rms, residual_max : ndarray (6,)
        Per leg, over the measurements, m.
    iterations : int
        Gauss-Newton iterations (the most over the legs).
    singular_values : ndarray (6, 7)
        Per leg, of the identification Jacobian at the solution, descending (m/m).
    observability : ndarray (6,)
        Per leg, O1 = (prod sigma)^(1/7) / sqrt(M).
    unidentifiable : list of (int, str)
        Legs (1-6) with a combination of parameters the poses cannot tell apart, and the combination.
    measurements : int
    """

    params: LegParameters
    nominal: LegParameters
    residual_rms: np.ndarray
    residual_max: np.ndarray
    iterations: int
    singular_values: np.ndarray
    observability: np.ndarray
    unidentifiable: list[tuple[int, str]]
    measurements: int


def _combination(vector: np.ndarray) -> str:
    """A right singular vector as the parameters that dominate it: ``0.71 bx - 0.71 ax``."""
    order = np.argsort(-np.abs(vector))
    terms = [f"{vector[k]:+.2f} {PARAMETER_NAMES[k]}" for k in order if abs(vector[k]) >= 0.2]
    return " ".join(terms)


def calibrate(nominal: LegParameters, poses: np.ndarray, readings: np.ndarray, tol: float = 1e-12,
              max_iter: int = 30, rank_tol: float = 1e-6) -> CalibrationResult:
    """Identify the 42 parameters from M measured poses (M, 6) (m, rad) and readings (M, 6) (m).

    Parameters
    ----------
    nominal : LegParameters
        The starting layout (the design's).
    tol : float
        Gauss-Newton stops when a step is below this, m.
    rank_tol : float
        A singular value below ``rank_tol`` times the leg's largest counts as zero.

    Raises
    ------
    CalibrationError
        Fewer than 7 measurements, or a leg whose Gauss-Newton iteration does not converge.
    """
    poses, readings = np.atleast_2d(np.asarray(poses, dtype=float)), np.atleast_2d(np.asarray(readings, dtype=float))
    m = poses.shape[0]
    if m < 7:
        raise CalibrationError(f"{m} measurements cannot identify 7 parameters per leg; give at least 7 "
                               "(50 spread poses are a good number)")
    legs, rms, worst, sigmas, index, hidden, most = [], [], [], [], [], [], 0
    for i in range(6):
        theta = nominal.leg(i)
        for it in range(1, max_iter + 1):
            r, j = _evaluate(theta, poses, readings[:, i])
            step = np.linalg.lstsq(j, -r, rcond=None)[0]
            theta = theta + step
            if np.max(np.abs(step)) < tol:
                break
        else:
            raise CalibrationError(f"leg {i + 1}: Gauss-Newton did not converge in {max_iter} iterations "
                                   f"(last step {np.max(np.abs(step)):.3g} m); the poses may not excite it")
        most = max(most, it)
        r, j = _evaluate(theta, poses, readings[:, i])
        _, s, vt = np.linalg.svd(j, full_matrices=False)
        legs.append(theta)
        rms.append(float(np.sqrt(np.mean(r ** 2))))
        worst.append(float(np.max(np.abs(r))))
        sigmas.append(s)
        index.append(float(np.prod(s) ** (1 / 7) / np.sqrt(m)) if s[-1] > 0 else 0.0)
        for k in np.flatnonzero(s < rank_tol * s[0]):
            hidden.append((i + 1, _combination(vt[k])))
    return CalibrationResult(LegParameters.from_legs(np.array(legs)), nominal, np.array(rms), np.array(worst), most,
                             np.array(sigmas), np.array(index), hidden, m)


def suggest_poses(geometry: StewartGeometry, count: int = 50, seed: int = 0, candidates: int = 2000,
                  translation: float = 0.03, rotation: float = np.deg2rad(4.0),
                  margin: float = 2e-3) -> np.ndarray:
    """``count`` measurement poses (count, 6) (m, rad) that excite all 42 parameters.

    Candidates are drawn (seeded) uniformly within +-``translation`` m and +-``rotation`` rad of home,
    kept when every leg stays ``margin`` m inside the stroke window; the greedy D-optimal selection adds
    the candidate that most increases the sum over the legs of log det(J^T J + eps I).
    """
    from .kinematics import inverse_kinematics  # noqa: PLC0415

    rng = np.random.default_rng(seed)
    spread = np.array([translation] * 3 + [rotation] * 3)
    pool = geometry.home_pose + rng.uniform(-1.0, 1.0, (candidates, 6)) * spread
    ext = inverse_kinematics(geometry, pool) - geometry.home_lengths
    pool = pool[np.all((ext > geometry.stroke_min + margin) & (ext < geometry.stroke_max - margin), axis=1)]
    if pool.shape[0] < count:
        raise CalibrationError(f"only {pool.shape[0]} candidate poses inside the stroke window; ask for fewer "
                               "poses or a larger range")
    jac = identification_jacobian(LegParameters.nominal(geometry), pool)       # (6, K, 7)
    info = np.tile(1e-12 * np.eye(7), (6, 1, 1))
    chosen: list[int] = []
    free = np.ones(pool.shape[0], dtype=bool)
    for _ in range(count):
        # log det(A + j j^T) = log det A + log(1 + j^T A^-1 j), per leg
        inv = np.linalg.inv(info)
        gain = np.sum(np.log1p(np.einsum("lki,lij,lkj->lk", jac, inv, jac)), axis=0)
        gain[~free] = -np.inf
        best = int(np.argmax(gain))
        chosen.append(best)
        free[best] = False
        info = info + np.einsum("li,lj->lij", jac[:, best], jac[:, best])
    return pool[chosen]
