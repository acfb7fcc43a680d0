"""Typed, validated, unit-explicit loading of design files.

``load_design(path=None)`` reads a TOML design file (None: the paper's baseline,
``design/specs/ms17_657.toml``), checks every key against the schema below, and
returns a frozen :class:`Design` whose numbers are all SI (m, kg, s, rad, N,
N*m). Nothing below this module sees mm or degrees.
"""

from __future__ import annotations

import copy
import hashlib
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .fingerprint import design_sha256
from .schema import DesignError, Field, NamedTables, Table, TableArray, _Context, read_table
from ..models.errors import KinematicsError
from ..models.fidelities import DESIGN_DEFAULTS
from ..models.geometry import StewartGeometry, WorkpieceGeometry
from ..models.sensors import SensorError, SensorSpec
from ..models.faults import FAULT_KINDS, LEG_CHANNEL_FAULT_KINDS, SENSOR_FAULT_KINDS, LegChannelFault, LegJam, SensorFault
from ..models.kinematics import inverse_kinematics, require_well_conditioned, require_within_stroke

# the position controller's synthesis routes; the first is the default
POSITION_ROUTES = ("at-control-rate", "continuous-tustin")
# who complies with the internal wrench (docs/readings.md §29); the first is the default
ADMITTANCE_MODES = ("primary-secondary", "shared")
# what the admittance does about the wrench channel's delay; the first is the default
DELAY_COMPENSATIONS = ("none", "wrench-prediction")

__all__ = ["POSITION_ROUTES", "ADMITTANCE_MODES", "DELAY_COMPENSATIONS", "Design", "DesignError", "load_design", "BASELINE", "PlatformSpec", "Condition", "ReferenceSpec",
           "SensorsSpec", "CalibrationSpec", "platform_geometry",
           "read_design_file", "design_from_parsed"]

BASELINE = Path(__file__).resolve().parent / "specs" / "ms17_657.toml"

F = Field
_VEC_POS = dict(kind="vec", bound="positive")
# the diagonal M, D, K of an admittance (eq. 19): the secondary's in [admittance], the primary's in
# [admittance.shared]
_GAIN_FIELDS = (
    F("mass_translation", "N_s2_per_mm", **_VEC_POS),
    F("mass_rotation", "N_mm_s2_per_rad", **_VEC_POS),
    F("damping_translation", "N_s_per_mm", **_VEC_POS),
    F("damping_rotation", "N_mm_s_per_rad", **_VEC_POS),
    F("stiffness_translation", "N_per_mm", **_VEC_POS),
    F("stiffness_rotation", "N_mm_per_rad", **_VEC_POS),
)

