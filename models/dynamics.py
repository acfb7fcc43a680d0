"""Closed-chain dynamics of one 6-UCU Stewart platform with Pinocchio.

The moving platform is a free body; each leg is a U joint at its base point b_i (two
revolutes, about the leg frame's x then y axis), a cylinder body, a prismatic joint along the
leg (the electric cylinder: its coordinate is the extension, leg length minus home length) and
a rod body. The chain is closed at the platform by a 3-D point constraint between the rod end
and a_i (``CONTACT_3D``: the C joint's spin about the leg carries no load).

- :meth:`StewartDynamics.inverse_dynamics`: actuator forces (6) for a pose, pose rate and pose
  acceleration (pose coordinates as in eq. 1) and an external wrench on the platform, leg
  inertia included (eqs. 6-8), from RNEA and the closure constraint Jacobian.
- :meth:`StewartDynamics.forward_dynamics`: constrained forward dynamics (``constraintDynamics``,
  Baumgarte stabilisation, proximal settings); :meth:`StewartDynamics.simulate` a fixed-step
  RK4 integrator that reports the loop-closure drift.

Masses (platform, cylinder, rod) come from the design; inertias are those of a uniform disc
(platform, radius R_a, 20 mm thick) and of slender rods.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pinocchio as pin

from models.geometry import StewartGeometry, euler_rate_matrix, euler_zyx, rotation_zyx

__all__ = ["StewartDynamics", "Masses", "SimulationResult"]


@dataclass(frozen=True)
class Masses:
    """Masses (kg) of the moving platform, each cylinder body and each rod body."""

    platform: float
    cylinder: float
    rod: float

    @classmethod
    def from_design(cls, design: Any) -> "Masses":
        p = design.platform
        return cls(p.platform_mass, p.cylinder_mass, p.rod_mass)


@dataclass(frozen=True)
class SimulationResult:
    """A forward-dynamics run: times (N,), configurations (N, nq), velocities (N, nv), and the
    largest loop-closure error (m) and energy (J) over the run."""

    time: np.ndarray
    q: np.ndarray
    v: np.ndarray
    closure_error: np.ndarray
    energy: np.ndarray


def _leg_frame(direction: np.ndarray) -> np.ndarray:
    """Rotation whose z axis is ``direction`` (unit)."""
    z = direction / np.linalg.norm(direction)
    x = np.cross([0.0, 1.0, 0.0], z)
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def _rod_inertia(mass: float, length: float, radius: float = 0.02) -> pin.Inertia:
    """Uniform rod along z, centred at its frame's z = length/2."""
    ixx = mass * (3 * radius**2 + length**2) / 12.0
    izz = 0.5 * mass * radius**2
    return pin.Inertia(mass, np.array([0.0, 0.0, 0.5 * length]), np.diag([ixx, ixx, izz]))


