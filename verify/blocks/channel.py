"""The force side of the loop between the sensor and the admittances: the channel's delay line, the
internal force F_in = F_mea - F_sync, the wrench prediction over the delay (docs/readings.md §29), the
bushing deviation it predicts from, the generalised force on the secondary's pose axes, and the flags
of the event-driven parts (a frozen reading, a protective stop's trip) that the compiled engine hands
back to the reference loop."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ..faults import FROZEN_SAMPLES, MOTION_RESOLUTION
from .base import Block, with_parameters
from .control import bushing_map_sym

__all__ = ["ForceChannel", "SyncedWrench", "BushingDeviation", "GeneralisedForce", "WrenchPrediction",
           "FaultInjection", "ChannelMonitorBlock"]


class ForceChannel(Block):
    """A line of ``delay`` samples of ``channels`` signals: the reading is the signal ``delay`` periods
    ago (newest first in the state; at the first sample, ``first`` = 1, the line is filled with it)."""

    def __init__(self, delay: int, channels: int = 6, name: str = "channel") -> None:
        if delay < 0:
            raise ValueError(f"a channel's delay must be >= 0 samples, got {delay}")
        self.name, self.delay, self.channels = name, int(delay), int(channels)
        self.states = (("line", channels * self.delay),)
        self.inputs = (("signal", channels), ("first", 1))
        self.outputs = (("reading", channels),)
        self.feedthrough = frozenset({"signal", "first"})

    def _line(self, x: dict[str, Any], u: dict[str, Any]) -> Any:
        return ca.if_else(u["first"], ca.repmat(u["signal"], self.delay, 1), x["line"])

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        if not self.delay:
            return {"reading": u["signal"]}
        return {"reading": self._line(x, u)[self.channels * (self.delay - 1):]}

    def update(self, x: dict[str, Any], u: dict[str, Any], y: dict[str, Any]) -> dict[str, Any]:
        if not self.delay:
            return {"line": x["line"]}
        return {"line": ca.vertcat(u["signal"], self._line(x, u)[:self.channels * (self.delay - 1)])}


class SyncedWrench(Block):
    """F_in = F_mea - F_sync (the true internal force) and the drive the admittances read,
    reading - F_sync (eq. 18), N and N m in the bushing frame."""

    name = "synced"
    inputs = (("f_mea", 6), ("reading", 6), ("sync", 6))
    outputs = (("f_in", 6), ("drive", 6))
    feedthrough = frozenset({"f_mea", "reading", "sync"})

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        return {"f_in": u["f_mea"] - u["sync"], "drive": u["reading"] - u["sync"]}


class BushingDeviation(Block):
    """z = T(p2) q_c - w: the bushing deviation the compensation commands (the secondary's T q_c and,
    in shared impedance, the primary's yield w), m and rad."""

    name = "deviation"
    outputs = (("z", 6),)

    def __init__(self, shared: bool) -> None:
        self.shared = shared
        self.inputs = (("p2", 6), ("q_c", 6)) + ((("w", 6),) if shared else ())
        self.feedthrough = frozenset(n for n, _ in self.inputs)

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        z = ca.mtimes(bushing_map_sym(u["p2"]), u["q_c"])
        return {"z": z - u["w"] if self.shared else z}


class WrenchPrediction(Block):
    """The admittances read ``drive - K_b (z_k - z_(k-h))``: the wrench the commanded deviation's change
    over the last ``horizon`` samples will add (``horizon`` 0: the drive as it is). State: z_(k-1) ..
    z_(k-h), newest first."""

    name = "prediction"
    inputs = (("drive", 6), ("z", 6))
    outputs = (("predicted", 6),)
    feedthrough = frozenset({"drive", "z"})

    def __init__(self, stiffness: np.ndarray | None, horizon: int, parametric: bool = False) -> None:
        self.horizon = int(horizon) if stiffness is not None else 0
        self.stiffness = None if stiffness is None else np.asarray(stiffness, float)
        self.states = (("line", 6 * self.horizon),)
        if parametric and self.horizon:    # the stiffness an input ``prediction_stiffness`` (6), not ``stiffness``
            with_parameters(self, (("prediction_stiffness", 6),))

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        if not self.horizon:
            return {"predicted": u["drive"]}
        oldest = x["line"][6 * (self.horizon - 1):]
        stiffness = u["prediction_stiffness"] if self.parameters else ca.DM(self.stiffness)
        return {"predicted": u["drive"] - stiffness * (u["z"] - oldest)}

    def update(self, x: dict[str, Any], u: dict[str, Any], y: dict[str, Any]) -> dict[str, Any]:
        if not self.horizon:
            return {"line": x["line"]}
        return {"line": ca.vertcat(u["z"], x["line"][:6 * (self.horizon - 1)])}


class GeneralisedForce(Block):
    """F = T(p2)^T wrench: the bushing wrench as the generalised force on the secondary's pose axes."""

    name = "force"
    inputs = (("p2", 6), ("wrench", 6))
    outputs = (("force", 6),)
    feedthrough = frozenset({"p2", "wrench"})

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        return {"force": ca.mtimes(bushing_map_sym(u["p2"]).T, u["wrench"])}


class FaultInjection(Block):
    """The injected faults of the bushing channel (:mod:`verify.faults`): inputs the ``reading`` (6),
    ``dropout`` (1: the reading is NaN) and ``stuck`` (1: the index + 1 of the active stuck fault, 0:
    none) and, with ``noise``, the sensor's ``noise`` this period (6, drawn outside the map,
    :class:`verify.leg_faults.ChannelNoise`; added before the faults); output ``injected`` (6). State:
    the value a stuck fault holds (6), latched at its first active sample, and which fault latched it (1)."""

    name = "faults"
    outputs = (("injected", 6),)
    states = (("held", 6), ("held_id", 1))

    def __init__(self, noise: bool = False) -> None:
        self.noise = noise
        self.inputs = (("reading", 6), ("dropout", 1), ("stuck", 1)) + ((("noise", 6),) if noise else ())
        self.feedthrough = frozenset(n for n, _ in self.inputs)

    def _reading(self, u: dict[str, Any]) -> Any:
        return u["reading"] + u["noise"] if self.noise else u["reading"]

    def _held(self, x: dict[str, Any], u: dict[str, Any]) -> Any:
        return ca.if_else(u["stuck"] == x["held_id"], x["held"], self._reading(u))

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        stuck = ca.if_else(u["stuck"] > 0, self._held(x, u), self._reading(u))
        return {"injected": ca.if_else(u["dropout"], ca.DM.nan(6, 1), stuck)}

    def update(self, x: dict[str, Any], u: dict[str, Any], y: dict[str, Any]) -> dict[str, Any]:
        latch = u["stuck"] > 0
        return {"held": ca.if_else(latch, self._held(x, u), x["held"]),
                "held_id": ca.if_else(latch, u["stuck"], x["held_id"])}


class ChannelMonitorBlock(Block):
    """The fault monitor of :class:`verify.faults.ChannelMonitor`, which is not told what was injected:
    a reading is invalid when it is not finite, or when it has repeated bit for bit for
    ``FROZEN_SAMPLES`` samples while the cell moves (judged only once the channel's delay line has
    filled: ``judged``). Outputs: ``valid`` (1), ``finite`` (1), the reading the admittances may use
    ``masked`` (6: zero while invalid) and ``trip`` (1: a valid reading's force above the protective
    stop's limit, with admittance). State: the last reading (6), whether there is one (1), the last
    command (12) and the count of repeats (1)."""

    name = "monitor"
    inputs = (("reading", 6), ("cmd", 12), ("rate", 6), ("on", 1), ("judged", 1), ("sync", 6))
    outputs = (("valid", 1), ("finite", 1), ("masked", 6), ("trip", 1))
    states = (("last", 6), ("started", 1), ("cmd_last", 12), ("repeats", 1))
    feedthrough = frozenset(n for n, _ in inputs)

    def __init__(self, period: float, limit: float | None, parametric: bool = False) -> None:
        self.period = float(period)
        self.limit = np.inf if limit is None else float(limit)
        if parametric:            # the limit an input ``force_limit`` (1, N; inf: none), not ``limit``
            with_parameters(self, (("force_limit", 1),))

    def _judge(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        reading = u["reading"]
        # |x| < inf is false for NaN and inf alike (x == x would be simplified away symbolically)
        finite = ca.mmin(ca.fabs(reading) < np.inf)
        moving = u["judged"] * ca.fmax(ca.mmax(ca.fabs(u["cmd"] - x["cmd_last"])) > MOTION_RESOLUTION,
                                       u["on"] * (ca.mmax(ca.fabs(u["rate"])) * self.period > MOTION_RESOLUTION))
        same = x["started"] * finite * (1 - ca.mmax(reading != x["last"]))
        repeats = ca.if_else(same * moving, x["repeats"] + 1, 0)
        valid = finite * (1 - moving * (repeats >= FROZEN_SAMPLES - 1))
        masked = ca.if_else(valid, reading, ca.DM.zeros(6, 1))
        limit = u["force_limit"] if "force_limit" in self.parameters else self.limit
        trip = u["on"] * valid * (ca.norm_2(masked[:3] - u["sync"][:3]) > limit)
        return {"valid": valid, "finite": finite, "masked": masked, "trip": trip, "_repeats": repeats}

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        return self._judge(x, u)

    def update(self, x: dict[str, Any], u: dict[str, Any], y: dict[str, Any]) -> dict[str, Any]:
        return {"last": u["reading"], "started": ca.DM.ones(1), "cmd_last": u["cmd"], "repeats": y["_repeats"]}
