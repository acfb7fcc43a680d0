"""A design's model objects, built once: the only code below the application that reads a ``Design``.

:func:`build_cell` turns the validated design into what the lower layers take: the platforms'
geometry, the workpiece and base placement, the masses, the admittance gains, the cylinder, the
bushing, the control period and the home poses (:class:`Cell`). It imports nothing above models/:
the loop model of a cell is :func:`verify.model.loop_model`, its rigid-drive certificate parts
:func:`synthesis.certificate.cell_loop_parts`, and the campaign plan of a design
:func:`hexalign.plan.build_plan`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np

from ..models.dynamics import Masses
from ..models.faults import LegChannelFault, LegJam, SensorFault
from ..models.fingerprint import fingerprint
from ..models.gains import AdmittanceGains
from ..models.geometry import StewartGeometry, TwoPlatforms, WorkpieceGeometry
from .spec import ActuatorSpec, Design, SensorsSpec, platform_geometry, stewart_geometry, workpiece_geometry

__all__ = ["Cell", "build_cell", "cell_of", "stewart_geometry", "workpiece_geometry", "masses", "admittance_gains", "primary_gains"]


def masses(design: Design) -> Masses:
    """Moving platform, cylinder body and rod body masses, kg."""
    p = design.platform
    return Masses(p.platform_mass, p.cylinder_mass, p.rod_mass)


def admittance_gains(design: Design) -> AdmittanceGains:
    """The diagonal M, D, K of eq. (19), SI."""
    a = design.admittance
    return AdmittanceGains(a.mass, a.damping, a.stiffness)


@dataclass(frozen=True)
class Cell(TwoPlatforms):
    """The two-platform cell as model objects (SI).

    Attributes
    ----------
    geometry : StewartGeometry
        The primary platform's geometry (its ``[calibration.primary]`` legs when the design has
        them, else the symmetric layout of ``[platform]``).
    workpiece : WorkpieceGeometry
    masses : Masses
    gains : AdmittanceGains
        The design's admittance gains.
    actuator : ActuatorSpec
        The electric cylinder of eq. (16) and the multibody servo screw.
    bushing_stiffness, bushing_damping : ndarray (6,)
        Table 2 in the bushing frame (N/m, N m/rad; N s/m, N m s/rad).
    period : float
        Control period, s.
    clearance : float
        Radial U-joint clearance, m.
    stroke_overrun : str
        ``"stop"`` or ``"record"`` when a leg leaves its stroke window.
    multibody_substeps : int
        Plant steps per control period on the multibody fidelity.
    sensors : SensorsSpec
        The bushing's and the legs' force channels (filter and delay).
    source : str
        The design file the cell was built from (for messages).
    faults : tuple of SensorFault, LegChannelFault and LegJam
        Faults injected into every simulated run (``[[faults]]``).
    internal_force_limit : float or None
        N: an internal force magnitude above it trips the protective stop (None: no protective stop).
    protective_stop_time : float
        s from a protective stop's trip to rest on the path.
    primary_gains : AdmittanceGains or None
        Shared impedance: the primary's admittance on the bushing's axes (None: primary-secondary).
    wrench_prediction : bool
        The admittances read the wrench predicted over the channel's delay (docs/readings.md §29).
    prediction_horizon : int or None
        Samples the prediction spans (None: the driving channel's delay).
    secondary_geometry : StewartGeometry or None
        The secondary platform's geometry (its ``[calibration.secondary]`` legs, else the symmetric
        layout); None: as the primary's.

    Notes
    -----
    Calibration also identifies each leg's length-reading offset (m); it is a sensor offset that
    calibration removes from the readings. The simulated legs act on extensions (length minus home
    length), so the offsets do not enter the dynamics and the cell does not carry them; the
    attachment points do.
    """

    geometry: StewartGeometry
    workpiece: WorkpieceGeometry
    masses: Masses
    gains: AdmittanceGains
    actuator: ActuatorSpec
    bushing_stiffness: np.ndarray
    bushing_damping: np.ndarray
    period: float
    clearance: float
    stroke_overrun: str
    multibody_substeps: int
    sensors: SensorsSpec = SensorsSpec()
    source: str = ""
    faults: tuple[SensorFault | LegChannelFault | LegJam, ...] = ()
    internal_force_limit: float | None = None
    protective_stop_time: float = 0.02
    primary_gains: AdmittanceGains | None = None
    wrench_prediction: bool = False
    prediction_horizon: int | None = None
    secondary_geometry: StewartGeometry | None = None

    def with_gains(self, gains: AdmittanceGains | None) -> Cell:
        """This cell with other admittance gains of the secondary (``None``: this cell): the cell
        :func:`build_cell` makes of the design with those gains."""
        return self if gains is None else dataclasses.replace(self, gains=gains)

    @property
    def home_poses(self) -> tuple[np.ndarray, np.ndarray]:
        """The primary's and the secondary's {P} in their own {B} at the workpiece's home (6,) each."""
        return self.workpiece.platform_poses(self.workpiece.home_pose)

    @property
    def secondary_home(self) -> np.ndarray:
        return self.home_poses[1]


def primary_gains(design: Design) -> AdmittanceGains | None:
    """The primary's admittance on the bushing's axes in shared mode (SI), None in primary-secondary."""
    a = design.admittance
    return AdmittanceGains(*a.primary) if a.shared else None


def build_cell(design: Design, gains: AdmittanceGains | None = None) -> Cell:
    """The cell of ``design`` (``gains``: other admittance gains than the design's, the secondary's):
    each platform with its calibrated legs when the design has ``[calibration.<platform>]``, else
    the symmetric layout (:func:`design.spec.platform_geometry`; the reading offsets stay out)."""
    return _assemble(design, gains)


def _assemble(design: Design, gains: AdmittanceGains | None) -> Cell:
    """The fields of :func:`build_cell`'s cell, read from ``design`` (about 0.3 ms)."""
    return Cell(platform_geometry(design, "primary")[0], workpiece_geometry(design), masses(design),
                gains if gains is not None else admittance_gains(design), design.actuator,
                np.asarray(design.bushing.stiffness), np.asarray(design.bushing.damping),
                design.simulation.control_period, design.disturbances.clearance.radial_clearance,
                design.simulation.stroke_overrun, design.simulation.multibody_substeps, design.sensors,
                str(design.source), design.faults, design.acceptance.internal_force_limit,
                design.simulation.stop_time, primary_gains(design),
                design.admittance.delay_compensation == "wrench-prediction", design.admittance.prediction_horizon,
                platform_geometry(design, "secondary")[0])


def cell_of(design: Design, cell: Cell | None = None) -> Cell:
    """``cell`` when the caller built it (a command builds its cell once and hands it down), else the
    cell of ``design``: the convenience of the public functions called with a design alone.

    Raises
    ------
    ValueError
        When ``cell`` is not the design's (any field differs from the cell :func:`build_cell` makes of
        ``design``: geometry, loads, gains, bushing, sensors, faults, mode...): a certificate or a run of it
        would be labelled with the wrong design.
    """
    if cell is None:
        return build_cell(design)
    # every field against the cell the design gives (assembled to compare, not handed on: ~0.3 ms)
    expected = _assemble(design, None)
    wrong = [f.name for f in dataclasses.fields(Cell)
             if fingerprint(getattr(cell, f.name)) != fingerprint(getattr(expected, f.name))]
    if wrong:
        raise ValueError(f"cell: the cell handed down is not the cell of {design.source} ({', '.join(wrong)} "
                         "differ); pass the design's own cell (design.cell.build_cell(design)) or none")
    return cell
