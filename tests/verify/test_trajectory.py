"""The 7th-order rest-to-rest profile against finite differences and its boundary conditions."""

from __future__ import annotations

import numpy as np

from hexalign.verify.trajectory import blend7, rest_to_rest


def test_blend_derivatives_by_finite_difference():
    tau = np.linspace(0.05, 0.95, 19)
    h = 1e-6
    for order in range(3):
        plus, minus = blend7(tau + h)[order], blend7(tau - h)[order]
        np.testing.assert_allclose((plus - minus) / (2 * h), blend7(tau)[order + 1], rtol=1e-6, atol=1e-6)


def test_blend_rest_to_rest_boundaries():
    s, ds, dds, ddds = blend7(np.array([0.0, 1.0]))
    np.testing.assert_allclose(s, [0, 1])
    np.testing.assert_allclose([ds, dds, ddds], 0, atol=1e-12)


def test_trajectory_holds_after_motion():
    start, goal = np.zeros(6), np.arange(6.0)
    traj = rest_to_rest(start, goal, 3.0, 4.0, 1e-3)
    assert traj.time.shape == (4001,)
    np.testing.assert_allclose(traj.position[-1001:], np.broadcast_to(goal, (1001, 6)))
    np.testing.assert_allclose(traj.velocity[3000:], 0, atol=1e-12)
    # mid-motion velocity of the blend: 140/64 * delta / T
    np.testing.assert_allclose(traj.velocity[1500], 140 / 64 * goal / 3.0)
