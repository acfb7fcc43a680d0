"""The protective stop's follower written as CasADi expressions (verify.blocks.stop.follow_function) against
the numpy follower of the reference loop (verify.follow.FollowPrimary, scipy's rotation vectors): the
secondary's target pose from the primary's extensions and a planned internal wrench. The shipped plans
have F_sync = 0 to round-off, so the runs compared in tests/verify/test_compiled_loop.py do not reach
the planned relative pose -F_sync / K_b; this does, on both branches of its rotation (Rodrigues and the
series below 1e-4 rad)."""

from __future__ import annotations

import numpy as np
import pytest

from hexalign.models.kinematics import inverse_kinematics
from hexalign.verify.blocks.stop import follow_function
from hexalign.verify.follow import FollowPrimary
from hexalign.verify.model import loop_model


@pytest.mark.parametrize("moment", [0.0, 3e-2, 2e-6])
def test_the_followers_target_is_the_references(cell, controller, moment):
    model = loop_model(cell, controller)
    g, wp, k_b = model.geometry, model.workpiece, np.asarray(model.bushing_stiffness, float)
    start = g.home_pose + np.array([0.01, -0.02, 0.005, 0.02, -0.01, 0.03])   # FK's guess: near, not at, the pose
    pose = start + np.array([1e-3, -2e-3, 1.5e-3, 4e-3, -3e-3, 2e-3])        # where the primary is
    extension = inverse_kinematics(g, pose[None])[0] - g.home_lengths
    # a planned internal wrench whose relative pose turns by `moment` rad about a tilted axis
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    sync = -k_b * np.concatenate([[2e-5, -1e-5, 3e-5], moment * axis])
    reference = FollowPrimary(g, wp, k_b, start[None], model.cylinder, model.period)
    reference.extensions.begin(np.array([0]), np.stack([extension, np.zeros(6)], axis=1)[None])   # no departure
    expected = reference.secondary_pose(np.array([0]), extension[None], sync[None], 0.0, ["probe"])[0]
    target, found, residual, mode = (np.asarray(v).ravel() for v in follow_function(g, wp, k_b)(start, extension, sync))
    assert residual[0] <= 1e-12 and mode[0] == 1.0
    np.testing.assert_allclose(found, pose, rtol=0, atol=1e-11)                 # FK found the primary
    np.testing.assert_allclose(target, expected, rtol=0, atol=1e-12)
    if moment:      # the planned relative pose is in the target: without it the target moves
        plain = np.asarray(follow_function(g, wp, k_b)(start, extension, np.zeros(6))[0]).ravel()
        assert np.abs(plain - target)[3:].max() > 0.5 * moment
