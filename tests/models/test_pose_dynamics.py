"""The closed-chain dynamics in pose coordinates against the Pinocchio models (a second method:
Kane's equations on 6 coordinates vs RNEA and constraint dynamics on the constrained tree)."""

from __future__ import annotations

import numpy as np
import pytest

from hexalign.models.dynamics import DualAssembly, StewartDynamics, static_actuator_forces
from hexalign.models.pose_dynamics import AssemblyStepper, PlatformInverseDynamics
from hexalign.verify.reduced_plant import static_servo_forces


def _states(geometry, count, seed=3):
    rng = np.random.default_rng(seed)
    pose = geometry.home_pose + rng.normal(0.0, [0.03, 0.03, 0.03, 0.05, 0.05, 0.05], (count, 6))
    return pose, rng.normal(0.0, 0.3, (count, 6)), rng.normal(0.0, 4.0, (count, 6)), rng.normal(0.0, 2e3, (count, 6))


def test_inverse_dynamics_matches_pinocchio(cell):
    """Axial forces for random poses, rates, accelerations and wrenches: the compiled Kane form
    agrees with Pinocchio's RNEA on the closed tree to round-off (forces of ~1e4 N)."""
    pinocchio = StewartDynamics(cell.geometry, cell.masses)
    compiled = PlatformInverseDynamics(cell.geometry, cell.masses)
    pose, rate, acc, wrench = _states(cell.geometry, 6)
    ours = compiled(pose, rate, acc, wrench)
    for i in range(6):
        reference = pinocchio.inverse_dynamics(pose[i], rate[i], acc[i], wrench[i])[0]
        np.testing.assert_allclose(ours[i], reference, rtol=0, atol=1e-7 * np.abs(reference).max())


def test_static_forces_match_pinocchio(cell):
    """The servo feedforward of the pose-coordinate plant is the Pinocchio plant's."""
    p1, p2 = cell.home_poses
    single = StewartDynamics(cell.geometry, cell.masses)
    pin = static_actuator_forces(single, cell.workpiece, p1, p2, 693.57)

    class _Model:
        geometry, workpiece, masses = cell.geometry, cell.workpiece, cell.masses
        geometries = cell.geometries

    ours = static_servo_forces(_Model, p1[None], p2[None], np.array([693.57]))[0]
    np.testing.assert_allclose(ours, pin, rtol=1e-10, atol=1e-6)


def test_assembly_at_rest_stays_at_rest(cell):
    """Held at its static feedforward with the motor sides at zero, the assembly does not move:
    the Kane gravity terms balance the Pinocchio static forces (any mismatch would drive it at
    about (force error) / (servo stiffness))."""
    p1, p2 = cell.home_poses
    single = StewartDynamics(cell.geometry, cell.masses)
    ff = static_actuator_forces(single, cell.workpiece, p1, p2, 1387.14)[None]
    stepper = AssemblyStepper(cell.geometry, cell.workpiece, cell.masses, cell.actuator, cell.bushing_stiffness,
                              cell.bushing_damping, cell.period, 4)
    x = np.concatenate([p1, p2, np.zeros(12)])[None]
    motor = np.zeros((1, 24))
    inf = np.full((1, 1), np.inf)
    for _ in range(200):
        x, motor, *_ = stepper.advance(x, motor, np.zeros((1, 12)), np.ones((1, 12)), -inf, inf, ff,
                                       np.array([[1387.14]]))
    assert np.abs(x[0, :12] - np.concatenate([p1, p2])).max() < 1e-12
    assert np.abs(x[0, 12:]).max() < 1e-10


def test_stepper_follows_pinocchio_free_response(cell):
    """A 2 mm step of one primary motor side, 100 ms of free response compared at every period: the
    pose-coordinate plant and the Pinocchio assembly (its own trapezoidal steps with exact
    derivatives) agree through the transient to a few micrometres of the legs and a fraction of a
    percent of the bushing wrench."""
    from hexalign.models.dynamics import implicit_step  # noqa: PLC0415

    p1, p2 = cell.home_poses
    load, sub = 693.57, 4
    single = StewartDynamics(cell.geometry, cell.masses)
    ff = static_actuator_forces(single, cell.workpiece, p1, p2, load)
    asm = DualAssembly(cell.geometry, cell.workpiece, cell.masses, load, cell.bushing_stiffness, cell.bushing_damping)
    stepper = AssemblyStepper(cell.geometry, cell.workpiece, cell.masses, cell.actuator, cell.bushing_stiffness,
                              cell.bushing_damping, cell.period, sub)
    q, v = asm.configuration(p1, p2), np.zeros(asm.model.nv)
    x = np.concatenate([p1, p2, np.zeros(12)])[None]
    motor = np.zeros((12, 2))
    motor[0, 0] = 2e-3                       # held there: the screw pulls the leg after it
    inf = np.full((1, 1), np.inf)
    free = np.zeros((1, 12))                 # every motor side held where it is
    worst_ext, worst_wrench, peak_wrench = 0.0, 0.0, 0.0
    for _ in range(100):                     # compared at every period, through the transient
        for _ in range(sub):
            q, v, _ = implicit_step(asm, q, v, cell.actuator, motor, ff, cell.period / sub, motor)
        x, m_out, _, _, ext, _, wrench, _, _, _ = stepper.advance(x, motor.reshape(1, 24), np.zeros((1, 12)), free,
                                                                -inf, inf, ff[None], np.array([[load]]))
        np.testing.assert_array_equal(m_out[0], motor.reshape(24))
        pin_wrench = asm.bushing(q, v)[0]
        worst_ext = max(worst_ext, np.abs(ext[0] - q[asm.q_index_prismatic]).max())
        worst_wrench = max(worst_wrench, np.abs(wrench[0] - pin_wrench).max())
        peak_wrench = max(peak_wrench, np.abs(pin_wrench).max())
    assert abs(q[asm.q_index_prismatic][0]) > 1e-3          # the leg did follow its motor side
    # measured: 1.5 um and 0.17 % (the W-method's stiff-only Jacobian against Pinocchio's exact one);
    # implicit Euler in either integrator misses by 0.6 mm and 90 %
    assert worst_ext < 5e-6
    assert worst_wrench < 5e-3 * peak_wrench
