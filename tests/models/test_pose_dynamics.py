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
    """A 2 mm step of one primary motor side, 40 ms of free response compared at every period: the
    pose-coordinate plant (exponential steps) and the Pinocchio assembly (its own trapezoidal steps
    with exact derivatives, at 16 and 32 steps a period and Richardson-extrapolated: its 4-step
    run is itself 0.6 mm off through the transient) agree to 10 micrometres of the legs (measured
    6 um, in the first period: the 2 mm screw offset's jump of the leg to 1.6 mm, 0.4 %) and a
    fraction of a percent of the bushing wrench."""
    from hexalign.models.dynamics import implicit_step  # noqa: PLC0415

    p1, p2 = cell.home_poses
    load = 693.57
    single = StewartDynamics(cell.geometry, cell.masses)
    ff = static_actuator_forces(single, cell.workpiece, p1, p2, load)
    asm = DualAssembly(cell.geometry, cell.workpiece, cell.masses, load, cell.bushing_stiffness, cell.bushing_damping)
    stepper = AssemblyStepper(cell.geometry, cell.workpiece, cell.masses, cell.actuator, cell.bushing_stiffness,
                              cell.bushing_damping, cell.period, 4)
    motor = np.zeros((12, 2))
    motor[0, 0] = 2e-3                       # held there: the screw pulls the leg after it
    periods = 40

    def pinocchio(sub):
        q, v = asm.configuration(p1, p2), np.zeros(asm.model.nv)
        ext, wrench = [], []
        for _ in range(periods):
            for _ in range(sub):
                q, v, _ = implicit_step(asm, q, v, cell.actuator, motor, ff, cell.period / sub, motor)
            ext.append(q[asm.q_index_prismatic])
            wrench.append(asm.bushing(q, v)[0])
        return np.array(ext), np.array(wrench)

    (e16, w16), (e32, w32) = pinocchio(16), pinocchio(32)
    pin_ext, pin_wrench = (4 * e32 - e16) / 3, (4 * w32 - w16) / 3      # trapezoid: error ~ h^2
    x = np.concatenate([p1, p2, np.zeros(12)])[None]
    inf = np.full((1, 1), np.inf)
    free = np.zeros((1, 12))                 # every motor side held where it is
    ext, wrench, operator = [], [], None
    for _ in range(periods):
        x, m_out, _, _, e, _, w, _, _, operator = stepper.advance(x, motor.reshape(1, 24), np.zeros((1, 12)), free,
                                                                  -inf, inf, ff[None], np.array([[load]]), operator)
        np.testing.assert_array_equal(m_out[0], motor.reshape(24))
        ext.append(e[0])
        wrench.append(w[0])
    assert abs(pin_ext[-1, 0]) > 1e-3          # the leg did follow its motor side
    assert np.abs(np.array(ext) - pin_ext).max() < 1e-5
    assert np.abs(np.array(wrench) - pin_wrench).max() < 5e-3 * np.abs(pin_wrench).max()
