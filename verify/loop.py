"""The primary-secondary loop of Fig. 4 at the control period, rigid-drive fidelity, batched.

Primary: q_d -> IK -> leg extensions -> per-leg discrete H-infinity controller -> cylinder.
Secondary: its planned leg extensions from q_d + Delta q -> FK -> + q_c -> IK -> per-leg
controller -> cylinder. Admittance driven by F_in = F_mea - F_sync (eq. 18): F_mea the bushing
wrench of Table 2 from the relative pose and twist of the two attachment frames, F_sync the
same wrench at the planned (synchronized) poses of the model.

Two plants behind one loop: ``rigid-drive`` (paper Sect. 4.2: irreversible cylinders): leg
length = home length + cylinder extension (+ U-joint clearance); platform poses by warm-started
FK; workpiece pose from the primary (welded); leg forces quasi-static (gravity through J^-T), for
the record and for the clearance model. Many runs advance together: every array has a leading run
axis and each FK call solves all platforms of all runs at once. ``multibody``: the Pinocchio
assembly (models.dynamics.DualAssembly) with the servo as a force source, integrated linearly
implicitly (the servo screws and the bushing are the stiff parts). With a screw much softer than
the design's 2e9 N/m the cantilevered workpiece rocks on the primary's screws below the position
loop's crossover and the closed loop oscillates at ~35 Hz until it diverges.

The loop acts on extensions (docs/readings.md §7): G maps commanded to actual extension.
"""

from __future__ import annotations

import time as _time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pinocchio as pin

from ..models.coupling import bushing_wrench, rotation_vector, transport
from ..models.errors import HexalignError
from ..models.dynamics import Masses, implicit_step
from ..models.geometry import (StewartGeometry, WorkpieceGeometry, euler_rate_matrix, euler_zyx, pose_to_transform,
                             rotation_zyx)
from ..models.kinematics import forward_kinematics, inverse_kinematics, jacobian, pose_jacobian
from ..models.observer import LegForceObserver
from ..synthesis.admittance import AdmittanceGains, admittance_discrete
from ..models.actuator import cylinder_physical_discrete
from ..synthesis.certificate import bushing_map
from .disturbance import DriftSchedule, clearance_offset

__all__ = ["LoopError", "LoopModel", "RunSpec", "RunRecord", "simulate"]

GRAVITY = 9.80665


class LoopError(HexalignError):
    """A run that had to stop: NaN, FK failure or stroke overrun (time, run, platform and leg named)."""


@dataclass(frozen=True)
class LoopModel:
    """Everything fixed for a design: geometry, controller, cylinder, admittance, bushing (SI)."""

    geometry: StewartGeometry
    workpiece: WorkpieceGeometry
    controller: tuple[np.ndarray, ...]   # discrete per-leg controller (A, B, C, D), u = K e
    cylinder: tuple[np.ndarray, ...]     # discrete ZOH cylinder (A, B), state [l, l']
    gains: AdmittanceGains
    bushing_stiffness: np.ndarray
    bushing_damping: np.ndarray
    period: float
    platform_mass: float
    clearance: float
    stroke_overrun: str = "stop"
    actuator: Any = None      # ActuatorSpec with the servo (multibody only)
    masses: Any = None        # models.dynamics.Masses (multibody only)
    substeps: int = 4         # plant RK4 steps per control period (multibody only)

    @classmethod
    def from_design(cls, design: Any, controller: Any) -> "LoopModel":
        """``controller``: the discrete per-leg controller (python-control, dt = control period)."""
        period = design.simulation.control_period
        cyl = cylinder_physical_discrete(design.actuator, period)
        ctrl = tuple(np.asarray(m, dtype=float) for m in (controller.A, controller.B, controller.C, controller.D))
        return cls(StewartGeometry.from_design(design), WorkpieceGeometry.from_design(design), ctrl,
                   (np.asarray(cyl.A), np.asarray(cyl.B)), AdmittanceGains.from_design(design),
                   np.asarray(design.bushing.stiffness), np.asarray(design.bushing.damping), period,
                   design.platform.platform_mass, design.disturbances.clearance.radial_clearance,
                   design.simulation.stroke_overrun, design.actuator, Masses.from_design(design),
                   design.simulation.multibody_substeps)


