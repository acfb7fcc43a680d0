"""The per-leg position problem of a design: the cylinder of eq. (16) and the weights of eq. (17) as
python-control transfer functions (what the H-infinity synthesis and its studies take)."""

from __future__ import annotations

import control as ct

from .design.spec import Design
from .models.actuator import cylinder_transfer_function
from .synthesis.weights import make_weight

__all__ = ["weights", "position_problem"]


def weights(design: Design) -> tuple[ct.TransferFunction, ct.TransferFunction | None, ct.TransferFunction | None]:
    """W1, W2, W3 of eq. (17) (s in rad/s); W2, W3 None when the design omits them.

    Raises
    ------
    WeightError
        Naming the file and table, when a weight is improper, unstable or has a pole on the axis.
    """
    out = []
    for key in ("W1", "W2", "W3"):
        spec = getattr(design.weights, key)
        out.append(None if spec is None else
                   make_weight(spec.numerator, spec.denominator, f"{design.source}: [weights.{key}]"))
    return out[0], out[1], out[2]


def position_problem(design: Design) -> tuple[ct.TransferFunction, ...]:
    """The mixed-sensitivity problem ``(G, W1, W2, W3)`` of the per-leg position loop."""
    return (cylinder_transfer_function(design.actuator), *weights(design))