SCHEMA = Table((
    ("meta", Table((F("name", kind="str"), F("description", kind="str", required=False),
                    F("reference", kind="str", required=False)))),
    ("platform", Table((
        F("moving_radius", "mm", bound="positive"),
        F("fixed_radius", "mm", bound="positive"),
        F("moving_pair_separation", "deg", bound="open_0_120"),
        F("fixed_pair_separation", "deg", bound="open_0_120"),
        F("moving_pair_centre", "deg"),
        F("home_height", "mm", bound="positive"),
        F("stroke", "mm", bound="positive"),
        F("stroke_min_extension", "mm"),
        F("stroke_max_extension", "mm"),
        F("max_jacobian_condition", bound="positive"),
        F("platform_mass", "kg", bound="positive"),
        F("cylinder_mass", "kg", bound="positive"),
        F("rod_mass", "kg", bound="positive"),
    ))),
    ("placement", Table((F("primary_base", "mm", kind="vec"), F("secondary_base", "mm", kind="vec")))),
    ("workpiece", Table((
        F("size", "mm", **_VEC_POS),
        F("home_centre", "mm", kind="vec"),
        F("primary_attachment", "mm", kind="vec"),
        F("secondary_attachment", "mm", kind="vec"),
    ))),
    ("loads", NamedTables(Table((F("mass", "kg", bound="positive"),)))),
    ("targets", NamedTables(Table((F("position", "mm", kind="vec"), F("orientation", "deg", kind="vec"))))),
    ("conditions", TableArray(Table((F("id", kind="int", bound="positive"), F("load", kind="str"),
                                     F("target", kind="str"))))),
    ("actuator", Table((F("a0", bound="positive"), F("a1", "per_s", bound="positive"),
                        F("a2", "per_s2", bound="positive"), F("b0", "per_s2", bound="positive"),
                        F("servo_stiffness", "N_per_mm", bound="positive"),
                        F("servo_damping", "N_s_per_mm", bound="nonneg"),
                        F("identification_noise_fraction", bound="nonneg"),
                        F("identification_seed", kind="int", bound="nonneg")))),
    ("weights", Table(tuple(
        (name, Table((F("numerator", "coeffs", kind="coeffs"), F("denominator", "coeffs", kind="coeffs")),
                     required=(name == "W1")))
        for name in ("W1", "W2", "W3")))),
    # how the position controller is synthesised (optional): at the control period on the ZOH-sampled
    # problem (the default), or the paper's route, continuous and then Tustin (docs/readings.md §27)
    ("synthesis", Table((F("position_route", kind="str", choices=POSITION_ROUTES, required=False),),
                        required=False)),
    ("admittance", Table((
        *_GAIN_FIELDS,
        F("desired_force", "N", kind="vec"),
        F("desired_moment", "N_mm", kind="vec"),
        F("force_source", kind="str", choices=("bushing", "legs")),
        F("leg_force_noise_fraction", bound="nonneg"),
        F("leg_force_noise_seed", kind="int", bound="nonneg"),
        F("mode", kind="str", choices=ADMITTANCE_MODES, required=False),
        F("delay_compensation", kind="str", choices=DELAY_COMPENSATIONS, required=False),
        # the prediction's horizon (optional; default the driving channel's delay, a delay it knows)
        F("prediction_horizon_samples", kind="int", bound="nonneg", required=False),
        # shared impedance: the primary's admittance on the bushing's axes (optional; mode = "shared"
        # needs it, and a primary-secondary design that has it is compared with its shared twin)
        ("shared", Table(_GAIN_FIELDS, required=False)),
    ))),
    ("bushing", Table((
        F("stiffness_translation", "N_per_mm", **_VEC_POS),
        F("damping_translation", "N_s_per_mm", kind="vec", bound="nonneg"),
        F("stiffness_rotation", "N_mm_per_deg", **_VEC_POS),
        F("damping_rotation", "N_mm_s_per_deg", kind="vec", bound="nonneg"),
        F("preload_force", "N", kind="vec"),
        F("preload_torque", "N_mm", kind="vec"),
    ))),
    # force channels with their dynamics (optional; a missing channel is ideal: no filter, no delay) and
    # their white Gaussian noise (optional, std; drawn from the run's seed, docs/readings.md §39): the
    # bushing's forces (noise_N) and moments (noise_N_mm), the legs' axial forces (noise_N) and
    # extension readings (noise_mm)
    ("sensors", Table(tuple(
        (channel, Table((F("filter_order", kind="int", bound="nonneg"),
                         F("filter_corner", "Hz", bound="positive", required=False),
                         F("delay_samples", kind="int", bound="nonneg"),
                         F("noise", "N", bound="nonneg", required=False),
                         # a stem of its own (values are keyed by stem); in the key's unit, turned to SI below
                         F(f"noise_{second}", bound="nonneg", required=False)), required=False))
        for channel, second in (("bushing", "N_mm"), ("legs", "mm"))), required=False)),
    # faults injected into every run (optional): the bushing channel drops out or sticks, a leg's
    # length or force channel drops out, sticks or drifts, a cylinder jams
    ("faults", TableArray(Table((F("kind", kind="str", choices=FAULT_KINDS), F("start", "s", bound="nonneg"),
                                 F("duration", "s", bound="positive", required=False),
                                 F("platform", kind="str", choices=("primary", "secondary"), required=False),
                                 F("leg", kind="int", bound="positive", required=False),
                                 F("rate", "mm_per_s", required=False))), required=False)),
    ("disturbances", Table((
        ("asynchrony", Table((
            F("seed", kind="int", bound="nonneg"),
            F("knot_interval", "s", bound="positive"),
            F("mean_abs_translation", "mm", kind="vec", bound="nonneg"),
            F("mean_abs_rotation", "deg", kind="vec", bound="nonneg"),
            F("noise_fraction", bound="nonneg"),
        ))),
        ("clearance", Table((F("seed", kind="int", bound="nonneg"),
                             F("radial_clearance", "mm", bound="nonneg")))),
        ("step", Table((F("leg", kind="int", bound="positive"), F("size", "mm"),
                        F("time", "s", bound="nonneg")))),
        ("drift", Table((F("seed", kind="int", bound="nonneg"), F("segments", kind="int", bound="positive"),
                         F("fraction", bound="nonneg")))),
    ))),
    ("simulation", Table((
        F("control_period", "s", bound="positive"),
        F("duration", "s", bound="positive"),
        F("motion_time", "s", bound="positive"),
        F("fidelity", kind="str", choices=DESIGN_DEFAULTS),
        F("stroke_overrun", kind="str", choices=("end-stop", "stop", "record")),
        F("seeds", kind="int", bound="positive"),
        F("multibody_substeps", kind="int", bound="positive"),
        F("protective_stop_time", "s", bound="positive", required=False),
    ))),
    ("acceptance", Table((
        F("position", "mm", bound="positive"),
        F("orientation", "deg", bound="positive"),
        F("leg_length", "mm", bound="positive"),
        F("suppression", "percent", bound="positive"),
        F("internal_force_limit", "N", bound="positive", required=False),
    ))),
    # the kinematic calibration of a platform (optional; hexalign calibrate writes it): every leg's
    # attachment points and the offset of its length reading, overriding the symmetric layout
    ("calibration", Table(tuple(
        (name, Table((F("fixed_points", "mm", kind="points", size=6), F("moving_points", "mm", kind="points", size=6),
                      F("length_offsets", "mm", kind="vec", size=6), F("measurements", kind="int", bound="positive"),
                      F("source", kind="str", required=False)), required=False))
        for name in ("primary", "secondary")), required=False)),
    # published results to compare against (optional): the report shows them only when declared
    ("reference", Table((
        F("source", kind="str"),
        # the fingerprint (design/fingerprint.py) of the design the numbers were measured on
        F("design_sha256", kind="str", bound="sha256", required=False),
        F("step_recovery", "s", bound="positive", required=False),
        ("final_error", Table((F("condition", kind="int", bound="positive"),
                               F("position", "mm", kind="vec"), F("orientation", "deg", kind="vec")),
                              required=False)),
        ("suppression", TableArray(Table((F("condition", kind="int", bound="positive"),
                                          F("suppression", "percent", kind="vec", size=6))), required=False)),
    ), required=False)),
))


