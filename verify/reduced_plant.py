"""The multibody plant in pose coordinates: the same bodies, bushing and servos as the Pinocchio
assembly (:class:`verify.plants.MultibodyPlant`), 12 coordinates instead of 2 x 24 + 7 closed by
constraints, compiled steps batched over the runs (:class:`models.pose_dynamics.AssemblyStepper`).

This is the ``multibody`` fidelity. The Pinocchio assembly stays as ``multibody-pinocchio``: the
reference it is tested against (tests/verify/test_reduced_plant.py) and the peer of the speed
figures in BENCHMARKS.md.
"""

from __future__ import annotations

import numpy as np

from ..models.dynamics import STANDARD_GRAVITY
from ..models.pose_dynamics import OPERATOR_SIZE, AssemblyStepper, PlatformInverseDynamics
from .endstops import END_STOP
from .model import LoopModel, RunSpec
from .plants import LoopError

__all__ = ["ReducedMultibodyPlant", "static_servo_forces"]


def static_servo_forces(model: LoopModel, p1: np.ndarray, p2: np.ndarray, load_mass: np.ndarray) -> np.ndarray:
    """Servo forces (R, 12), N, that hold both platforms at rest at p1, p2 (R, 6) with no bushing
    load: the primary carries the welded workpiece of ``load_mass`` (R,) kg, the secondary itself
    (as :func:`models.dynamics.static_actuator_forces`, by the pose-coordinate inverse dynamics)."""
    wp = model.workpiece
    inverse1, inverse2 = (PlatformInverseDynamics(g, model.masses) for g in model.geometries)
    centre = wp.workpiece_pose_from_primary(p1)[:, :3]
    arm = centre - wp.primary_base - p1[:, :3]
    weight = np.zeros_like(arm)
    weight[:, 2] = -load_mass * STANDARD_GRAVITY
    payload = np.concatenate([weight, np.cross(arm, weight)], axis=1)
    zero = np.zeros_like(p1)
    return np.concatenate([inverse1(p1, zero, zero, payload), inverse2(p2, zero, zero)], axis=1)


class ReducedMultibodyPlant:
    """Both platforms, the welded workpiece, the bushing and the servos of R runs in pose
    coordinates; the motor sides follow G(s) exactly per substep (as in the Pinocchio plant),
    ``substeps`` exponential steps per control period (:class:`models.pose_dynamics.AssemblyStepper`,
    its step operator carried per run)."""

    def __init__(self, model: LoopModel, runs: list[RunSpec], p1: np.ndarray, p2: np.ndarray) -> None:
        if model.actuator is None or model.masses is None:
            raise LoopError("the multibody plant needs the actuator servo and the masses: build the "
                            "LoopModel with LoopModel.build (hexalign.design.cell.Cell.loop_model)")
        self.model, self.nr = model, len(runs)
        self.stepper = AssemblyStepper(model.geometry, model.workpiece, model.masses, model.actuator,
                                       model.bushing_stiffness, model.bushing_damping, model.period, model.substeps,
                                       secondary_geometry=model.secondary_geometry)
        p1, p2 = np.atleast_2d(p1), np.atleast_2d(p2)
        self.load = np.array([[r.load_mass] for r in runs], dtype=float)
        self.x = np.concatenate([p1, p2, np.zeros((self.nr, 12))], axis=1)
        self.motor = np.zeros((self.nr, 24))
        self.operator = np.zeros((self.nr, OPERATOR_SIZE))      # none yet: computed in the first period
        self.feedforward = static_servo_forces(model, p1, p2, self.load[:, 0])
        g = model.geometry          # one stroke window for both platforms (LoopModel)
        self._stops = (np.full((self.nr, 1), g.stroke_min), np.full((self.nr, 1), g.stroke_max)) \
            if model.stroke_overrun == END_STOP else (np.full((self.nr, 1), -np.inf), np.full((self.nr, 1), np.inf))
        self._interior_bushing = bool(model.bushing_sensor.filter_order)
        self.record_interior = bool(self._interior_bushing or model.leg_sensor.filter_order)
        self.sensor_substeps = model.substeps if self.record_interior else 1
        self._interior: list[tuple[np.ndarray, ...]] = []
        self._held = np.zeros((self.nr, 12), dtype=bool)
        self._now = self._outputs()

    def _outputs(self) -> tuple[np.ndarray, ...]:
        """Extensions, rates, bushing wrench, workpiece pose and servo forces at the present state."""
        return self.stepper.outputs(self.x, self.motor, self.feedforward, self.load)

    def legs(self) -> tuple[np.ndarray, np.ndarray]:
        """Actual extensions and rates (R, 12)."""
        return self._now[0], self._now[1]

    def observe(self, ext: np.ndarray, rate: np.ndarray, t: float,
                labels: list[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Secondary pose, workpiece pose, bushing wrench and the servo forces (R, ...) now (the
        measured extensions are not needed: the plant has its own)."""
        del ext, rate, t, labels
        return self.x[:, 6:12].copy(), self._now[3], self._now[2], self._now[4]

    def axial_forces(self, r: int, f_mea: np.ndarray, load_mass: float) -> np.ndarray:
        """The 12 servo forces (N) of run ``r`` now (what its legs' axial force sensors see)."""
        del f_mea, load_mass
        return self._now[4][r]

    def interior(self) -> list[tuple[np.ndarray, ...]]:
        """Bushing wrench (R, 6), servo forces, leg extensions and rates (R, 12 each) at the substeps
        inside the last period."""
        return self._interior

    def advance(self, u: np.ndarray, jammed: np.ndarray | None = None) -> None:
        """Hold the servo commands u (R, 12), m, over one control period (one compiled call of
        ``substeps`` steps); the ``jammed`` drives' (12,) motor sides stay where they are (the screw
        still carries the load)."""
        free = np.ones((self.nr, 12))
        if jammed is not None:
            free[:, jammed] = 0.0
        self.x, self.motor, held, interior, *now, self.operator = self.stepper.advance(
            self.x, self.motor, u, free, *self._stops, self.feedforward, self.load, self.operator)
        self._held = held > 0.5
        self._now = tuple(now)
        if self.record_interior:
            inner = interior.reshape(self.nr, self.model.substeps - 1, 42)
            wrench = inner[..., :6] if self._interior_bushing else np.zeros_like(inner[..., :6])
            self._interior = [(wrench[:, j], inner[:, j, 6:18], inner[:, j, 18:30], inner[:, j, 30:])
                              for j in range(self.model.substeps - 1)]

    def held_at_stops(self) -> np.ndarray:
        """Which drives (R, 12) were held on an end stop at some substep of the last period."""
        return self._held

    def finite(self) -> np.ndarray:
        """Per run (R,): is the state finite."""
        return np.all(np.isfinite(self.x), axis=1) & np.all(np.isfinite(self.motor), axis=1)