class StewartDynamics:
    """Pinocchio model of one platform, built once; reuse it (its ``data``) in loops.

    Parameters
    ----------
    geometry : StewartGeometry
    masses : Masses
    gravity : float
        Gravity along -z of {B}, m/s^2.
    """

    def __init__(self, geometry: StewartGeometry, masses: Masses, gravity: float = 9.80665) -> None:
        self.geometry = geometry
        self.masses = masses
        model = pin.Model()
        model.gravity = pin.Motion(np.array([0, 0, -gravity, 0, 0, 0]))
        self.platform_joint = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "platform")
        radius, thick = float(np.linalg.norm(geometry.moving_points[0, :2])), 0.02
        m = max(masses.platform, 0.0)
        model.appendBodyToJoint(self.platform_joint, pin.Inertia(
            m, np.zeros(3), np.diag([m * (3 * radius**2 + thick**2) / 12] * 2 + [m * radius**2 / 2])),
            pin.SE3.Identity())
        home = geometry.home_pose
        self.home_length = geometry.home_lengths
        self.leg_rotations = []
        self.prismatic_joints = []
        self.u_joints = []
        rod_ends = []
        for i in range(6):
            b = geometry.fixed_points[i]
            a_home = rotation_zyx(home[3:]) @ geometry.moving_points[i] + home[:3]
            rot = _leg_frame(a_home - b)
            self.leg_rotations.append(rot)
            ju1 = model.addJoint(0, pin.JointModelRX(), pin.SE3(rot, b), f"leg{i + 1}_u1")
            ju2 = model.addJoint(ju1, pin.JointModelRY(), pin.SE3.Identity(), f"leg{i + 1}_u2")
            model.appendBodyToJoint(ju2, _rod_inertia(masses.cylinder, 0.5 * self.home_length[i]),
                                    pin.SE3.Identity())
            jp = model.addJoint(ju2, pin.JointModelPZ(), pin.SE3.Identity(), f"leg{i + 1}_cylinder")
            model.appendBodyToJoint(jp, _rod_inertia(masses.rod, 0.5 * self.home_length[i]),
                                    pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.5 * self.home_length[i]])))
            self.u_joints.append((ju1, ju2))
            self.prismatic_joints.append(jp)
            rod_ends.append((jp, pin.SE3(np.eye(3), np.array([0.0, 0.0, self.home_length[i]]))))
        self.model = model
        self.data = model.createData()
        # constraints are created after the model is complete (Pinocchio 4 requirement)
        self.constraints = pin.StdVec_RigidConstraintModel()
        for c in [pin.RigidConstraintModel(pin.ContactType.CONTACT_3D, model, jp, placement,
                                                     self.platform_joint,
                                                     pin.SE3(np.eye(3), geometry.moving_points[i]),
                                                     pin.ReferenceFrame.LOCAL)
                  for i, (jp, placement) in enumerate(rod_ends)]:
            self.constraints.append(c)
        self.constraint_datas = pin.StdVec_RigidConstraintData()
        for c in self.constraints:
            self.constraint_datas.append(c.createData())
        pin.initConstraintDynamics(self.model, self.data, self.constraints, self.constraint_datas)
        self.v_index_platform = model.joints[self.platform_joint].idx_v
        self.v_index_prismatic = [model.joints[j].idx_v for j in self.prismatic_joints]
        self.v_index_legs = [idx for i in range(6) for idx in
                             (model.joints[self.u_joints[i][0]].idx_v, model.joints[self.u_joints[i][1]].idx_v,
                              model.joints[self.prismatic_joints[i]].idx_v)]

    # ------------------------------------------------------------------ configuration

    def configuration(self, pose: np.ndarray) -> np.ndarray:
        """Full configuration q (nq,) of the mechanism at a platform pose (6,) (leg joints by IK)."""
        g = self.geometry
        rot = rotation_zyx(pose[3:])
        q = pin.neutral(self.model)
        iq = self.model.joints[self.platform_joint].idx_q
        q[iq:iq + 3] = pose[:3]
        q[iq + 3:iq + 7] = pin.Quaternion(rot).coeffs()
        for i in range(6):
            leg = rot @ g.moving_points[i] + pose[:3] - g.fixed_points[i]
            d = self.leg_rotations[i].T @ leg / np.linalg.norm(leg)
            # z of Rx(alpha) Ry(beta) = (sin b, -sin a cos b, cos a cos b)
            beta = np.arcsin(np.clip(d[0], -1, 1))
            alpha = np.arctan2(-d[1], d[2])
            ju1, ju2 = self.u_joints[i]
            q[self.model.joints[ju1].idx_q] = alpha
            q[self.model.joints[ju2].idx_q] = beta
            q[self.model.joints[self.prismatic_joints[i]].idx_q] = np.linalg.norm(leg) - self.home_length[i]
        return q

    def platform_pose(self, q: np.ndarray) -> np.ndarray:
        """Platform pose (6,) of a configuration."""
        iq = self.model.joints[self.platform_joint].idx_q
        rot = pin.Quaternion(q[iq + 3:iq + 7]).toRotationMatrix()
        return np.concatenate([q[iq:iq + 3], euler_zyx(rot)])

    def extensions(self, q: np.ndarray) -> np.ndarray:
        """Cylinder extensions (6,) of a configuration, m."""
        return np.array([q[self.model.joints[j].idx_q] for j in self.prismatic_joints])

    def _constraint_jacobian(self, q: np.ndarray) -> np.ndarray:
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        rows = []
        for c in self.constraints:
            rows.append(self._point_jacobian(c.joint1_id, c.joint1_placement)
                        - self._point_jacobian(c.joint2_id, c.joint2_placement))
        return np.vstack(rows)

    def _point_jacobian(self, joint: int, placement: pin.SE3) -> np.ndarray:
        """World-aligned linear Jacobian (3, nv) of a point fixed to a joint."""
        jac = pin.getJointJacobian(self.model, self.data, joint, pin.ReferenceFrame.LOCAL)
        # velocity of the point in world axes: R_joint (v + w x p)
        lin = jac[:3] - pin.skew(placement.translation) @ jac[3:]
        return self.data.oMi[joint].rotation @ lin

    def closure_error(self, q: np.ndarray) -> float:
        """Largest distance (m) between a rod end and its platform point."""
        pin.forwardKinematics(self.model, self.data, q)
        errors = [np.linalg.norm((self.data.oMi[c.joint1_id] * c.joint1_placement).translation
                                 - (self.data.oMi[c.joint2_id] * c.joint2_placement).translation)
                  for c in self.constraints]
        return float(max(errors))

    def velocity(self, q: np.ndarray, pose_rate: np.ndarray, pose: np.ndarray) -> np.ndarray:
        """Full velocity v (nv,) from the platform pose rate (6,), leg joint rates by closure."""
        v = np.zeros(self.model.nv)
        rot = rotation_zyx(pose[3:])
        omega = euler_rate_matrix(pose[3:]) @ pose_rate[3:]
        i = self.v_index_platform
        v[i:i + 3] = rot.T @ pose_rate[:3]        # free-flyer velocity is the body twist
        v[i + 3:i + 6] = rot.T @ omega
        jc = self._constraint_jacobian(q)
        legs = self.v_index_legs
        v[legs] = -np.linalg.solve(jc[:, legs], jc[:, i:i + 6] @ v[i:i + 6])
        return v

    def _constraint_drift(self, q: np.ndarray, v: np.ndarray) -> np.ndarray:
        """J_dot v: the constraint acceleration (18,) with zero joint accelerations."""
        pin.forwardKinematics(self.model, self.data, q, v, np.zeros(self.model.nv))
        out = []
        for c in self.constraints:
            acc = []
            for joint, placement in ((c.joint1_id, c.joint1_placement), (c.joint2_id, c.joint2_placement)):
                vel = self.data.v[joint]
                a = self.data.a[joint]
                # classical acceleration of a point fixed to the joint, in world axes
                p = placement.translation
                vp = vel.linear + np.cross(vel.angular, p)
                ap = a.linear + np.cross(a.angular, p) + np.cross(vel.angular, vp)
                acc.append(self.data.oMi[joint].rotation @ ap)
            out.append(acc[0] - acc[1])
        return np.concatenate(out)

    def acceleration(self, q: np.ndarray, v: np.ndarray, pose: np.ndarray, pose_rate: np.ndarray,
                     pose_acc: np.ndarray) -> np.ndarray:
        """Full acceleration (nv,) from the platform pose acceleration (6,), legs by closure."""
        a = np.zeros(self.model.nv)
        rot = rotation_zyx(pose[3:])
        e = euler_rate_matrix(pose[3:])
        h = 1e-7
        e_dot = (euler_rate_matrix(pose[3:] + h * pose_rate[3:]) - euler_rate_matrix(pose[3:] - h * pose_rate[3:])) / (2 * h)
        omega_dot_w = e @ pose_acc[3:] + e_dot @ pose_rate[3:]
        i = self.v_index_platform
        v_b, w_b = v[i:i + 3], v[i + 3:i + 6]
        a[i:i + 3] = rot.T @ pose_acc[:3] - np.cross(w_b, v_b)
        a[i + 3:i + 6] = rot.T @ omega_dot_w
        jc = self._constraint_jacobian(q)
        drift = self._constraint_drift(q, v)
        legs = self.v_index_legs
        a[legs] = -np.linalg.solve(jc[:, legs], jc[:, i:i + 6] @ a[i:i + 6] + drift)
        return a

    # ------------------------------------------------------------------ dynamics

    def inverse_dynamics(self, pose: np.ndarray, pose_rate: np.ndarray | None = None,
                         pose_acc: np.ndarray | None = None,
                         wrench: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """Actuator forces (6,) N along the legs, and the closure forces (18,) N.

        Parameters
        ----------
        pose, pose_rate, pose_acc : ndarray (6,)
            Platform pose in {B} (m, rad), its rate and acceleration in pose coordinates.
        wrench : ndarray (6,), optional
            External force (N) and moment (N m) on the platform at its origin, in {B} axes.
        """
        pose_rate = np.zeros(6) if pose_rate is None else np.asarray(pose_rate, dtype=float)
        pose_acc = np.zeros(6) if pose_acc is None else np.asarray(pose_acc, dtype=float)
        q = self.configuration(pose)
        v = self.velocity(q, pose_rate, pose)
        a = self.acceleration(q, v, pose, pose_rate, pose_acc)
        fext = pin.StdVec_Force()
        for _ in range(self.model.njoints):
            fext.append(pin.Force.Zero())
        if wrench is not None:
            rot = rotation_zyx(pose[3:])
            fext[self.platform_joint] = pin.Force(rot.T @ wrench[:3], rot.T @ wrench[3:])
        tau_full = pin.rnea(self.model, self.data, q, v, a, fext)
        jc = self._constraint_jacobian(q)
        # tau_full = S^T tau_act + J_c^T lambda
        sel = np.zeros((self.model.nv, 6))
        for k, idx in enumerate(self.v_index_prismatic):
            sel[idx, k] = 1.0
        solution = np.linalg.solve(np.hstack([sel, jc.T]), tau_full)
        return solution[:6], solution[6:]

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray, actuator_force: np.ndarray,
                         baumgarte: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
        """Constrained acceleration (nv,) under actuator forces (6,) N (``constraintDynamics``)."""
        tau = np.zeros(self.model.nv)
        tau[self.v_index_prismatic] = actuator_force
        for c in self.constraints:
            c.m_baumgarte_parameters.Kp = baumgarte[0]
            c.m_baumgarte_parameters.Kd = baumgarte[1]
        prox = pin.ProximalSettings(1e-12, 1e-10, 20)
        return pin.constraintDynamics(self.model, self.data, q, v, tau, self.constraints,
                                      self.constraint_datas, prox).copy()

    def energy(self, q: np.ndarray, v: np.ndarray) -> float:
        """Kinetic plus potential energy, J."""
        return float(pin.computeKineticEnergy(self.model, self.data, q, v)
                     + pin.computePotentialEnergy(self.model, self.data, q))

    def simulate(self, q0: np.ndarray, v0: np.ndarray, actuator_force: np.ndarray, duration: float,
                 step: float, baumgarte: tuple[float, float] = (0.0, 0.0)) -> SimulationResult:
        """Fixed-step RK4 of the constrained dynamics under constant actuator forces."""
        n = int(round(duration / step))
        q, v = q0.copy(), v0.copy()
        qs, vs, closure, energy = [q.copy()], [v.copy()], [self.closure_error(q)], [self.energy(q, v)]

        def f(qq, vv):
            return vv, self.forward_dynamics(qq, vv, actuator_force, baumgarte)

        for _ in range(n):
            k1q, k1v = f(q, v)
            k2q, k2v = f(pin.integrate(self.model, q, 0.5 * step * k1q), v + 0.5 * step * k1v)
            k3q, k3v = f(pin.integrate(self.model, q, 0.5 * step * k2q), v + 0.5 * step * k2v)
            k4q, k4v = f(pin.integrate(self.model, q, step * k3q), v + step * k3v)
            q = pin.integrate(self.model, q, step / 6 * (k1q + 2 * k2q + 2 * k3q + k4q))
            v = v + step / 6 * (k1v + 2 * k2v + 2 * k3v + k4v)
            qs.append(q.copy())
            vs.append(v.copy())
            closure.append(self.closure_error(q))
            energy.append(self.energy(q, v))
        return SimulationResult(np.arange(n + 1) * step, np.array(qs), np.array(vs), np.array(closure),
                                np.array(energy))
