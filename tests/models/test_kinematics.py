"""Kinematics against closed forms, finite differences, published numbers and each other."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hexalign.models.errors import KinematicsError
from hexalign.models.geometry import euler_zyx, rotation_zyx
from hexalign.models.kinematics import (_FKFunctions, forward_kinematics, inverse_kinematics, jacobian, pose_jacobian,
                               require_well_conditioned, require_within_stroke, stroke_check)
from hexalign.verify.trajectory import rest_to_rest

# random poses inside the stroke window: +-20 mm, 30 to 90 mm up, +-5 deg
_SPAN = np.array([0.02, 0.02, 0.03, 0.087, 0.087, 0.087])
_OFFSET = np.array([0.0, 0.0, 0.06, 0.0, 0.0, 0.0])


def test_home_leg_length_is_spec_value(geometry):
    np.testing.assert_allclose(geometry.home_lengths * 1e3, 337.909, atol=5e-4)
    np.testing.assert_allclose(inverse_kinematics(geometry, geometry.home_pose), geometry.home_lengths)


def test_vertical_translation_closed_form(geometry):
    # pure z translation: l = sqrt(z^2 + |a_i - b_i|^2) with the horizontal offset of each leg
    z = 0.4
    horizontal = np.linalg.norm(geometry.moving_points[:, :2] - geometry.fixed_points[:, :2], axis=1)
    np.testing.assert_allclose(inverse_kinematics(geometry, [0, 0, z, 0, 0, 0]),
                               np.sqrt(z**2 + horizontal**2), rtol=1e-14)


def test_extensive_target_uses_spec_stroke(geometry, workpiece, design):
    primary, _ = workpiece.platform_poses(design.targets["extensive"].pose)
    extension = stroke_check(geometry, inverse_kinematics(geometry, primary)).extension
    np.testing.assert_allclose(extension.max() * 1e3, 177.3, atol=0.05)  # docs/readings.md §3


def test_ik_is_batched(geometry):
    poses = geometry.home_pose + np.random.default_rng(0).uniform(-1, 1, (4, 5, 6)) * _SPAN
    lengths = inverse_kinematics(geometry, poses)
    assert lengths.shape == (4, 5, 6)
    np.testing.assert_allclose(lengths[2, 3], inverse_kinematics(geometry, poses[2, 3]))


def _displace(pose, twist, h):
    """Pose after moving along a twist (v, omega in {B}) for time h, rotation exactly."""
    omega = twist[3:] * h
    angle = np.linalg.norm(omega)
    k = np.array([[0, -omega[2], omega[1]], [omega[2], 0, -omega[0]], [-omega[1], omega[0], 0]]) / angle
    rot = np.eye(3) + np.sin(angle) * k + (1 - np.cos(angle)) * k @ k
    return np.concatenate([pose[:3] + twist[:3] * h, euler_zyx(rot @ rotation_zyx(pose[3:]))])


@pytest.mark.parametrize("seed", range(5))
def test_jacobian_against_finite_difference(geometry, seed):
    rng = np.random.default_rng(seed)
    pose = geometry.home_pose + _OFFSET + rng.uniform(-1, 1, 6) * _SPAN
    twist = rng.normal(size=6)
    h = 1e-6
    numeric = (inverse_kinematics(geometry, _displace(pose, twist, h))
               - inverse_kinematics(geometry, _displace(pose, twist, -h))) / (2 * h)
    np.testing.assert_allclose(jacobian(geometry, pose) @ twist, numeric, rtol=1e-7, atol=1e-9)


def test_pose_jacobian_against_finite_difference(geometry):
    pose = geometry.home_pose + _OFFSET + np.array([0.01, -0.01, 0.01, 0.05, -0.04, 0.06])
    h = 1e-7
    numeric = np.stack([(inverse_kinematics(geometry, pose + h * e) - inverse_kinematics(geometry, pose - h * e))
                        / (2 * h) for e in np.eye(6)], axis=1)
    np.testing.assert_allclose(pose_jacobian(geometry, pose), numeric, rtol=1e-6, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6),
       st.sampled_from(["newton", "broyden"]))
def test_ik_fk_round_trip(geometry, unit, method):
    pose = geometry.home_pose + _OFFSET + np.array(unit) * _SPAN
    lengths = inverse_kinematics(geometry, pose)
    assert stroke_check(geometry, lengths).within
    fk = forward_kinematics(geometry, lengths, method=method)
    assert fk.converged, fk.reason
    assert fk.residual < 1e-10
    np.testing.assert_allclose(fk.pose, pose, atol=1e-9)


def test_batched_fk_both_methods_agree(geometry):
    rng = np.random.default_rng(7)
    poses = geometry.home_pose + _OFFSET + rng.uniform(-1, 1, (500, 6)) * _SPAN
    lengths = inverse_kinematics(geometry, poses)
    newton = forward_kinematics(geometry, lengths, method="newton")
    broyden = forward_kinematics(geometry, lengths, method="broyden")
    assert newton.all_converged and broyden.all_converged
    assert newton.pose.shape == (500, 6) and newton.iterations.shape == (500,)
    np.testing.assert_allclose(newton.pose, broyden.pose, atol=1e-10)
    np.testing.assert_allclose(newton.pose, poses, atol=1e-10)
    # Newton converges quadratically; inverse Broyden superlinearly: more iterations
    assert broyden.iterations.mean() > newton.iterations.mean()


def test_compiled_and_vm_backends_agree(geometry):
    rng = np.random.default_rng(8)
    q = geometry.home_pose + rng.uniform(-1, 1, (20, 6)) * _SPAN
    lengths = inverse_kinematics(geometry, q + 1e-3)
    vm = _FKFunctions(geometry, "vm")
    auto = _FKFunctions(geometry, "auto")
    for a, b in zip(vm.newton(q, lengths), auto.newton(q, lengths)):
        np.testing.assert_allclose(a, b, rtol=1e-12, atol=1e-15)


def _det_dfdq_numeric(geometry, pose, h=1e-7):
    cols = [(inverse_kinematics(geometry, pose + h * e) - inverse_kinematics(geometry, pose - h * e))
            / (2 * h) for e in np.eye(6)]
    return np.linalg.det(np.stack(cols, axis=1))


def test_never_returns_another_assembly_mode(geometry):
    # far guesses: some solves land in another assembly mode; all of those must be flagged
    rng = np.random.default_rng(1)
    n = 400
    targets = geometry.home_pose + rng.uniform(-1, 1, (n, 6)) * np.array([0.05, 0.05, 0.08, 0.3, 0.3, 0.3])
    guesses = geometry.home_pose + rng.uniform(-1, 1, (n, 6)) * np.array([0.3, 0.3, 0.3, 1.2, 1.2, 1.2])
    lengths = inverse_kinematics(geometry, targets)
    flagged = 0
    for method in ("newton", "broyden"):
        fk = forward_kinematics(geometry, lengths, guess=guesses, method=method)
        for i in range(n):
            if fk.converged[i]:
                assert np.sign(_det_dfdq_numeric(geometry, fk.pose[i])) == \
                    np.sign(_det_dfdq_numeric(geometry, guesses[i]))
                assert fk.residual[i] <= 1e-12
            else:
                assert fk.reason[i]
                flagged += "assembly mode" in fk.reason[i]
    assert flagged > 0  # the check is exercised, not vacuous


def test_tracking_at_1khz_keeps_assembly_mode(geometry, workpiece, design):
    traj = rest_to_rest(workpiece.home_pose, design.targets["extensive"].pose, 3.0, 3.2, 1e-3)
    for poses in workpiece.platform_poses(traj.position):
        lengths = inverse_kinematics(geometry, poses)
        for method in ("newton", "broyden"):
            guess = poses[0]
            for k in range(0, poses.shape[0], 4):
                fk = forward_kinematics(geometry, lengths[k], guess=guess, method=method)
                assert fk.converged, (k, fk.reason)
                np.testing.assert_allclose(fk.pose, poses[k], atol=1e-10)
                assert fk.iterations <= 4
                guess = fk.pose


def test_unassemblable_lengths_fail_cleanly(geometry):
    fk = forward_kinematics(geometry, np.full(6, 0.01))
    assert not fk.converged
    assert "no convergence" in fk.reason[0]
    fk = forward_kinematics(geometry, np.full((3, 6), np.nan), method="broyden")
    assert not np.any(fk.converged) and all(fk.reason)


def test_fk_rejects_bad_arguments(geometry):
    with pytest.raises(ValueError, match="method"):
        forward_kinematics(geometry, geometry.home_lengths, method="secant")
    with pytest.raises(ValueError, match="shape"):
        forward_kinematics(geometry, np.ones(5))


def test_stroke_check_names_the_leg(geometry):
    lengths = geometry.home_lengths.copy()
    lengths[3] += 0.185
    with pytest.raises(KinematicsError, match="leg 4 .*185.000 mm.*window"):
        require_within_stroke(geometry, lengths)
    report = stroke_check(geometry, lengths)
    assert not report.within
    np.testing.assert_allclose(report.margin_extend[3], 0.179 - 0.185)


def test_singularity_is_a_clear_error(geometry):
    # the platform lying in the base plane is the classic singular configuration
    with pytest.raises(KinematicsError, match="singularity"):
        require_well_conditioned(geometry, np.array([0, 0, 1e-9, 0, 0, 0]))
    require_well_conditioned(geometry, geometry.home_pose)


def test_an_iterate_landing_at_the_tolerance_is_still_accepted(geometry):
    """Leg lengths met in a multibody run whose Newton iterate landed at 1.00003e-12 m: within tol by
    CasADi's residual, above it by the numpy re-check (they round differently). FK iterates to tol/2."""
    lengths = np.array([0.3379085191093787, 0.337909253253068, 0.33790865668862746,
                        0.3379092944641225, 0.33790821702198015, 0.337909206683043])
    guess = np.array([3.7462050810700259e-07, -2.4559953701196290e-07, 3.1545999923828066e-01,
                      -1.1857419845995310e-07, -3.3341776841666615e-06, -9.0576784255169684e-06])
    for method in ("newton", "broyden"):
        fk = forward_kinematics(geometry, lengths, guess=guess, method=method)
        assert fk.converged and fk.residual <= 0.5e-12, (method, fk.residual)
        np.testing.assert_allclose(inverse_kinematics(geometry, fk.pose), lengths, atol=1e-12)
