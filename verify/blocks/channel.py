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
from .base import Block
from .control import bushing_map_sym

__all__ = ["ForceChannel", "SyncedWrench", "BushingDeviation", "GeneralisedForce", "WrenchPrediction",
           "EventFlags"]


class ForceChannel(Block):
    """A line of ``delay`` samples of ``channels`` signals: the reading is the signal ``delay`` periods
    ago (newest first in the state; at the first sample, ``first`` = 1, the line is filled with it)."""

    inputs_names = ("signal", "first")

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

    def __init__(self, stiffness: np.ndarray | None, horizon: int) -> None:
        self.horizon = int(horizon) if stiffness is not None else 0
        self.stiffness = None if stiffness is None else np.asarray(stiffness, float)
        self.states = (("line", 6 * self.horizon),)

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        if not self.horizon:
            return {"predicted": u["drive"]}
        oldest = x["line"][6 * (self.horizon - 1):]
        return {"predicted": u["drive"] - ca.DM(self.stiffness) * (u["z"] - oldest)}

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


class EventFlags(Block):
    """What the event-driven parts of the reference loop would do this period, as flags: ``frozen``
    (the fault monitor of :mod:`verify.faults` would judge the reading frozen) and ``trip`` (the
    protective stop of :mod:`verify.protective` would trip). State: the last reading (6), the last
    command (12) and the count of repeated readings while moving (1; it starts at ``-delay``: the
    channel's fill repeats its first sample, which the reference does not judge)."""

    name = "events"
    inputs = (("reading", 6), ("cmd", 12), ("rate", 6), ("on", 1), ("first", 1), ("drive", 6))
    outputs = (("frozen", 1), ("trip", 1))
    states = (("last", 6), ("cmd_last", 12), ("repeats", 1))
    feedthrough = frozenset(n for n, _ in inputs)

    def __init__(self, delay: int, period: float, limit: float | None) -> None:
        self.delay, self.period = int(delay), float(period)
        self.limit = np.inf if limit is None else float(limit)

    def _repeats(self, x: dict[str, Any], u: dict[str, Any]) -> tuple[Any, Any]:
        first, on = u["first"], u["on"]
        moving = (1 - first) * ca.fmax(ca.mmax(ca.fabs(u["cmd"] - x["cmd_last"])) > MOTION_RESOLUTION,
                                       on * (ca.mmax(ca.fabs(u["rate"])) * self.period > MOTION_RESOLUTION))
        same = (1 - first) * (ca.mmax(ca.fabs(u["reading"] - x["last"])) == 0)
        repeats = ca.if_else(first, -float(self.delay), ca.if_else(same * moving, x["repeats"] + 1, 0))
        return moving, repeats

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        moving, repeats = self._repeats(x, u)
        return {"frozen": moving * (repeats >= FROZEN_SAMPLES - 1),
                "trip": u["on"] * (ca.norm_2(u["drive"][:3]) > self.limit), "_repeats": repeats}

    def update(self, x: dict[str, Any], u: dict[str, Any], y: dict[str, Any]) -> dict[str, Any]:
        return {"last": u["reading"], "cmd_last": u["cmd"], "repeats": y["_repeats"]}
