"""The leg-force observer as a block of the linearised loop: the deviation of its bushing-wrench
estimate from the legs' forces, extensions and rates as the channel hands them over, and the previous
sample's rates (the backward-difference acceleration), :class:`models.observer.LinearObserver`.
The time-domain observer (:class:`models.observer.LegForceObserver`) runs in the reference loop."""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import casadi as ca
import numpy as np

from .base import Block, Linearisation

if TYPE_CHECKING:
    from ...models.observer import LinearObserver

__all__ = ["LinearObserverBlock"]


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
