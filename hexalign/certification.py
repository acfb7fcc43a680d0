"""Stability certificates of a design's compensation loop (``hexalign.certify``).

The LMIs and their numpy re-checks live in :mod:`hexalign.synthesis.certificate`; this module
applies them to a design: at the secondary's home pose (nominal, robust to the design's drift,
passivity), along every target motion, the largest certified drift and, on request, the delay
margin. The verdict states which plant it covers.

Two plants (``fidelity``): ``multibody`` (default) certifies the whole cell linearised at rest on the
Pinocchio assembly (:mod:`models.linear_assembly`, :mod:`synthesis.multibody_certificate`) at every
load of the design; ``rigid-drive`` the secondary's compensation loop with rigid legs (the paper's
irreversible drives), as the simulation's ``rigid-drive`` plant does.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace
from typing import Any

import control as ct
import numpy as np

from .design.cell import Cell, cell_of
from .design.spec import Design
from .position import discrete_controller
from .synthesis.admittance import AdmittanceGains
from .synthesis.certificate import (Certificate, combined_verdict, certify as certify_loop, certify_passivity,
                                    max_certified_delay, max_stable_delay,
                                    max_certified_drift, secondary_poses_along, bisect_drift,
                                    blend_from_home)
from .models.dynamics import DualAssembly, StewartDynamics, static_actuator_forces
from .models.errors import HexalignError
from .models.fidelities import CERTIFIED
from .models.kinematics import inverse_kinematics, pose_jacobian
from .models.linear_assembly import LinearisationError, body_energy_shares, linearise_assembly
from .models.observer import linearise_observer
from .models.sensors import SensorSpec
from .synthesis.realisation import canonical_controller
from .synthesis.compensation import PrimaryCompliance, bushing_map, primary_bushing_map
from .synthesis.multibody_certificate import MultibodyLoopParts, SampledLoopFamily, max_multibody_delay
from .certificate_cache import certify_multibody          # searched once, then read back and re-checked (§46)
from .synthesis.switching import SwitchingRate
from .verify.disturbance import drift_rate
from .verify.files import POSE_AXES, JsonResult, keyed
from .verify.period import MultibodyLoopMatrix, RigidLoopMatrix
from .verify.pools import process_pool
from .verify.model import loop_model
from .synthesis.certificate import cell_loop_parts

__all__ = ["CertificationResult", "PoseVerdict", "LoadVerdict", "certify", "delay_margin", "DelayMargin", "CertificationError",
           "COVERS", "FIDELITIES", "switching_summary", "switching_rate"]

# what the certificates model, said in every verdict
WIRED_RIGID_COVERS = ("rigid-drive: the cell's loop as the period map wires it, linearised at each pose, both "
                      "platforms' legs rigid and drives irreversible (the H-infinity controller and ZOH cylinder per "
                      "leg, the bushing between the two platforms, the admittances, the channel's delay); the same "
                      "loop at every load; the multibody plant's leg and servo-screw modes are not in it")
"""What the rigid-drive certificate covers when the period map wires it (:class:`RigidDriveCell`)."""

COVERS = {
    "rigid-drive": ("rigid-drive: the secondary's compensation loop linearised at each pose, legs rigid and drives "
                    "irreversible (the H-infinity controller and ZOH cylinder per leg, the bushing, the admittance); "
                    "the multibody plant's leg and servo-screw modes are not in it"),
    "multibody": ("multibody: the whole cell linearised at rest at each pose and load (both platforms with their "
                  "legs, servo screws and motor-side servos, the welded workpiece, the bushing; closures "
                  "eliminated, 48 states), sampled exactly (ZOH) at the control period and closed with the twelve "
                  "per-leg controllers and the admittance, through the force sensor's anti-aliasing filter and "
                  "delay (and the leg-force observer, linearised, when it drives the admittance); not in it: "
                  "stroke end stops, U-joint clearance, sensor noise, and motions large enough to leave the "
                  "linearisation"),
}
FIDELITIES = CERTIFIED
if set(COVERS) != set(CERTIFIED):
    raise ImportError(f"internal: the certificates cover {sorted(COVERS)}, the registry says {sorted(CERTIFIED)}")


class CertificationError(HexalignError):
    """A certification request with an argument out of range."""


@dataclass(frozen=True)
class PoseVerdict:
    """The certificate at one pose along a target motion (pose in m and rad); on the multibody route the
    nominal one, and with drift the switching of the drifting gains (``switching``: the
    :func:`synthesis.switching.certify_switching` result)."""

    target: str
    sample: int
    secondary_pose: np.ndarray
    certified: bool
    decay_rate: float | None
    reason: str
    load: str | None = None
    verdict: str = ""
    switching: dict[str, Any] | None = None

    def to_dict(self) -> dict[str, Any]:
        return {"target": self.target, "sample": self.sample, "load": self.load, "verdict": self.verdict,
                "secondary_position_mm": keyed(POSE_AXES[:3], self.secondary_pose[:3], 1e3),
                "secondary_orientation_deg": keyed(POSE_AXES[3:], np.rad2deg(self.secondary_pose[3:])),
                "certified": self.certified, "decay_rate": self.decay_rate, "reason": self.reason,
                "switching": self.switching}


@dataclass(frozen=True)
class LoadVerdict:
    """The multibody certificates at home for one load of the design."""

    load: str
    mass: float
    nominal: Certificate
    robust: Certificate

    @property
    def certified(self) -> bool:
        return self.nominal.certified and self.robust.certified

    @property
    def verdict(self) -> str:
        return combined_verdict([self.nominal.verdict, self.robust.verdict])

    def to_dict(self) -> dict[str, Any]:
        return {"load": self.load, "mass_kg": self.mass, "certified": self.certified, "verdict": self.verdict,
                "nominal": asdict(self.nominal), "robust": asdict(self.robust)}


@dataclass(frozen=True)
class CertificationResult(JsonResult):
    """The certificates of a design's compensation loop.

    Attributes
    ----------
    certified : bool
        Nominal, robust, passivity and every pose along the motions certified.
    verdict : str
        ``certified``; ``not stable`` when an eigenvalue of one of the certified loops shows it unstable
        (the reason gives it); ``not proven`` when neither (a solver or a re-check failed: which, where
        and at what rate is in the reason).
    decay_rate : float or None
        Of the robust certificate at home (rho: ||x_k|| <= c rho^k).
    reason : str
        Why not, when not ("" when certified).
    drift : float
        The drift delta the robust certificates hold for.
    max_drift : float or None
        The largest drift certified at home (None when not searched).
    max_delay_samples : int or None
        Extra samples of wrench delay certified, nominal gains (None when not searched).
    nominal, robust, passivity : Certificate
    along_motion : tuple of PoseVerdict
    covers : str
        The plant the certificates model.
    fidelity : str
        ``multibody`` or ``rigid-drive``.
    loads : tuple of LoadVerdict
        Multibody: the certificates at home per load (``nominal`` and ``robust`` are the worst of them).
    stable_delay_samples : int or None
        Multibody, with the delay search: the most extra samples for which the loop is stable (spectral
        radius), the boundary the certified margin is measured against.
    """

    SCHEMA = "hexalign.certificate/2"
    certified: bool
    decay_rate: float | None
    reason: str
    drift: float
    max_drift: float | None
    max_delay_samples: int | None
    nominal: Certificate
    robust: Certificate
    passivity: Certificate
    along_motion: tuple[PoseVerdict, ...]
    covers: str = COVERS["rigid-drive"]
    fidelity: str = "rigid-drive"
    loads: tuple[LoadVerdict, ...] = ()
    stable_delay_samples: int | None = None
    verdict: str = field(init=False)

    def __post_init__(self) -> None:
        parts = [c.verdict for c in (self.nominal, self.robust, self.passivity)]
        parts += [v.verdict for v in self.loads] + [v.verdict for v in self.along_motion]
        verdict = combined_verdict(parts)
        if not self.certified and verdict == "certified":    # refused by a part not listed (the primary's)
            verdict = "not proven"
        object.__setattr__(self, "verdict", "certified" if self.certified else verdict)

    def _payload(self) -> dict[str, Any]:
        return {"certified": self.certified, "verdict": self.verdict, "fidelity": self.fidelity, "decay_rate": self.decay_rate,
                "reason": self.reason, "covers": self.covers, "drift": self.drift, "max_drift": self.max_drift,
                "max_delay_samples": self.max_delay_samples, "stable_delay_samples": self.stable_delay_samples,
                "loads": [v.to_dict() for v in self.loads],
                "nominal": asdict(self.nominal), "robust": asdict(self.robust), "passivity": asdict(self.passivity),
                "along_motion": [a.to_dict() for a in self.along_motion]}


def certify(design: Design, controller: ct.StateSpace | None = None, drift: float | None = None,
            along: int = 5, max_drift: bool = True, delay: bool = False,
            gains: AdmittanceGains | None = None, fidelity: str = "multibody",
            delay_limit: int = 40, drive_blocks: tuple = (), cell: Cell | None = None) -> CertificationResult:
    """Certificates of the compensation loop of ``design`` on a plant fidelity.

    Parameters
    ----------
    design : Design
    controller : control.StateSpace, optional
        Discrete per-leg position controller (``dt`` = control period); synthesized from the design
        when omitted.
    drift : float, optional
        Drift delta of M, D, K for the robust certificates, in [0, 1); default the design's
        ``[disturbances.drift]`` fraction.
    along : int
        Poses per target motion (home to target) at which the robust certificate is repeated (>= 1).
    max_drift : bool
        Also search the largest certified drift at home.
    delay : bool
        Also find the delay margin: the most extra samples of wrench delay for which the nominal
        certificate holds at every delay up to it (tens of seconds).
    delay_limit : int
        The most samples the delay search tries (>= 0).
    gains : AdmittanceGains, optional
        Admittance gains to certify instead of the design's (SI).
    fidelity : str
        ``multibody`` (default: the whole cell on the linearised Pinocchio assembly, every load of the
        design; along the motions the nominal certificate) or ``rigid-drive`` (the secondary's loop with
        rigid legs, LMIs; along the motions the robust certificate; with shared impedance, the wrench
        prediction or ``drive_blocks``: both platforms' rigid drives wired by the period map,
        Lyapunov functions, along the motions the nominal certificate).
    drive_blocks : tuple of verify.blocks.Block
        A user's blocks between the drive and the admittances (:class:`verify.period.LoopDefinition`).
    cell : Cell, optional
        The cell of ``design`` as the calling command built it (:func:`design.cell.build_cell`); built
        from ``design`` when omitted.

    Raises
    ------
    CertificationError
        On an argument out of range, or a pose where the multibody cell cannot be linearised.
    """
    if fidelity not in COVERS:
        raise CertificationError(f"certify: fidelity must be one of {list(COVERS)}, got {fidelity!r}")
    if drift is not None and not 0 <= drift < 1:
        raise CertificationError(f"certify: drift must be in [0, 1), got {drift}")
    if along < 1:
        raise CertificationError(f"certify: along must be >= 1, got {along}")
    if delay_limit < 0:
        raise CertificationError(f"certify: delay_limit must be >= 0, got {delay_limit}")
    own = cell_of(design, cell)                  # the design's cell; the loop cells below take the gains
    cell = own.with_gains(gains)
    controller = discrete_controller(design) if controller is None else controller
    drift = design.disturbances.drift.fraction if drift is None else drift
    if fidelity == "multibody":
        return _certify_multibody(design, controller, drift, along, max_drift, delay_limit if delay else None,
                                  MultibodyCell(design, controller, gains, drive_blocks=drive_blocks, cell=own))
    if wired_rigid_drive(design, drive_blocks):
        if design.sensors.bushing.filter_order:
            raise CertificationError(f"certify: {design.source}: the bushing sensor's filter "
                                     f"({design.sensors.bushing.describe()}) is not in the rigid-drive loop model: "
                                     "certify on the multibody linearisation (--fidelity multibody, the default)")
        return _certify_multibody(design, controller, drift, along, max_drift, delay_limit if delay else None,
                                  RigidDriveCell(design, controller, gains, drive_blocks=drive_blocks, cell=own))
    gains = cell.gains
    parts = cell_loop_parts(cell, controller)
    nominal = certify_loop(parts, 0.0, steps=10)
    robust = certify_loop(parts, drift, steps=10)
    passivity = certify_passivity(gains, drift)
    verdicts: list[PoseVerdict] = []
    failed_at = ""
    for name, target in design.targets.items():
        for k, pose in enumerate(secondary_poses_along(cell.workpiece, target.pose, along)):
            cert = certify_loop(cell_loop_parts(cell, controller, pose), drift, grid=1)
            verdicts.append(PoseVerdict(name, k, np.asarray(pose), cert.certified, cert.decay_rate, cert.reason,
                                        verdict=cert.verdict))
            if not cert.certified and not failed_at:
                failed_at = f"along the motion to '{name}', sample {k}: {cert.reason}"
    found_drift = max_certified_drift(parts) if max_drift else None
    found_delay = max_certified_delay(parts, 0.0, limit=delay_limit)[0] if delay else None
    stable_delay = max_stable_delay(parts, 0.0, limit=delay_limit) if delay else None
    reasons = [f"{c.kind}: {c.reason}" for c in (nominal, robust, passivity) if not c.certified]
    reasons += [failed_at] if failed_at else []
    return CertificationResult(not reasons, robust.decay_rate, "; ".join(reasons), drift, found_drift, found_delay,
                               nominal, robust, passivity, tuple(verdicts), _covers(design, "rigid-drive"),
                               stable_delay_samples=stable_delay)


def _driving_sensor(design: Design) -> tuple[bool, SensorSpec]:
    """Whether the leg-force observer drives the admittance, and the channel the admittance reads."""
    legs = design.admittance.force_source == "legs"
    return legs, design.sensors.legs if legs else design.sensors.bushing


def _covers(design: Design, fidelity: str, wired: bool = False) -> str:
    """What a certificate of ``design`` on ``fidelity`` models, with the sensor that drives the admittance
    (``wired``: the rigid-drive loop of both platforms wired by the period map)."""
    legs, sensor = _driving_sensor(design)
    if fidelity == "rigid-drive" and wired:
        return (WIRED_RIGID_COVERS + _mode_text(design)
                + ("; the leg-force observer is not in it: the loop is certified as if the bushing sensor drove the "
                   "admittance (the multibody certificate covers the observer)" if legs else ""))
    if fidelity == "rigid-drive":
        note = (f"; the bushing sensor's delay ({design.sensors.bushing.delay_samples} samples) is in it"
                + ("; the leg-force observer is not: the loop is certified as if the bushing sensor drove "
                   "the admittance (the multibody certificate covers the observer)" if legs else ""))
        return COVERS[fidelity] + note
    source = "the leg-force observer on the legs' axial force sensors" if legs else "the bushing's force/torque sensor"
    return f"{COVERS[fidelity]}; here the admittance is driven by {source}: {sensor.describe()}{_mode_text(design)}"


def _mode_text(design: Design) -> str:
    """``; mode: ...`` and the wrench prediction, as a certificate's coverage states them."""
    ad = design.admittance
    mode = ("shared impedance (both platforms comply, the primary on the bushing's axes)" if ad.shared else
            "primary-secondary (the secondary complies)")
    horizon = ("over the channel's delay, which it is taken to know (in a delay-margin search its horizon follows "
               "the delay)" if ad.prediction_horizon is None else
               f"over a fixed horizon of {ad.prediction_horizon} samples (a delay-margin search's extra delay is "
               "unknown to it)")
    compensation = (f"; the wrench the admittances read is predicted {horizon} (wrench prediction)"
                    if ad.delay_compensation == "wrench-prediction" else "")
    return f"; mode: {mode}{compensation}"


