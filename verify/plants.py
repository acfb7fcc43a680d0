"""The plants behind the primary-secondary loop (:mod:`verify.loop`): what turns the controllers'
cylinder commands into leg motion, platform and workpiece poses and the bushing wrench.

``rigid-drive`` (:class:`RigidDrivePlant`): irreversible cylinders, the cylinder bank of
:mod:`synthesis.compensation` stepped per leg, poses by batched FK. ``multibody-pinocchio``
(:class:`MultibodyPlant`): the Pinocchio assembly with the servo as a force source (the ``multibody``
fidelity is the same assembly in pose coordinates, :mod:`verify.reduced_plant`). All satisfy
:class:`Plant`. Every array has a leading run axis R.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from ..models.actuator import cylinder_physical_zoh, servo_force
from ..models.coupling import bushing_wrench, rotation_vector, transport
from ..models.dynamics import STANDARD_GRAVITY, implicit_step
from ..models.errors import HexalignError
from ..models.geometry import (StewartGeometry, cross, euler_rate_matrix, euler_rate_matrix_dot, euler_zyx,
                               pose_to_transform, rotation_zyx)
from ..models.kinematics import forward_kinematics, jacobian, pose_jacobian
from ..models.lazy import lazy_module
from ..synthesis.compensation import CylinderBank
from .disturbance import clearance_offset
from .endstops import END_STOP, hold_at_stops
from .model import LoopModel, RunSpec
from ..models.symbolic_kinematics import FK_TOLERANCE
from .rigid_observation import RigidObservation

pin = lazy_module("pinocchio")   # the Pinocchio assembly's plant only

__all__ = ["LoopError", "Plant", "RigidDrivePlant", "MultibodyPlant", "relative_pose"]




class LoopError(HexalignError):
    """A run that had to stop: NaN, FK failure or stroke overrun (time, run, platform and leg named)."""


class Plant(Protocol):
    """A plant fidelity for R runs advancing together (12 legs: primary 0-5, secondary 6-11)."""

    sensor_substeps: int
    """Signal values per period the sensors' filters are fed (:meth:`interior` and the sample)."""

    def legs(self) -> tuple[np.ndarray, np.ndarray]:
        """Actual leg extensions (m) and rates (m/s), (R, 12) each."""
        ...

    def observe(self, ext: np.ndarray, rate: np.ndarray, t: float,
                labels: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """From the measured extensions and rates (R, 12) at time ``t`` s: secondary pose (R, 6),
        workpiece pose (R, 6), bushing wrench F_mea in the bushing frame (R, 6; N, N m) and the 12
        axial leg forces (R, 12; N). Raises :class:`LoopError` naming the run in ``labels``."""
        ...

    def advance(self, u: np.ndarray, jammed: np.ndarray | None = None) -> None:
        """Hold the cylinder commands u (R, 12), m, over one control period; the ``jammed`` drives
        (12,) bool do not move whatever their command."""
        ...

    def finite(self) -> np.ndarray:
        """Per run (R,) bool: is the plant's state finite."""
        ...

    def held_at_stops(self) -> np.ndarray:
        """Per run and drive (R, 12) bool: was the drive held on an end stop in the last period
        (always False unless the model's ``stroke_overrun`` is ``"end-stop"``)."""
        ...

    def interior(self) -> list[tuple[np.ndarray, ...]]:
        """The bushing wrench (R, 6), the axial leg forces, extensions and rates (R, 12 each) at the
        substep boundaries inside the last period (empty for a plant without substeps), for the
        sensors' filters."""
        ...

    def axial_forces(self, r: int, f_mea: np.ndarray, load_mass: float) -> np.ndarray:
        """What the 12 legs' axial force sensors of run ``r`` see now (12,), N, given its bushing
        wrench ``f_mea`` (6,) and load ``load_mass`` kg (a plant that has its own may ignore them)."""
        ...


def relative_pose(att_pose: np.ndarray, plat_pose: np.ndarray) -> np.ndarray:
    """Pose (R, 6) of the platform frame relative to the attachment frame: translation in the
    attachment frame and rotation vector."""
    t_att, t_pl = pose_to_transform(att_pose), pose_to_transform(plat_pose)
    rel = np.linalg.solve(t_att, t_pl)
    return np.concatenate([rel[..., :3, 3], rotation_vector(rel[..., :3, :3])], axis=-1)


def _twist(geometry: StewartGeometry, pose: np.ndarray, rates: np.ndarray) -> np.ndarray:
    """Platform twist (R, 6) = (v, omega) in {B} from leg rates (R, 6)."""
    return np.linalg.solve(jacobian(geometry, pose), rates[..., None])[..., 0]


def _static_leg_forces(geometry: StewartGeometry, pose: np.ndarray, mass: np.ndarray) -> np.ndarray:
    """Axial leg forces (R, 6), N, holding ``mass`` (R,) kg at the platform origin against gravity."""
    wrench = np.zeros(pose.shape[:-1] + (6,))
    wrench[..., 2] = mass * STANDARD_GRAVITY
    return np.linalg.solve(np.swapaxes(jacobian(geometry, pose), -1, -2), wrench[..., None])[..., 0]



class RigidDrivePlant:
    """Irreversible cylinders: leg = home + cylinder output (+ clearance); poses by batched FK."""

    sensor_substeps = 1

    def __init__(self, model: LoopModel, runs: list[RunSpec], p1: np.ndarray, p2: np.ndarray) -> None:
        self.model = model
        self.nr = len(runs)
        self.cylinders = CylinderBank.of(model.cylinder, 12)
        self.xg = np.zeros((self.nr, 12, 2))
        self.guess = np.concatenate([p1, p2])
        masses = np.array([r.load_mass for r in runs])
        self._dynamics = None
        self._observation = None
        self._rate_before = np.zeros((self.nr, 12))
        self.platform_masses = np.concatenate([masses + model.platform_mass, np.full(self.nr, model.platform_mass)])
        self._held = np.zeros((self.nr, 12), dtype=bool)

    def legs(self) -> tuple[np.ndarray, np.ndarray]:
        """Actual extensions and rates (R, 12)."""
        return self.xg[..., 0], self.xg[..., 1]

    def observe(self, ext: np.ndarray, rate: np.ndarray, t: float,
                labels: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Secondary pose, workpiece pose, bushing wrench (bushing frame) and leg forces (R, ...): one
        compiled call (:class:`verify.rigid_observation.RigidObservation`); a period whose FK does not
        meet the tolerance there is redone by :meth:`observe_reference`, which names the failure."""
        if self._observation is None:      # built (or loaded from the compile cache) on first use
            m = self.model
            self._observation = RigidObservation(m.geometry, m.workpiece, m.clearance, m.bushing_stiffness,
                                                 m.bushing_damping, secondary_geometry=m.secondary_geometry)
        nr = self.nr
        poses, residual, same_mode, workpiece, f_mea, force = self._observation(
            np.concatenate([self.guess[:nr], self.guess[nr:]], axis=1), ext, rate,
            np.stack([self.platform_masses[:nr], self.platform_masses[nr:]], axis=1))
        if not (np.all(residual <= FK_TOLERANCE) and np.all(same_mode > 0.5) and np.all(np.isfinite(poses))):
            return self.observe_reference(ext, rate, t, labels)
        # the angle in (-pi, pi], as forward_kinematics reports it
        poses[:, 3:6], poses[:, 9:] = (np.pi - np.mod(np.pi - poses[:, 3:6], 2 * np.pi),
                                       np.pi - np.mod(np.pi - poses[:, 9:], 2 * np.pi))
        workpiece[:, 3:] = poses[:, 3:6]
        self.guess = np.concatenate([poses[:, :6], poses[:, 6:]])
        return poses[:, 6:], workpiece, f_mea, force

    def observe_reference(self, ext: np.ndarray, rate: np.ndarray, t: float,
                          labels: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`observe` in numpy: batched FK to convergence from the previous poses, the
        bushing from :func:`relative_pose` and the twists (the readable reference)."""
        (g1, g2), wp, nr = self.model.geometries, self.model.workpiece, self.nr
        guess1, guess2 = self.guess[:nr], self.guess[nr:]
        force = np.concatenate([_static_leg_forces(g1, guess1, self.platform_masses[:nr]),
                                _static_leg_forces(g2, guess2, self.platform_masses[nr:])], axis=1)
        lengths = (np.concatenate([g1.home_lengths, g2.home_lengths]) + ext
                   + clearance_offset(force, self.model.clearance))
        poses = []
        for name, g, part, guess in (("primary", g1, lengths[:, :6], guess1), ("secondary", g2, lengths[:, 6:], guess2)):
            fk = forward_kinematics(g, part, guess=guess)     # each platform with its own legs
            if not fk.all_converged:
                i = int(np.flatnonzero(~fk.converged)[0])
                raise LoopError(f"run '{labels[i]}' at t = {t:.3f} s: FK of the {name} platform failed: "
                                f"{fk.reason[i]}")
            poses.append(fk.pose)
        p1, p2 = poses
        self.guess = np.concatenate([p1, p2])
        workpiece = wp.workpiece_pose_from_primary(p1)
        att = wp.platform_poses(workpiece)[1]
        # bushing: relative pose and twist of the secondary frame w.r.t. the workpiece's attachment
        delta = relative_pose(att, p2)
        tw1 = _twist(g1, p1, rate[:, :6])
        tw2 = _twist(g2, p2, rate[:, 6:])
        arm = att[:, :3] + wp.secondary_base - (p1[:, :3] + wp.primary_base)
        v_att = tw1[:, :3] + cross(tw1[:, 3:], arm)
        rot_att_t = np.swapaxes(pose_to_transform(att)[:, :3, :3], -1, -2)
        dv = tw2[:, :3] - v_att - cross(tw1[:, 3:], p2[:, :3] - att[:, :3])
        rel_twist = np.concatenate([np.einsum("rij,rj->ri", rot_att_t, dv),
                                    np.einsum("rij,rj->ri", rot_att_t, tw2[:, 3:] - tw1[:, 3:])], axis=1)
        f_mea = bushing_wrench(delta, rel_twist, self.model.bushing_stiffness, self.model.bushing_damping)
        return p2, workpiece, f_mea, force

    def advance(self, u: np.ndarray, jammed: np.ndarray | None = None) -> None:
        """Hold the cylinder commands u (R, 12), m, over one control period (``jammed`` drives (12,)
        stay where they are)."""
        self._rate_before = self.xg[..., 1].copy()
        before = self.xg
        self.xg = self.cylinders.step(self.xg, u)
        if jammed is not None:
            self.xg[:, jammed, 0], self.xg[:, jammed, 1] = before[:, jammed, 0], 0.0
        if self.model.stroke_overrun == END_STOP:
            g = self.model.geometry
            self.xg, self._held = hold_at_stops(self.xg, g.stroke_min, g.stroke_max)

    def held_at_stops(self) -> np.ndarray:
        """Which cylinders (R, 12) ended the last period on an end stop."""
        return self._held

    def axial_forces(self, r: int, f_mea: np.ndarray, load_mass: float) -> np.ndarray:
        """The 12 actuator forces (N) of run ``r`` by closed-chain inverse dynamics: each platform
        with its legs, moved as the cylinders move it, loaded by the bushing wrench ``f_mea``
        (6,) (secondary) and by the welded workpiece of ``load_mass`` kg with the bushing's
        reaction (primary).

        The forces are those of a sensor channel that averages over the control period (its
        anti-aliasing): the accelerations are the period means ``(v_k - v_(k-1)) / T``. The
        instantaneous force is not observable at 1 kHz: the ZOH-driven cylinder has an
        intra-sample acceleration ripple of ``a2 v T / 2`` (about 30 m/s^2 at 0.05 m/s).
        """
        if self._dynamics is None:
            from ..models.pose_dynamics import PlatformInverseDynamics  # noqa: PLC0415

            self._dynamics = tuple(PlatformInverseDynamics(g, self.model.masses) for g in self.model.geometries)
        geometries, wp = self.model.geometries, self.model.workpiece
        rate = self.xg[r, :, 1]
        leg_acc = (rate - self._rate_before[r]) / self.model.period
        poses = self.guess[[r, self.nr + r]]

        def each(q: np.ndarray) -> np.ndarray:           # dl/dq (2, 6, 6), each platform its own
            return np.stack([pose_jacobian(g, q[i]) for i, g in enumerate(geometries)])

        jp = each(poses)
        q_rate = np.linalg.solve(jp, rate.reshape(2, 6, 1))[..., 0]
        h = 1e-6
        jp_dot = (each(poses + h * q_rate) - each(poses - h * q_rate)) / (2 * h)
        q_acc = np.linalg.solve(jp, (leg_acc.reshape(2, 6) - np.einsum("pij,pj->pi", jp_dot, q_rate))[..., None])[..., 0]
        # the bushing's wrench on the secondary at its origin, world axes (attachment = workpiece axes)
        workpiece = wp.workpiece_pose_from_primary(poses[0])
        rot = rotation_zyx(workpiece[3:])
        on_secondary = np.concatenate([rot @ f_mea[:3], rot @ f_mea[3:]])
        # the welded workpiece: what the primary must apply to it, then its reaction on the primary
        e = euler_rate_matrix(poses[0, 3:])
        e_dot = euler_rate_matrix_dot(poses[0, 3:], q_rate[0, 3:])
        omega, alpha = e @ q_rate[0, 3:], e @ q_acc[0, 3:] + e_dot @ q_rate[0, 3:]
        o1, o2 = wp.primary_base + poses[0, :3], wp.secondary_base + poses[1, :3]
        arm = workpiece[:3] - o1
        acc_c = q_acc[0, :3] + np.cross(alpha, arm) + np.cross(omega, np.cross(omega, arm))
        sx, sy, sz = wp.size
        inertia = rot @ np.diag(load_mass / 12 * np.array([sy**2 + sz**2, sx**2 + sz**2, sx**2 + sy**2])) @ rot.T
        reaction_about_c = transport(-on_secondary, o2 - workpiece[:3])
        by_primary = np.concatenate([load_mass * (acc_c - np.array([0.0, 0.0, -STANDARD_GRAVITY])) - reaction_about_c[:3],
                                     inertia @ alpha + np.cross(omega, inertia @ omega) - reaction_about_c[3:]])
        on_primary = -transport(by_primary, workpiece[:3] - o1)
        return np.concatenate([inverse(poses[i], q_rate[i], q_acc[i], wrench)[0] for i, (inverse, wrench)
                               in enumerate(zip(self._dynamics, (on_primary, on_secondary)))])

    def finite(self) -> np.ndarray:
        """Per run (R,): is the plant's state finite."""
        return np.all(np.isfinite(self.xg.reshape(self.nr, -1)), axis=1)

    def interior(self) -> list[tuple[np.ndarray, ...]]:
        """None: the rigid-drive plant exists at the samples only (its sensors are fed once a period)."""
        return []


class MultibodyPlant:
    """Pinocchio assembly per run, the servo as a force source (motor side follows G(s), the screw
    ties it to the leg, with the drive's static load feedforward), linearly implicit trapezoidal steps
    (:func:`models.dynamics.implicit_step`, the motor side stepped exactly beside them) per control period."""

    def __init__(self, model: LoopModel, runs: list[RunSpec], p1: np.ndarray, p2: np.ndarray) -> None:
        from ..models.dynamics import DualAssembly, StewartDynamics, static_actuator_forces  # noqa: PLC0415

        if model.actuator is None or model.masses is None:
            raise LoopError("the multibody plant needs the actuator servo and the masses: build the "
                            "LoopModel with LoopModel.build (hexalign.design.cell.Cell.loop_model)")
        self.model, self.nr = model, len(runs)
        single, second = (StewartDynamics(g, model.masses) for g in model.geometries)
        self.assemblies, self.q, self.v, self.motor, self.feedforward = [], [], [], [], []
        for r, run in enumerate(runs):
            asm = DualAssembly(model.geometry, model.workpiece, model.masses, run.load_mass,
                               model.bushing_stiffness, model.bushing_damping,
                               secondary_geometry=model.secondary_geometry)
            self.assemblies.append(asm)
            self.q.append(asm.configuration(p1[r], p2[r]))
            self.v.append(np.zeros(asm.model.nv))
            # the drive's load feedforward: the static forces of the home pose
            self.feedforward.append(static_actuator_forces(single, model.workpiece, p1[r], p2[r], run.load_mass,
                                                           secondary=second))
            self.motor.append(np.zeros((12, 2)))
        sub = model.period / model.substeps
        self._am, self._bm = cylinder_physical_zoh(model.actuator, sub)
        # the sensors' filters need the signals between the samples too (an unfiltered channel's are zeros)
        self._interior_bushing = bool(model.bushing_sensor.filter_order)
        self.record_interior = bool(self._interior_bushing or model.leg_sensor.filter_order)
        self.sensor_substeps = model.substeps if self.record_interior else 1
        self._interior: list[tuple[np.ndarray, ...]] = []
        self._held = np.zeros((self.nr, 12), dtype=bool)

    def legs(self) -> tuple[np.ndarray, np.ndarray]:
        """Actual extensions and rates (R, 12) of the assemblies' prismatic joints."""
        ext = np.array([q[a.q_index_prismatic] for a, q in zip(self.assemblies, self.q)])
        rate = np.array([v[a.v_index_prismatic] for a, v in zip(self.assemblies, self.v)])
        return ext, rate

    def observe(self, ext: np.ndarray, rate: np.ndarray, t: float,
                labels: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Secondary pose, workpiece pose, bushing wrench and the servo forces (R, ...) of the
        assemblies now (the measured extensions are not needed: the assembly has its own)."""
        del ext, rate, t, labels
        p2, workpiece, f_mea = [], [], []
        for asm, q, v in zip(self.assemblies, self.q, self.v):
            wrench, _ = asm.bushing(q, v)
            f_mea.append(wrench)
            iq = asm.model.joints[asm.workpiece_joint].idx_q
            rot = pin.Quaternion(q[iq + 3:iq + 7]).toRotationMatrix()
            workpiece.append(np.concatenate([q[iq:iq + 3], euler_zyx(rot)]))
            ip = asm.model.joints[asm.platform_joints[1]].idx_q
            rot2 = pin.Quaternion(q[ip + 3:ip + 7]).toRotationMatrix()
            p2.append(np.concatenate([q[ip:ip + 3], euler_zyx(rot2)]))
        return np.array(p2), np.array(workpiece), np.array(f_mea), self._servo_forces()

    def _servo_force(self, r: int, q: np.ndarray, v: np.ndarray, motor: np.ndarray) -> np.ndarray:
        """The servo forces (12,) of run ``r`` at the state (q, v, motor), N (load feedforward included)."""
        asm = self.assemblies[r]
        return (servo_force(self.model.actuator, motor, q[asm.q_index_prismatic], v[asm.v_index_prismatic])
                + self.feedforward[r])

    def _servo_forces(self) -> np.ndarray:
        """The servo forces (R, 12) at the assemblies' present state, N."""
        return np.array([self._servo_force(r, *state) for r, state in enumerate(zip(self.q, self.v, self.motor))])

    def axial_forces(self, r: int, f_mea: np.ndarray, load_mass: float) -> np.ndarray:
        """The 12 servo forces (N) of run ``r`` now: what each leg's axial force sensor sees (the
        assembly has its own wrench and load, so ``f_mea`` and ``load_mass`` are not needed)."""
        del f_mea, load_mass
        return self._servo_force(r, self.q[r], self.v[r], self.motor[r])

    def interior(self) -> list[tuple[np.ndarray, ...]]:
        """Bushing wrench (R, 6), servo forces, leg extensions and rates (R, 12 each) at the substeps
        inside the last period."""
        return self._interior

    def advance(self, u: np.ndarray, jammed: np.ndarray | None = None) -> None:
        """Hold the servo commands u (R, 12), m, over one control period (``substeps`` trapezoidal steps);
        the ``jammed`` drives' (12,) motor sides stay where they are (the screw still carries the load)."""
        step = self.model.period / self.model.substeps
        act = self.model.actuator
        inner = self.model.substeps - 1 if self.record_interior else 0
        wrench, force = np.zeros((inner, self.nr, 6)), np.empty((inner, self.nr, 12))
        ext, rate = np.empty((inner, self.nr, 12)), np.empty((inner, self.nr, 12))
        stops = self.model.stroke_overrun == END_STOP
        g = self.model.geometry
        self._held[:] = False
        for r, asm in enumerate(self.assemblies):
            q, v, motor = self.q[r], self.v[r], self.motor[r]
            for j in range(self.model.substeps):
                motor_next = motor @ self._am.T + u[r][:, None] * self._bm[:, 0]
                if jammed is not None:
                    motor_next[jammed, 0], motor_next[jammed, 1] = motor[jammed, 0], 0.0
                if stops:       # the drive side stops; the screw ties the leg to it
                    motor_next, held = hold_at_stops(motor_next, g.stroke_min, g.stroke_max)
                    self._held[r] |= held
                q, v, _ = implicit_step(asm, q, v, act, motor, self.feedforward[r], step, motor_next)
                motor = motor_next
                if j < inner:
                    if self._interior_bushing:
                        wrench[j, r] = asm.bushing(q, v)[0]
                    ext[j, r], rate[j, r] = q[asm.q_index_prismatic], v[asm.v_index_prismatic]
                    force[j, r] = self._servo_force(r, q, v, motor)
            self.q[r], self.v[r], self.motor[r] = q, v, motor
        self._interior = list(zip(wrench, force, ext, rate))

    def held_at_stops(self) -> np.ndarray:
        """Which drives (R, 12) were held on an end stop at some substep of the last period."""
        return self._held

    def finite(self) -> np.ndarray:
        """Per run (R,): are the configuration and velocity finite."""
        return np.array([np.all(np.isfinite(q)) and np.all(np.isfinite(v)) for q, v in zip(self.q, self.v)])
