"""The plant blocks, one per fidelity the period map has: what the plant shows the loop at a sample
(the drives' actual extensions and rates, the secondary's pose, the workpiece pose, the bushing wrench
F_mea, the legs' forces) and its advance over the period under the servo commands u.

- :class:`RigidDrivePlantBlock`: irreversible cylinders (the ZOH cylinder bank with its hard stops),
  poses by warm-started FK (:mod:`verify.rigid_observation`), the workpiece welded to the primary;
- :class:`MultibodyPlantBlock`: both platforms, the workpiece, the bushing and the servos in pose
  coordinates (:class:`models.pose_dynamics.AssemblyStepper`, its substeps inside the period);
- :class:`SampledPlantBlock`: a plant linearised and sampled at the period (the multibody
  certificate's, :class:`synthesis.multibody_certificate.MultibodyLoopParts`), whose matrices the
  loop's linearisation takes as they are.
"""

from __future__ import annotations

from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

from ...models.pose_dynamics import OPERATOR_SIZE, AssemblyStepper
from ...models.sensors import SensorSpec, sampled_filter
from ..endstops import END_STOP
from ..rigid_observation import leg_forces_function, observation_function
from .base import Block, LinearBlock, with_parameters

__all__ = ["RigidDrivePlantBlock", "MultibodyPlantBlock", "SampledPlantBlock", "SensorFilter", "PLANT_OUTPUTS",
           "LEG_SIGNALS"]

PLANT_OUTPUTS = (("actual", 12), ("rate", 12), ("p2", 6), ("workpiece", 6), ("f_mea", 6), ("force", 12),
                 ("residual", 2), ("same_mode", 2))
"""What a time-domain plant block shows: extensions (m) and rates (m/s) of the 12 drives, the
secondary's pose and the workpiece pose (m, rad), the bushing wrench (N, N m), the legs' forces (N),
and the checks of its pose solution (FK residual, m; assembly mode kept, 1 or 0)."""
STOPPED = (("stopped", 12),)
"""Shown too by the time-domain plants: the drives that ended the last period held on an end stop (1/0;
the state ``stopped`` keeps the period's ``held``), which the legs' length monitor does not judge."""


RIGID_PARAMETERS = (("stops", 2), ("clearance", 1), ("bushing", 12))
"""The rigid-drive plant's parameter inputs: its hard stops (min, max, m: :func:`plant_stops`), the
U-joints' clearance (m) and the bushing's stiffness and damping (6 each, N/m, N m/rad; N s/m, N m s/rad)."""
MULTIBODY_PARAMETERS = (("stops", 2),)
"""The multibody plant block's parameter inputs when it takes them: its hard stops (:func:`plant_stops`)."""


def plant_stops(model: Any) -> np.ndarray:
    """The drives' hard stops (2,), m, as a plant block's ``stops`` input: :func:`_stops` of ``model``."""
    return np.array(_stops(model), float)


def _stops(model: Any) -> tuple[float, float]:
    """The drives' hard stops, m: the stroke window under ``stroke_overrun = "end-stop"``, else none
    (the ``stop`` and ``record`` policies watch the window, the plant does not hold it)."""
    if model.stroke_overrun == END_STOP:
        return model.geometry.stroke_min, model.geometry.stroke_max
    return -np.inf, np.inf