def loads_used(design: Design) -> dict[str, float]:
    """The loads (name -> kg) the design's conditions carry, in the order of first use."""
    used: dict[str, float] = {}
    for c in design.conditions:
        used.setdefault(c.load, c.mass)
    return used


def _describe(asm: DualAssembly, lin: Any) -> Any:
    """``describe(plant eigenvector) -> str``: the bodies sharing the mode's kinetic energy."""
    def describe(vec: np.ndarray) -> str:
        shares = body_energy_shares(asm, lin.q0, lin.basis @ vec[12:24])
        legs = np.abs(vec[:12])
        top = sorted(shares.items(), key=lambda kv: -kv[1])[:3]
        moving = ", ".join(f"{k} {100 * v:.0f} %" for k, v in top if v >= 0.01)
        leg = int(np.argmax(legs))
        return (f"kinetic energy in: {moving}; largest leg motion: {'primary' if leg < 6 else 'secondary'} "
                f"leg {leg % 6 + 1}")
    return describe


class MultibodyCell:
    """Linearisations of a design's cell per load, sampled and ready to close (cached per pose).

    ``cell``: the design's cell as the caller built it (else built from ``design``); ``gains`` replace
    its secondary's admittance gains."""

    fidelity = "multibody"

    def __init__(self, design: Design, controller: ct.StateSpace, gains: AdmittanceGains | None = None,
                 drive_blocks: tuple = (), cell: Cell | None = None) -> None:
        self.cell = cell_of(design, cell).with_gains(gains)
        self.drive_blocks = tuple(drive_blocks)
        # each platform alone (its own geometry), for the drives' static feedforward
        self.single, self.second = (StewartDynamics(g, self.cell.masses) for g in self.cell.geometries)
        self.controller = canonical_controller(controller)     # certificates independent of its coordinates
        self.assemblies: dict[str, DualAssembly] = {}
        self.masses = loads_used(design)
        self.legs_source, self.sensor = _driving_sensor(design)

    def parts(self, load: str, workpiece_pose: np.ndarray, where: str) -> tuple[MultibodyLoopParts, Any]:
        cell = self.cell
        mass = self.masses[load]
        if load not in self.assemblies:
            self.assemblies[load] = DualAssembly(cell.geometry, cell.workpiece, cell.masses, mass,
                                                 cell.bushing_stiffness, cell.bushing_damping,
                                                 secondary_geometry=cell.secondary_geometry)
        asm = self.assemblies[load]
        p1, p2 = cell.workpiece.platform_poses(np.asarray(workpiece_pose, dtype=float))
        try:
            lin = linearise_assembly(asm, self.single, cell.actuator, p1, p2, mass, secondary=self.second)
        except LinearisationError as exc:
            pose = ", ".join(f"{a} {v:.1f}" for a, v in zip(("x_mm", "y_mm", "z_mm"), 1e3 * p2[:3]))
            raise CertificationError(f"certify: the multibody cell cannot be linearised {where} (load '{load}', "
                                     f"secondary at {pose}): {exc}") from exc
        observer = None
        if self.legs_source:
            extensions = np.concatenate([inverse_kinematics(g, p) - g.home_lengths
                                         for g, p in zip(cell.geometries, (p1, p2))])
            observer = linearise_observer(cell.geometry, cell.workpiece, cell.masses, cell.period, extensions,
                                          static_actuator_forces(self.single, cell.workpiece, p1, p2, mass,
                                                                 secondary=self.second),
                                          secondary_geometry=cell.secondary_geometry)
        primary = None if cell.primary_gains is None else PrimaryCompliance(
            cell.primary_gains, pose_jacobian(cell.geometry, p1), primary_bushing_map(p1, cell.workpiece.bushing_attachment))
        parts = MultibodyLoopParts.sample(lin, self.controller, cell.gains, cell.period,
                                          pose_jacobian(cell.secondary_geometry, p2), bushing_map(p2),
                                          sensor=self.sensor, observer=observer, primary=primary,
                                          prediction=cell.bushing_stiffness if cell.wrench_prediction else None,
                                          prediction_horizon=cell.prediction_horizon)
        # the loop matrix is the Jacobian of the period map the engines run, around this sampled plant
        matrix = MultibodyLoopMatrix(cell.geometry, cell.secondary_geometry, p1, p2,
                                     cell.workpiece.bushing_attachment if cell.shared else None, self.drive_blocks)
        return replace(parts, loop_matrix=matrix), _describe(asm, lin)


