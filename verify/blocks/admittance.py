"""The admittances (eq. 15, exact ZOH per pose axis): the secondary's on its pose axes, driven by the
generalised force, and in shared impedance the primary's on the bushing's axes, driven by the
reaction. Their gains enter as an input (``coefficients``: the discrete block's 36 numbers, so that a
drift schedule switches them period by period without a new map)."""

from __future__ import annotations

import functools
from typing import Any

import casadi as ca
import numpy as np

from ...synthesis.admittance import AdmittanceGains
from ...synthesis.compensation import AdmittanceBlock
from .base import Block

__all__ = ["Admittance", "admittance_coefficients", "coefficients_of_gains"]


def admittance_coefficients(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The 36 numbers (6 axes x [a_pp, a_pv, a_vp, a_vv, b_p, b_v], axis-major) of a decoupled
    six-axis block (A (12, 12), B (12, 6)); refused when the block couples the axes."""
    idx = np.arange(6)
    out = np.stack([a[idx, idx], a[idx, 6 + idx], a[6 + idx, idx], a[6 + idx, 6 + idx], b[idx, idx], b[6 + idx, idx]],
                   axis=1)
    rebuilt_a, rebuilt_b = np.zeros_like(a), np.zeros_like(b)
    rebuilt_a[idx, idx], rebuilt_a[idx, 6 + idx], rebuilt_a[6 + idx, idx], rebuilt_a[6 + idx, 6 + idx] = out[:, :4].T
    rebuilt_b[idx, idx], rebuilt_b[6 + idx, idx] = out[:, 4], out[:, 5]
    if not (np.array_equal(rebuilt_a, a) and np.array_equal(rebuilt_b, b)):
        raise ValueError("internal: the admittance block is not decoupled per axis")
    return out.reshape(36)


def coefficients_of_gains(gains: AdmittanceGains, period: float) -> np.ndarray:
    """:func:`admittance_coefficients` of the gains' block at ``period`` s (a copy; the discretisation of
    each distinct gain set is remembered: a certificate asks the same drift vertices at every pose)."""
    return _coefficients(np.concatenate([gains.mass, gains.damping, gains.stiffness]).tobytes(), float(period)).copy()


@functools.lru_cache(maxsize=256)
def _coefficients(gains: bytes, period: float) -> np.ndarray:
    mass, damping, stiffness = np.frombuffer(gains).reshape(3, 6)
    block = AdmittanceBlock.discretise(mass, damping, stiffness, period)
    return admittance_coefficients(block.a, block.b)


class Admittance(Block):
    """Six decoupled discrete admittance axes, state ``x`` = [position (6); rate (6)].

    Inputs: the driving ``force`` (6), the block's ``coefficients`` (36, :func:`admittance_coefficients`),
    ``on`` (1: the run has admittance; 0: its output is zero) and ``adapting`` (1; 0: the compensation is
    held, its position kept and its rate zeroed, as while the reading is refused). Outputs: ``position``
    (6, times ``on``) and ``rate`` (6). ``sign`` -1 drives it by the reaction (the primary's in shared
    impedance).
    """

    inputs = (("force", 6), ("coefficients", 36), ("on", 1), ("adapting", 1))
    outputs = (("position", 6), ("rate", 6))
    states = (("x", 12),)
    feedthrough = frozenset({"on"})

    def __init__(self, name: str = "admittance", sign: float = 1.0) -> None:
        self.name, self.sign = name, float(sign)

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        return {"position": u["on"] * x["x"][:6], "rate": x["x"][6:]}

    def update(self, x: dict[str, Any], u: dict[str, Any], y: dict[str, Any]) -> dict[str, Any]:
        axes = ca.reshape(u["coefficients"], 6, 6)      # row: a_pp, a_pv, a_vp, a_vv, b_p, b_v; column: axis
        pos, vel, force = x["x"][:6], x["x"][6:], self.sign * u["force"]
        stepped = ca.vertcat(axes[0, :].T * pos + axes[1, :].T * vel + axes[4, :].T * force,
                             axes[2, :].T * pos + axes[3, :].T * vel + axes[5, :].T * force)
        return {"x": ca.if_else(u["adapting"], stepped, ca.vertcat(pos, 0 * vel))}
