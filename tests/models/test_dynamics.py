"""Pinocchio closed-chain dynamics of one platform against virtual work, Newton and energy."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from hexalign.models.dynamics import Masses, StewartDynamics
from hexalign.models.kinematics import inverse_kinematics, jacobian, pose_jacobian
from hexalign.design.cell import build_cell

G = 9.80665
TABLE2_ROT_STIFFNESS = 8.73e6 * 1e-3 * 180 / np.pi  # Table 2: 8.73e6 N mm/deg, in N m/rad
POSE_OFFSET = np.array([0.01, -0.005, 0.05, 0.03, -0.02, 0.04])


@pytest.fixture(scope="module")
def massless(geometry):
    return StewartDynamics(geometry, Masses(25.0, 0.0, 0.0))


@pytest.fixture(scope="module")
def heavy_legs(geometry):
    return StewartDynamics(geometry, Masses(25.0, 3.0, 3.0))


def test_configuration_closes_the_chain(geometry, heavy_legs):
    pose = geometry.home_pose + POSE_OFFSET
    q = heavy_legs.configuration(pose)
    assert heavy_legs.closure_error(q) < 1e-12
    np.testing.assert_allclose(heavy_legs.extensions(q), inverse_kinematics(geometry, pose) - geometry.home_lengths,
                               atol=1e-14)
    np.testing.assert_allclose(heavy_legs.platform_pose(q), pose, atol=1e-14)


@pytest.mark.parametrize("seed", range(3))
def test_static_massless_legs_is_virtual_work(geometry, massless, seed):
    rng = np.random.default_rng(seed)
    pose = geometry.home_pose + POSE_OFFSET * rng.uniform(-1, 1, 6)
    wrench = rng.normal(size=6) * np.array([50, 50, 50, 5, 5, 5])
    tau, _ = massless.inverse_dynamics(pose, wrench=wrench)
    weight = np.array([0, 0, -25.0 * G, 0, 0, 0])
    # virtual work: J^T tau + applied wrench = 0 at rest (J of eq. 3)
    np.testing.assert_allclose(tau, np.linalg.solve(jacobian(geometry, pose).T, -(wrench + weight)), rtol=1e-9)


def test_static_with_leg_masses_is_energy_gradient(geometry, heavy_legs):
    """At rest the actuators' virtual work balances the potential energy: (dl/dq)^T tau = dV/dq,
    with dV/dq by finite differences of the mechanism's potential energy."""
    pose = geometry.home_pose + POSE_OFFSET
    tau, _ = heavy_legs.inverse_dynamics(pose)
    h = 1e-6
    grad = np.array([(pin.computePotentialEnergy(heavy_legs.model, heavy_legs.data, heavy_legs.configuration(pose + h * e))
                      - pin.computePotentialEnergy(heavy_legs.model, heavy_legs.data, heavy_legs.configuration(pose - h * e)))
                     / (2 * h) for e in np.eye(6)])
    np.testing.assert_allclose(pose_jacobian(geometry, pose).T @ tau, grad, rtol=1e-6, atol=1e-6)
    # the legs' own weight changes the forces against the massless-leg solution
    weight = np.array([0, 0, -25.0 * G, 0, 0, 0])
    assert not np.allclose(tau, np.linalg.solve(jacobian(geometry, pose).T, -weight), rtol=1e-3)


def test_inverse_then_forward_dynamics(geometry, heavy_legs):
    pose = geometry.home_pose + POSE_OFFSET
    rate = np.array([0.01, 0.02, -0.01, 0.05, -0.03, 0.02])
    acc = np.array([0.1, -0.2, 0.3, 0.5, 0.4, -0.3])
    tau, _ = heavy_legs.inverse_dynamics(pose, rate, acc)
    q = heavy_legs.configuration(pose)
    v = heavy_legs.velocity(q, rate, pose)
    expected = heavy_legs.acceleration(q, v, pose, rate, acc)
    np.testing.assert_allclose(heavy_legs.forward_dynamics(q, v, tau), expected, atol=1e-8)


def test_passive_run_conserves_energy(geometry):
    dyn = StewartDynamics(geometry, Masses(25.0, 3.0, 3.0), gravity=0.0)
    pose = geometry.home_pose + POSE_OFFSET
    q = dyn.configuration(pose)
    v = dyn.velocity(q, np.array([0.02, -0.01, 0.03, 0.1, -0.05, 0.08]), pose)
    run = dyn.simulate(q, v, np.zeros(6), duration=1.0, step=1e-3)
    drift = np.abs(run.energy - run.energy[0]).max() / run.energy[0]
    assert drift < 1e-4
    assert run.closure_error.max() < 1e-9


