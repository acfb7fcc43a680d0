"""The linearised assembly against the nonlinear Pinocchio assembly, and against rigid legs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pinocchio as pin
import pytest
import scipy.linalg as sla

from hexalign.models.actuator import servo_force
from hexalign.models.dynamics import DualAssembly, StewartDynamics, static_actuator_forces
from hexalign.models.linear_assembly import LinearisationError, closure_basis, linearise_assembly
from hexalign.synthesis.certificate import cell_loop_parts

LIGHT = 346.7853


@pytest.fixture(scope="module")
def setup(cell):
    asm = DualAssembly(cell.geometry, cell.workpiece, cell.masses, LIGHT, cell.bushing_stiffness,
                       cell.bushing_damping)
    single = StewartDynamics(cell.geometry, cell.masses)
    p1, p2 = cell.workpiece.platform_poses(cell.workpiece.home_pose)
    return asm, single, p1, p2


def test_closure_basis_moves_the_legs_and_keeps_the_closures(setup):
    asm, _, p1, p2 = setup
    q = asm.configuration(p1, p2)
    basis = closure_basis(asm, q)
    jc = pin.getConstraintsJacobian(asm.model, asm.data, asm.constraints, asm.constraint_datas)
    assert np.abs(jc @ basis).max() <= 1e-9 * np.abs(basis).max()
    np.testing.assert_allclose(basis[asm.v_index_prismatic], np.eye(12), atol=1e-12)


def test_linearisation_predicts_the_nonlinear_assembly(cell, setup):
    """A 0.1 um leg perturbation with the servos running: RK4 of the nonlinear constrained dynamics
    (20 us steps) against exp(A t) of the linearisation over 4 ms."""
    asm, single, p1, p2 = setup
    act = cell.actuator
    lin = linearise_assembly(asm, single, act, p1, p2, LIGHT)
    feedforward = static_actuator_forces(single, cell.workpiece, p1, p2, LIGHT)
    dz = np.random.default_rng(1).standard_normal(12) * 1e-7
    idx_q, idx_v = asm.q_index_prismatic, asm.v_index_prismatic
    z0 = lin.q0[idx_q].copy()
    u_rest = act.a2 / act.b0 * z0                 # the command that holds the motors at the legs
    motor_a = np.array([[0.0, 1.0], [-act.a2 / act.a0, -act.a1 / act.a0]])

    def rates(q, v, motor):
        force = servo_force(act, motor, q[idx_q], v[idx_v]) + feedforward
        dm = motor @ motor_a.T
        dm[:, 1] += act.b0 / act.a0 * u_rest
        return asm.forward_dynamics(q, v, force)[0], dm

    q, v = pin.integrate(asm.model, lin.q0, lin.basis @ dz), np.zeros(asm.model.nv)
    motor = np.stack([z0, np.zeros(12)], axis=1)
    h, steps = 2e-5, 200
    for _ in range(steps):
        a1, m1 = rates(q, v, motor)
        a2, m2 = rates(pin.integrate(asm.model, q, 0.5 * h * v), v + 0.5 * h * a1, motor + 0.5 * h * m1)
        v2 = v + 0.5 * h * a1
        a3, m3 = rates(pin.integrate(asm.model, q, 0.5 * h * v2), v + 0.5 * h * a2, motor + 0.5 * h * m2)
        v3 = v + 0.5 * h * a2
        v4 = v + h * a3
        a4, m4 = rates(pin.integrate(asm.model, q, h * v3), v4, motor + h * m3)
        q = pin.integrate(asm.model, q, h / 6 * (v + 2 * v2 + 2 * v3 + v4))
        v = v + h / 6 * (a1 + 2 * a2 + 2 * a3 + a4)
        motor = motor + h / 6 * (m1 + 2 * m2 + 2 * m3 + m4)
    x0 = np.zeros(48)
    x0[:12] = dz
    predicted = lin.c_extension @ sla.expm(lin.a * h * steps) @ x0
    moved = q[idx_q] - z0
    assert np.abs(moved - dz).max() > 0.1 * np.abs(dz).max()          # the legs did move
    np.testing.assert_allclose(moved, predicted, rtol=0, atol=1e-4 * np.abs(dz).max())


def test_at_rest_under_the_feedforward(cell, setup):
    asm, single, p1, p2 = setup
    lin = linearise_assembly(asm, single, cell.actuator, p1, p2, LIGHT)
    assert lin.rest_residual <= 1e-8


def test_stiff_screws_approach_the_rigid_drive_loop(design, cell, controller):
    """As the screw stiffens, the multibody loop's slowest mode tends to the rigid-drive loop's."""
    from hexalign.synthesis.certificate import compensation_loop, spectral_radius
    from hexalign.synthesis.multibody_certificate import multibody_loop
    from hexalign.certification import MultibodyCell

    rigid = spectral_radius(compensation_loop(cell_loop_parts(cell, controller)))
    gaps = []
    for stiffness in (2e9, 1e11):
        stiff = dataclasses.replace(design, actuator=dataclasses.replace(design.actuator, servo_stiffness=stiffness))
        parts, _ = MultibodyCell(stiff, controller, None).parts("light", cell.workpiece.home_pose, "home")
        gaps.append(abs(spectral_radius(multibody_loop(parts)) - rigid))
    # the slowest mode (the admittance and the H-infinity slow pole, time constant ~68 ms) within 0.1 % of
    # its distance to the unit circle; the rest of the gap is what rigid drives leave out (leg inertia)
    assert gaps[1] <= 1e-3 * (1 - rigid) and gaps[1] < gaps[0], gaps


def test_a_singular_pose_is_refused(cell, setup):
    asm, single, p1, _ = setup
    flat = np.array([0.0, 0.0, 0.0, 0.0, 0.0, 0.0])       # the secondary's platform in its base plane
    with pytest.raises(LinearisationError, match="singular"):
        linearise_assembly(asm, single, cell.actuator, p1, flat, LIGHT)


def test_linear_observer_reads_the_bushing_wrench_at_a_static_offset(cell, setup):
    """Held servo commands: the linearised assembly settles (x = -A^-1 B u) with the legs loaded; the
    linearised leg-force observer, fed the settled extensions and axial forces (rates zero), gives the
    assembly's own bushing wrench (Pinocchio's closed chain on one side, the observer's inverse
    dynamics and grasp split on the other)."""
    from hexalign.models.kinematics import inverse_kinematics
    from hexalign.models.observer import linearise_observer

    asm, single, p1, p2 = setup
    lin = linearise_assembly(asm, single, cell.actuator, p1, p2, LIGHT)
    g = cell.geometry
    rest = np.concatenate([inverse_kinematics(g, p) - g.home_lengths for p in (p1, p2)])
    obs = linearise_observer(g, cell.workpiece, cell.masses, cell.period, rest,
                             static_actuator_forces(single, cell.workpiece, p1, p2, LIGHT))
    u = np.zeros(12)
    u[6:] = 1e-6 * np.array([1.0, -0.5, 0.8, 0.3, -1.0, 0.6])       # the secondary squeezes the bushing
    x = -np.linalg.solve(lin.a, lin.b @ u)
    wrench = lin.c_wrench @ x
    estimate = obs.extension @ (lin.c_extension @ x) + obs.force @ (lin.c_force @ x)
    assert np.abs(wrench).max() > 1.0                                # newtons
    np.testing.assert_allclose(estimate, wrench, atol=1e-6 * np.abs(wrench).max())
