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

from .actuator import servo_force
from .lazy import lazy_module
from .geometry import StewartGeometry, euler_rate_matrix, euler_rate_matrix_dot, euler_zyx, rotation_zyx

pin = lazy_module("pinocchio")   # imported where a Pinocchio model is built: not on a rigid-drive run's path

__all__ = ["STANDARD_GRAVITY", "StewartDynamics", "DualAssembly", "Masses", "SimulationResult", "static_actuator_forces",
           "rk4_step", "implicit_step"]


STANDARD_GRAVITY = 9.80665  # m/s^2, pointing -z in {W} and in every {B}


@dataclass(frozen=True)
class Masses:
    """Masses (kg) of the moving platform, each cylinder body and each rod body."""

    platform: float
    cylinder: float
    rod: float



@dataclass(frozen=True)
class SimulationResult:
    """A forward-dynamics run: times (N,), configurations (N, nq), velocities (N, nv), and the
    largest loop-closure error (m) and energy (J) over the run."""

    time: np.ndarray
    q: np.ndarray
    v: np.ndarray
    closure_error: np.ndarray
    energy: np.ndarray


def rk4_step(model: pin.Model, q: np.ndarray, v: np.ndarray, acceleration, step: float):
    """One classical RK4 step on the configuration manifold: ``acceleration(q, v) -> a``."""
    k1v = acceleration(q, v)
    q2, v2 = pin.integrate(model, q, 0.5 * step * v), v + 0.5 * step * k1v
    k2v = acceleration(q2, v2)
    q3, v3 = pin.integrate(model, q, 0.5 * step * v2), v + 0.5 * step * k2v
    k3v = acceleration(q3, v3)
    q4, v4 = pin.integrate(model, q, step * v3), v + step * k3v
    k4v = acceleration(q4, v4)
    return (pin.integrate(model, q, step / 6 * (v + 2 * v2 + 2 * v3 + v4)),
            v + step / 6 * (k1v + 2 * k2v + 2 * k3v + k4v))


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b of two 3-vectors (np.cross costs ~40 us a call; this is the inner loop of ID)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def _leg_frame(direction: np.ndarray) -> np.ndarray:
    """Rotation whose z axis is ``direction`` (unit)."""
    z = direction / np.linalg.norm(direction)
    x = np.cross([0.0, 1.0, 0.0], z)
    x = x / np.linalg.norm(x) if np.linalg.norm(x) > 1e-9 else np.array([1.0, 0.0, 0.0])
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=1)


def _rod_inertia(mass: float, length: float, radius: float = 0.02) -> pin.Inertia:
    """Uniform rod along z, centred at its frame's z = length/2."""
    about_centre = pin.Inertia.FromCylinder(mass, radius, length)
    return pin.Inertia(mass, np.array([0.0, 0.0, 0.5 * length]), about_centre.inertia)


@dataclass
class _PlatformIds:
    platform_joint: int
    leg_rotations: list
    u_joints: list
    prismatic: list
    rod_ends: list


def _add_platform(model: pin.Model, geometry: StewartGeometry, masses: Masses, base: pin.SE3, prefix: str,
                  platform_joint: int) -> _PlatformIds:
    """Add the six legs of a platform whose base frame is ``base`` in the world (the moving
    platform's free joint ``platform_joint`` already exists)."""
    home = geometry.home_pose
    home_length = geometry.home_lengths
    ids = _PlatformIds(platform_joint, [], [], [], [])
    for i in range(6):
        b = geometry.fixed_points[i]
        a_home = rotation_zyx(home[3:]) @ geometry.moving_points[i] + home[:3]
        rot = _leg_frame(a_home - b)
        ids.leg_rotations.append(rot)
        ju1 = model.addJoint(0, pin.JointModelRX(), base * pin.SE3(rot, b), f"{prefix}leg{i + 1}_u1")
        ju2 = model.addJoint(ju1, pin.JointModelRY(), pin.SE3.Identity(), f"{prefix}leg{i + 1}_u2")
        model.appendBodyToJoint(ju2, _rod_inertia(masses.cylinder, 0.5 * home_length[i]), pin.SE3.Identity())
        jp = model.addJoint(ju2, pin.JointModelPZ(), pin.SE3.Identity(), f"{prefix}leg{i + 1}_cylinder")
        model.appendBodyToJoint(jp, _rod_inertia(masses.rod, 0.5 * home_length[i]),
                                pin.SE3(np.eye(3), np.array([0.0, 0.0, 0.5 * home_length[i]])))
        ids.u_joints.append((ju1, ju2))
        ids.prismatic.append(jp)
        ids.rod_ends.append((jp, pin.SE3(np.eye(3), np.array([0.0, 0.0, home_length[i]]))))
    return ids


