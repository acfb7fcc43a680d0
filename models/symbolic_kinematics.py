"""Stewart kinematics as CasADi (SX) expressions, for the compiled functions that need them inside a
larger step: the rotation of eq. (1), its Euler-rate matrix and rotation vector, leg lengths, the
Jacobian of eq. (3), and Newton's FK from a warm start with its checks (the same rules as
:func:`models.kinematics.forward_kinematics`). The numpy twins are in :mod:`models.geometry` and
:mod:`models.coupling`."""

from __future__ import annotations

import casadi as ca

from .geometry import StewartGeometry

__all__ = ["FK_TOLERANCE", "NEWTON_ITERATIONS", "rotation", "euler_rate", "rotation_vector", "lengths",
           "twist_jacobian", "warm_newton"]

FK_TOLERANCE = 1.0e-12
"""Largest leg-length residual (m) of an accepted pose, as :func:`models.kinematics.forward_kinematics`."""
NEWTON_ITERATIONS = 3
"""Newton iterations per period from the previous poses: a platform moves at most ~0.3 mm in a
1 ms period; Newton's quadratic convergence takes that to ~1e-8 m, then ~1e-16 m (round-off)."""


def rotation(angles: ca.SX) -> ca.SX:
    """Rz(psi) Ry(theta) Rx(phi) of eq. (1) (as :func:`models.geometry.rotation_zyx`)."""
    cf, sf = ca.cos(angles[0]), ca.sin(angles[0])
    ct, st = ca.cos(angles[1]), ca.sin(angles[1])
    cp, sp = ca.cos(angles[2]), ca.sin(angles[2])
    return ca.vertcat(
        ca.horzcat(ct * cp, -cf * sp + sf * st * cp, sf * sp + cf * st * cp),
        ca.horzcat(ct * sp, cf * cp + sf * st * sp, -sf * cp + cf * st * sp),
        ca.horzcat(-st, sf * ct, cf * ct))


def euler_rate(angles: ca.SX) -> ca.SX:
    """E with omega (fixed axes) = E (phi', theta', psi') (as :func:`models.geometry.euler_rate_matrix`)."""
    ct, st = ca.cos(angles[1]), ca.sin(angles[1])
    cp, sp = ca.cos(angles[2]), ca.sin(angles[2])
    return ca.vertcat(ca.horzcat(ct * cp, -sp, 0), ca.horzcat(ct * sp, cp, 0), ca.horzcat(-st, 0, 1))


def rotation_vector(rot: ca.SX) -> ca.SX:
    """Rotation vector of a rotation matrix (as :func:`models.coupling.rotation_vector`)."""
    vee = 0.5 * ca.vertcat(rot[2, 1] - rot[1, 2], rot[0, 2] - rot[2, 0], rot[1, 0] - rot[0, 1])
    sin = ca.norm_2(vee)
    cos = 0.5 * (ca.trace(rot) - 1.0)
    return vee * ca.if_else(sin > 1e-12, ca.atan2(sin, cos) / ca.fmax(sin, 1e-12), 1.0)


def _legs(geometry: StewartGeometry, q: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Leg vectors (6 x 3) from b_i to the platform points and the arms R a_i (6 x 3), {B}."""
    rot = rotation(q[3:])
    arms = ca.mtimes(ca.DM(geometry.moving_points), rot.T)
    legs = arms + ca.repmat(q[:3].T, 6, 1) - ca.DM(geometry.fixed_points)
    return legs, arms


def twist_jacobian(geometry: StewartGeometry, q: ca.SX) -> ca.SX:
    """J of eq. (3) (6 x 6): rows [n_i, (R a_i) x n_i]."""
    legs, arms = _legs(geometry, q)
    rows = []
    for i in range(6):
        n = legs[i, :].T / ca.norm_2(legs[i, :])
        rows.append(ca.horzcat(n.T, ca.cross(arms[i, :].T, n).T))
    return ca.vertcat(*rows)


def lengths(geometry: StewartGeometry, q: ca.SX) -> ca.SX:
    """Leg lengths (6,) at the pose q, m."""
    legs, _ = _legs(geometry, q)
    return ca.vertcat(*[ca.norm_2(legs[i, :]) for i in range(6)])



def warm_newton(geometry: StewartGeometry, guess: ca.SX, target: ca.SX,
                iterations: int = NEWTON_ITERATIONS) -> tuple[ca.SX, ca.SX, ca.SX]:
    """The pose whose leg lengths are ``target`` (6,), m, by ``iterations`` Newton steps from ``guess``
    (6,); its largest leg-length residual (m), and 1 where it kept the guess's assembly mode
    (det dl/dq of the same sign). An iterate already within half of :data:`FK_TOLERANCE` is kept, as
    forward_kinematics stops there, so a cell at rest repeats its poses to the last bit."""
    q_sym = ca.SX.sym("q", 6)
    jac_sym = ca.jacobian(lengths(geometry, q_sym), q_sym)
    det = ca.Function("det", [q_sym], [ca.det(jac_sym)])
    q = guess
    for _ in range(iterations):
        error = lengths(geometry, q) - target
        step = ca.solve(ca.substitute(jac_sym, q_sym, q), error)
        q = ca.if_else(ca.mmax(ca.fabs(error)) <= 0.5 * FK_TOLERANCE, q, q - step)
    return q, ca.mmax(ca.fabs(lengths(geometry, q) - target)), ca.sign(det(guess)) == ca.sign(det(q))