@dataclass(frozen=True)
class RunSpec:
    """One run: workpiece trajectory (N, 6) in {W}, asynchrony (N, 6), and what is switched on.

    ``leg_step`` (N, 12) is an output disturbance on the cylinders (primary legs 0-5,
    secondary 6-11); ``drift`` the admittance gain schedule (None: no drift).
    ``force_source``: what drives the admittance, the bushing reading (``"bushing"``) or the
    leg-force observer (``"legs"``, :mod:`models.observer`) fed with the 12 axial forces, each
    with Gaussian noise of ``sensor_noise`` times its reading drawn from ``sensor_seed``.
    """

    label: str
    workpiece_path: np.ndarray
    asynchrony: np.ndarray
    admittance: bool = True
    load_mass: float = 0.0
    drift: DriftSchedule | None = None
    leg_step: np.ndarray | None = None
    force_source: str = "bushing"
    sensor_noise: float = 0.0
    sensor_seed: int = 0


@dataclass
class RunRecord:
    """Time series of one run (SI). Shapes (N, k)."""

    label: str
    time: np.ndarray
    workpiece_pose: np.ndarray
    workpiece_target: np.ndarray
    leg_error: np.ndarray            # commanded - actual extension, primary 0-5, secondary 6-11
    bushing_wrench: np.ndarray       # F_mea in the bushing frame (N, N m)
    internal_force: np.ndarray       # F_in = F_mea - F_sync (N, N m)
    compensation: np.ndarray         # q_c (m, rad)
    leg_force: np.ndarray            # quasi-static axial forces (N), 12 legs
    wall_time: float = 0.0
    info: dict[str, Any] = field(default_factory=dict)
    internal_force_estimate: np.ndarray | None = None   # the observer's F_in (legs source only)
    resultant_estimate: np.ndarray | None = None        # the observer's resultant on the workpiece


def _relative(att_pose: np.ndarray, plat_pose: np.ndarray) -> np.ndarray:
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
    wrench[..., 2] = mass * GRAVITY
    return np.linalg.solve(np.swapaxes(jacobian(geometry, pose), -1, -2), wrench[..., None])[..., 0]


def _check_stroke(geometry: StewartGeometry, extension: np.ndarray, what: str, t: float,
                  labels: list[str], policy: str, events: list[list[str]]) -> None:
    """Stop (policy ``stop``) or note in ``events[run]`` (``record``) legs outside the window."""
    bad = (extension < geometry.stroke_min) | (extension > geometry.stroke_max)
    if not np.any(bad):
        return
    for r, leg in np.argwhere(bad):
        platform = "primary" if leg < 6 else "secondary"
        message = (f"run '{labels[r]}' at t = {t:.3f} s: {what} of the {platform} leg {leg % 6 + 1} "
                   f"is {extension[r, leg] * 1e3:.3f} mm, outside the stroke window "
                   f"[{geometry.stroke_min * 1e3:g}, {geometry.stroke_max * 1e3:g}] mm")
        if policy == "stop":
            raise LoopError(message)
        events[r].append(message)