class SensorFilter:
    """A sensor's analog filter (:func:`models.sensors.analog_filter`, one per channel: the bushing's 6
    wrench channels, or the legs' 36 forces, extensions and rates) as part of a time-domain plant block:
    fed the signal at every boundary of the plant's substeps, first-order hold between them (as
    :class:`models.sensors.SensorChannels` in the numpy loop). Its state is the filter's
    ``(order, channels)`` states *before* the sample's own value is fed, so that the reading at a sample
    is ``C x + D w`` of the signal there; at the first sample it starts in steady state at that signal.

    Parameters
    ----------
    spec : SensorSpec
        The channel (``filter_order`` > 0).
    substep : float
        s between two fed values (the period over the values fed per period).
    channels : int
        How many signals it filters.
    """

    def __init__(self, spec: SensorSpec, substep: float, channels: int = 6) -> None:
        self.order, self.channels = spec.filter_order, int(channels)
        self.ad, self.bd, self.cd, self.dd, self.unit = sampled_filter(spec, substep)
        self.size = self.channels * self.order

    def _start(self, state: Any, first: Any, wrench: Any) -> Any:
        x = ca.reshape(state, self.order, self.channels)
        return ca.if_else(first, ca.mtimes(ca.DM(self.unit), wrench.T), x)

    def reading(self, state: Any, first: Any, wrench: Any) -> Any:
        """The filter's output (channels,) at the sample whose signal is ``wrench``."""
        x = self._start(state, first, wrench)
        return ca.mtimes(ca.DM(self.cd).T, x).T + self.dd * wrench

    def advance(self, state: Any, first: Any, wrench: Any, interior: list[Any]) -> Any:
        """The state at the next sample: the sample's ``wrench`` fed, then the period's ``interior``
        boundary values (each (channels,), in order) but the next sample's."""
        x = self._start(state, first, wrench)
        for value in [wrench, *interior]:
            x = ca.mtimes(ca.DM(self.ad), x) + ca.mtimes(ca.DM(self.bd), value.T)
        return ca.reshape(x, self.size, 1)


LEG_SIGNALS = 36
"""What the legs' channel carries per run: the 12 true axial forces (N), extensions (m) and rates (m/s)."""


def _with_filter(block: Block, spec: SensorSpec | None, substep: float, legs: bool = False) -> SensorFilter | None:
    """Give ``block`` the driving sensor's filter when ``spec`` has one: a state ``filter``, an input
    ``first`` and an output ``signal`` (the reading the force channel takes, before its delay). With
    ``legs`` the driving channel is the legs' (:data:`LEG_SIGNALS` signals, the leg-force observer's
    input): ``signal`` is there, filtered or not."""
    channels = LEG_SIGNALS if legs else 6
    filt = SensorFilter(spec, substep, channels) if spec is not None and spec.filter_order else None
    if filt is None and not legs:
        return None
    block.states = type(block).states + ((("filter", filt.size),) if filt else ())
    block.inputs = type(block).inputs + ((("first", 1),) if filt else ())
    block.outputs = type(block).outputs + (("signal", channels),)
    block.feedthrough = type(block).feedthrough | ({"first"} if filt else set())
    return filt


def _signal(block: Any, x: dict[str, Any], u: dict[str, Any], raw: Any) -> Any:
    """The channel's signal at the sample: ``raw`` through the block's filter, if it has one."""
    return raw if block.filter is None else block.filter.reading(x["filter"], u["first"], raw)