class RigidDriveCell:
    """The rigid-drive loop of a design wired by the period map (:class:`verify.period.RigidLoopMatrix`):
    for what the paper's secondary-only loop (the LMI certificates) does not model, i.e. shared
    impedance, the wrench prediction and a user's blocks. The rigid-drive loop does not depend on the
    load (the drives are irreversible), so every load of the design has the same loop (built once per pose)."""

    fidelity = "rigid-drive"

    def __init__(self, design: Design, controller: ct.StateSpace, gains: AdmittanceGains | None = None,
                 drive_blocks: tuple = (), cell: Cell | None = None) -> None:
        self.cell = cell_of(design, cell).with_gains(gains)
        self.model = loop_model(self.cell, canonical_controller(controller))
        self.masses = loads_used(design)
        self.drive_blocks = tuple(drive_blocks)
        self._families: dict[bytes, SampledLoopFamily] = {}

    def parts(self, load: str, workpiece_pose: np.ndarray, where: str) -> tuple[SampledLoopFamily, Any]:
        del load, where                          # the same loop at every load; linearised in closed form
        pose = np.asarray(workpiece_pose, dtype=float)
        key = pose.tobytes()
        if key not in self._families:
            p1, p2 = self.cell.workpiece.platform_poses(pose)
            matrix = RigidLoopMatrix(self.cell, tuple(self.model.controller), self.model.cylinder, p1, p2,
                                     self.drive_blocks)
            self._families[key] = SampledLoopFamily(self.cell.gains, self.cell.period, matrix, "rigid-drive", 24)
        return self._families[key], None