class RigidDrivePlant:
    """Irreversible cylinders: leg = home + cylinder output (+ clearance); poses by batched FK."""

    def __init__(self, model: LoopModel, runs: list[RunSpec], p1: np.ndarray, p2: np.ndarray) -> None:
        self.model = model
        self.nr = len(runs)
        self.xg = np.zeros((self.nr, 12, 2))
        self.guess = np.concatenate([p1, p2])
        masses = np.array([r.load_mass for r in runs])
        self._dynamics = None
        self._rate_before = np.zeros((self.nr, 12))
        self.platform_masses = np.concatenate([masses + model.platform_mass, np.full(self.nr, model.platform_mass)])

    def legs(self) -> tuple[np.ndarray, np.ndarray]:
        """Actual extensions and rates (R, 12)."""
        return self.xg[..., 0], self.xg[..., 1]

    def observe(self, ext: np.ndarray, rate: np.ndarray, t: float, labels: list[str]):
        """Platform poses, workpiece pose, bushing wrench (bushing frame) and leg forces (R, ...)."""
        g, wp, nr = self.model.geometry, self.model.workpiece, self.nr
        force = _static_leg_forces(g, self.guess, self.platform_masses).reshape(2, nr, 6)
        force = np.concatenate([force[0], force[1]], axis=1)
        lengths = np.tile(g.home_lengths, 2) + ext + clearance_offset(force, self.model.clearance)
        fk = forward_kinematics(g, np.concatenate([lengths[:, :6], lengths[:, 6:]]), guess=self.guess)
        if not fk.all_converged:
            i = int(np.flatnonzero(~fk.converged)[0])
            raise LoopError(f"run '{labels[i % nr]}' at t = {t:.3f} s: FK of the "
                            f"{'primary' if i < nr else 'secondary'} platform failed: {fk.reason[i]}")
        self.guess = fk.pose
        p1, p2 = fk.pose[:nr], fk.pose[nr:]
        workpiece = wp.workpiece_pose_from_primary(p1)
        att = wp.platform_poses(workpiece)[1]
        # bushing: relative pose and twist of the secondary frame w.r.t. the workpiece's attachment
        delta = _relative(att, p2)
        tw1 = _twist(g, p1, rate[:, :6])
        tw2 = _twist(g, p2, rate[:, 6:])
        arm = att[:, :3] + wp.secondary_base - (p1[:, :3] + wp.primary_base)
        v_att = tw1[:, :3] + np.cross(tw1[:, 3:], arm)
        rot_att_t = np.swapaxes(pose_to_transform(att)[:, :3, :3], -1, -2)
        dv = tw2[:, :3] - v_att - np.cross(tw1[:, 3:], p2[:, :3] - att[:, :3])
        rel_twist = np.concatenate([np.einsum("rij,rj->ri", rot_att_t, dv),
                                    np.einsum("rij,rj->ri", rot_att_t, tw2[:, 3:] - tw1[:, 3:])], axis=1)
        f_mea = bushing_wrench(delta, rel_twist, self.model.bushing_stiffness, self.model.bushing_damping)
        return p2, workpiece, f_mea, force

    def advance(self, u: np.ndarray) -> None:
        ag, bg = self.model.cylinder
        self._rate_before = self.xg[..., 1].copy()
        self.xg = np.einsum("ij,rlj->rli", ag, self.xg) + bg[:, 0] * u[..., None]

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
            from ..models.dynamics import StewartDynamics  # noqa: PLC0415

            self._dynamics = StewartDynamics(self.model.geometry, self.model.masses)
        g, wp = self.model.geometry, self.model.workpiece
        rate = self.xg[r, :, 1]
        leg_acc = (rate - self._rate_before[r]) / self.model.period
        poses = self.guess[[r, self.nr + r]]
        jp = pose_jacobian(g, poses)
        q_rate = np.linalg.solve(jp, rate.reshape(2, 6, 1))[..., 0]
        h = 1e-6
        jp_dot = (pose_jacobian(g, poses + h * q_rate) - pose_jacobian(g, poses - h * q_rate)) / (2 * h)
        q_acc = np.linalg.solve(jp, (leg_acc.reshape(2, 6) - np.einsum("pij,pj->pi", jp_dot, q_rate))[..., None])[..., 0]
        # the bushing's wrench on the secondary at its origin, world axes (attachment = workpiece axes)
        workpiece = wp.workpiece_pose_from_primary(poses[0])
        rot = rotation_zyx(workpiece[3:])
        on_secondary = np.concatenate([rot @ f_mea[:3], rot @ f_mea[3:]])
        # the welded workpiece: what the primary must apply to it, then its reaction on the primary
        e = euler_rate_matrix(poses[0, 3:])
        e_dot = (euler_rate_matrix(poses[0, 3:] + h * q_rate[0, 3:])
                 - euler_rate_matrix(poses[0, 3:] - h * q_rate[0, 3:])) / (2 * h)
        omega, alpha = e @ q_rate[0, 3:], e @ q_acc[0, 3:] + e_dot @ q_rate[0, 3:]
        o1, o2 = wp.primary_base + poses[0, :3], wp.secondary_base + poses[1, :3]
        arm = workpiece[:3] - o1
        acc_c = q_acc[0, :3] + np.cross(alpha, arm) + np.cross(omega, np.cross(omega, arm))
        sx, sy, sz = wp.size
        inertia = rot @ np.diag(load_mass / 12 * np.array([sy**2 + sz**2, sx**2 + sz**2, sx**2 + sy**2])) @ rot.T
        reaction_about_c = transport(-on_secondary, o2 - workpiece[:3])
        by_primary = np.concatenate([load_mass * (acc_c - np.array([0.0, 0.0, -GRAVITY])) - reaction_about_c[:3],
                                     inertia @ alpha + np.cross(omega, inertia @ omega) - reaction_about_c[3:]])
        on_primary = -transport(by_primary, workpiece[:3] - o1)
        out = [self._dynamics.inverse_dynamics(poses[i], q_rate[i], q_acc[i], w)[0]
               for i, w in enumerate((on_primary, on_secondary))]
        return np.concatenate(out)

    def finite(self) -> np.ndarray:
        return np.all(np.isfinite(self.xg.reshape(self.nr, -1)), axis=1)


