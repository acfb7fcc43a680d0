"""Stewart kinematics as CasADi (SX) expressions, for the compiled functions that need them inside a
larger step: leg lengths, the Jacobian of eq. (3), and Newton's FK from a warm start with its checks
(the same rules as :func:`models.kinematics.forward_kinematics`)."""

from __future__ import annotations

import casadi as ca

from .geometry import StewartGeometry
from .pose_dynamics import _rotation

__all__ = ["FK_TOLERANCE", "NEWTON_ITERATIONS", "lengths", "twist_jacobian", "warm_newton"]

FK_TOLERANCE = 1.0e-12
"""Largest leg-length residual (m) of an accepted pose, as :func:`models.kinematics.forward_kinematics`."""
NEWTON_ITERATIONS = 3
"""Newton iterations per period from the previous poses: a platform moves at most ~0.3 mm in a
1 ms period; Newton's quadratic convergence takes that to ~1e-8 m, then ~1e-16 m (round-off)."""


def _legs(geometry: StewartGeometry, q: ca.SX) -> tuple[ca.SX, ca.SX]:
    """Leg vectors (6 x 3) from b_i to the platform points and the arms R a_i (6 x 3), {B}."""
    rot = _rotation(q[3:])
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