def _add_platform_body(model: pin.Model, geometry: StewartGeometry, mass: float, base: pin.SE3,
                       name: str) -> int:
    joint = model.addJoint(0, pin.JointModelFreeFlyer(), base, name)
    radius, thick = float(np.linalg.norm(geometry.moving_points[0, :2])), 0.02
    model.appendBodyToJoint(joint, pin.Inertia.FromCylinder(mass, radius, thick), pin.SE3.Identity())
    return joint


def _platform_configuration(model: pin.Model, ids: _PlatformIds, geometry: StewartGeometry, pose: np.ndarray,
                            q: np.ndarray) -> None:
    """Write the free joint and the leg joints of one platform at ``pose`` (in its base frame) into q."""
    rot = rotation_zyx(pose[3:])
    iq = model.joints[ids.platform_joint].idx_q
    q[iq:iq + 3] = pose[:3]
    q[iq + 3:iq + 7] = pin.Quaternion(rot).coeffs()
    for i in range(6):
        leg = rot @ geometry.moving_points[i] + pose[:3] - geometry.fixed_points[i]
        d = ids.leg_rotations[i].T @ leg / np.linalg.norm(leg)
        # z of Rx(alpha) Ry(beta) = (sin b, -sin a cos b, cos a cos b)
        ju1, ju2 = ids.u_joints[i]
        q[model.joints[ju1].idx_q] = np.arctan2(-d[1], d[2])
        q[model.joints[ju2].idx_q] = np.arcsin(np.clip(d[0], -1, 1))
        q[model.joints[ids.prismatic[i]].idx_q] = np.linalg.norm(leg) - geometry.home_lengths[i]