class RigidDrivePlantBlock(Block):
    """The rigid-drive plant (module docstring). States: the cylinders ``xg`` (24: [l, l'] per leg),
    the previous poses ``guess`` (12, FK's warm start), the carried masses ``mass`` (2, kg). Inputs: the
    servo commands ``u``, the output disturbance ``leg_step`` and ``free`` (12: 0 for a jammed drive).

    With ``legs`` (the leg-force observer drives the admittance) its ``signal`` is what the legs'
    channel carries: the true axial forces (:func:`verify.rigid_observation.leg_forces_function`, with
    two more states: the leg rates a period before ``before`` (12) and the workpiece's mass ``load``
    (1, kg)), the extensions and the rates, through the legs' sensor filter."""

    name = "plant"
    states = (("xg", 24), ("guess", 12), ("mass", 2), ("stopped", 12))
    inputs = (("u", 12), ("leg_step", 12), ("free", 12))
    outputs = PLANT_OUTPUTS + STOPPED
    post = (("held", 12),)
    feedthrough = frozenset({"leg_step"})

    def __init__(self, model: Any, sensor_filter: bool = True, legs: bool = False) -> None:
        self.model, self.geometry, self.legs = model, model.geometry, legs
        self.cyl_a, self.cyl_b = (np.asarray(m, dtype=float) for m in model.cylinder)
        # rigid drives feed the sensor's filter once a period (no substeps inside it)
        spec = model.leg_sensor if legs else model.bushing_sensor
        self.filter = _with_filter(self, spec if sensor_filter else None, model.period, legs)
        if legs:
            self.states = self.states + (("before", 12), ("load", 1))
        # the stops, the clearance and the bushing read as inputs (the model's values are not in the code)
        with_parameters(self, RIGID_PARAMETERS)

    @cached_property
    def leg_forces(self) -> ca.Function:
        """The true axial leg forces (:func:`verify.rigid_observation.leg_forces_function`)."""
        m = self.model
        return leg_forces_function(m.geometry, m.workpiece, m.masses, m.period, m.secondary_geometry)

    @cached_property
    def observation(self) -> ca.Function:
        """The observation of :mod:`verify.rigid_observation` (built when the step is first written)."""
        m = self.model
        return observation_function(m.geometry, m.workpiece, m.clearance, np.asarray(m.bushing_stiffness, float),
                                    np.asarray(m.bushing_damping, float), m.secondary_geometry, parametric=True)

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        xg = ca.reshape(x["xg"], 2, 12)                   # column j: [l, l'] of leg j
        actual, rate = xg[0, :].T, xg[1, :].T
        poses, residual, same_mode, workpiece, f_mea, force = self.observation(
            x["guess"], actual + u["leg_step"], rate, x["mass"], u["clearance"], u["bushing"][:6], u["bushing"][6:])
        out = {"actual": actual, "rate": rate, "p2": poses[6:], "workpiece": workpiece, "f_mea": f_mea,
               "force": force, "residual": residual, "same_mode": same_mode, "stopped": x["stopped"], "_poses": poses}
        out["_sensed"] = (ca.vertcat(self.leg_forces(poses, rate, x["before"], f_mea, x["load"]), actual, rate)
                          if self.legs else f_mea)
        if "signal" in dict(self.outputs):
            out["signal"] = _signal(self, x, u, out["_sensed"])
        return out

    def update(self, x: dict[str, Any], u: dict[str, Any], y: dict[str, Any]) -> dict[str, Any]:
        before = ca.reshape(x["xg"], 2, 12)
        xg_next = ca.mtimes(ca.DM(self.cyl_a), before) + ca.mtimes(ca.DM(self.cyl_b), u["u"].T)
        free = u["free"].T                                  # a jammed drive (free 0) stays where it is
        position = ca.if_else(free, xg_next[0, :], before[0, :])
        speed = ca.if_else(free, xg_next[1, :], ca.DM.zeros(1, 12))
        # the hard stops (verify.endstops.hold_at_stops), where the stroke window is a physical limit
        low, high = u["stops"][0], u["stops"][1]
        below, above = position < low, position > high
        speed = ca.if_else(below, ca.fmax(speed, 0), ca.if_else(above, ca.fmin(speed, 0), speed))
        xg_next = ca.vertcat(ca.fmin(ca.fmax(position, low), high), speed)
        held = ca.fmax(below, above).T
        out = {"xg": ca.reshape(xg_next, 24, 1), "guess": y["_poses"], "mass": x["mass"], "held": held,
               "stopped": held}
        if self.legs:
            out.update({"before": y["rate"], "load": x["load"]})
        if self.filter is not None:
            out["filter"] = self.filter.advance(x["filter"], u["first"], y["_sensed"], [])
        return out