class MultibodyPlant:
    """Pinocchio assembly per run, the servo as a force source (motor side follows G(s), the screw
    ties it to the leg, with the drive's static load feedforward), linearly implicit steps
    (:func:`models.dynamics.implicit_step`) per control period."""

    def __init__(self, model: LoopModel, runs: list[RunSpec], p1: np.ndarray, p2: np.ndarray) -> None:
        from ..models.dynamics import DualAssembly, StewartDynamics, static_actuator_forces  # noqa: PLC0415

        if model.actuator is None or model.masses is None:
            raise LoopError("the multibody plant needs the actuator servo and the masses: build the "
                            "LoopModel with LoopModel.from_design")
        self.model, self.nr = model, len(runs)
        single = StewartDynamics(model.geometry, model.masses)
        self.assemblies, self.q, self.v, self.motor, self.feedforward = [], [], [], [], []
        for r, run in enumerate(runs):
            asm = DualAssembly(model.geometry, model.workpiece, model.masses, run.load_mass,
                               model.bushing_stiffness, model.bushing_damping)
            self.assemblies.append(asm)
            self.q.append(asm.configuration(p1[r], p2[r]))
            self.v.append(np.zeros(asm.model.nv))
            # the drive's load feedforward: the static forces of the home pose
            self.feedforward.append(static_actuator_forces(single, model.workpiece, p1[r], p2[r], run.load_mass))
            self.motor.append(np.zeros((12, 2)))
        sub = model.period / model.substeps
        cyl = cylinder_physical_discrete(model.actuator, sub)
        self._am, self._bm = np.asarray(cyl.A), np.asarray(cyl.B)
        self._last_force = np.zeros((self.nr, 12))

    def legs(self) -> tuple[np.ndarray, np.ndarray]:
        ext = np.array([q[a.q_index_prismatic] for a, q in zip(self.assemblies, self.q)])
        rate = np.array([v[a.v_index_prismatic] for a, v in zip(self.assemblies, self.v)])
        return ext, rate

    def observe(self, ext: np.ndarray, rate: np.ndarray, t: float, labels: list[str]):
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
        return np.array(p2), np.array(workpiece), np.array(f_mea), self._last_force.copy()

    def advance(self, u: np.ndarray) -> None:
        step = self.model.period / self.model.substeps
        act = self.model.actuator
        for r, asm in enumerate(self.assemblies):
            q, v, motor = self.q[r], self.v[r], self.motor[r]
            for _ in range(self.model.substeps):
                q, v, force = implicit_step(asm, q, v, act, motor, self.feedforward[r], step)
                motor = motor @ self._am.T + u[r][:, None] * self._bm[:, 0]
            self.q[r], self.v[r], self.motor[r] = q, v, motor
            self._last_force[r] = force

    def finite(self) -> np.ndarray:
        return np.array([np.all(np.isfinite(q)) and np.all(np.isfinite(v)) for q, v in zip(self.q, self.v)])