class StewartDynamics:
    """Pinocchio model of one platform, built once; reuse it (its ``data``) in loops.

    Parameters
    ----------
    geometry : StewartGeometry
    masses : Masses
    gravity : float
        Gravity along -z of {B}, m/s^2.
    """

    def __init__(self, geometry: StewartGeometry, masses: Masses, gravity: float = STANDARD_GRAVITY) -> None:
        self.geometry = geometry
        self.masses = masses
        model = pin.Model()
        model.gravity = pin.Motion(np.array([0, 0, -gravity, 0, 0, 0]))
        self.platform_joint = _add_platform_body(model, geometry, masses.platform, pin.SE3.Identity(), "platform")
        ids = _add_platform(model, geometry, masses, pin.SE3.Identity(), "", self.platform_joint)
        self.home_length = geometry.home_lengths
        self.leg_rotations, self.u_joints, self.prismatic_joints = ids.leg_rotations, ids.u_joints, ids.prismatic
        rod_ends = ids.rod_ends
        self._ids = ids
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
        self._selection = np.zeros((model.nv, 6))
        self._selection[self.v_index_prismatic, np.arange(6)] = 1.0
        self.v_index_legs = [idx for i in range(6) for idx in
                             (model.joints[self.u_joints[i][0]].idx_v, model.joints[self.u_joints[i][1]].idx_v,
                              model.joints[self.prismatic_joints[i]].idx_v)]

    # ------------------------------------------------------------------ configuration

    def configuration(self, pose: np.ndarray) -> np.ndarray:
        """Full configuration q (nq,) of the mechanism at a platform pose (6,) (leg joints by IK)."""
        q = pin.neutral(self.model)
        _platform_configuration(self.model, self._ids, self.geometry, np.asarray(pose, dtype=float), q)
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

    def velocity(self, q: np.ndarray, pose_rate: np.ndarray, pose: np.ndarray,
                 jc: np.ndarray | None = None) -> np.ndarray:
        """Full velocity v (nv,) from the platform pose rate (6,), leg joint rates by closure
        (``jc``: the constraint Jacobian at ``q`` when already known)."""
        v = np.zeros(self.model.nv)
        rot = rotation_zyx(pose[3:])
        omega = euler_rate_matrix(pose[3:]) @ pose_rate[3:]
        i = self.v_index_platform
        v[i:i + 3] = rot.T @ pose_rate[:3]        # free-flyer velocity is the body twist
        v[i + 3:i + 6] = rot.T @ omega
        jc = self._constraint_jacobian(q) if jc is None else jc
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
                vp = vel.linear + _cross(vel.angular, p)
                ap = a.linear + _cross(a.angular, p) + _cross(vel.angular, vp)
                acc.append(self.data.oMi[joint].rotation @ ap)
            out.append(acc[0] - acc[1])
        return np.concatenate(out)

    def acceleration(self, q: np.ndarray, v: np.ndarray, pose: np.ndarray, pose_rate: np.ndarray,
                     pose_acc: np.ndarray, jc: np.ndarray | None = None) -> np.ndarray:
        """Full acceleration (nv,) from the platform pose acceleration (6,), legs by closure."""
        a = np.zeros(self.model.nv)
        rot = rotation_zyx(pose[3:])
        e = euler_rate_matrix(pose[3:])
        e_dot = euler_rate_matrix_dot(pose[3:], pose_rate[3:])
        omega_dot_w = e @ pose_acc[3:] + e_dot @ pose_rate[3:]
        i = self.v_index_platform
        v_b, w_b = v[i:i + 3], v[i + 3:i + 6]
        a[i:i + 3] = rot.T @ pose_acc[:3] - np.cross(w_b, v_b)
        a[i + 3:i + 6] = rot.T @ omega_dot_w
        jc = self._constraint_jacobian(q) if jc is None else jc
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
        jc = self._constraint_jacobian(q)
        v = self.velocity(q, pose_rate, pose, jc)
        a = self.acceleration(q, v, pose, pose_rate, pose_acc, jc)
        fext = pin.StdVec_Force()
        for _ in range(self.model.njoints):
            fext.append(pin.Force.Zero())
        if wrench is not None:
            rot = rotation_zyx(pose[3:])
            fext[self.platform_joint] = pin.Force(rot.T @ wrench[:3], rot.T @ wrench[3:])
        tau_full = pin.rnea(self.model, self.data, q, v, a, fext)
        # tau_full = S^T tau_act + J_c^T lambda
        solution = np.linalg.solve(np.hstack([self._selection, jc.T]), tau_full)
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

        def accel(qq, vv):
            return self.forward_dynamics(qq, vv, actuator_force, baumgarte)

        for _ in range(n):
            q, v = rk4_step(self.model, q, v, accel, step)
            qs.append(q.copy())
            vs.append(v.copy())
            closure.append(self.closure_error(q))
            energy.append(self.energy(q, v))
        return SimulationResult(np.arange(n + 1) * step, np.array(qs), np.array(vs), np.array(closure),
                                np.array(energy))


