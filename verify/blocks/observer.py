"""The leg-force observer as blocks of the loop, from the legs' forces, extensions and rates as the
channel hands them over (36 per run):

- :class:`LegForceObserverBlock`, the time-domain observer of the period map the engines run: the
  expressions of :class:`models.observer.LegForceObserver` (:func:`models.observer.observer_function`,
  written once there), with the run's multiplicative force noise as an input and the legs' force
  monitor's rule as a flag;
- :class:`LinearObserverBlock`, the observer linearised (:class:`models.observer.LinearObserver`): the
  deviation of its estimate, with the previous sample's rates (the backward-difference acceleration)
  as its state, for the certificates.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from ...models.observer import observer_function
from ..faults import FROZEN_SAMPLES, MOTION_RESOLUTION
from .base import Block, Linearisation
from .legs import latched_faults

if TYPE_CHECKING:
    from ...models.dynamics import Masses
    from ...models.geometry import StewartGeometry, WorkpieceGeometry
    from ...models.observer import LinearObserver

__all__ = ["LinearObserverBlock", "LegForceObserverBlock"]


class LegForceObserverBlock(Block):
    """The leg-force observer of one run (:class:`models.observer.LegForceObserver`) as a block.

    Inputs: ``reading`` (36: the legs' forces, N, extensions, m, and rates, m/s, as the channel hands
    them over), ``leg_step`` (12, m: the output disturbance, added to the extensions read, as the
    reference loop does), ``noise`` (12: the factor ``1 + sigma n`` of each force reading this period,
    drawn outside the map), ``first`` (1 at the first sample), ``cmd`` (12, m: the commands sent), and
    what the legs' force channels add: ``force_noise`` (12, N, drawn outside the map,
    :class:`verify.leg_faults.ChannelNoise`) and the injected faults ``force_dropout`` (1/0 per leg) and
    ``force_stuck`` (per leg the index + 1 of the run's active stuck fault; :func:`verify.blocks.legs.latched_faults`).
    Outputs: ``wrench`` (6: the estimate of F_mea, N and N m in the bushing frame), ``resultant`` (6:
    the sum of both platforms' wrenches on the workpiece, world axes), the FK checks ``residual`` (2, m)
    and ``same_mode`` (2), and ``refused`` (1: a force reading the legs' force monitor
    (:class:`verify.leg_faults.LegForceMonitor`) would refuse, not finite or repeated bit for bit
    :data:`verify.faults.FROZEN_SAMPLES` samples while its leg's command moved; the reference loop
    then drives the admittance from the bushing, so the compiled engine hands such a run back).
    States: the last poses ``guess`` (12: FK's warm start; the home poses before the first sample), the
    last pose rates ``last_rate`` (12), the commands of the last two periods ``sent`` (24, newest
    first) and how many were sent ``count`` (1, up to 2), the last force readings ``forces`` (12), the
    repeats counted ``repeats`` (12) and whether there was a reading ``started`` (1).

    Parameters
    ----------
    primary, secondary : StewartGeometry
    workpiece : WorkpieceGeometry
    masses : Masses
        Platform and leg masses of the model the observer removes.
    period : float
        s (the backward-difference acceleration).
    """

    name = "observer"
    inputs = (("reading", 36), ("leg_step", 12), ("noise", 12), ("first", 1), ("cmd", 12), ("force_noise", 12),
              ("force_dropout", 12), ("force_stuck", 12))
    outputs = (("wrench", 6), ("resultant", 6), ("residual", 2), ("same_mode", 2), ("refused", 1))
    states = (("guess", 12), ("last_rate", 12), ("sent", 24), ("count", 1), ("forces", 12), ("repeats", 12),
              ("started", 1), ("force_held", 12), ("force_held_id", 12))
    feedthrough = frozenset({"reading", "leg_step", "noise", "first", "force_noise", "force_dropout", "force_stuck"})

    def __init__(self, primary: StewartGeometry, secondary: StewartGeometry, workpiece: WorkpieceGeometry,
                 masses: Masses, period: float) -> None:
        self.function = observer_function((primary, secondary), workpiece, masses, period)
        self.home = np.concatenate([primary.home_pose, secondary.home_pose])

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        reading, first = u["reading"], u["first"]
        # the force readings: the run's multiplicative noise, the channel's additive noise, then the faults
        forces, held, held_id = latched_faults(reading[:12] * u["noise"] + u["force_noise"], x["force_held"],
                                               x["force_held_id"], u["force_dropout"], u["force_stuck"], 0.0)
        guess = ca.if_else(first, ca.DM(self.home), x["guess"])
        poses, residual, same_mode, pose_rate, wrench, resultant = self.function(
            guess, reading[12:24] + u["leg_step"], reading[24:], forces, x["last_rate"], 1 - first)
        # the force monitor: a leg moves when its command changed between the last two periods
        moving = (x["count"] >= 2) * (ca.fabs(x["sent"][:12] - x["sent"][12:]) > MOTION_RESOLUTION)
        finite = ca.fabs(forces) < np.inf         # false for NaN and inf alike
        same = x["started"] * finite * (forces == x["forces"])
        repeats = ca.if_else(same * moving, x["repeats"] + 1, 0)
        refused = ca.mmax((1 - finite) + moving * (repeats >= FROZEN_SAMPLES - 1)) > 0
        return {"wrench": wrench, "resultant": resultant, "residual": residual, "same_mode": same_mode,
                "refused": refused, "_poses": poses, "_pose_rate": pose_rate, "_forces": forces, "_repeats": repeats,
                "_held": held, "_held_id": held_id}

    def update(self, x: dict[str, Any], u: dict[str, Any], y: dict[str, Any]) -> dict[str, Any]:
        poses = y["_poses"]
        angle = [3, 4, 5, 9, 10, 11]        # in (-pi, pi], as the observer keeps them (forward_kinematics reports)
        wrapped = ca.vertcat(*[np.pi - ca.fmod(np.pi - poses[i], 2 * np.pi) if i in angle else poses[i]
                               for i in range(12)])
        return {"guess": wrapped, "last_rate": y["_pose_rate"], "sent": ca.vertcat(u["cmd"], x["sent"][:12]),
                "count": ca.fmin(x["count"] + 1, 2), "forces": y["_forces"], "repeats": y["_repeats"],
                "started": ca.DM.ones(1), "force_held": y["_held"], "force_held_id": y["_held_id"]}


class LinearObserverBlock(Block):
    """Input ``reading`` (36: forces, extensions, rates of the 12 legs); output ``wrench`` (6); state
    ``previous`` (12): the last sample's rates."""

    name = "observer"
    inputs = (("reading", 36),)
    outputs = (("wrench", 6),)
    states = (("previous", 12),)
    feedthrough = frozenset({"reading"})

    def __init__(self, observer: LinearObserver) -> None:
        self.observer = observer
        self._d = np.hstack([observer.force, observer.extension, observer.rate])

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        return {"wrench": ca.mtimes(ca.DM(self._d), u["reading"]) + ca.mtimes(ca.DM(self.observer.previous_rate),
                                                                               x["previous"])}

    def update(self, x: dict[str, Any], u: dict[str, Any], y: dict[str, Any]) -> dict[str, Any]:
        return {"previous": u["reading"][24:36]}

    def linearise(self, x: np.ndarray, u: np.ndarray) -> Linearisation:
        pick = np.zeros((12, 36))
        pick[:, 24:] = np.eye(12)
        return Linearisation({"wrench": np.asarray(self.observer.previous_rate, float)},
                             {("wrench", "reading"): self._d}, np.zeros((12, 12)), {"reading": pick})

    def evaluate(self, x: np.ndarray, u: np.ndarray) -> dict[str, np.ndarray]:
        return {"wrench": self._d @ np.asarray(u, float) + self.observer.previous_rate @ np.asarray(x, float)}
