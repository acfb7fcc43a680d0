"""The admittance's gains as data: the diagonals of M, D, K of eq. (15) (SI), validated. The admittance
law itself (its state space, its discretisation) is in :mod:`synthesis.admittance`."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import HexalignError

__all__ = ["AdmittanceError", "AdmittanceGains", "drifted_gains"]


class AdmittanceError(HexalignError):
    """Admittance gains that cannot be used."""


def _vec6(name: str, value: Any) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape == ():
        arr = np.full(6, float(arr))
    if arr.shape != (6,):
        raise AdmittanceError(f"admittance {name} must have 6 diagonal entries (x, y, z, phi, theta, "
                              f"psi), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        raise AdmittanceError(f"admittance {name} must be finite, got {arr.tolist()}")
    return arr


@dataclass(frozen=True)
class AdmittanceGains:
    """Diagonals (6,) of M (> 0), D (>= 0) and K (>= 0), SI units."""

    mass: np.ndarray
    damping: np.ndarray
    stiffness: np.ndarray

    def __post_init__(self) -> None:
        mass = _vec6("mass", self.mass)
        damping = _vec6("damping", self.damping)
        stiffness = _vec6("stiffness", self.stiffness)
        if np.any(mass <= 0):
            raise AdmittanceError(f"admittance mass must be > 0 on every axis, got {mass.tolist()}")
        if np.any(damping < 0):
            raise AdmittanceError(f"admittance damping must be >= 0 on every axis, got {damping.tolist()}")
        if np.any(stiffness < 0):
            raise AdmittanceError(f"admittance stiffness must be >= 0 on every axis, got {stiffness.tolist()}")
        for name, arr in (("mass", mass), ("damping", damping), ("stiffness", stiffness)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def scaled(self, mass: float = 1.0, damping: float = 1.0, stiffness: float = 1.0) -> "AdmittanceGains":
        """The gains with M, D, K multiplied by the given factors (parameter drift)."""
        return AdmittanceGains(self.mass * mass, self.damping * damping, self.stiffness * stiffness)


def drifted_gains(reference: AdmittanceGains, drifted: AdmittanceGains, other: AdmittanceGains) -> AdmittanceGains:
    """``other`` scaled, axis by axis, by the factors that turn ``reference`` into ``drifted`` (the
    primary's gains follow the secondary's drift in shared mode)."""
    def ratio(new: np.ndarray, old: np.ndarray) -> np.ndarray:
        return np.divide(new, old, out=np.ones_like(new), where=old != 0)
    return AdmittanceGains(other.mass * ratio(drifted.mass, reference.mass),
                           other.damping * ratio(drifted.damping, reference.damping),
                           other.stiffness * ratio(drifted.stiffness, reference.stiffness))