# --------------------------------------------------------------------------- typed design


def _arr(values: Any) -> np.ndarray:
    out = np.array(values, dtype=float)
    out.setflags(write=False)
    return out


@dataclass(frozen=True)
class PlatformSpec:
    """Platform geometry and masses (m, rad, kg): the symmetric layout both platforms share, which a
    ``[calibration.<platform>]`` table overrides leg by leg (:func:`platform_geometry`)."""

    moving_radius: float
    fixed_radius: float
    moving_pair_separation: float
    fixed_pair_separation: float
    moving_pair_centre: float
    home_height: float
    stroke: float
    stroke_min_extension: float
    stroke_max_extension: float
    max_jacobian_condition: float
    platform_mass: float
    cylinder_mass: float
    rod_mass: float


@dataclass(frozen=True)
class PlacementSpec:
    """Origins of the primary's and the secondary's fixed frames {B} in {W}, m (3,)."""

    primary_base: np.ndarray
    secondary_base: np.ndarray


@dataclass(frozen=True)
class WorkpieceSpec:
    """Workpiece box (m) and its attachment frames in the workpiece frame (m)."""

    size: np.ndarray
    home_centre: np.ndarray
    primary_attachment: np.ndarray
    secondary_attachment: np.ndarray


@dataclass(frozen=True)
class Target:
    """A workpiece target pose in {W}: ``pose`` (6,) in m and rad."""

    name: str
    pose: np.ndarray


@dataclass(frozen=True)
class Condition:
    """A working condition of Table 5: a load (kg) and a target."""

    id: int
    load: str
    mass: float
    target: Target


@dataclass(frozen=True)
class ActuatorSpec:
    """Electric cylinder of eq. (16): ``G(s) = b0 / (a0 s^2 + a1 s + a2)``, s in rad/s."""

    a0: float
    a1: float
    a2: float
    b0: float
    servo_stiffness: float
    servo_damping: float
    identification_noise_fraction: float
    identification_seed: int


@dataclass(frozen=True)
class WeightSpec:
    """A weighting function as coefficient tuples in descending powers of s."""

    numerator: tuple[float, ...]
    denominator: tuple[float, ...]


@dataclass(frozen=True)
class WeightsSpec:
    W1: WeightSpec
    W2: WeightSpec | None
    W3: WeightSpec | None


@dataclass(frozen=True)
class AdmittanceSpec:
    """Diagonal admittance of eq. (19) in SI, axes (x, y, z, phi, theta, psi).

    ``mass`` in kg and kg*m^2/rad, ``damping`` in N*s/m and N*m*s/rad,
    ``stiffness`` in N/m and N*m/rad, ``desired_wrench`` F_d in N and N*m; all (6,): the
    secondary's. ``mode``: :data:`ADMITTANCE_MODES`; ``primary``: the primary's (mass, damping,
    stiffness) on the bushing's axes for shared impedance (``[admittance.shared]``), or None;
    ``delay_compensation``: :data:`DELAY_COMPENSATIONS`; ``prediction_horizon``: samples the
    wrench prediction spans (None: the driving channel's delay).
    """

    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray
    desired_wrench: np.ndarray
    force_source: str
    leg_force_noise_fraction: float = 0.0
    leg_force_noise_seed: int = 0
    mode: str = ADMITTANCE_MODES[0]
    delay_compensation: str = DELAY_COMPENSATIONS[0]
    primary: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    prediction_horizon: int | None = None

    @property
    def shared(self) -> bool:
        """Whether both platforms comply (shared impedance)."""
        return self.mode == "shared"


@dataclass(frozen=True)
class BushingSpec:
    """Bushing of Table 2 (SI), (6,) each: N/m and N*m/rad, N*s/m and N*m*s/rad, N and N*m."""

    stiffness: np.ndarray
    damping: np.ndarray
    preload: np.ndarray


@dataclass(frozen=True)
class AsynchronySpec:
    """Asynchrony disturbance: mean absolute size per axis (6,) in m and rad."""

    seed: int
    knot_interval: float
    mean_abs: np.ndarray
    noise_fraction: float


@dataclass(frozen=True)
class ClearanceSpec:
    seed: int
    radial_clearance: float


@dataclass(frozen=True)
class StepSpec:
    """Leg-length step (Fig. 7b, d): ``leg`` is 1-based, ``size`` m, ``time`` s."""

    leg: int
    size: float
    time: float


@dataclass(frozen=True)
class DriftSpec:
    seed: int
    segments: int
    fraction: float


@dataclass(frozen=True)
class DisturbanceSpec:
    asynchrony: AsynchronySpec
    clearance: ClearanceSpec
    step: StepSpec
    drift: DriftSpec


@dataclass(frozen=True)
class SimulationSpec:
    control_period: float
    duration: float
    motion_time: float
    fidelity: str
    stroke_overrun: str
    seeds: int
    multibody_substeps: int
    protective_stop_time: float | None = None   # s from a protective stop's trip to rest (None: 0.02 s)

    @property
    def stop_time(self) -> float:
        """s from a protective stop's trip to rest on the path."""
        return 0.02 if self.protective_stop_time is None else self.protective_stop_time