PLANTS = {"rigid-drive": RigidDrivePlant, "multibody": MultibodyPlant}


def simulate(model: LoopModel, runs: list[RunSpec], fidelity: str = "rigid-drive") -> list[RunRecord]:
    """Simulate the runs together (same length N) on a plant fidelity and return their records.

    The loop (commands, controllers, admittance, F_in) is the same for every fidelity; the plant
    (``rigid-drive`` or ``multibody``) turns controller outputs into leg motion, poses and the
    bushing wrench.

    Raises
    ------
    LoopError
        On a NaN state, an FK failure or a stroke overrun, naming the time, run, platform and leg.
    """
    if fidelity not in PLANTS:
        raise LoopError(f"fidelity must be one of {sorted(PLANTS)}, got {fidelity!r}")
    start = _time.perf_counter()
    g, wp = model.geometry, model.workpiece
    n = runs[0].workpiece_path.shape[0]
    if any(r.workpiece_path.shape[0] != n or r.asynchrony.shape[0] != n for r in runs):
        raise ValueError("all runs must have the same number of samples")
    nr = len(runs)
    labels = [r.label for r in runs]
    time = np.arange(n) * model.period
    home = g.home_lengths
    path = np.stack([r.workpiece_path for r in runs], axis=1)               # (N, R, 6)
    p1_plan, p2_plan = wp.platform_poses(path)                               # (N, R, 6)
    l1_cmd = inverse_kinematics(g, p1_plan) - home                           # primary commands
    # secondary: its planned leg curves (with the asynchrony) turned back into poses by FK (Fig. 4)
    p2_async = p2_plan + np.stack([r.asynchrony for r in runs], axis=1)
    fk_plan = forward_kinematics(g, inverse_kinematics(g, p2_async).reshape(-1, 6),
                                 guess=p2_async.reshape(-1, 6))
    if not fk_plan.all_converged:
        i = int(np.flatnonzero(~fk_plan.converged)[0])
        raise LoopError(f"run '{labels[i % nr]}' at t = {time[i // nr]:.3f} s: FK of the secondary's "
                        f"planned legs failed: {fk_plan.reason[i]}")
    p2_cmd_plan = fk_plan.pose.reshape(n, nr, 6)
    leg_step = np.stack([r.leg_step if r.leg_step is not None else np.zeros((n, 12)) for r in runs], axis=1)
    use_adm = np.array([r.admittance for r in runs])
    # F_sync: the bushing wrench at the planned, synchronized poses (zero for a consistent plan)
    att_plan = wp.platform_poses(wp.workpiece_pose_from_primary(p1_plan))[1]
    f_sync = -_relative(att_plan, p2_plan) * model.bushing_stiffness

    plant = PLANTS[fidelity](model, runs, p1_plan[0], p2_plan[0])
    ak, bk, ck, dk = model.controller
    xk = np.zeros((nr, 12, ak.shape[0]))
    xa = np.zeros((nr, 12))
    adm_a = np.empty((nr, 12, 12))
    adm_b = np.empty((nr, 12, 6))
    factors_now = np.full((nr, 3), np.nan)

    def set_gains(r: int, factors: np.ndarray) -> None:
        sysd = admittance_discrete(model.gains.scaled(*factors), model.period)
        adm_a[r], adm_b[r] = np.asarray(sysd.A), np.asarray(sysd.B)
        factors_now[r] = factors

    for r in range(nr):
        set_gains(r, np.ones(3))
    unknown = sorted({r.force_source for r in runs} - {"bushing", "legs"})
    if unknown:
        raise LoopError(f"force_source must be 'bushing' or 'legs', got {unknown}")
    legs_runs = [r for r, run in enumerate(runs) if run.force_source == "legs" and run.admittance]
    if legs_runs and fidelity != "rigid-drive":
        raise LoopError(f"run '{labels[legs_runs[0]]}': force_source = 'legs' runs on the rigid-drive plant only. "
                        "On the multibody plant the servo force carries the stiff screw's leg mode (about "
                        "4 kHz with the 2e9 N/m screw), which a 1 kHz force channel aliases, and the "
                        "observer-driven loop diverges within 0.1 s; use force_source = 'bushing' there")
    observers = {r: LegForceObserver(g, wp, model.masses, model.period) for r in legs_runs}
    noise = {r: np.random.default_rng(runs[r].sensor_seed) for r in legs_runs}
    rec_est = np.full((n, nr, 6), np.nan)
    rec_res = np.full((n, nr, 6), np.nan)
    rec_pose = np.empty((n, nr, 6))
    rec_err = np.empty((n, nr, 12))
    rec_fb = np.empty((n, nr, 6))
    rec_fin = np.empty((n, nr, 6))
    rec_qc = np.empty((n, nr, 6))
    rec_force = np.empty((n, nr, 12))
    events: list[list[str]] = [[] for _ in runs]
    for k in range(n):
        t = time[k]
        for r, run in enumerate(runs):
            if run.drift is not None:
                f = run.drift.factors_at(k)
                if not np.array_equal(f, factors_now[r]):
                    set_gains(r, f)
        q_c = np.where(use_adm[:, None], xa[:, :6], 0.0)
        l2_cmd = inverse_kinematics(g, p2_cmd_plan[k] + q_c) - home
        cmd = np.concatenate([l1_cmd[k], l2_cmd], axis=1)                      # (R, 12)
        actual, rate = plant.legs()
        ext = actual + leg_step[k]                                             # measured extensions
        _check_stroke(g, cmd, "the commanded extension", t, labels, model.stroke_overrun, events)
        _check_stroke(g, ext, "the extension", t, labels, model.stroke_overrun, events)
        p2, workpiece, f_mea, force = plant.observe(ext, rate, t, labels)
        f_in = f_mea - f_sync[k]
        drive = f_in.copy()
        for r in legs_runs:
            true = plant.axial_forces(r, f_mea[r], runs[r].load_mass)
            measured = true * (1.0 + runs[r].sensor_noise * noise[r].standard_normal(12))
            est = observers[r].update(ext[r], rate[r], measured)
            drive[r] = est.bushing_wrench - f_sync[k, r]
            rec_est[k, r], rec_res[k, r] = drive[r], est.resultant
        gen_force = np.einsum("rji,rj->ri", bushing_map(p2), drive)
        # controllers, then the plant over one period, then the admittance with this sample's wrench
        err = cmd - ext
        u = np.einsum("ij,rlj->rli", ck, xk)[..., 0] + dk[0, 0] * err
        xk = np.einsum("ij,rlj->rli", ak, xk) + bk[:, 0] * err[..., None]
        plant.advance(u)
        xa = np.einsum("rij,rj->ri", adm_a, xa) + np.einsum("rij,rj->ri", adm_b, gen_force)
        bad = ~(plant.finite() & np.all(np.isfinite(xa), axis=1))
        if np.any(bad):
            raise LoopError(f"run '{labels[int(np.flatnonzero(bad)[0])]}' at t = {t:.3f} s: the state is not "
                            "finite (NaN/inf)")
        rec_pose[k], rec_err[k], rec_fb[k], rec_fin[k], rec_qc[k], rec_force[k] = (
            workpiece, err, f_mea, f_in, q_c, force)
    wall = _time.perf_counter() - start
    return [RunRecord(run.label, time, rec_pose[:, r], run.workpiece_path, rec_err[:, r], rec_fb[:, r],
                      rec_fin[:, r], rec_qc[:, r], rec_force[:, r], wall,
                      {"batch": nr, "fidelity": fidelity, "stroke_events": len(events[r]),
                       "first_stroke_event": events[r][0] if events[r] else "",
                       "force_source": run.force_source if r in observers else "bushing"},
                      rec_est[:, r] if r in observers else None, rec_res[:, r] if r in observers else None)
            for r, run in enumerate(runs)]
