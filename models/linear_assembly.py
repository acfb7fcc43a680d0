"""The two-platform assembly with its servo drives, linearised at rest (continuous time, minimal state).

The Pinocchio assembly (:class:`models.dynamics.DualAssembly`: both platforms with their legs, the
workpiece welded to the primary, the bushing to the secondary) has 54 velocity coordinates and 42
closure constraints; its 12 degrees of freedom are the 12 leg extensions z. The closures are
eliminated by the basis N of the constraint Jacobian's null space parametrised by the extensions
(``[J_c; S] N = [0; I]``, S the selection of the prismatic joints), so a motion dz, dz' of the legs
moves the assembly by dq = N dz, dv = N dz'. Each leg's servo (docs/readings.md §7) is the cylinder
G(s) on the motor side (state: motor extension and rate, driven by the command u) tied to the leg by
the screw: f = k_s (motor - z) + d_s (motor' - z') on top of the drive's static load feedforward.

Linearised at the rest configuration of two platform poses, where the feedforward holds the
assembly with the bushing unloaded:

    x = [dz (12); dz' (12); motor_1, motor_1', ..., motor_12, motor_12' (24)],   x' = A x + B u,

with outputs the leg extensions and rates, the servo (axial leg) forces and the bushing wrench
(bushing frame). The mechanical
part comes from Pinocchio's constraint-dynamics derivatives (tangent space, closures included),
the bushing's generalised force from ``-J^T K J`` and ``-J^T D J`` with J the relative Jacobian of
the bushing frames (exact at an unloaded bushing).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from .dynamics import DualAssembly, StewartDynamics, static_actuator_forces
from .errors import HexalignError

__all__ = ["AssemblyLinearisation", "LinearisationError", "linearise_assembly", "closure_basis",
           "closure_error", "body_energy_shares"]


class LinearisationError(HexalignError):
    """The assembly cannot be linearised at the requested poses (singular closure, not at rest)."""


@dataclass(frozen=True)
class AssemblyLinearisation:
    """The linearised assembly with its drives (SI).

    Attributes
    ----------
    a : ndarray (48, 48)
        Continuous state matrix, 1/s; state as in the module docstring.
    b : ndarray (48, 12)
        Input: the twelve servo commands u (m), primary legs 0-5, secondary 6-11.
    c_extension : ndarray (12, 48)
        Leg extensions dz, m.
    c_wrench : ndarray (6, 48)
        Bushing wrench on the secondary in the bushing frame (N, N m).
    c_force : ndarray (12, 48)
        Deviation of the servo forces (the legs' axial forces) from the feedforward, N.
    basis : ndarray (nv, 12)
        N: assembly velocities of unit leg rates.
    q0 : ndarray (nq,)
        The configuration linearised at.
    rest_residual : float
        Largest acceleration of the assembly at q0 under the feedforward (m/s^2 or rad/s^2): how
        far q0 is from rest.
    """

    a: np.ndarray
    b: np.ndarray
    c_extension: np.ndarray
    c_wrench: np.ndarray
    c_force: np.ndarray
    basis: np.ndarray
    q0: np.ndarray
    rest_residual: float

    @property
    def states(self) -> int:
        return self.a.shape[0]

    @property
    def c_rate(self) -> np.ndarray:
        """Leg extension rates dz' (12, 48), m/s."""
        out = np.zeros((12, self.states))
        out[:, 12:24] = np.eye(12)
        return out


def closure_basis(asm: DualAssembly, q: np.ndarray) -> np.ndarray:
    """N (nv, 12): the assembly velocities for unit leg extension rates (closures kept).

    Raises
    ------
    LinearisationError
        When the closures and the leg extensions do not determine the assembly (a singular pose).
    """
    pin.computeJointJacobians(asm.model, asm.data, q)
    pin.constraintDynamics(asm.model, asm.data, q, np.zeros(asm.model.nv), np.zeros(asm.model.nv),
                           asm.constraints, asm.constraint_datas)
    jc = pin.getConstraintsJacobian(asm.model, asm.data, asm.constraints, asm.constraint_datas)
    select = np.zeros((12, asm.model.nv))
    select[np.arange(12), asm.v_index_prismatic] = 1.0
    square = np.vstack([jc, select])
    if square.shape[0] != square.shape[1]:
        raise LinearisationError(f"the assembly has {asm.model.nv} velocities and {jc.shape[0]} closure "
                                 "constraints: the leg extensions are not a minimal set of coordinates")
    cond = np.linalg.cond(square)
    if not np.isfinite(cond) or cond > 1e10:
        raise LinearisationError(f"the closure Jacobian with the leg extensions is singular (condition "
                                 f"{cond:.3g}): the pose is at or near a singularity of a platform")
    rhs = np.vstack([np.zeros((jc.shape[0], 12)), np.eye(12)])
    return np.linalg.solve(square, rhs)


def closure_error(asm: DualAssembly, q: np.ndarray) -> float:
    """Largest gap (m) of the assembly's point closures at q (the rod ends and the platform points)."""
    pin.forwardKinematics(asm.model, asm.data, q)
    return max(float(np.linalg.norm((asm.data.oMi[c.joint1_id] * c.joint1_placement).translation
                                    - (asm.data.oMi[c.joint2_id] * c.joint2_placement).translation))
               for c in asm.constraints)


def linearise_assembly(asm: DualAssembly, single: StewartDynamics, actuator: Any, primary_pose: np.ndarray,
                       secondary_pose: np.ndarray, load_mass: float,
                       secondary: StewartDynamics | None = None) -> AssemblyLinearisation:
    """Linearise ``asm`` with its servo drives at rest at two platform poses (each in its own {B}).

    Parameters
    ----------
    asm : DualAssembly
        The assembly of the load (``load_mass`` kg).
    single : StewartDynamics
        The primary platform alone, for the drives' static feedforward.
    actuator : ActuatorSpec
        ``a0 .. b0`` of eq. (16) and ``servo_stiffness`` (N/m), ``servo_damping`` (N s/m).
    primary_pose, secondary_pose : ndarray (6,)
        m and rad.
    load_mass : float
        kg.
    secondary : StewartDynamics, optional
        The secondary platform alone; it may be left out only when the assembly's secondary has the
        primary's geometry (then ``single`` serves both).

    Raises
    ------
    LinearisationError
        At a singular pose, or when the feedforward does not hold the assembly at rest there.
    """
    if secondary is None and asm.geometries[1].cache_key() != single.geometry.cache_key():
        raise ValueError("linearise_assembly: the assembly's secondary has its own geometry (calibrated legs); "
                         "pass its StewartDynamics as secondary=")
    model, data = asm.model, asm.data
    nv = model.nv
    q0 = asm.configuration(np.asarray(primary_pose, float), np.asarray(secondary_pose, float))
    closure = closure_error(asm, q0)
    if not closure <= 1e-9:
        raise LinearisationError(f"the closures are not assembled at the pose (error {closure:.3g} m): a leg "
                                 "cannot reach its platform point there")
    basis = closure_basis(asm, q0)
    v0 = np.zeros(nv)
    feedforward = static_actuator_forces(single, asm.workpiece, primary_pose, secondary_pose, load_mass,
                                         secondary=secondary)
    acc, _, _ = asm.forward_dynamics(q0, v0, feedforward)
    rest = float(np.abs(acc).max())
    if not np.isfinite(rest) or rest > 1e-6:
        raise LinearisationError(f"the assembly is not at rest at the pose under its feedforward (largest "
                                 f"acceleration {rest:.3g}): the closures or the feedforward do not hold")
    da_dq, da_dv, da_dtau = pin.computeConstraintDynamicsDerivatives(
        model, data, asm.constraints, asm.constraint_datas)[:3]
    jrel = asm.relative_jacobian(q0)
    dtau_dq = -jrel.T @ np.diag(asm.k_b) @ jrel
    dtau_dv = -jrel.T @ np.diag(asm.d_b) @ jrel
    select = np.zeros((12, nv))
    select[np.arange(12), asm.v_index_prismatic] = 1.0
    ks, ds = float(actuator.servo_stiffness), float(actuator.servo_damping)
    # accelerations of the legs: mechanics along N, the servo force on the prismatic joints
    acc_z = select @ (da_dq + da_dtau @ dtau_dq) @ basis - ks * select @ da_dtau @ select.T
    acc_zd = select @ (da_dv + da_dtau @ dtau_dv) @ basis - ds * select @ da_dtau @ select.T
    acc_motor = select @ da_dtau @ select.T                      # per unit servo force
    a = np.zeros((48, 48))
    b = np.zeros((48, 12))
    a[:12, 12:24] = np.eye(12)
    a[12:24, :12] = acc_z
    a[12:24, 12:24] = acc_zd
    pos, rate = 24 + 2 * np.arange(12), 25 + 2 * np.arange(12)
    a[12:24, pos] = ks * acc_motor
    a[12:24, rate] = ds * acc_motor
    a[pos, rate] = 1.0
    a[rate, rate] = -actuator.a1 / actuator.a0
    a[rate, pos] = -actuator.a2 / actuator.a0
    b[rate, np.arange(12)] = actuator.b0 / actuator.a0
    c_ext = np.zeros((12, 48))
    c_ext[:, :12] = np.eye(12)
    # the unloaded bushing's wrench is linear in the relative pose and twist: -(K J dq + D J dv)
    c_wrench = np.zeros((6, 48))
    c_wrench[:, :12] = -np.diag(asm.k_b) @ jrel @ basis
    c_wrench[:, 12:24] = -np.diag(asm.d_b) @ jrel @ basis
    # the servo forces: f = k_s (motor - z) + d_s (motor' - z')
    c_force = np.zeros((12, 48))
    c_force[:, :12] = -ks * np.eye(12)
    c_force[:, 12:24] = -ds * np.eye(12)
    c_force[np.arange(12), pos] = ks
    c_force[np.arange(12), rate] = ds
    return AssemblyLinearisation(a, b, c_ext, c_wrench, c_force, basis, q0, rest)


def body_energy_shares(asm: DualAssembly, q0: np.ndarray, velocity: np.ndarray) -> dict[str, float]:
    """Kinetic-energy shares of the assembly's body groups in a motion ``velocity`` (nv,), real or
    complex (a mode: the energies of its real and imaginary parts, i.e. averaged over a period).

    Groups: primary platform, primary legs, secondary platform, secondary legs, workpiece.
    """
    model, data = asm.model, asm.data
    shares: dict[str, float] = {}
    velocity = np.asarray(velocity)
    for part in (velocity.real, velocity.imag if np.iscomplexobj(velocity) else np.zeros(model.nv)):
        pin.forwardKinematics(model, data, q0, np.ascontiguousarray(part, dtype=float))
        for j in range(1, model.njoints):
            name = model.names[j]
            group = ("workpiece" if name == "workpiece" else
                     f"{name.split('_')[0]} {'platform' if name.endswith('platform') else 'legs'}")
            energy = 0.5 * float(data.v[j].vector @ model.inertias[j].matrix() @ data.v[j].vector)
            shares[group] = shares.get(group, 0.0) + energy
    total = sum(shares.values()) or 1.0
    return {k: v / total for k, v in shares.items()}