@dataclass(frozen=True)
class SensorsSpec:
    """The force channels (:class:`models.sensors.SensorSpec`): the bushing's force/torque sensor
    and the legs' axial force sensors (the leg-force observer's input)."""

    bushing: SensorSpec = SensorSpec()
    legs: SensorSpec = SensorSpec()


@dataclass(frozen=True)
class AcceptanceSpec:
    """Table 1 specs: position m, orientation rad, leg length m, suppression fraction (0.9)."""

    position: float
    orientation: float
    leg_length: float
    suppression: float
    internal_force_limit: float | None = None   # N: |F_in| above it trips the protective stop (None: off)


@dataclass(frozen=True)
class ReferenceSpec:
    """Published results the design is compared against (SI; None / empty when not declared).

    ``final_error`` is ``(condition id, pose error (6,) actual - target, m and rad)``;
    ``suppression`` maps a condition id to its six suppression fractions (Fx..Mz);
    ``design_sha256`` the fingerprint (:func:`design.fingerprint.design_sha256`) of the design the
    numbers were measured on (None when the section does not say).
    """

    source: str
    step_recovery: float | None
    final_error: tuple[int, np.ndarray] | None
    suppression: dict[int, np.ndarray]
    design_sha256: str | None = None


@dataclass(frozen=True)
class Design:
    """A validated design, SI throughout.

    ``source`` is the file it came from and ``sha256`` the hash of its bytes; ``design_sha256`` the
    fingerprint of its content without ``[meta]`` and ``[reference]``
    (:func:`design.fingerprint.design_sha256`), which a reference measured on it records.
    """

    source: Path
    sha256: str
    name: str
    description: str
    platform: PlatformSpec
    placement: PlacementSpec
    workpiece: WorkpieceSpec
    loads: dict[str, float]
    targets: dict[str, Target]
    conditions: tuple[Condition, ...]
    actuator: ActuatorSpec
    weights: WeightsSpec
    admittance: AdmittanceSpec
    bushing: BushingSpec
    disturbances: DisturbanceSpec
    simulation: SimulationSpec
    acceptance: AcceptanceSpec
    reference: ReferenceSpec | None = None
    sensors: SensorsSpec = SensorsSpec()
    faults: tuple[SensorFault | LegJam, ...] = ()
    calibration: dict[str, "CalibrationSpec"] = field(default_factory=dict)
    position_route: str = POSITION_ROUTES[0]
    design_sha256: str = ""

    def condition(self, condition_id: int) -> Condition:
        """The condition with Table 5 number ``condition_id``."""
        for cond in self.conditions:
            if cond.id == condition_id:
                return cond
        ids = ", ".join(str(c.id) for c in self.conditions)
        raise DesignError(f"{self.source}: no condition {condition_id}; the design has {ids}")


# --------------------------------------------------------------------------- loading


def _parse(path: Path) -> dict[str, Any]:
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise DesignError(f"{path}: no such design file; give the path of a .toml design "
                          f"(the paper's baseline is {BASELINE})") from None
    except OSError as exc:
        raise DesignError(f"{path}: cannot read the design file ({exc.strerror}); "
                          "check the path and its permissions") from None
    try:
        return tomllib.loads(data.decode("utf-8")) | {"__sha256__": hashlib.sha256(data).hexdigest()}
    except UnicodeDecodeError:
        raise DesignError(f"{path}: not a text file (not UTF-8); a design file is TOML text") from None
    except tomllib.TOMLDecodeError as exc:
        raise DesignError(f"{path}: TOML syntax error: {exc}; fix the file at that line") from None


