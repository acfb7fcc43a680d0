"""The per-leg position problem of a design: the cylinder of eq. (16) and the weights of eq. (17) as
python-control transfer functions (what the H-infinity synthesis and its studies take), or as their
coefficients (:func:`position_coefficients`, numpy only: the controller cache's key and re-check)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .design.spec import Design
from .models.actuator import cylinder_coefficients, cylinder_transfer_function

if TYPE_CHECKING:
    import control as ct

__all__ = ["weights", "position_problem", "position_coefficients"]

_WEIGHTS = ("W1", "W2", "W3")


def weights(design: Design) -> tuple[ct.TransferFunction, ct.TransferFunction | None, ct.TransferFunction | None]:
    """W1, W2, W3 of eq. (17) (s in rad/s); W2, W3 None when the design omits them.

    Raises
    ------
    WeightError
        Naming the file and table, when a weight is improper, unstable or has a pole on the axis.
    """
    from .synthesis.weights import make_weight  # noqa: PLC0415  (python-control)

    out = []
    for key in _WEIGHTS:
        spec = getattr(design.weights, key)
        out.append(None if spec is None else
                   make_weight(spec.numerator, spec.denominator, f"{design.source}: [weights.{key}]"))
    return out[0], out[1], out[2]


def position_problem(design: Design) -> tuple[ct.TransferFunction, ...]:
    """The mixed-sensitivity problem ``(G, W1, W2, W3)`` of the per-leg position loop."""
    return (cylinder_transfer_function(design.actuator), *weights(design))


def position_coefficients(design: Design) -> tuple[tuple[np.ndarray, np.ndarray] | None, ...]:
    """:func:`position_problem` as (numerator, denominator) pairs in descending powers of s (s in rad/s),
    the coefficients the transfer functions are made of (W2, W3 None when the design omits them); the
    weights are not checked here (:func:`weights` checks them)."""
    out: list[tuple[np.ndarray, np.ndarray] | None] = [cylinder_coefficients(design.actuator)]
    for key in _WEIGHTS:
        spec = getattr(design.weights, key)
        out.append(None if spec is None else (np.asarray(spec.numerator, dtype=float),
                                              np.asarray(spec.denominator, dtype=float)))
    return tuple(out)