class MultibodyPlantBlock(Block):
    """The multibody plant in pose coordinates (module docstring). States as
    :class:`models.pose_dynamics.AssemblyStepper`'s: ``x`` (24: q1, q2, v1, v2), the motor sides
    ``motor`` (24), the servo's load feedforward ``ff`` (12, N), the workpiece mass ``load`` (1, kg),
    the step operator ``op`` (zero at the start: computed in the first period).
    MX: the substeps stay calls of one generated step. With ``legs`` its ``signal`` is what the legs'
    channel carries (the servo forces, the extensions and the rates), through the legs' sensor filter
    fed at every substep boundary."""

    name = "plant"
    states = (("x", 24), ("motor", 24), ("ff", 12), ("load", 1), ("op", OPERATOR_SIZE), ("stopped", 12))
    inputs = (("u", 12), ("leg_step", 12), ("free", 12))
    outputs = PLANT_OUTPUTS + STOPPED
    post = (("held", 12),)
    symbols = ca.MX

    def __init__(self, model: Any, sensor_filter: bool = True, legs: bool = False, parametric: bool = False) -> None:
        self.model, self.geometry, self.legs = model, model.geometry, legs
        # fed at every substep boundary, as the numpy loop feeds it
        spec = model.leg_sensor if legs else model.bushing_sensor
        self.filter = _with_filter(self, spec if sensor_filter else None, model.period / model.substeps, legs)
        if parametric:            # the stops an input ``stops`` (the model's not in the code)
            with_parameters(self, MULTIBODY_PARAMETERS)

    @cached_property
    def functions(self) -> tuple[ca.Function, ca.Function]:
        """The assembly's period and outputs functions (built when the step is first written). Only their
        expressions are wanted, which the chain's own library compiles: the stepper is asked for the CasADi
        VM, so that a library of the stepper alone is not compiled beside it (7 s of a C compiler)."""
        m = self.model
        return AssemblyStepper(m.geometry, m.workpiece, m.masses, m.actuator, m.bushing_stiffness, m.bushing_damping,
                               m.period, m.substeps, backend="vm", secondary_geometry=m.secondary_geometry).functions

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        ext, rate, wrench, workpiece, servo = self.functions[1](x["x"], x["motor"], x["ff"], x["load"])
        out = {"actual": ext, "rate": rate, "p2": x["x"][6:12], "workpiece": workpiece, "f_mea": wrench,
               "force": servo, "residual": ca.MX.zeros(2), "same_mode": ca.MX.ones(2), "stopped": x["stopped"],
               "_sensed": ca.vertcat(servo, ext, rate) if self.legs else wrench}
        if "signal" in dict(self.outputs):
            out["signal"] = _signal(self, x, u, out["_sensed"])
        return out

    def update(self, x: dict[str, Any], u: dict[str, Any], y: dict[str, Any]) -> dict[str, Any]:
        low, high = (u["stops"][0], u["stops"][1]) if self.parameters else _stops(self.model)
        nxt, motor, held, *rest = self.functions[0](x["x"], x["motor"], u["u"], u["free"], low, high,
                                                    x["ff"], x["load"], x["op"])
        out = {"x": nxt, "motor": motor, "ff": x["ff"], "load": x["load"], "op": rest[-1], "held": held,
               "stopped": held}
        if self.filter is not None:       # the signal at the period's inner substep boundaries: of 42 numbers
            # each (wrench 6, servo forces, extensions, rates 12 each), the wrench or the legs' 36
            at, width = (6, 36) if self.legs else (0, 6)
            inner = [rest[0][42 * j + at:42 * j + at + width] for j in range(self.model.substeps - 1)]
            out["filter"] = self.filter.advance(x["filter"], u["first"], y["_sensed"], inner)
        return out


class SampledPlantBlock(LinearBlock):
    """A sampled linear plant about an operating point: ``x+ = A x + B u``; ``actual`` = the operating
    extensions + C_l x, ``rate`` = C_r x, ``signal`` = what the force channel reads (C_s x: the bushing
    wrench, or the legs' forces, extensions and rates for the observer), ``f_mea`` the bushing wrench
    (C_F x), ``p2`` the operating pose of
    the secondary (its deviation does not enter the loop's linearisation: the wrench it maps is zero
    there)."""

    def __init__(self, a: np.ndarray, b: np.ndarray, c_extension: np.ndarray, c_rate: np.ndarray,
                 c_signal: np.ndarray, c_wrench: np.ndarray, extensions: np.ndarray,
                 secondary_pose: np.ndarray) -> None:
        n = a.shape[0]
        pad = (lambda rows: np.hstack([rows, np.zeros((rows.shape[0], n - rows.shape[1]))]))
        super().__init__("plant", a, {"u": b}, {"actual": pad(c_extension), "rate": pad(c_rate),
                                                 "signal": c_signal, "f_mea": pad(c_wrench), "p2": np.zeros((6, n))},
                         {"actual": extensions, "p2": secondary_pose})


