"""The primary-secondary loop's period map, defined once: which blocks, wired how.

:func:`loop_map` wires the blocks of :mod:`verify.blocks` around a plant block into the map of one
control period (:class:`verify.wire.PeriodMap`). The same definition serves

- the compiled engine (:mod:`verify.compiled_loop`), around the rigid-drive or the multibody plant
  block, with the injected faults and the fault monitor (:class:`verify.blocks.ChannelMonitorBlock`);
- the multibody certificate (:func:`multibody_loop_matrix`), around the plant linearised and sampled
  at the operating point, whose loop matrix is the map's Jacobian there;

so the loop that is certified and the loop that runs are one wiring. The numpy loop of
:mod:`verify.loop` is written separately and kept as the oracle both are tested against.

The wiring, one period: the plant shows its extensions, poses and the bushing wrench; the force
channel delays the reading (the legs' readings through the observer when it drives); an extra line
of delay (the delay-margin search's) follows; F_in = F_mea - F_sync and the drive reading - F_sync;
the wrench prediction corrects the drive by the bushing deviation z the compensation commanded over
its horizon; the secondary's admittance reads T^T of it, the primary's (shared impedance) its
reaction; the commands are the secondary's IK of the planned pose plus q_c and the primary's plan
(or its IK of the yield); the controllers drive the plant.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from ..models.fingerprint import fingerprint
from ..models.geometry import StewartGeometry
from ..models.kinematics import inverse_kinematics, pose_jacobian
from ..models.gains import AdmittanceGains, drifted_gains
from ..synthesis.compensation import bushing_map, primary_bushing_map
from .blocks import (Admittance, BushingDeviation, ChannelMonitorBlock, FaultInjection, FollowedCommands,
                     ForceChannel, GeneralisedForce, LegCommands, LegReadings, ProtectiveStop, StopHold,
                     LinearObserverBlock, PositionControllers, SampledPlantBlock, SyncedWrench, WrenchPrediction,
                     coefficients_of_gains)
from .blocks.base import Block
from .wire import PeriodMap, wire

if TYPE_CHECKING:                 # types only: the chain's import stays light
    from ..models.observer import LinearObserver
    from ..synthesis.multibody_certificate import MultibodyLoopParts

__all__ = ["LoopDefinition", "loop_map", "MultibodyLoopMatrix", "RigidLoopMatrix", "rigid_drive_plant"]


@dataclass(frozen=True)
class LoopDefinition:
    """What fixes the loop's wiring apart from the plant (SI).

    Attributes
    ----------
    primary, secondary : StewartGeometry
        Each platform's geometry (the IK of the commands; one stroke window for all 12 legs).
    controller : tuple of ndarray
        The discrete per-leg controller (A, B, C, D).
    channel_delay : int
        Samples of delay of the channel that drives the admittances.
    attachment : ndarray (4, 4) or None
        Shared impedance: the bushing's attachment frame in the primary's {P}; None: primary-secondary.
    prediction : ndarray (6,) or None
        The wrench prediction's bushing stiffness (None: no prediction).
    horizon : int or None
        The prediction's horizon, samples (None: the channel's delay plus ``extra_delay``).
    observer : LinearObserver or Block or None
        The leg-force observer when it drives (the channel then carries the legs' 36 signals): linearised
        (the certificates') or the time-domain block (:class:`verify.blocks.LegForceObserverBlock`, the
        engines'; its inputs other than ``reading`` are the map's inputs of those names, ``cmd`` the
        commands).
    extra_delay : int
        Samples of delay after the channel (the delay-margin search's).
    stroke_limit : bool
        The legs' commands limited to the stroke window (the drives' software limit, ``stroke_overrun
        = "end-stop"``).
    length_monitor : Block or None
        The legs' length monitor (:class:`verify.blocks.LegLengthMonitorBlock`, the engines' map): the
        extension readings (:class:`verify.blocks.LegReadings`, with the sensor's noise and the injected
        faults as inputs) judged, the controllers reading its ``seen``; with it the bushing channel's
        noise is an input too. None: the controllers read the extensions (the certificates' and the
        exported controller's map).
    follower : Block or None
        The protective stop's reaction (:class:`verify.blocks.FollowPrimary`, the engines' map of runs that
        trip; needs ``length_monitor`` and the time-domain monitor): with it the map takes ``stopping``
        and ``tripped`` as inputs, the admittances are held and q_c dropped from the trip on
        (:class:`verify.blocks.ProtectiveStop`, :class:`verify.blocks.StopHold`) and the secondary's commands follow the primary
        (:class:`verify.blocks.FollowedCommands`; docs/readings.md §48).
    drive_blocks : tuple of Block
        A user's blocks between the (predicted) drive and the admittances, in order: each has an input
        ``wrench`` (6) and an output ``wrench`` (6), N and N m in the bushing frame (e.g. a force
        filter in front of the admittance; ``examples/custom_admittance_law.py``).
    parameters : bool
        The commands' stroke window and the prediction's stiffness read as the map's inputs ``stroke``
        and ``prediction_stiffness`` (the compiled engine's map, filled from the model for each run:
        :mod:`verify.chain_parameters`), not written into its code (the certificates' maps).
    """

    primary: StewartGeometry
    secondary: StewartGeometry
    controller: tuple[np.ndarray, ...]
    channel_delay: int = 0
    attachment: np.ndarray | None = None
    prediction: np.ndarray | None = None
    horizon: int | None = None
    observer: LinearObserver | Block | None = None
    extra_delay: int = 0
    drive_blocks: tuple[Block, ...] = ()
    stroke_limit: bool = True
    length_monitor: Block | None = None
    parameters: bool = False
    follower: Block | None = None

    @property
    def shared(self) -> bool:
        return self.attachment is not None

    @property
    def prediction_horizon(self) -> int:
        """Samples the prediction spans (0: no prediction)."""
        if self.prediction is None:
            return 0
        return self.channel_delay + self.extra_delay if self.horizon is None else int(self.horizon)


_BLOCKS: dict[str, Block] = {}


def _shared_block(key: str, make: Any) -> Block:
    """A block built once per key (its CasADi Jacobian is built once with it)."""
    if key not in _BLOCKS:
        _BLOCKS[key] = make()
    return _BLOCKS[key]


def loop_map(plant: Block, d: LoopDefinition, monitor: ChannelMonitorBlock | None = None) -> PeriodMap:
    """The period map of ``d`` around ``plant`` (module docstring); with ``monitor``, the channel's
    injected faults and the monitor that holds the compensation while the reading is refused (the
    time-domain map), else the compensation always adapts (the certificates' map).

    External inputs: ``l1_plan``, ``p1_plan``, ``p2_plan`` (6 each: the primary's planned commands and
    pose, the secondary's planned pose through its own legs), ``leg_step`` (12), ``first`` (1 at the
    first sample), ``sync`` (F_sync, 6), ``coefficients`` (36: the secondary's admittance block this
    period), ``on`` (1: the run has admittance), shared, ``primary_coefficients`` (36), and with the
    length monitor ``watched`` (1: the departure of the legs' readings judged) beside the readings' noise and faults;
    and each block's parameters (:attr:`verify.blocks.Block.parameters`) by their names.
    """
    legs, reads = d.observer is not None, d.length_monitor is not None
    blocks: list[Block] = [plant,
                           _shared_block(fingerprint("controllers", d.controller, reads),
                                         lambda: PositionControllers(d.controller, reads)),
                           _shared_block("admittance", Admittance),
                           _shared_block(f"channel/{d.channel_delay}/{36 if legs else 6}",
                                         lambda: ForceChannel(d.channel_delay, 36 if legs else 6))]
    observer = d.observer if isinstance(d.observer, Block) or not legs else LinearObserverBlock(d.observer)
    if legs:
        blocks.append(observer)
    blocks.append(_shared_block(f"extra/{d.extra_delay}", lambda: ForceChannel(d.extra_delay, 6, "extra")))
    if d.shared:
        blocks.append(_shared_block("primary", lambda: Admittance("primary", -1.0)))
    horizon = d.prediction_horizon
    blocks.append(_shared_block(fingerprint("prediction", d.prediction, horizon, d.parameters),
                                lambda: WrenchPrediction(d.prediction, horizon, d.parameters)))
    blocks.append(_shared_block(fingerprint("commands", d.primary, d.secondary, d.attachment, d.stroke_limit,
                                            d.parameters),
                                lambda: LegCommands(d.primary, d.secondary, d.attachment, d.stroke_limit,
                                                    d.parameters)))
    blocks += list(d.drive_blocks)
    blocks += [_shared_block("synced", SyncedWrench),
               _shared_block(f"deviation/{d.shared}", lambda: BushingDeviation(d.shared)),
               _shared_block("force", GeneralisedForce)]
    if monitor is not None:
        blocks += [_shared_block(f"faults/{reads}", lambda: FaultInjection(reads)), monitor]
    if reads:
        blocks += [_shared_block("lengths_read", LegReadings), d.length_monitor]
    if d.follower is not None:
        blocks += [_shared_block("stop", ProtectiveStop), _shared_block("hold", StopHold), d.follower,
                   _shared_block(fingerprint("followed", d.secondary, d.stroke_limit, d.parameters),
                                 lambda: FollowedCommands(d.secondary, d.secondary.stroke_min, d.secondary.stroke_max,
                                                          d.stroke_limit, d.parameters))]
    plant_inputs = dict(plant.inputs)
    c = {"commands.l1_plan": "in.l1_plan", "commands.p1_plan": "in.p1_plan", "commands.p2_plan": "in.p2_plan",
         "controllers.leg_step": "in.leg_step", "channel.first": "in.first", "synced.sync": "in.sync",
         "admittance.coefficients": "in.coefficients", "admittance.on": "in.on",
         "commands.q_c": "admittance.position", "controllers.cmd": "commands.cmd", "controllers.actual": "plant.actual",
         "plant.u": "controllers.u",
         # what the channel reads: the plant's sensor signal where the plant block has one (the sampled
         # plant with the sensor's analog filter, or the legs' 36 signals), else the bushing wrench
         "channel.signal": "plant.signal" if "signal" in dict(plant.outputs) else "plant.f_mea",
         "extra.signal": "observer.wrench" if legs else "channel.reading", "extra.first": "in.first",
         "synced.f_mea": "plant.f_mea",
         "deviation.p2": "plant.p2", "deviation.q_c": "admittance.position",
         "prediction.drive": "synced.drive", "prediction.z": "deviation.z",
         "force.p2": "plant.p2", "admittance.force": "force.force"}
    drive = "prediction.predicted"               # through the user's blocks, in order, to the admittances
    for b in d.drive_blocks:
        c[f"{b.name}.wrench"], drive = drive, f"{b.name}.wrench"
    c["force.wrench"] = drive
    for name in plant_inputs:                # the plant's other inputs (disturbances, jams, what is measured)
        if name != "u":
            c[f"plant.{name}"] = f"in.{name}"
    adapting = "in.adapting" if monitor is None else "monitor.valid"
    c["admittance.adapting"] = adapting
    if legs:
        c["observer.reading"] = "channel.reading"
        for name, _ in observer.inputs:      # a time-domain observer's other inputs (noise, leg step, first)
            if name != "reading":
                c[f"observer.{name}"] = "commands.cmd" if name == "cmd" else f"in.{name}"
    if d.shared:
        c.update({"primary.force": drive, "primary.coefficients": "in.primary_coefficients",
                  "primary.on": "in.on", "primary.adapting": adapting, "commands.w": "primary.position",
                  "deviation.w": "primary.position"})
    if monitor is None:
        c["synced.reading"] = "extra.reading"
    else:
        c.update({"faults.reading": "extra.reading", "faults.dropout": "in.dropout", "faults.stuck": "in.stuck",
                  "monitor.reading": "faults.injected", "monitor.cmd": "commands.cmd", "monitor.rate": "admittance.rate",
                  "monitor.on": "in.on", "monitor.judged": "in.judged", "monitor.sync": "in.sync",
                  "synced.reading": "monitor.masked"})
        if reads:
            c["faults.noise"] = "in.bushing_noise"
    if reads:
        c.update({"lengths_read.actual": "plant.actual", "lengths_read.leg_step": "in.leg_step",
                  "lengths_read.noise": "in.length_noise", "lengths_read.dropout": "in.length_dropout",
                  "lengths_read.stuck": "in.length_stuck", "lengths_read.bias": "in.length_bias",
                  "lengths.reading": "lengths_read.reading", "lengths.u": "controllers.u", "lengths.cmd": "commands.cmd",
                  "lengths.stopped": "plant.stopped", "lengths.watched": "in.watched", "controllers.seen": "lengths.seen"})
    if d.follower is not None:
        _wire_stop(c, legs, d.shared)
    for b in blocks:                         # the model's parameters a block reads: inputs of the map, by name
        for name in b.parameters:
            c.setdefault(f"{b.name}.{name}", f"in.{name}")
    return wire(blocks, c)


def _wire_stop(c: dict[str, str], legs: bool, shared: bool) -> None:
    """The connections of the protective stop's reaction (:attr:`LoopDefinition.follower`) into ``c``:
    the admittances held and q_c dropped from the trip on, the drives, the length monitor and the
    observer taking the followed commands, the channel's monitor judging the commands before the trip."""
    c.update({"stop.stopping": "in.stopping", "stop.tripped": "in.tripped", "stop.on": "in.on",
              "hold.valid": "monitor.valid", "hold.stopping": "in.stopping",
              "admittance.on": "stop.compensating", "admittance.adapting": "hold.adapting",
              "follower.stopping": "in.stopping", "follower.tripped": "in.tripped", "follower.actual": "plant.actual",
              "follower.leg_step": "in.leg_step", "follower.reading": "lengths_read.reading",
              "follower.seen": "lengths.seen", "follower.anchor": "lengths.estimate", "follower.u": "controllers.u",
              "follower.sync": "in.sync", "follower.p1_plan": "in.p1_plan",
              "followed.cmd_raw": "commands.cmd_raw", "followed.target": "follower.target",
              "followed.stopping": "in.stopping", "followed.tripped": "in.tripped",
              "controllers.cmd": "followed.sent", "lengths.cmd": "followed.sent", "monitor.cmd": "followed.judged"})
    if legs and "observer.cmd" in c:
        c["observer.cmd"] = "followed.sent"
    if shared:
        c["primary.adapting"] = "hold.adapting"


class MultibodyLoopMatrix:
    """The multibody certificate's loop matrix as the Jacobian of the period map (:func:`loop_map`)
    around the sampled plant of :class:`synthesis.multibody_certificate.MultibodyLoopParts`, at the
    operating poses ``p1``, ``p2`` (6,) of the primary and the secondary.

    Called as ``matrix(parts, gains)``, the signature of
    :func:`synthesis.multibody_certificate.multibody_loop` (``gains``: the secondary's in place of the
    parts', the primary's scaled by the same factors), so that it is the certificate's
    ``parts.loop_matrix``.
    """

    def __init__(self, primary: StewartGeometry, secondary: StewartGeometry, p1: np.ndarray, p2: np.ndarray,
                 attachment: np.ndarray | None, drive_blocks: tuple[Block, ...] = ()) -> None:
        self.primary, self.secondary, self.attachment = primary, secondary, attachment
        self.drive_blocks = tuple(drive_blocks)
        self.p1, self.p2 = np.asarray(p1, float), np.asarray(p2, float)
        self.extensions = np.concatenate([inverse_kinematics(g, p) - g.home_lengths
                                          for g, p in ((primary, self.p1), (secondary, self.p2))])

    def period_map(self, parts: MultibodyLoopParts) -> PeriodMap:
        """The period map of ``parts`` around their sampled plant."""
        ctrl = parts.controller
        mats = tuple(np.asarray(m, float) for m in (ctrl.A, ctrl.B, ctrl.C, ctrl.D))
        shared = parts.primary is not None
        if shared != (self.attachment is not None):
            raise ValueError("the parts' admittance mode differs from the operating point's")
        definition = LoopDefinition(self.primary, self.secondary, mats, parts.sensor.delay_samples,
                                    self.attachment if shared else None, parts.prediction, parts.prediction_horizon,
                                    parts.observer, parts.delay, drive_blocks=self.drive_blocks)
        ad, bd = parts.plant_discrete
        plant = SampledPlantBlock(ad, bd, parts.plant.c_extension, parts.plant.c_rate, parts.reading,
                                  parts.plant.c_wrench, self.extensions, self.p2)
        return loop_map(plant, definition)

    def operating_inputs(self, parts: MultibodyLoopParts, gains: AdmittanceGains | None,
                         period_map: PeriodMap) -> np.ndarray:
        """The map's inputs at the operating point: the plans at the poses, no disturbance, the
        admittance on with ``gains`` (default the parts'; the primary's scaled by the same factors)."""
        return self._operating(period_map, parts.gains, gains, parts.period,
                               None if parts.primary is None else parts.primary.gains)

    def _operating(self, period_map: PeriodMap, nominal: AdmittanceGains, gains: AdmittanceGains | None,
                   period: float, primary: AdmittanceGains | None) -> np.ndarray:
        """The operating inputs with the secondary's ``gains`` (default ``nominal``) and, shared, the
        ``primary`` gains scaled by the factors that turn ``nominal`` into ``gains``."""
        gains = gains or nominal
        values = {"l1_plan": self.extensions[:6], "p1_plan": self.p1, "p2_plan": self.p2,
                  "coefficients": coefficients_of_gains(gains, period), "on": np.ones(1), "adapting": np.ones(1)}
        if primary is not None:
            values["primary_coefficients"] = coefficients_of_gains(drifted_gains(nominal, gains, primary), period)
        return period_map.pack(values, period_map.input_layout, period_map.input_size)

    def __call__(self, parts: MultibodyLoopParts, gains: AdmittanceGains | None = None) -> np.ndarray:
        # one map per parts (a certificate asks the same parts for every gain set of its drift box)
        cached = self.__dict__.setdefault("_maps", {})
        if id(parts) not in cached or cached[id(parts)][0] is not parts:
            if len(cached) > 8:
                cached.clear()
            cached[id(parts)] = (parts, self.period_map(parts))
        period_map = cached[id(parts)][1]
        inputs = self.operating_inputs(parts, gains, period_map)
        return period_map.linearise(np.zeros(period_map.state_size), inputs)


def rigid_drive_plant(cylinder: tuple[np.ndarray, np.ndarray], primary: StewartGeometry, secondary: StewartGeometry,
                      p1: np.ndarray, p2: np.ndarray, attachment: np.ndarray, bushing_stiffness: np.ndarray,
                      bushing_damping: np.ndarray) -> SampledPlantBlock:
    """The rigid-drive plant linearised at the poses ``p1``, ``p2`` (6,): the twelve ZOH cylinders
    (state [l, l'] leg by leg), the platforms' pose deviations J^-1 dl, the bushing's relative pose
    T_2 dq_2 + T_1 dq_1 and its wrench -K_b (.) - D_b (.)' (the U-joint clearance's offset left out: it
    depends on the poses only through the quasi-static leg forces)."""
    cyl_a, cyl_b = (np.asarray(m, float) for m in cylinder)
    a, b = np.kron(np.eye(12), cyl_a), np.kron(np.eye(12), cyl_b)
    pick_l, pick_r = np.kron(np.eye(12), [[1.0, 0.0]]), np.kron(np.eye(12), [[0.0, 1.0]])
    rel = np.hstack([primary_bushing_map(p1, attachment) @ np.linalg.inv(pose_jacobian(primary, p1)),
                     bushing_map(p2) @ np.linalg.inv(pose_jacobian(secondary, p2))])       # (6, 12): dl -> delta
    wrench = -np.diag(bushing_stiffness) @ rel @ pick_l - np.diag(bushing_damping) @ rel @ pick_r
    extensions = np.concatenate([inverse_kinematics(g, p) - g.home_lengths for g, p in ((primary, p1), (secondary, p2))])
    return SampledPlantBlock(a, b, pick_l, pick_r, wrench, wrench, extensions, p2)


class RigidLoopMatrix(MultibodyLoopMatrix):
    """The rigid-drive certificate's loop matrix as the Jacobian of the period map around the
    rigid-drive plant linearised at ``p1``, ``p2`` (:func:`rigid_drive_plant`): the same map, the same
    blocks, another plant block. Called as ``matrix(family, gains)`` on a
    :class:`synthesis.multibody_certificate.SampledLoopFamily`."""

    def __init__(self, cell: Any, controller: tuple[np.ndarray, ...], cylinder: tuple[np.ndarray, np.ndarray],
                 p1: np.ndarray, p2: np.ndarray, drive_blocks: tuple[Block, ...] = ()) -> None:
        super().__init__(cell.geometry, cell.secondary_geometry, p1, p2,
                         cell.workpiece.bushing_attachment if cell.shared else None, drive_blocks)
        self.controller, self.channel_delay = controller, cell.sensors.bushing.delay_samples
        self.prediction = np.asarray(cell.bushing_stiffness, float) if cell.wrench_prediction else None
        self.horizon, self.primary_gains = cell.prediction_horizon, cell.primary_gains
        self.plant = rigid_drive_plant(cylinder, cell.geometry, cell.secondary_geometry, self.p1, self.p2,
                                       cell.workpiece.bushing_attachment, cell.bushing_stiffness, cell.bushing_damping)

    def period_map(self, family: Any) -> PeriodMap:
        definition = LoopDefinition(self.primary, self.secondary, self.controller, self.channel_delay, self.attachment,
                                    self.prediction, self.horizon, None, family.delay, drive_blocks=self.drive_blocks)
        return loop_map(self.plant, definition)

    def operating_inputs(self, family: Any, gains: AdmittanceGains | None, period_map: PeriodMap) -> np.ndarray:
        return self._operating(period_map, family.gains, gains, family.period, self.primary_gains)
