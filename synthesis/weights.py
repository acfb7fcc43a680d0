"""Weighting functions of the mixed-sensitivity problem, checked before they are used.

A weight is a SISO transfer function (s in rad/s) given by its coefficients in
descending powers of s. :func:`make_weight` refuses an improper weight, an
unstable one and one with a pole on the imaginary axis (a weight with a pole at
s = 0 makes the generalized plant undetectable: the H-infinity problem is ill-posed).
"""

from __future__ import annotations

from typing import Sequence

import control as ct
import numpy as np

from ..models.errors import HexalignError

__all__ = ["WeightError", "make_weight", "check_weight"]

# docs/readings.md §8 explains the reading of eq. (17) that makes W2 and W3 proper, stable weights
_W3_READING = ("the paper's printed W3 = (900/s)/(s/2400+1) has a pole at s = 0; hexalign reads it (docs/readings.md §8) as "
              "W3 = (s/900)/(s/2400+1), a high-frequency robustness weight")


class WeightError(HexalignError):
    """A weighting function that cannot be used for synthesis."""


def check_weight(weight: ct.TransferFunction, name: str = "W", imag_tol: float = 1e-9) -> None:
    """Raise :class:`WeightError` unless ``weight`` is SISO, proper, stable, non-zero.

    Parameters
    ----------
    weight : control.TransferFunction
    name : str
        Used in the messages (``W1``, ``[weights.W3]``, ...).
    imag_tol : float
        Poles with ``|Re p| <= imag_tol * max(1, |p|)`` count as on the imaginary axis.
    """
    if weight.ninputs != 1 or weight.noutputs != 1:
        raise WeightError(f"{name} must be SISO (one weight per channel), got "
                          f"{weight.noutputs}x{weight.ninputs}")
    num = np.trim_zeros(np.atleast_1d(np.squeeze(weight.num[0][0])), "f")
    den = np.trim_zeros(np.atleast_1d(np.squeeze(weight.den[0][0])), "f")
    if num.size == 0 or not np.any(num):
        raise WeightError(f"{name} is identically zero; give a non-zero numerator")
    if num.size > den.size:
        raise WeightError(f"{name} is improper (numerator degree {num.size - 1} > denominator degree "
                          f"{den.size - 1}); add poles, e.g. a factor 1/(s/wc + 1) above the band")
    poles = np.roots(den) if den.size > 1 else np.array([])
    on_axis = [p for p in poles if abs(p.real) <= imag_tol * max(1.0, abs(p))]
    if on_axis:
        at_zero = any(abs(p) <= imag_tol for p in on_axis)
        where = "at s = 0" if at_zero else f"at s = {on_axis[0]:.4g}"
        hint = f"; {_W3_READING}" if at_zero else ""
        raise WeightError(f"{name} has a pole on the imaginary axis ({where}): the generalized plant "
                          f"is then not stabilizable/detectable and the H-infinity problem is ill-posed; "
                          f"move the pole into the left half-plane{hint}")
    unstable = [p for p in poles if p.real > 0]
    if unstable:
        raise WeightError(f"{name} is unstable (pole at s = {unstable[0]:.4g}); weights must be stable")


def make_weight(numerator: Sequence[float], denominator: Sequence[float], name: str = "W") -> ct.TransferFunction:
    """A checked weight from coefficients in descending powers of s (s in rad/s)."""
    den = np.asarray(denominator, dtype=float)
    if den.size == 0 or not np.any(den):
        raise WeightError(f"{name}: the denominator is zero")
    weight = ct.tf(np.asarray(numerator, dtype=float), den)
    check_weight(weight, name)
    return weight

