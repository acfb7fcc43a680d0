"""What the loop of :mod:`hexalign.verify.loop` is made of (:class:`LoopModel`) and what one run is
(:class:`RunSpec`): plain data, shared by the loop and the plants behind it."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..models.actuator import cylinder_physical_zoh
from ..models.dynamics import Masses
from ..models.gains import AdmittanceGains
from ..models.geometry import StewartGeometry, TwoPlatforms, WorkpieceGeometry
from ..models.sensors import SensorSpec
from .disturbance import DriftSchedule
from ..models.faults import LegChannelFault
from .faults import LegJam, SensorFault

__all__ = ["LoopModel", "RunSpec", "TwoPlatforms", "loop_model"]


@dataclass(frozen=True)
class LoopModel(TwoPlatforms):
    """Everything fixed for a design: geometry, controller, cylinder, admittance, bushing (SI).

    ``geometry`` is the primary platform's, ``secondary_geometry`` the secondary's (None: as the
    primary's; :attr:`geometries` gives both). The legs act on extensions (length minus each
    platform's own home length), so a calibration's leg-reading offsets do not enter the model.
    """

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
    substeps: int = 4         # plant steps per control period (multibody only)
    bushing_sensor: SensorSpec = SensorSpec()   # the bushing's force/torque channel
    leg_sensor: SensorSpec = SensorSpec()       # the legs' axial force channels (observer input)
    faults: tuple[SensorFault | LegChannelFault | LegJam, ...] = ()   # injected into every run (verify.faults)
    internal_force_limit: float | None = None   # N: the protective stop's trip level (None: no protective stop)
    protective_stop_time: float = 0.02          # s from the trip to rest on the path
    primary_gains: AdmittanceGains | None = None   # shared impedance: the primary's, on the bushing axes
    wrench_prediction: bool = False             # the admittances read the wrench predicted over its delay
    prediction_horizon: int | None = None       # samples the prediction spans (None: the channel's delay)
    secondary_geometry: StewartGeometry | None = None   # the secondary's (None: as the primary's)
    drive_blocks: tuple[Any, ...] = ()          # a user's blocks between the drive and the admittances (verify.period)

    def __post_init__(self) -> None:
        super().__post_init__()
        g1, g2 = self.geometries
        if (g1.stroke_min, g1.stroke_max) != (g2.stroke_min, g2.stroke_max):
            raise ValueError("the two platforms' stroke windows differ: the loop models one window for "
                             f"all 12 legs ([{g1.stroke_min}, {g1.stroke_max}] m, [{g2.stroke_min}, {g2.stroke_max}] m)")

    @classmethod
    def build(cls, geometry: StewartGeometry, workpiece: WorkpieceGeometry, controller: Any, actuator: Any,
              gains: AdmittanceGains, bushing_stiffness: np.ndarray, bushing_damping: np.ndarray, period: float,
              masses: Masses, clearance: float, stroke_overrun: str = "stop", substeps: int = 4,
              bushing_sensor: SensorSpec = SensorSpec(), leg_sensor: SensorSpec = SensorSpec(),
              faults: tuple[SensorFault | LegChannelFault | LegJam, ...] = (), internal_force_limit: float | None = None,
              protective_stop_time: float = 0.02, primary_gains: AdmittanceGains | None = None,
              wrench_prediction: bool = False, prediction_horizon: int | None = None,
              secondary_geometry: StewartGeometry | None = None) -> "LoopModel":
        """The model from the cell's objects.

        ``controller``: the discrete per-leg controller (python-control, ``dt`` = ``period`` s);
        ``actuator``: the cylinder of eq. (16) with the servo screw (``a0 .. b0``, ``servo_*``);
        ``primary_gains``: shared impedance's primary admittance (None: primary-secondary);
        ``wrench_prediction``: the delay compensation of docs/readings.md §29, over
        ``prediction_horizon`` samples (None: the driving channel's delay);
        ``geometry``, ``secondary_geometry``: the primary's and the secondary's (None: the primary's).
        """
        ctrl = tuple(np.asarray(m, dtype=float) for m in (controller.A, controller.B, controller.C, controller.D))
        return cls(geometry, workpiece, ctrl, cylinder_physical_zoh(actuator, period), gains,
                   np.asarray(bushing_stiffness), np.asarray(bushing_damping), period, masses.platform, clearance,
                   stroke_overrun, actuator, masses, substeps, bushing_sensor, leg_sensor, tuple(faults),
                   internal_force_limit, protective_stop_time, primary_gains, wrench_prediction, prediction_horizon,
                   secondary_geometry)


@dataclass(frozen=True)
class RunSpec:
    """One run: workpiece trajectory (N, 6) in {W}, asynchrony (N, 6), and what is switched on.

    ``leg_step`` (N, 12) is an output disturbance on the cylinders (primary legs 0-5,
    secondary 6-11); ``drift`` the admittance gain schedule (None: no drift).
    ``force_source``: what drives the admittance, the bushing reading (``"bushing"``) or the
    leg-force observer (``"legs"``, :mod:`models.observer`) fed with the 12 axial forces, each
    with Gaussian noise of ``sensor_noise`` times its reading drawn from ``sensor_seed`` (which also
    seeds the channels' noise of the model's sensors). ``faults``: faults of the sensor channels
    injected into this run only (:class:`SensorFault`, :class:`LegChannelFault`; a fault campaign's
    scenario), beside the model's, which every run has. ``length_watched``: whether the legs' length
    monitor judges the run's readings' departure from G(z) (with admittance only; False: a probe of the
    loop's own physics, e.g. a growing mode, whose legs leave G(z) by design and must not be handed the
    model's prediction; non-finite and frozen readings are refused all the same). Both engines read it
    through :func:`verify.leg_faults.departure_watched`.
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
    faults: tuple[SensorFault | LegChannelFault, ...] = ()
    length_watched: bool = True

    def __post_init__(self) -> None:
        if any(not isinstance(f, (SensorFault, LegChannelFault)) for f in self.faults):
            raise ValueError(f"run '{self.label}': a run's own faults are of the sensor channels (SensorFault, "
                             "LegChannelFault); a jammed cylinder is the model's (LoopModel.faults)")


def loop_model(cell: Any, controller: Any) -> LoopModel:
    """The time-domain loop of Fig. 4 of a cell (:class:`hexalign.design.cell.Cell`) with ``controller``
    (discrete, ``dt`` = the control period)."""
    return LoopModel.build(cell.geometry, cell.workpiece, controller, cell.actuator, cell.gains,
                           cell.bushing_stiffness, cell.bushing_damping, cell.period, cell.masses,
                           cell.clearance, cell.stroke_overrun, cell.multibody_substeps,
                           cell.sensors.bushing, cell.sensors.legs, cell.faults, cell.internal_force_limit,
                           cell.protective_stop_time, cell.primary_gains, cell.wrench_prediction,
                           cell.prediction_horizon, cell.secondary_geometry)
