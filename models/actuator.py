"""The electric cylinder of eq. (16): ``G(s) = b0 / (a0 s^2 + a1 s + a2)``.

G maps the commanded cylinder extension to the actual extension (m/m, unit DC
gain for the paper's numbers); SPEC.md: the loop acts on the extension, not on
the absolute leg length.
"""

from __future__ import annotations

from typing import Any

import control as ct
import numpy as np

__all__ = ["cylinder_transfer_function", "cylinder_discrete", "natural_frequency_damping"]


def cylinder_transfer_function(actuator: Any) -> ct.TransferFunction:
    """G(s) of eq. (16) from an actuator spec with ``a0, a1, a2, b0`` (s in rad/s)."""
    return ct.tf([actuator.b0], [actuator.a0, actuator.a1, actuator.a2])


def cylinder_discrete(actuator: Any, period: float) -> ct.TransferFunction:
    """G(s) discretised exactly for a zero-order-hold input at ``period`` s."""
    return ct.c2d(cylinder_transfer_function(actuator), period, method="zoh")


def natural_frequency_damping(actuator: Any) -> tuple[float, float]:
    """Natural frequency (rad/s) and damping ratio of G(s)."""
    wn = float(np.sqrt(actuator.a2 / actuator.a0))
    return wn, float(actuator.a1 / (2.0 * actuator.a0 * wn))