def wired_rigid_drive(design: Design, drive_blocks: tuple = ()) -> bool:
    """Whether the rigid-drive certificate of ``design`` takes the period map's route (shared impedance,
    the wrench prediction on a delayed channel or with a horizon, a user's blocks) instead of the LMIs
    of the secondary's loop alone."""
    ad, sensor = design.admittance, design.sensors.bushing
    predicted = ad.delay_compensation == "wrench-prediction" and (sensor.delay_samples > 0
                                                                  or ad.prediction_horizon is not None)
    return bool(ad.shared or predicted or drive_blocks)


def _load_delay_margin(args: tuple[Any, ...]) -> tuple[int, int, Certificate | None]:
    design, cell, matrices, dt, load, limit = args
    # python-control systems do not pickle: a worker rebuilds the controller from its matrices
    mb = MultibodyCell(design, ct.ss(*matrices, dt), cell=cell)
    return max_multibody_delay(mb.parts(load, mb.cell.workpiece.home_pose, "at home")[0], 0.0, limit=limit,
                               certify=certify_multibody)


@dataclass(frozen=True)
class DelayMargin:
    """The multibody delay margin of a design (:func:`delay_margin`).

    Attributes
    ----------
    certified_samples : int
        The most extra samples of wrench delay certified at every delay up to it (``limit`` when the
        search ended there: then a lower bound).
    stable_samples : int
        The stable boundary it is measured against (the loop's eigenvalues), samples.
    limit : int
        Where the search stopped, samples.
    first_failure : str
        The first failing certificate's reason ("" when none failed).
    wall_s : float
        s the search took.
    """

    certified_samples: int
    stable_samples: int
    limit: int
    first_failure: str
    wall_s: float

    @property
    def at_limit(self) -> bool:
        """The search ended at its limit: ``certified_samples`` is a lower bound."""
        return self.certified_samples >= self.limit

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def delay_margin(design: Design, controller: ct.StateSpace | None = None, limit: int = 40,
                 workers: int = 1, cell: Cell | None = None) -> DelayMargin:
    """The multibody delay margin of ``design`` alone (no other certificate): the most extra samples of
    wrench delay certified at every delay up to it, at home, nominal gains, every load of the design
    (the least of them), with the stable boundary it is measured against; the loads on ``workers``
    processes. A wrench prediction without ``prediction_horizon_samples`` is told each delay of the
    search; with a horizon the extra delay is unknown to it (:func:`max_multibody_delay`). ``cell``: the
    design's cell as the caller built it (else built from ``design``); the controller is synthesised
    from the design when omitted.

    Returns
    -------
    DelayMargin
    """
    if limit < 0:
        raise CertificationError(f"delay_margin: limit must be >= 0, got {limit}")
    start = time.perf_counter()
    controller = discrete_controller(design) if controller is None else controller
    cell = cell_of(design, cell)
    matrices = tuple(np.asarray(m) for m in (controller.A, controller.B, controller.C, controller.D))
    jobs = [(design, cell, matrices, controller.dt, load, limit) for load in loads_used(design)]
    if workers > 1 and len(jobs) > 1:
        with process_pool(min(workers, len(jobs))) as pool:
            margins = list(pool.map(_load_delay_margin, jobs))
    else:
        margins = [_load_delay_margin(job) for job in jobs]
    failing = next((m[2].reason for m in sorted(margins, key=lambda m: m[0]) if m[2] is not None), "")
    return DelayMargin(int(min(m[0] for m in margins)), int(min(m[1] for m in margins)), limit, failing,
                       time.perf_counter() - start)