class DualAssembly:
    """Both platforms at their world placements and the workpiece between them.

    The workpiece (a uniform box of the condition's mass) is welded to the primary's moving
    platform (``CONTACT_6D``) and tied to the secondary's by the bushing wrench of
    :func:`models.coupling.bushing_wrench`, applied as generalised forces. World frame {W} =
    the primary's fixed frame.

    Parameters
    ----------
    geometry : StewartGeometry
        The primary's geometry.
    workpiece : WorkpieceGeometry
    masses : Masses
    load_mass : float
        Workpiece mass, kg.
    bushing_stiffness, bushing_damping : ndarray (6,)
    gravity : float
        m/s^2 along -z of {W}.
    secondary_geometry : StewartGeometry, optional
        The secondary's geometry (default: the primary's).
    """

    def __init__(self, geometry: StewartGeometry, workpiece: Any, masses: Masses, load_mass: float,
                 bushing_stiffness: np.ndarray, bushing_damping: np.ndarray, gravity: float = STANDARD_GRAVITY,
                 secondary_geometry: StewartGeometry | None = None) -> None:
        self.geometry, self.workpiece = geometry, workpiece
        self.geometries = (geometry, geometry if secondary_geometry is None else secondary_geometry)
        self.k_b, self.d_b = np.asarray(bushing_stiffness), np.asarray(bushing_damping)
        model = pin.Model()
        model.gravity = pin.Motion(np.array([0, 0, -gravity, 0, 0, 0]))
        self.bases = [pin.SE3(np.eye(3), np.asarray(workpiece.primary_base)),
                      pin.SE3(np.eye(3), np.asarray(workpiece.secondary_base))]
        self.platform_joints, self.ids = [], []
        for base, name, platform in zip(self.bases, ("primary", "secondary"), self.geometries):
            joint = _add_platform_body(model, platform, masses.platform, base, f"{name}_platform")
            self.platform_joints.append(joint)
            self.ids.append(_add_platform(model, platform, masses, base, f"{name}_", joint))
        self.workpiece_joint = model.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "workpiece")
        sx, sy, sz = (float(v) for v in workpiece.size)
        model.appendBodyToJoint(self.workpiece_joint, pin.Inertia.FromBox(load_mass, sx, sy, sz), pin.SE3.Identity())
        self.model, self.data = model, model.createData()
        self.primary_attachment = pin.SE3(np.eye(3), np.asarray(workpiece.primary_attachment))
        self.secondary_attachment = pin.SE3(np.eye(3), np.asarray(workpiece.secondary_attachment))
        self.constraints = pin.StdVec_RigidConstraintModel()
        for ids, platform in zip(self.ids, self.geometries):
            for i, (jp, placement) in enumerate(ids.rod_ends):
                self.constraints.append(pin.RigidConstraintModel(
                    pin.ContactType.CONTACT_3D, model, jp, placement, ids.platform_joint,
                    pin.SE3(np.eye(3), platform.moving_points[i]), pin.ReferenceFrame.LOCAL))
        self.weld_index = len(self.constraints)
        baumgarte = (1e4, 200.0)  # stabilises the closure drift of long runs (rad/s^2, 1/s)
        self.constraints.append(pin.RigidConstraintModel(
            pin.ContactType.CONTACT_6D, model, self.workpiece_joint, self.primary_attachment,
            self.platform_joints[0], pin.SE3.Identity(), pin.ReferenceFrame.LOCAL))
        for c in self.constraints:
            c.m_baumgarte_parameters.Kp, c.m_baumgarte_parameters.Kd = baumgarte
        self.constraint_datas = pin.StdVec_RigidConstraintData()
        for c in self.constraints:
            self.constraint_datas.append(c.createData())
        pin.initConstraintDynamics(self.model, self.data, self.constraints, self.constraint_datas)
        self.v_index_prismatic = [model.joints[j].idx_v for ids in self.ids for j in ids.prismatic]
        self.q_index_prismatic = [model.joints[j].idx_q for ids in self.ids for j in ids.prismatic]

    def configuration(self, primary_pose: np.ndarray, secondary_pose: np.ndarray,
                      workpiece_pose: np.ndarray | None = None) -> np.ndarray:
        """q of the assembly: platform poses in their base frames; the workpiece welded to the
        primary unless ``workpiece_pose`` (in {W}) is given."""
        q = pin.neutral(self.model)
        # the free joints are placed at their bases, so platform poses are in their own {B}
        for ids, platform, pose in zip(self.ids, self.geometries, (primary_pose, secondary_pose)):
            _platform_configuration(self.model, ids, platform, np.asarray(pose, dtype=float), q)
        if workpiece_pose is None:
            workpiece_pose = self.workpiece.workpiece_pose_from_primary(np.asarray(primary_pose, dtype=float))
        iq = self.model.joints[self.workpiece_joint].idx_q
        q[iq:iq + 3] = workpiece_pose[:3]
        q[iq + 3:iq + 7] = pin.Quaternion(rotation_zyx(workpiece_pose[3:])).coeffs()
        return q

    def bushing(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bushing wrench (6,) on the secondary platform in the bushing frame, and the generalised
        forces (nv,) of it and of its reaction on the workpiece."""
        from .coupling import bushing_wrench, rotation_vector  # noqa: PLC0415 (models-internal)

        pin.forwardKinematics(self.model, self.data, q, v)
        pin.computeJointJacobians(self.model, self.data, q)
        o_att = self.data.oMi[self.workpiece_joint] * self.secondary_attachment
        o_plat = self.data.oMi[self.platform_joints[1]]
        rel = o_att.inverse() * o_plat
        delta = np.concatenate([rel.translation, rotation_vector(rel.rotation)])
        # relative twist in attachment axes: both bodies' spatial velocities at the platform origin
        v_plat = o_plat.act(self.data.v[self.platform_joints[1]])           # world axes, about world origin
        v_att = self.data.oMi[self.workpiece_joint].act(self.data.v[self.workpiece_joint])
        dv = v_plat - v_att
        r_att = o_att.rotation.T
        lin = dv.linear + np.cross(dv.angular, o_plat.translation)          # velocity of the platform origin
        twist = np.concatenate([r_att @ lin, r_att @ dv.angular])
        wrench = bushing_wrench(delta, twist, self.k_b, self.d_b)
        # wrench on the platform at its origin, in attachment axes -> world -> generalised forces
        f_world = pin.Force(o_att.rotation @ wrench[:3], o_att.rotation @ wrench[3:])
        j_plat = pin.getJointJacobian(self.model, self.data, self.platform_joints[1], pin.ReferenceFrame.LOCAL)
        j_wp = pin.getJointJacobian(self.model, self.data, self.workpiece_joint, pin.ReferenceFrame.LOCAL)
        f_plat = o_plat.actInv(pin.SE3(np.eye(3), o_plat.translation).act(f_world))
        o_wp = self.data.oMi[self.workpiece_joint]
        f_wp = o_wp.actInv(pin.SE3(np.eye(3), o_plat.translation).act(-f_world))
        generalised = j_plat.T @ f_plat.vector + j_wp.T @ f_wp.vector
        return wrench, generalised

    def relative_jacobian(self, q: np.ndarray) -> np.ndarray:
        """J (6, nv): relative twist of the secondary platform frame w.r.t. the workpiece's
        attachment frame, in attachment axes (linear at the platform origin, angular)."""
        pin.computeJointJacobians(self.model, self.data, q)
        o_att = self.data.oMi[self.workpiece_joint] * self.secondary_attachment
        o_plat = self.data.oMi[self.platform_joints[1]]
        jp = pin.getJointJacobian(self.model, self.data, self.platform_joints[1],
                                  pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        jw = pin.getJointJacobian(self.model, self.data, self.workpiece_joint,
                                  pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        # workpiece twist moved to the platform origin: v_p = v_w + w x (p - o_w)
        r = o_plat.translation - self.data.oMi[self.workpiece_joint].translation
        jw_at_p = np.vstack([jw[:3] - pin.skew(r) @ jw[3:], jw[3:]])
        rt = o_att.rotation.T
        rel = jp - jw_at_p
        return np.vstack([rt @ rel[:3], rt @ rel[3:]])

    def forward_dynamics(self, q: np.ndarray, v: np.ndarray,
                         actuator_force: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Accelerations (nv,), the weld wrench (6,) on the workpiece in its attachment frame (N, N m),
        and the bushing wrench (6,), under the 12 actuator forces (primary legs, then secondary)."""
        wrench, generalised = self.bushing(q, v)
        tau = generalised.copy()
        tau[self.v_index_prismatic] += actuator_force
        prox = pin.ProximalSettings(1e-12, 1e-10, 20)
        a = pin.constraintDynamics(self.model, self.data, q, v, tau, self.constraints, self.constraint_datas,
                                   prox).copy()
        weld = np.asarray(self.constraint_datas[self.weld_index].contact_force.vector).copy()
        return a, weld, wrench

    def simulate(self, q0: np.ndarray, v0: np.ndarray, actuator_force: np.ndarray, duration: float,
                 step: float) -> SimulationResult:
        """Fixed-step RK4 under held actuator forces (12,); closure error and energy recorded
        (the energy excludes the bushing's elastic energy)."""
        n = int(round(duration / step))
        q, v = q0.copy(), v0.copy()
        qs, vs, closure, energy = [q.copy()], [v.copy()], [], []

        def accel(qq, vv):
            return self.forward_dynamics(qq, vv, actuator_force)[0]

        def record(qq, vv):
            pin.forwardKinematics(self.model, self.data, qq)
            closure.append(max(np.linalg.norm((self.data.oMi[c.joint1_id] * c.joint1_placement).translation
                                              - (self.data.oMi[c.joint2_id] * c.joint2_placement).translation)
                               for c in self.constraints))
            energy.append(float(pin.computeKineticEnergy(self.model, self.data, qq, vv)
                                + pin.computePotentialEnergy(self.model, self.data, qq)))

        record(q, v)
        for _ in range(n):
            q, v = rk4_step(self.model, q, v, accel, step)
            qs.append(q.copy())
            vs.append(v.copy())
            record(q, v)
        return SimulationResult(np.arange(n + 1) * step, np.array(qs), np.array(vs), np.array(closure),
                                np.array(energy))


def static_actuator_forces(single: StewartDynamics, workpiece: Any, primary_pose: np.ndarray,
                           secondary_pose: np.ndarray, load_mass: float,
                           gravity: float = STANDARD_GRAVITY, secondary: StewartDynamics | None = None) -> np.ndarray:
    """Actuator forces (12,) that hold the assembly at rest with no bushing load: the primary
    carries the welded workpiece (its weight at the workpiece centre), the secondary itself.
    ``single`` is the primary's platform, ``secondary`` the secondary's (default: ``single``)."""
    wp_pose = workpiece.workpiece_pose_from_primary(primary_pose)
    arm = wp_pose[:3] - np.asarray(workpiece.primary_base) - primary_pose[:3]
    weight = np.array([0.0, 0.0, -load_mass * gravity])
    payload = np.concatenate([weight, np.cross(arm, weight)])
    return np.concatenate([single.inverse_dynamics(primary_pose, wrench=payload)[0],
                           (single if secondary is None else secondary).inverse_dynamics(secondary_pose)[0]])


def implicit_step(asm: "DualAssembly", q: np.ndarray, v: np.ndarray, actuator: Any, motor: np.ndarray,
                  feedforward: np.ndarray, step: float, motor_next: np.ndarray | None = None,
                  theta: float = 0.5):
    """One linearly implicit theta-step of the assembly under the servo forces of
    :func:`models.actuator.servo_force` plus ``feedforward`` (12,), the stiff parts treated implicitly.

    ``v+ = v + h ((1 - theta) a(t) + theta a(t + h))`` with ``a(t + h)`` linearised about the start
    (one linear solve, no iteration), ``q+ = q (+) h (v + theta (v+ - v))``. The stiff parts are the
    servo springs and the bushing; their Jacobians are exact for the servo (diagonal on the cylinder
    coordinates) and ``-J^T K J``, ``-J^T D J`` for the bushing (J the relative Jacobian of the
    bushing frames), the rest from Pinocchio's constraint dynamics derivatives. The motor side at the
    end of the step (``motor_next``, (12, 2); default: held) enters the servo force of ``a(t + h)``.

    ``theta = 1/2`` (default) is the trapezoidal rule: A-stable and, on the linear part, free of
    numerical damping, so a lightly damped or growing mode keeps its true rate (docs/readings.md
    §19). ``theta = 1`` is linearly implicit Euler, which damps a mode of frequency w by about
    ``w^2 h / 2`` per second: at the 1 ms control period that hides a 155 Hz mode growing at 1.4/s.

    Returns
    -------
    q, v : ndarray
        At the end of the step.
    force : ndarray (12,)
        Servo forces at the start of the step, N.
    """
    nv = asm.model.nv
    idx_q, idx_v = asm.q_index_prismatic, asm.v_index_prismatic
    force = servo_force(actuator, motor, q[idx_q], v[idx_v]) + feedforward
    a, _, _ = asm.forward_dynamics(q, v, force)
    da_dq, da_dv, da_dtau = pin.computeConstraintDynamicsDerivatives(
        asm.model, asm.data, asm.constraints, asm.constraint_datas)[:3]
    dtau_dq = np.zeros((nv, nv))
    dtau_dv = np.zeros((nv, nv))
    dtau_dq[idx_v, idx_v] = -actuator.servo_stiffness
    dtau_dv[idx_v, idx_v] = -actuator.servo_damping
    jrel = asm.relative_jacobian(q)
    dtau_dq -= jrel.T @ np.diag(asm.k_b) @ jrel
    dtau_dv -= jrel.T @ np.diag(asm.d_b) @ jrel
    jq = da_dq + da_dtau @ dtau_dq
    jv = da_dv + da_dtau @ dtau_dv
    lhs = np.eye(nv) - step * theta * jv - (step * theta) ** 2 * jq
    rhs = step * (a + step * theta * jq @ v)
    if motor_next is not None:
        dmotor = motor_next - motor
        rhs += step * theta * da_dtau[:, idx_v] @ (actuator.servo_stiffness * dmotor[:, 0]
                                                   + actuator.servo_damping * dmotor[:, 1])
    dv = np.linalg.solve(lhs, rhs)
    return pin.integrate(asm.model, q, step * (v + theta * dv)), v + dv, force