def _build(path: Path, raw: dict[str, Any], sha256: str) -> Design:
    ctx = _Context(str(path))
    fingerprint = design_sha256(raw)
    v = read_table(ctx, SCHEMA, raw)
    p = v["platform"]
    w = v["workpiece"]
    ad = v["admittance"]
    bu = v["bushing"]
    dist = v["disturbances"]
    targets = {name: Target(name, _arr(t["position"] + t["orientation"]))
               for name, t in v["targets"].items()}
    loads = {name: t["mass"] for name, t in v["loads"].items()}
    conditions = []
    seen: set[int] = set()
    for i, c in enumerate(v["conditions"]):
        where = f"{path}: [[conditions]] #{i + 1}"
        if c["id"] in seen:
            raise DesignError(f"{where} id {c['id']} is used twice; give each condition its own id")
        seen.add(c["id"])
        if c["load"] not in loads:
            raise DesignError(f"{where} load {c['load']!r} is not defined; "
                              f"define [loads.{c['load']}] or use one of {sorted(loads)}")
        if c["target"] not in targets:
            raise DesignError(f"{where} target {c['target']!r} is not defined; "
                              f"define [targets.{c['target']}] or use one of {sorted(targets)}")
        conditions.append(Condition(c["id"], c["load"], loads[c["load"]], targets[c["target"]]))
    weights = WeightsSpec(*(WeightSpec(**v["weights"][n]) if v["weights"][n] else None
                            for n in ("W1", "W2", "W3")))
    a = dist["asynchrony"]
    design = Design(
        source=path, sha256=sha256, name=v["meta"]["name"],
        description=v["meta"]["description"] or "",
        platform=PlatformSpec(**p),
        placement=PlacementSpec(_arr(v["placement"]["primary_base"]),
                                _arr(v["placement"]["secondary_base"])),
        workpiece=WorkpieceSpec(*(_arr(w[k]) for k in ("size", "home_centre", "primary_attachment",
                                                       "secondary_attachment"))),
        loads=loads, targets=targets, conditions=tuple(conditions),
        actuator=ActuatorSpec(**v["actuator"]),
        weights=weights,
        admittance=AdmittanceSpec(
            **dict(zip(("mass", "damping", "stiffness"), _gains(ad))),
            desired_wrench=_arr(ad["desired_force"] + ad["desired_moment"]),
            force_source=ad["force_source"],
            leg_force_noise_fraction=ad["leg_force_noise_fraction"],
            leg_force_noise_seed=ad["leg_force_noise_seed"],
            mode=ad["mode"] or ADMITTANCE_MODES[0],
            delay_compensation=ad["delay_compensation"] or DELAY_COMPENSATIONS[0],
            prediction_horizon=ad["prediction_horizon_samples"],
            primary=None if ad["shared"] is None else _gains(ad["shared"])),
        bushing=BushingSpec(
            stiffness=_arr(bu["stiffness_translation"] + bu["stiffness_rotation"]),
            damping=_arr(bu["damping_translation"] + bu["damping_rotation"]),
            preload=_arr(bu["preload_force"] + bu["preload_torque"])),
        disturbances=DisturbanceSpec(
            asynchrony=AsynchronySpec(a["seed"], a["knot_interval"],
                                      _arr(a["mean_abs_translation"] + a["mean_abs_rotation"]),
                                      a["noise_fraction"]),
            clearance=ClearanceSpec(**dist["clearance"]),
            step=StepSpec(**dist["step"]),
            drift=DriftSpec(**dist["drift"])),
        simulation=SimulationSpec(**v["simulation"]),
        acceptance=AcceptanceSpec(**v["acceptance"]),
        reference=_reference(path, v["reference"], {c.id for c in conditions}),
        sensors=_sensors(path, v["sensors"]),
        faults=tuple(_fault(path, i, f) for i, f in enumerate(v["faults"] or ())),
        calibration=_calibration(path, v["calibration"]),
        position_route=(v["synthesis"] or {}).get("position_route") or POSITION_ROUTES[0],
        design_sha256=fingerprint,
    )
    _check_consistency(design)
    return design


@dataclass(frozen=True)
class CalibrationSpec:
    """One platform's calibrated legs (SI): base points (6, 3) in {B}, platform points (6, 3) in {P},
    reading offsets (6,) (reading = true length + offset), from ``measurements`` measured poses."""

    fixed_points: np.ndarray
    moving_points: np.ndarray
    length_offsets: np.ndarray
    measurements: int
    source: str = ""