def switching_summary(result: CertificationResult) -> str:
    """One sentence on the switching of the drifting gains: per load its kind and rate and the schedule's
    rate it holds for, or why not; and along the motions ("" without the multibody route's loads)."""
    found = [(v.load, v.robust.extra.get("switching")) for v in result.loads]
    if not found:
        return ""
    if all(sw is None for _, sw in found):
        return "Switching of the drifting gains: not examined (no drift)."
    rate = next(sw for _, sw in found if sw is not None)
    schedule = (f"at most {rate['chatter']} + k/{rate['dwell_samples']:g} jumps in any k samples"
                if rate["dwell_samples"] is not None else "a jump at any sample")
    per_load = "; ".join(
        f"load {load}: " + ("not examined" if sw is None else
                            f"{sw['kind']}, decay rate {sw['decay_rate']:.6f} per sample" if sw["certified"] else
                            f"NOT proven ({sw['text'].removeprefix('switching: not proven ')})")
        for load, sw in found)
    along = [a.switching for a in result.along_motion if a.switching is not None]
    kinds = sorted({sw["kind"] for sw in along if sw["certified"]})
    motion = (f"; along the motions {sum(sw['certified'] for sw in along)}/{len(result.along_motion)} poses "
              f"({', '.join(kinds) or 'none proven'}, among the box's vertices and the nominal gains)"
              if result.along_motion else "")
    return (f"Switching of the drifting gains (±{result.drift:g}, the drift schedule's rate: {schedule}, each jump up "
            f"to {rate['largest_step']:g} of a factor in one sample; at home among the {len(rate['gain_sets'])} gain "
            f"sets of a grid over the box; a jump to gains between the grid's points is not covered): "
            f"{per_load}{motion}.")


