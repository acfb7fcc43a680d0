"""The typed parts of :class:`hexalign.results.ReproduceResult` that its studies make outside the public
API: the kinematic study, the cylinder's re-identification, the figure runs, the leg-force observer
study, the delay margins of the gain sets and the fixed-structure (PID) study.

Each is a frozen dataclass that the report and the CLI read by attribute; ``to_dict()`` gives the
JSON-ready form ``results.json`` holds (units in the keys, lengths in mm and angles in degrees, as
before these types existed) and ``to_json()`` its text. Inside, poses are SI (m, rad).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any

import numpy as np

from .outputs import pose_keyed
from .verify.files import WRENCH_AXES, keyed, to_json
from .verify.metrics import COMPONENTS

__all__ = ["FkSolve", "FkTracking", "PlatformKinematics", "TargetKinematics", "ConditionEntry", "KinematicStudy",
           "CylinderIdentification", "FigureRunsSummary", "ObserverRuns", "ObserverCertificate", "ObserverStudy",
           "DelayRow", "DelayStudy", "LoopEntry", "PidStudy"]


class _Part:
    """``to_json()`` of a part's ``to_dict()``; ``to_dict()`` is the fields as they are (a part whose JSON
    renames or converts them overrides it)."""

    def to_dict(self) -> dict[str, Any]:
        """The fields as plain data (dataclasses.asdict)."""
        return asdict(self)

    def to_json(self) -> str:
        """:meth:`to_dict` as indented JSON text."""
        return to_json(self.to_dict())


# -- the kinematic study --------------------------------------------------------------------------

@dataclass(frozen=True)
class FkSolve(_Part):
    """One forward-kinematics solve from home of a target's leg lengths.

    Attributes
    ----------
    converged : bool
    iterations : int
    residual : float
        m.
    pose_error : ndarray (6,)
        Solution minus target, m and rad.
    """

    converged: bool
    iterations: int
    residual: float
    pose_error: np.ndarray

    def to_dict(self) -> dict[str, Any]:
        return {"converged": self.converged, "iterations": self.iterations, "residual_mm": self.residual * 1e3,
                **pose_keyed(self.pose_error, "pose_error_")}


@dataclass(frozen=True)
class FkTracking(_Part):
    """FK tracking of a planned path at the control period, each solve warm-started from the previous.

    Attributes
    ----------
    samples, failures : int
    mean_iterations : float
    max_iterations : int
    max_pose_error : float
        Largest component of the pose error over the path (m and rad alike).
    wall_s : float
        s of the batch the path was tracked in.
    paths_in_batch : int
    """

    samples: int
    failures: int
    mean_iterations: float
    max_iterations: int
    max_pose_error: float
    wall_s: float
    paths_in_batch: int


@dataclass(frozen=True)
class PlatformKinematics(_Part):
    """One platform at one target.

    Attributes
    ----------
    pose : ndarray (6,)
        The platform's {P} in its {B}, m and rad.
    leg_lengths, extension : ndarray (6,)
        m.
    max_extension, min_stroke_margin : float
        m.
    within_stroke : bool
    jacobian_condition : float
    fk_newton, fk_broyden : FkSolve
    trajectory_within_stroke : bool
    trajectory_min_stroke_margin : float
        m, over the planned path.
    tracking_newton, tracking_broyden : FkTracking
    """

    pose: np.ndarray
    leg_lengths: np.ndarray
    extension: np.ndarray
    max_extension: float
    min_stroke_margin: float
    within_stroke: bool
    jacobian_condition: float
    fk_newton: FkSolve
    fk_broyden: FkSolve
    trajectory_within_stroke: bool
    trajectory_min_stroke_margin: float
    tracking_newton: FkTracking
    tracking_broyden: FkTracking

    @property
    def tracking_failures(self) -> int:
        """FK tracking failures of both methods."""
        return self.tracking_newton.failures + self.tracking_broyden.failures

    def to_dict(self) -> dict[str, Any]:
        return {**pose_keyed(self.pose), "leg_lengths_mm": (self.leg_lengths * 1e3).tolist(),
                "extension_mm": (self.extension * 1e3).tolist(), "max_extension_mm": self.max_extension * 1e3,
                "min_stroke_margin_mm": self.min_stroke_margin * 1e3, "within_stroke": self.within_stroke,
                "jacobian_condition": self.jacobian_condition, "fk_newton": self.fk_newton.to_dict(),
                "fk_broyden": self.fk_broyden.to_dict(), "trajectory_within_stroke": self.trajectory_within_stroke,
                "trajectory_min_stroke_margin_mm": self.trajectory_min_stroke_margin * 1e3,
                "tracking": {"newton": self.tracking_newton.to_dict(), "broyden": self.tracking_broyden.to_dict()}}


@dataclass(frozen=True)
class TargetKinematics(_Part):
    """Both platforms at one target of the workpiece (``pose``: the workpiece's, m and rad)."""

    pose: np.ndarray
    primary: PlatformKinematics
    secondary: PlatformKinematics

    @property
    def platforms(self) -> tuple[tuple[str, PlatformKinematics], tuple[str, PlatformKinematics]]:
        """``(("primary", ...), ("secondary", ...))``."""
        return ("primary", self.primary), ("secondary", self.secondary)

    def to_dict(self) -> dict[str, Any]:
        return {**pose_keyed(self.pose, "workpiece_"), "primary": self.primary.to_dict(),
                "secondary": self.secondary.to_dict()}


@dataclass(frozen=True)
class ConditionEntry(_Part):
    """A working condition of the design: id, load name and mass (kg), target name."""

    id: int
    load: str
    mass_kg: float
    target: str


@dataclass(frozen=True)
class KinematicStudy(_Part):
    """The kinematics of every target of a design (:func:`hexalign.pipeline.kinematic_study`).

    Attributes
    ----------
    design : str
    home_leg_lengths, home_leg_lengths_secondary : ndarray (6,)
        m, each platform's.
    stroke_window : tuple of float
        (min, max) extension about home, m.
    control_period : float
        s.
    targets : dict of str to TargetKinematics
        By the design's target names, in the design's order.
    conditions : tuple of ConditionEntry
    """

    design: str
    home_leg_lengths: np.ndarray
    home_leg_lengths_secondary: np.ndarray
    stroke_window: tuple[float, float]
    control_period: float
    targets: dict[str, TargetKinematics]
    conditions: tuple[ConditionEntry, ...]

    def to_dict(self) -> dict[str, Any]:
        return {"design": self.design, "home_leg_length_mm": (self.home_leg_lengths * 1e3).tolist(),
                "home_leg_length_secondary_mm": (self.home_leg_lengths_secondary * 1e3).tolist(),
                "stroke_window_mm": [self.stroke_window[0] * 1e3, self.stroke_window[1] * 1e3],
                "control_period_s": self.control_period,
                "targets": {name: t.to_dict() for name, t in self.targets.items()},
                "conditions": [c.to_dict() for c in self.conditions]}


# -- the cylinder, the figure runs -----------------------------------------------------------------

@dataclass(frozen=True)
class CylinderIdentification(_Part):
    """Eq. (16) re-identified from a simulated step of the design's cylinder.

    Attributes
    ----------
    identified : dict of str to float
        The fit (:func:`models.actuator.identify_actuator`): ``a0`` (= 1), ``a1`` (1/s), ``a2``, ``b0``
        (1/s^2), ``rms_residual`` (m).
    design : dict of str to float
        The design's ``a1``, ``a2``, ``b0``, normalised by its ``a0``.
    relative_error : dict of str to float
        Fit over design minus 1, per parameter.
    noise_fraction : float
    samples : int
    """

    identified: dict[str, float]
    design: dict[str, float]
    relative_error: dict[str, float]
    noise_fraction: float
    samples: int


@dataclass(frozen=True)
class FigureRunsSummary(_Part):
    """What the report quotes of the figure runs: their condition and the leg step's recovery in the
    closed loop (s)."""

    condition: int
    step_recovery_in_loop_s: float


# -- the leg-force observer ------------------------------------------------------------------------

@dataclass(frozen=True)
class ObserverRuns(_Part):
    """The observer-driven, the bushing-driven and the run without admittance on one plant.

    Attributes
    ----------
    tracking_error, tracking_error_band : ndarray (6,)
        RMS error of the observer's F_in against the true one, raw and below the band (fraction).
    suppression_legs, suppression_bushing : ndarray (6,)
        Suppression of the legs- and the bushing-driven runs against the run without admittance (fraction).
    mean_internal : dict of str to ndarray (6,)
        Mean |F_in| (N, N m) of each run (``legs``, ``bushing``, ``none``).
    final_pose_error : dict of str to ndarray (6,)
        Final pose error of each run (m, rad).
    wall_s : float or None
        s of the three runs on the multibody plant (None on the rigid-drive plant: the study's own).
    """

    tracking_error: np.ndarray
    tracking_error_band: np.ndarray
    suppression_legs: np.ndarray
    suppression_bushing: np.ndarray
    mean_internal: dict[str, np.ndarray]
    final_pose_error: dict[str, np.ndarray]
    wall_s: float | None = None

    def to_dict(self) -> dict[str, Any]:
        def percent(values: np.ndarray) -> dict[str, float]:
            return dict(zip(COMPONENTS, (np.asarray(values) * 100).tolist()))

        out = {"tracking_error_percent": percent(self.tracking_error),
               "tracking_error_band_percent": percent(self.tracking_error_band),
               "suppression_legs_percent": percent(self.suppression_legs),
               "suppression_bushing_percent": percent(self.suppression_bushing),
               "mean_internal": {k: dict(zip(COMPONENTS, np.asarray(v).tolist())) for k, v in self.mean_internal.items()},
               "final_pose_error": {k: pose_keyed(v) for k, v in self.final_pose_error.items()}}
        return out if self.wall_s is None else {**out, "wall_s": self.wall_s}


@dataclass(frozen=True)
class ObserverCertificate(_Part):
    """The multibody certificate of the observer-driven loop, in brief."""

    certified: bool
    decay_rate: float | None
    reason: str
    covers: str


@dataclass(frozen=True)
class ObserverStudy(_Part):
    """The admittance driven by the leg-force observer against the bushing
    (:func:`hexalign.extensions.observer_study`).

    Attributes
    ----------
    condition : int
    noise_fraction : float
    band_hz : float
    leg_sensor : str
        The legs' force channels, described.
    rigid, multibody : ObserverRuns
        On the rigid-drive and on the multibody plant.
    resultant_mean : ndarray (6,)
        Mean resultant of both platforms' wrenches on the workpiece (N, N m).
    expected_weight_N : float
    wall_s : float
        s of the rigid-drive runs.
    certificate : ObserverCertificate
    """

    condition: int
    noise_fraction: float
    band_hz: float
    leg_sensor: str
    rigid: ObserverRuns
    resultant_mean: np.ndarray
    expected_weight_N: float
    wall_s: float
    multibody: ObserverRuns
    certificate: ObserverCertificate

    def to_dict(self) -> dict[str, Any]:
        return {"condition": self.condition, "noise_fraction": self.noise_fraction, "band_hz": self.band_hz,
                "leg_sensor": self.leg_sensor, **self.rigid.to_dict(),
                "resultant_mean": np.asarray(self.resultant_mean).tolist(),
                "expected_weight_N": self.expected_weight_N, "wall_s": self.wall_s,
                "multibody": self.multibody.to_dict(), "certificate_multibody": self.certificate.to_dict()}


# -- the delay margins of the gain sets ------------------------------------------------------------

@dataclass(frozen=True)
class DelayRow(_Part):
    """One gain set's robust delay margin at home (rigid-drive LMIs).

    Attributes
    ----------
    robust_samples : int
        The most extra samples of wrench delay certified robust to the drift at every delay up to it.
    stable_samples : int
        The eigenvalues' stable boundary, samples.
    first_failure, first_failure_verdict : str
        The first failing certificate's reason and verdict ("" when none failed).
    wall_s : float
    """

    robust_samples: int
    stable_samples: int
    first_failure: str
    first_failure_verdict: str
    wall_s: float


@dataclass(frozen=True)
class DelayStudy(_Part):
    """The delay margins of the design's and (when the tuning was accepted) the tuned gains
    (:func:`hexalign.extensions.delay_study`).

    Attributes
    ----------
    limit : int
        Where the searches stopped, samples.
    period_s : float
    design, tuned : DelayRow or None
        None: not searched.
    """

    limit: int
    period_s: float
    design: DelayRow | None = None
    tuned: DelayRow | None = None

    @property
    def rows(self) -> tuple[tuple[str, DelayRow], ...]:
        """The gain sets searched, named (``design``, ``tuned``)."""
        return tuple((name, row) for name, row in (("design", self.design), ("tuned", self.tuned))
                     if row is not None)

    def to_dict(self) -> dict[str, Any]:
        return {"limit": self.limit, "period_s": self.period_s, **{name: row.to_dict() for name, row in self.rows}}


# -- the fixed-structure study ---------------------------------------------------------------------

@dataclass(frozen=True)
class LoopEntry(_Part):
    """One controller on the mixed-sensitivity problem and in the loop (one condition, seed 0).

    Attributes
    ----------
    gamma : float
    order : int
    gain_margin, phase_margin_deg, delay_margin_ms : float
        Of the sampled position loop.
    step_recovery_ms, step_final_error_mm : float
        The design's output step.
    suppression : ndarray (6,)
        In the loop, fraction (Fx..Mz).
    final_position_error_max_mm : float
    """

    gamma: float
    order: int
    gain_margin: float
    phase_margin_deg: float
    delay_margin_ms: float
    step_recovery_ms: float
    step_final_error_mm: float
    suppression: np.ndarray
    final_position_error_max_mm: float

    def to_dict(self) -> dict[str, Any]:
        out = asdict(self)
        del out["suppression"], out["final_position_error_max_mm"]
        return {**out, "suppression_percent": keyed(WRENCH_AXES, self.suppression, 100.0),
                "final_position_error_max_mm": self.final_position_error_max_mm}


@dataclass(frozen=True)
class PidStudy(_Part):
    """A per-leg PID by fixed-structure H-infinity beside the full-order controller
    (:func:`hexalign.structured_study.pid_study`).

    Attributes
    ----------
    condition : int
    parameters : dict of str to float
        The tuned PID's own parameters (``kp``, ``ki`` 1/s, ``kd`` s, ``tau`` s).
    lower_bound, certified_gamma : float
    certificate_holds : bool
    pid, full_order : LoopEntry
    """

    condition: int
    parameters: dict[str, float]
    lower_bound: float
    certified_gamma: float
    certificate_holds: bool
    pid: LoopEntry
    full_order: LoopEntry

    def to_dict(self) -> dict[str, Any]:
        return {"condition": self.condition, "parameters": self.parameters, "lower_bound": self.lower_bound,
                "certified_gamma": self.certified_gamma, "certificate_holds": self.certificate_holds,
                "pid": self.pid.to_dict(), "full_order": self.full_order.to_dict()}
