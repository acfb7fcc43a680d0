"""Geometry against the layout reading of docs/readings.md §2 and closed forms."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hexalign.models.geometry import euler_zyx, pose_to_transform, rotation_zyx, transform_to_pose


def _polar_deg(points):
    return np.rad2deg(np.arctan2(points[:, 1], points[:, 0])) % 360


def test_layout_matches_spec_reading(geometry):
    # docs/readings.md §2: a_i at 80, 100, 200, 220, 320, 340 deg; b_i at 45, 135, 165, 255, 285, 15 deg
    np.testing.assert_allclose(_polar_deg(geometry.moving_points), [80, 100, 200, 220, 320, 340])
    np.testing.assert_allclose(_polar_deg(geometry.fixed_points), [45, 135, 165, 255, 285, 15])
    np.testing.assert_allclose(np.linalg.norm(geometry.moving_points, axis=1), 0.125)
    np.testing.assert_allclose(np.linalg.norm(geometry.fixed_points, axis=1), 0.200)


def test_rotation_is_eq1_product_of_elementary_rotations():
    phi, theta, big_phi = 0.3, -0.7, 1.1
    c, s = np.cos, np.sin
    rx = np.array([[1, 0, 0], [0, c(phi), -s(phi)], [0, s(phi), c(phi)]])
    ry = np.array([[c(theta), 0, s(theta)], [0, 1, 0], [-s(theta), 0, c(theta)]])
    rz = np.array([[c(big_phi), -s(big_phi), 0], [s(big_phi), c(big_phi), 0], [0, 0, 1]])
    np.testing.assert_allclose(rotation_zyx([phi, theta, big_phi]), rz @ ry @ rx, atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-1.5, 1.5), min_size=3, max_size=3))
def test_euler_round_trip(angles):
    angles = np.array(angles)
    np.testing.assert_allclose(euler_zyx(rotation_zyx(angles)), angles, atol=1e-9)


def test_pose_transform_round_trip_batched():
    rng = np.random.default_rng(3)
    poses = rng.uniform(-1, 1, (50, 6))
    np.testing.assert_allclose(transform_to_pose(pose_to_transform(poses)), poses, atol=1e-12)


def test_workpiece_home_puts_both_platforms_at_home(geometry, workpiece):
    primary, secondary = workpiece.platform_poses(workpiece.home_pose)
    np.testing.assert_allclose(primary, [0, 0, 0.3154599, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(secondary, [0, 0, 0.3154599, 0, 0, 0], atol=1e-12)


def test_workpiece_pose_recovered_from_primary(workpiece, design):
    target = design.targets["extensive"].pose
    primary, _ = workpiece.platform_poses(target)
    np.testing.assert_allclose(workpiece.workpiece_pose_from_primary(primary), target, atol=1e-12)


def test_secondary_pose_is_rigid_offset(workpiece, design):
    # the two attachment frames are 1300 mm apart along the workpiece x axis
    target = design.targets["medium"].pose
    primary, secondary = workpiece.platform_poses(target)
    p_world = primary[:3] + workpiece.primary_base
    s_world = secondary[:3] + workpiece.secondary_base
    x_axis = rotation_zyx(target[3:])[:, 0]
    np.testing.assert_allclose(s_world - p_world, 1.3 * x_axis, atol=1e-12)
    np.testing.assert_allclose(primary[3:], secondary[3:], atol=1e-12)


def test_euler_rate_derivative_is_the_time_derivative():
    from hexalign.models.geometry import euler_rate_matrix, euler_rate_matrix_dot

    rng = np.random.default_rng(3)
    angles, rates = rng.uniform(-1.2, 1.2, (20, 3)), rng.normal(size=(20, 3))
    h = 1e-6
    numeric = (euler_rate_matrix(angles + h * rates) - euler_rate_matrix(angles - h * rates)) / (2 * h)
    np.testing.assert_allclose(euler_rate_matrix_dot(angles, rates), numeric, atol=1e-8)


def test_rotation_vector_matches_pinocchio_log3():
    import pinocchio as pin

    from hexalign.models.coupling import rotation_vector

    rng = np.random.default_rng(4)
    for angles in rng.uniform(-3.0, 3.0, (50, 3)):
        rot = rotation_zyx(angles)
        np.testing.assert_allclose(rotation_vector(rot), pin.log3(rot), atol=1e-10)


def test_cross_is_numpys_to_the_bit():
    """The loop's cross product (without np.cross's axis handling) gives np.cross's numbers exactly."""
    from hexalign.models.geometry import cross

    rng = np.random.default_rng(3)
    for shape_a, shape_b in (((5, 6, 3), (5, 6, 3)), ((4, 1, 3), (4, 6, 3)), ((3,), (3,))):
        a = rng.normal(size=shape_a) * 10.0 ** rng.uniform(-6, 6, size=shape_a)
        b = rng.normal(size=shape_b)
        np.testing.assert_array_equal(cross(a, b), np.cross(a, b))