@pytest.fixture(scope="module")
def assembly(design, geometry, workpiece):
    from hexalign.models.dynamics import DualAssembly

    return DualAssembly(geometry, workpiece, build_cell(design).masses, design.condition(6).mass,
                        design.bushing.stiffness, design.bushing.damping)


def test_assembly_at_rest_weld_carries_the_workpiece(design, geometry, workpiece, assembly):
    from hexalign.models.dynamics import static_actuator_forces

    mass = design.condition(6).mass
    p1, p2 = workpiece.platform_poses(workpiece.home_pose)
    q = assembly.configuration(p1, p2)
    v = np.zeros(assembly.model.nv)
    forces = static_actuator_forces(StewartDynamics(geometry, build_cell(design).masses), workpiece, p1, p2, mass)
    acc, weld, bushing = assembly.forward_dynamics(q, v, forces)
    assert np.abs(acc).max() < 1e-8                    # the single-platform statics hold it still
    np.testing.assert_allclose(bushing, 0.0, atol=1e-9)  # no mismatch, no bushing force
    # the weld carries the weight, and its moment about the attachment (centre 650 mm along x)
    np.testing.assert_allclose(weld[:3], [0, 0, mass * G], atol=1e-6)
    np.testing.assert_allclose(weld[3:], [0, -mass * G * 0.65, 0], atol=1e-5)


def test_assembly_bushing_mismatch(workpiece, assembly):
    p1, p2 = workpiece.platform_poses(workpiece.home_pose)
    v = np.zeros(assembly.model.nv)
    wrench, _ = assembly.bushing(assembly.configuration(p1, p2 + np.array([0.001, 0, 0, 0, 0, 0])), v)
    np.testing.assert_allclose(wrench, [-3.5e4, 0, 0, 0, 0, 0], atol=1e-6)
    wrench, _ = assembly.bushing(assembly.configuration(p1, p2 + np.array([0, 0, 0, 0, 0, 1e-3])), v)
    np.testing.assert_allclose(wrench[5], -TABLE2_ROT_STIFFNESS * 1e-3, rtol=1e-6)


def test_assembly_short_run_keeps_closure(design, geometry, workpiece, assembly):
    from hexalign.models.dynamics import static_actuator_forces

    p1, p2 = workpiece.platform_poses(workpiece.home_pose)
    q = assembly.configuration(p1, p2 + np.array([0.0002, 0, 0, 0, 0, 0]))
    forces = static_actuator_forces(StewartDynamics(geometry, build_cell(design).masses), workpiece, p1, p2,
                                    design.condition(6).mass)
    run = assembly.simulate(q, np.zeros(assembly.model.nv), forces, duration=0.02, step=2e-4)
    assert run.closure_error.max() < 1e-9 and np.all(np.isfinite(run.q))


def test_relative_jacobian_is_the_bushing_twist(workpiece, assembly):
    p1, p2 = workpiece.platform_poses(workpiece.home_pose)
    q = assembly.configuration(p1, p2 + np.array([0.0003, -0.0002, 0.0001, 0.001, 0, -0.001]))
    v = np.random.default_rng(4).normal(size=assembly.model.nv) * 0.01
    with_v, _ = assembly.bushing(q, v)
    without, _ = assembly.bushing(q, np.zeros_like(v))
    np.testing.assert_allclose(with_v - without, -assembly.d_b * (assembly.relative_jacobian(q) @ v),
                               rtol=1e-9, atol=1e-9)


def test_implicit_step_is_stable_at_the_control_period(design, geometry, workpiece, assembly):
    from hexalign.models.dynamics import implicit_step, static_actuator_forces

    p1, p2 = workpiece.platform_poses(workpiece.home_pose)
    q = assembly.configuration(p1, p2 + np.array([0.0002, 0, 0, 0, 0, 0]))
    v = np.zeros(assembly.model.nv)
    forces = static_actuator_forces(StewartDynamics(geometry, build_cell(design).masses), workpiece, p1, p2,
                                    design.condition(6).mass)
    start, _ = assembly.bushing(q, v)
    act = design.actuator
    for _ in range(300):  # 0.3 s at 1 ms, a step at which explicit RK4 diverges
        q, v, _ = implicit_step(assembly, q, v, act, np.zeros((12, 2)), forces, 1e-3)
    end, _ = assembly.bushing(q, v)
    assert np.all(np.isfinite(q))
    assert np.abs(end).max() < 0.01 * np.abs(start).max()   # the screws take up the mismatch