def switching_rate(design: Design, drift: float) -> SwitchingRate:
    """How the design's drift schedule switches the gains (:func:`verify.disturbance.drift_rate`) over a run
    of the design's duration, with jumps of up to the box's width at ``drift``."""
    sim = design.simulation
    return drift_rate(int(round(sim.duration / sim.control_period)) + 1, design.disturbances.drift.segments, drift)


def _certify_multibody(design: Design, controller: ct.StateSpace, drift: float, along: int, max_drift: bool,
                       delay_limit: int | None, mb: MultibodyCell | RigidDriveCell) -> CertificationResult:
    """The Lyapunov route of the certificates, over every load and along the motions, on the plant of
    ``mb``."""
    wp = mb.cell.workpiece
    rate = switching_rate(design, drift)
    loads, home_parts = [], []
    for load in mb.masses:
        parts, describe = mb.parts(load, wp.home_pose, "at home")
        home_parts.append(parts)
        loads.append(LoadVerdict(load, mb.masses[load], certify_multibody(parts, 0.0, describe=describe),
                                 certify_multibody(parts, drift, describe=describe, switching=rate)))
    verdicts: list[PoseVerdict] = []
    failed_at = ""
    for name, target in design.targets.items():
        for load in mb.masses:
            for k, pose in enumerate(blend_from_home(wp, target.pose, along)):
                parts, describe = mb.parts(load, pose, f"along the motion to '{name}', sample {k}")
                cert = certify_multibody(parts, 0.0, describe=describe, steps=6)
                switched = None
                if drift > 0 and cert.certified:     # the drifting gains' switching at this pose: among the
                    # vertices and the nominal gains (grid 2: a third of the home proof's 27 gain sets' time)
                    robust = certify_multibody(parts, drift, describe=describe, grid=2, steps=0, switching=rate)
                    switched = robust.extra.get("switching")
                    cert = cert if robust.certified else robust
                p2 = wp.platform_poses(pose)[1]
                verdicts.append(PoseVerdict(name, k, p2, cert.certified, cert.decay_rate, cert.reason, load,
                                            cert.verdict, switching=switched))
                if not cert.certified and not failed_at:
                    failed_at = f"along the motion to '{name}', sample {k}, load '{load}': {cert.reason}"
    refused = [v for v in loads if not v.certified]
    worst = refused[0] if refused else max(loads, key=lambda v: v.robust.decay_rate or 0.0)
    found_drift = bisect_drift(lambda delta: all(certify_multibody(p, delta, grid=1, steps=0).certified
                                                 for p in home_parts)) if max_drift else None
    found_delay = stable_delay = None
    if delay_limit is not None:
        margins = [max_multibody_delay(p, 0.0, limit=delay_limit, certify=certify_multibody)[:2] for p in home_parts]
        found_delay, stable_delay = min(m[0] for m in margins), min(m[1] for m in margins)
    reasons = [f"load '{v.load}' ({v.mass:g} kg) {c.kind}: {c.reason}" for v in loads
               for c in (v.nominal, v.robust) if not c.certified]
    passivity = certify_passivity(mb.cell.gains, drift)
    reasons += [f"passivity: {passivity.reason}"] if not passivity.certified else []
    if mb.cell.primary_gains is not None:
        primary_passivity = certify_passivity(mb.cell.primary_gains, drift)
        reasons += [f"passivity of the primary's admittance: {primary_passivity.reason}"] \
            if not primary_passivity.certified else []
    reasons += [failed_at] if failed_at else []
    return CertificationResult(not reasons, worst.robust.decay_rate, "; ".join(reasons), drift, found_drift,
                               found_delay, worst.nominal, worst.robust, passivity, tuple(verdicts),
                               _covers(design, mb.fidelity, isinstance(mb, RigidDriveCell)), mb.fidelity, tuple(loads),
                               stable_delay)
