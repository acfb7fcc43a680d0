"""The leg-force observer (models.observer) and the grasp-map split (models.coupling), against
Pinocchio's closed-chain inverse dynamics and closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from hexalign.models.coupling import grasp_map, split_wrenches, transport
from hexalign.models.dynamics import StewartDynamics, static_actuator_forces
from hexalign.models.geometry import rotation_zyx
from hexalign.models.observer import LegForceObserver, load_wrench_from_forces
from hexalign.design.cell import build_cell

GRAVITY = 9.80665


@pytest.fixture(scope="module")
def dynamics(design, geometry):
    return StewartDynamics(geometry, build_cell(design).masses)


def test_load_wrench_is_recovered_from_inverse_dynamics_in_motion(dynamics, geometry):
    rng = np.random.default_rng(4)
    for _ in range(3):
        pose = geometry.home_pose + np.concatenate([rng.uniform(-0.02, 0.02, 3), rng.uniform(-0.05, 0.05, 3)])
        rate, acc = rng.normal(0, 0.05, 6), rng.normal(0, 2.0, 6)
        wrench = rng.normal(0, 500.0, 6)
        tau, _ = dynamics.inverse_dynamics(pose, rate, acc, wrench)   # RNEA + closure solve
        np.testing.assert_allclose(load_wrench_from_forces(dynamics, pose, rate, acc, tau), wrench,
                                   atol=1e-8 * np.abs(wrench).max())


def test_split_plant_share_is_squeeze_free_and_moore_penrose_is_not(workpiece):
    centre = workpiece.home_centre
    points = np.array([centre + workpiece.primary_attachment, centre + workpiece.secondary_attachment])
    mass = 693.5706
    # the weld holds the box at rest: the primary applies m g up and the moment of the lever arm
    hold = transport(np.array([0, 0, mass * GRAVITY, 0, 0, 0]), centre - points[0])
    wrenches = np.array([hold, np.zeros(6)])
    resultant, internal = split_wrenches(wrenches, centre, points, share="plant")
    np.testing.assert_allclose(resultant, [0, 0, mass * GRAVITY, 0, 0, 0], atol=1e-9)
    np.testing.assert_allclose(internal, 0.0, atol=1e-9)
    _, internal_mp = split_wrenches(wrenches, centre, points, share="moore-penrose")
    assert np.abs(internal_mp[1, 2]) > 0.4 * mass * GRAVITY   # half the weight called "internal"
    # any internal part lies in the null space of the grasp map; the secondary's wrench is internal
    rng = np.random.default_rng(1)
    random = rng.normal(0, 100, (2, 6))
    for share in ("plant", "moore-penrose"):
        res, inner = split_wrenches(random, centre, points, share=share)
        np.testing.assert_allclose(grasp_map(centre, points) @ inner.reshape(12), 0.0, atol=1e-9)
        np.testing.assert_allclose(grasp_map(centre, points) @ random.reshape(12), res, atol=1e-9)
    np.testing.assert_allclose(split_wrenches(random, centre, points)[1][1], random[1], atol=1e-9)


def _bushing_load(dynamics, workpiece, target, mass, f_mea):
    """A bushing wrench ``f_mea`` (bushing-frame axes = workpiece axes) on the secondary, its reaction on
    the workpiece carried by the weld: the wrench on the secondary (world axes) and the primary's static
    axial forces (6,) holding the workpiece of ``mass`` kg at ``target`` under it."""
    p1, p2 = workpiece.platform_poses(target)
    rot = rotation_zyx(target[3:])
    on_secondary = np.concatenate([rot @ f_mea[:3], rot @ f_mea[3:]])
    o1, o2 = workpiece.primary_base + p1[:3], workpiece.secondary_base + p2[:3]
    static = static_actuator_forces(dynamics, workpiece, p1, p2, mass)
    # the weld applies on_secondary at o2 to the workpiece; the workpiece pushes back on the primary
    extra = -transport(on_secondary, o2 - o1)
    return on_secondary, static[:6] + dynamics.inverse_dynamics(p1, wrench=extra)[0] - dynamics.inverse_dynamics(p1)[0]


def test_observer_at_rest_and_under_a_bushing_wrench(design, geometry, workpiece, dynamics):
    mass = design.loads["medium"]
    target = workpiece.home_pose + np.array([0.004, -0.003, 0.02, 0.03, -0.02, 0.04])
    p1, p2 = workpiece.platform_poses(target)
    ext = np.concatenate([np.linalg.norm(rotation_zyx(p[3:]) @ geometry.moving_points.T + p[:3, None]
                                         - geometry.fixed_points.T, axis=0) for p in (p1, p2)])
    ext = ext - np.tile(geometry.home_lengths, 2)
    obs = LegForceObserver(geometry, workpiece, build_cell(design).masses, 1e-3)
    rest = obs.update(ext, np.zeros(12), static_actuator_forces(dynamics, workpiece, p1, p2, mass))
    np.testing.assert_allclose(rest.resultant[:3], [0, 0, mass * GRAVITY], atol=1e-6)
    np.testing.assert_allclose(rest.resultant[3:], 0.0, atol=1e-6)
    np.testing.assert_allclose(rest.bushing_wrench, 0.0, atol=1e-6)
    np.testing.assert_allclose(rest.platform_poses, [p1, p2], atol=1e-10)
    # a bushing wrench on the secondary, its reaction on the workpiece carried by the weld:
    # the observer returns it from the legs alone
    f_mea = np.array([800.0, -1500.0, 2500.0, 40.0, -60.0, 25.0])
    on_secondary, tau1 = _bushing_load(dynamics, workpiece, target, mass, f_mea)
    tau2 = dynamics.inverse_dynamics(p2, wrench=on_secondary)[0]
    est = LegForceObserver(geometry, workpiece, build_cell(design).masses, 1e-3).update(
        ext, np.zeros(12), np.concatenate([tau1, tau2]))
    np.testing.assert_allclose(est.bushing_wrench, f_mea, atol=1e-6)
    np.testing.assert_allclose(est.resultant[:3], [0, 0, mass * GRAVITY], atol=1e-6)


def test_observer_in_motion_removes_the_platforms_inertia(design, geometry, workpiece, dynamics):
    """Two samples of a moving secondary (rates change between them): the bushing wrench comes back
    exactly only if the observer subtracts the platform's and legs' inertia at the sampled acceleration."""
    from hexalign.models.kinematics import pose_jacobian

    period, mass = 1e-3, design.loads["medium"]
    target = workpiece.home_pose + np.array([0.002, 0.001, 0.01, -0.02, 0.01, 0.03])
    p1, p2 = workpiece.platform_poses(target)
    ext = np.concatenate([np.linalg.norm(rotation_zyx(p[3:]) @ geometry.moving_points.T + p[:3, None]
                                         - geometry.fixed_points.T, axis=0) for p in (p1, p2)])
    ext = ext - np.tile(geometry.home_lengths, 2)
    rate_before = np.array([0.03, -0.02, 0.05, 0.1, -0.05, 0.08])
    rate_now = rate_before + period * np.array([1.5, -2.0, 3.0, 6.0, -4.0, 5.0])   # accelerations 1.5 .. 6
    acc = (rate_now - rate_before) / period
    f_mea = np.array([300.0, -900.0, 1200.0, 20.0, -35.0, 15.0])
    on_secondary, tau1 = _bushing_load(dynamics, workpiece, target, mass, f_mea)
    tau2 = dynamics.inverse_dynamics(p2, rate_now, acc, on_secondary)[0]
    jp = pose_jacobian(geometry, p2)
    obs = LegForceObserver(geometry, workpiece, build_cell(design).masses, period)
    obs.update(ext, np.concatenate([np.zeros(6), jp @ rate_before]), np.concatenate([tau1, tau2]))
    est = obs.update(ext, np.concatenate([np.zeros(6), jp @ rate_now]), np.concatenate([tau1, tau2]))
    np.testing.assert_allclose(est.bushing_wrench, f_mea, atol=1e-6)
    # the inertial part is far above that tolerance: the test would see it dropped
    moving = dynamics.inverse_dynamics(p2, rate_now, acc)[0] - dynamics.inverse_dynamics(p2)[0]
    assert np.abs(moving).max() > 10.0


def test_compiled_update_matches_the_numpy_reference(design):
    """A moving, loaded sequence of leg samples: the compiled update (warm Newton FK, pose rates,
    inverse dynamics, split in one call) and update_reference (FK to convergence, numpy split) agree
    to round-off, step after step (the second step on uses the backward-difference acceleration)."""
    from hexalign.design.cell import build_cell
    from hexalign.models.observer import LegForceObserver

    cell = build_cell(design)
    compiled = LegForceObserver(cell.geometry, cell.workpiece, cell.masses, cell.period)
    reference = LegForceObserver(cell.geometry, cell.workpiece, cell.masses, cell.period)
    rng = np.random.default_rng(4)
    ext, rate = np.zeros(12), np.zeros(12)
    for k in range(20):
        rate = rate + rng.normal(0, 0.01, 12)
        ext = ext + rate * cell.period + rng.normal(0, 2e-6, 12)
        forces = 1e4 + rng.normal(0, 500.0, 12)
        a, b = compiled.update(ext, rate, forces), reference.update_reference(ext, rate, forces)
        np.testing.assert_allclose(a.platform_poses, b.platform_poses, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.bushing_wrench, b.bushing_wrench, rtol=0, atol=1e-7 * np.abs(b.bushing_wrench).max())
        np.testing.assert_allclose(a.resultant, b.resultant, rtol=0, atol=1e-7 * np.abs(b.resultant).max())