def _gains(table: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(mass, damping, stiffness) (6,) each, SI, from a table read with :data:`_GAIN_FIELDS`."""
    return tuple(_arr(table[f"{q}_translation"] + table[f"{q}_rotation"]) for q in ("mass", "damping", "stiffness"))


def _calibration(path: Path, raw: dict[str, Any] | None) -> dict[str, CalibrationSpec]:
    """The ``[calibration.<platform>]`` tables; each point within 20 mm of its place in the symmetric
    layout is checked against the layout once the geometry exists (:func:`_check_consistency`)."""
    out = {}
    for name, t in (raw or {}).items():
        if t is None:
            continue
        out[name] = CalibrationSpec(np.array(t["fixed_points"]), np.array(t["moving_points"]),
                                    _arr(t["length_offsets"]), t["measurements"], t["source"] or "")
    return out


def _fault(path: Path, i: int, f: dict[str, Any]) -> SensorFault | LegChannelFault | LegJam:
    """One ``[[faults]]`` table: the keys its kind needs, and none it does not."""
    where = f"{path}: [faults#{i + 1}]"
    drift = f["kind"] == "leg_length_drift"
    if drift and f["rate"] is None:
        raise DesignError(f"{where} rate_mm_per_s is missing: a leg_length_drift ramps the reading's bias at "
                          "rate_mm_per_s (signed, != 0)")
    if drift and f["rate"] == 0:
        raise DesignError(f"{where} rate_mm_per_s must be != 0 for a leg_length_drift, got 0; give the bias "
                          "ramp's rate (mm/s, signed)")
    if not drift and f["rate"] is not None:
        raise DesignError(f"{where} rate_mm_per_s does not apply to a {f['kind']} fault (only to "
                          "leg_length_drift); remove it")
    if f["kind"] in SENSOR_FAULT_KINDS:
        if f["duration"] is None:
            raise DesignError(f"{where} duration_s is missing: a {f['kind']} fault lasts duration_s seconds")
        extra = [k for k in ("platform", "leg") if f[k] is not None]
        if extra:
            raise DesignError(f"{where} {extra[0]} does not apply to a {f['kind']} fault (the bushing channel); "
                              "remove it")
        return SensorFault(f["kind"], f["start"], f["duration"])
    missing = [k for k in ("platform", "leg") if f[k] is None]
    if missing:
        raise DesignError(f"{where} {missing[0]} is missing: a {f['kind']} fault names the platform "
                          "(\"primary\" or \"secondary\") and the leg (1-6)")
    if not 1 <= f["leg"] <= 6:
        raise DesignError(f"{where} leg must be 1-6, got {f['leg']}")
    duration = f["duration"] if f["duration"] is not None else float("inf")
    if f["kind"] in LEG_CHANNEL_FAULT_KINDS:
        return LegChannelFault(f["kind"], f["start"], f["platform"], f["leg"], duration,
                               f["rate"] if drift else 0.0)
    return LegJam(f["start"], f["platform"], f["leg"], f["duration"] if f["duration"] is not None else float("inf"))


def _sensors(path: Path, raw: dict[str, Any] | None) -> SensorsSpec:
    """The optional ``[sensors.bushing]`` and ``[sensors.legs]`` tables."""
    channels = {}
    for name, table in (raw or {}).items():
        if not table:
            continue
        try:
            corner = table["filter_corner"]
            second = table["noise_N_mm" if name == "bushing" else "noise_mm"]
            channels[name] = SensorSpec(table["filter_order"], float("inf") if corner is None else corner,
                                        table["delay_samples"], table["noise"] or 0.0,
                                        1e-3 * (second or 0.0))
        except SensorError as exc:
            raise DesignError(f"{path}: [sensors.{name}] {exc}; fix the key") from None
    return SensorsSpec(**channels)


def _reference(path: Path, ref: dict[str, Any] | None, ids: set[int]) -> ReferenceSpec | None:
    """The optional ``[reference]`` section, its condition ids checked against the design's."""
    if not ref:
        return None
    fe = ref["final_error"]
    rows = ref["suppression"] or []
    for key, cid in ([("final_error.condition", fe["condition"])] if fe else []) + \
            [(f"suppression #{i + 1} condition", r["condition"]) for i, r in enumerate(rows)]:
        if cid not in ids:
            raise DesignError(f"{path}: [reference] {key} = {cid} is not a condition of the design "
                              f"(it has {sorted(ids)}); use one of those ids")
    seen = [r["condition"] for r in rows]
    if len(set(seen)) != len(seen):
        raise DesignError(f"{path}: [[reference.suppression]] lists a condition twice ({seen}); give each once")
    return ReferenceSpec(ref["source"], ref["step_recovery"],
                         (fe["condition"], _arr(fe["position"] + fe["orientation"])) if fe else None,
                         {r["condition"]: _arr(r["suppression"]) for r in rows}, ref["design_sha256"])


def _check_consistency(d: Design) -> None:
    """Checks across keys: stroke window, timing, weights, step leg, reachable targets."""
    src = d.source
    p = d.platform
    if not p.stroke_min_extension <= 0 <= p.stroke_max_extension:
        raise DesignError(f"{src}: [platform] stroke window [stroke_min_extension_mm, "
                          "stroke_max_extension_mm] must contain the home length (0 mm); "
                          f"got [{p.stroke_min_extension * 1e3:g}, {p.stroke_max_extension * 1e3:g}] mm")
    if p.stroke_max_extension - p.stroke_min_extension > p.stroke * (1 + 1e-12):
        raise DesignError(f"{src}: [platform] the stroke window is "
                          f"{(p.stroke_max_extension - p.stroke_min_extension) * 1e3:g} mm wide, more "
                          f"than stroke_mm = {p.stroke * 1e3:g}; narrow the window or raise stroke_mm")
    s = d.simulation
    if s.control_period >= s.duration:
        raise DesignError(f"{src}: [simulation] control_period_s ({s.control_period:g}) must be "
                          f"shorter than duration_s ({s.duration:g})")
    if s.motion_time > s.duration:
        raise DesignError(f"{src}: [simulation] motion_time_s ({s.motion_time:g}) must not exceed "
                          f"duration_s ({s.duration:g})")
    if not 1 <= d.disturbances.step.leg <= 6:
        raise DesignError(f"{src}: [disturbances.step] leg must be 1..6, got {d.disturbances.step.leg}")
    for name in ("W1", "W2", "W3"):
        wt = getattr(d.weights, name)
        if wt is not None and not any(c != 0 for c in wt.denominator):
            raise DesignError(f"{src}: [weights.{name}] denominator_coeffs is all zeros; "
                              "give a non-zero denominator")
    _check_ranges(d)
    _check_shared(d)
    _check_calibration(d)        # first: the target checks use the calibrated legs
    _check_targets(d)


def _check_shared(d: Design) -> None:
    """Shared impedance needs the primary's gains, and the primary is the stiffer platform: its
    stiffness and damping at least the secondary's on every axis."""
    ad = d.admittance
    if ad.prediction_horizon is not None and ad.delay_compensation != "wrench-prediction":
        raise DesignError(f"{d.source}: [admittance] prediction_horizon_samples is given but delay_compensation = "
                          f"\"{ad.delay_compensation}\": set delay_compensation = \"wrench-prediction\" or remove the horizon")
    if ad.prediction_horizon is not None and ad.prediction_horizon > MAX_DELAY_SAMPLES:
        raise DesignError(f"{d.source}: [admittance] prediction_horizon_samples ({ad.prediction_horizon}) must be at most "
                          f"{MAX_DELAY_SAMPLES}")
    if ad.shared and ad.primary is None:
        raise DesignError(f"{d.source}: [admittance] mode = \"shared\" needs the primary's gains: add an "
                          "[admittance.shared] table (mass, damping and stiffness on the bushing's axes), or set "
                          "mode = \"primary-secondary\"")
    if ad.primary is None:
        return
    _, damping, stiffness = ad.primary
    axes = ("x", "y", "z", "phi", "theta", "psi")
    for name, primary, secondary in (("stiffness", stiffness, ad.stiffness), ("damping", damping, ad.damping)):
        soft = np.flatnonzero(primary < secondary)
        if soft.size:
            i = int(soft[0])
            units = {"stiffness": ("N_per_mm", "N_mm_per_rad"), "damping": ("N_s_per_mm", "N_mm_s_per_rad")}[name]
            key = f"{name}_translation_{units[0]}" if i < 3 else f"{name}_rotation_{units[1]}"
            raise DesignError(f"{d.source}: [admittance.shared] {key}: the primary's {name} on axis {axes[i]} is "
                              f"below the secondary's ([admittance] {key}); in shared impedance the primary is "
                              "the stiffer platform: raise it to at least the secondary's")


def _check_calibration(d: Design) -> None:
    """Each calibrated point within 20 mm of the symmetric layout's, each offset within 20 mm: a
    calibration is a correction of the layout, not another machine."""
    nominal = stewart_geometry(d)
    for name, cal in d.calibration.items():
        for key, got, layout in (("fixed_points_mm", cal.fixed_points, nominal.fixed_points),
                                 ("moving_points_mm", cal.moving_points, nominal.moving_points),
                                 ("length_offsets_mm", cal.length_offsets, np.zeros(6))):
            far = np.flatnonzero(np.max(np.abs(np.reshape(got - layout, (6, -1))), axis=1) > 0.02)
            if far.size:
                raise DesignError(f"{d.source}: [calibration.{name}] {key}: leg {far[0] + 1} is "
                                  f"{np.max(np.abs(np.reshape(got - layout, (6, -1))[far[0]])) * 1e3:.1f} mm from "
                                  "the symmetric layout of [platform] (at most 20 mm); recalibrate, or fix [platform]")


MAX_SAMPLES = 100_000        # a run's samples: the campaign holds (samples, runs, 6) arrays
MAX_DELAY_SAMPLES = 100      # a sensor's delay line; the certificates carry one state per sample
MAX_CLEARANCE = 1e-3         # m: a U-joint's radial clearance is micrometres to tenths of a millimetre


def _check_ranges(d: Design) -> None:
    """Values every later step needs inside a range (each refusal names the key and the fix)."""
    src, s, dist = d.source, d.simulation, d.disturbances
    samples = int(round(s.duration / s.control_period)) + 1
    problems = []
    if samples > MAX_SAMPLES:
        problems.append(f"[simulation] duration_s / control_period_s gives {samples} samples a run, more than "
                        f"{MAX_SAMPLES}: shorten the run or lengthen the period")
    if dist.asynchrony.knot_interval < s.control_period:
        problems.append(f"[disturbances.asynchrony] knot_interval_s ({dist.asynchrony.knot_interval:g}) is "
                        f"shorter than the control period ({s.control_period:g} s): the spline would have more "
                        "knots than samples; use a knot interval of a fraction of a second or more")
    if dist.drift.fraction >= 1:
        problems.append(f"[disturbances.drift] fraction ({dist.drift.fraction:g}) must be below 1: a drift of "
                        "100 % or more makes the admittance's mass, damping or stiffness zero or negative")
    if dist.drift.segments > samples:
        problems.append(f"[disturbances.drift] segments ({dist.drift.segments}) must not exceed the run's "
                        f"{samples} samples")
    if dist.clearance.radial_clearance > MAX_CLEARANCE:
        problems.append(f"[disturbances.clearance] radial_clearance_mm ({dist.clearance.radial_clearance * 1e3:g}) "
                        f"must be at most {MAX_CLEARANCE * 1e3:g} mm")
    if dist.step.size == 0:
        problems.append("[disturbances.step] size_mm must not be 0: the step drives the cylinder's "
                        "re-identification and the recovery test")
    if not dist.step.time < s.duration:
        problems.append(f"[disturbances.step] time_s ({dist.step.time:g}) must be inside the run "
                        f"(duration_s = {s.duration:g})")
    a = d.actuator
    if not 0.5 <= a.b0 / a.a2 <= 2.0:
        problems.append(f"[actuator] the cylinder's static gain b0/a2 is {a.b0 / a.a2:.4g}: the extension "
                        "follows a held command at rest, so b0_per_s2 must be close to a2_per_s2 (within a "
                        "factor of 2)")
    if a.identification_noise_fraction > 0.1:
        problems.append(f"[actuator] identification_noise_fraction ({a.identification_noise_fraction:g}) must be "
                        "at most 0.1: a step record noisier than 10 % of the step cannot be identified")
    for channel in ("bushing", "legs"):
        sensor = getattr(d.sensors, channel)
        if sensor.delay_samples > MAX_DELAY_SAMPLES:
            problems.append(f"[sensors.{channel}] delay_samples ({sensor.delay_samples}) must be at most "
                            f"{MAX_DELAY_SAMPLES}")
        if sensor.filter_order == 0 and np.isfinite(sensor.corner):
            problems.append(f"[sensors.{channel}] filter_corner_Hz is given but filter_order = 0 (no filter): "
                            "set filter_order or remove the corner")
    if d.acceptance.suppression > 1:
        problems.append(f"[acceptance] suppression_percent ({d.acceptance.suppression * 100:g}) must be at most 100")
    if d.reference is not None and any(np.any(np.asarray(row) > 1) for row in d.reference.suppression.values()):
        problems.append("[reference] a suppression_percent row has a value above 100")
    if np.any(d.admittance.desired_wrench != 0):
        problems.append("[admittance] desired_force_N / desired_moment_N_mm must be 0: the loop regulates the "
                        "internal force to zero (eq. 18) and does not model a desired wrench")
    if np.any(d.bushing.preload != 0):
        problems.append("[bushing] preload_force_N / preload_torque_N_mm must be 0: the bushing model has no "
                        "preload")
    for i, f in enumerate(d.faults):
        if not f.start < s.duration:
            problems.append(f"[faults#{i + 1}] start_s ({f.start:g}) must be inside the run "
                            f"(duration_s = {s.duration:g})")
    if problems:
        raise DesignError(f"{src}: {problems[0]}")


def stewart_geometry(design: Design) -> StewartGeometry:
    """The symmetric layout of ``[platform]`` (SI), without any calibration: a platform's own legs are
    :func:`platform_geometry`'s."""
    p = design.platform
    return StewartGeometry.from_layout(p.moving_radius, p.fixed_radius, p.moving_pair_separation,
                                       p.fixed_pair_separation, p.moving_pair_centre, p.home_height,
                                       p.stroke_min_extension, p.stroke_max_extension)


def platform_geometry(design: Design, platform: str) -> tuple[StewartGeometry, np.ndarray]:
    """The ``platform``'s ("primary" or "secondary") geometry and its legs' reading offsets (6,), m:
    the ``[calibration.<platform>]`` legs when the design has them, else the symmetric layout and zeros."""
    nominal = stewart_geometry(design)
    cal = design.calibration.get(platform)
    if cal is None:
        return nominal, np.zeros(6)
    return (StewartGeometry(cal.moving_points, cal.fixed_points, nominal.home_height, nominal.stroke_min,
                            nominal.stroke_max), cal.length_offsets)


def workpiece_geometry(design: Design) -> WorkpieceGeometry:
    """The workpiece box, its attachment frames and the placement of both bases in {W}."""
    w, pl = design.workpiece, design.placement
    return WorkpieceGeometry(w.size, w.home_centre, w.primary_attachment, w.secondary_attachment,
                             pl.primary_base, pl.secondary_base)


def _check_targets(d: Design) -> None:
    geometry = stewart_geometry(d)
    workpiece = workpiece_geometry(d)
    home_p, home_s = workpiece.platform_poses(workpiece.home_pose)
    for label, pose in (("primary", home_p), ("secondary", home_s)):
        if np.max(np.abs(pose - geometry.home_pose)) > 1e-9:
            raise DesignError(
                f"{d.source}: [workpiece] at home the {label} attachment frame is at "
                f"{np.round(pose[:3] * 1e3, 4).tolist()} mm in its base frame, not at the platform's "
                f"home {np.round(geometry.home_pose[:3] * 1e3, 4).tolist()} mm; make "
                "home_centre_mm, the attachments, [placement] and [platform] home_height_mm agree")
    legs = {label: platform_geometry(d, label)[0] for label in ("primary", "secondary")}   # each its own legs
    for target in d.targets.values():
        for label, pose in zip(("primary", "secondary"), workpiece.platform_poses(target.pose)):
            try:
                require_within_stroke(legs[label], inverse_kinematics(legs[label], pose),
                                      what=f"{label} platform at the target")
            except KinematicsError as exc:
                raise DesignError(f"{d.source}: [targets.{target.name}] {exc}") from None
            try:
                require_well_conditioned(legs[label], pose, d.platform.max_jacobian_condition)
            except KinematicsError as exc:
                raise DesignError(f"{d.source}: [targets.{target.name}] {exc} ([platform] max_jacobian_condition = "
                                  f"{d.platform.max_jacobian_condition:g})") from None


def load_design(path: str | Path | None = None) -> Design:
    """Load and validate a design file.

    Parameters
    ----------
    path : str or Path, optional
        A TOML design file; None loads the paper's baseline
        (``design/specs/ms17_657.toml``).

    Returns
    -------
    Design
        Frozen, SI units.

    Raises
    ------
    DesignError
        For anything wrong with the file, naming the file, the key and the fix.
    """
    path = BASELINE if path is None else Path(path)
    raw = _parse(path)
    sha256 = raw.pop("__sha256__")
    return _build(path, raw, sha256)


def read_design_file(path: str | Path | None = None) -> tuple[Path, dict[str, Any], str]:
    """The parsed TOML of a design file (None: the baseline), unvalidated, with its path and the SHA-256
    of its bytes: what :func:`design_from_parsed` builds a design (or a variant of it) from.

    Raises
    ------
    DesignError
        The file cannot be read or is not TOML.
    """
    path = BASELINE if path is None else Path(path)
    raw = _parse(path)
    return path, raw, raw.pop("__sha256__")


def design_from_parsed(parsed: dict[str, Any], source: str | Path, sha256: str) -> Design:
    """Validate and build a :class:`Design` from a parsed design file (a copy of ``parsed`` is read).

    Parameters
    ----------
    parsed : dict
        The file as ``tomllib`` parses it (:func:`read_design_file`), possibly with keys changed.
    source : str or Path
        The file named in error messages.
    sha256 : str
        What :attr:`Design.sha256` holds.

    Raises
    ------
    DesignError
        As :func:`load_design`.
    """
    return _build(Path(source), copy.deepcopy(parsed), sha256)
