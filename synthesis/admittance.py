"""The admittance controller of eqs. (13)-(15): ``M q_c'' + D q_c' + K q_c = dF``.

Diagonal M, D, K in SI (kg and kg m^2/rad; N s/m and N m s/rad; N/m and N m/rad),
axes (x, y, z, phi, theta, psi). The continuous model is eq. (15) with an extra
output for q_c'; its discretisation at the control period is exact for an input
held constant over each period (zero-order hold). :class:`AdmittanceController`
steps it in the loop, with optional limits on |q_c| that raise an event when they
bind.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np

from ..models.errors import HexalignError

__all__ = ["AdmittanceError", "AdmittanceGains", "admittance_ss", "admittance_discrete",
           "AdmittanceController", "LimitEvent"]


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

    @classmethod
    def from_design(cls, design: Any) -> "AdmittanceGains":
        a = design.admittance
        return cls(a.mass, a.damping, a.stiffness)

    def scaled(self, mass: float = 1.0, damping: float = 1.0, stiffness: float = 1.0) -> "AdmittanceGains":
        """The gains with M, D, K multiplied by the given factors (parameter drift)."""
        return AdmittanceGains(self.mass * mass, self.damping * damping, self.stiffness * stiffness)


def admittance_ss(gains: AdmittanceGains) -> ct.StateSpace:
    """Continuous eq. (15): state ``[q_c; q_c']`` (12), input dF (6), outputs ``[q_c; q_c']`` (12)."""
    m_inv = np.diag(1.0 / gains.mass)
    a = np.block([[np.zeros((6, 6)), np.eye(6)],
                  [-m_inv @ np.diag(gains.stiffness), -m_inv @ np.diag(gains.damping)]])
    b = np.vstack([np.zeros((6, 6)), m_inv])
    return ct.ss(a, b, np.eye(12), np.zeros((12, 6)))


def admittance_discrete(gains: AdmittanceGains, period: float) -> ct.StateSpace:
    """Exact (zero-order-hold) discretisation of :func:`admittance_ss` at ``period`` s."""
    if not period > 0:
        raise AdmittanceError(f"control period must be > 0 s, got {period}")
    return ct.c2d(admittance_ss(gains), period, method="zoh")


@dataclass(frozen=True)
class LimitEvent:
    """The compensation limit on ``axis`` (0-5) bound at step ``step``; value before clamping (SI)."""

    step: int
    axis: int
    value: float


@dataclass
class AdmittanceController:
    """The discrete admittance stepped in the loop.

    Parameters
    ----------
    gains : AdmittanceGains
    period : float
        Control period, s.
    limits : ndarray, shape (6,), optional
        Bounds on |q_c| per axis (m, rad); exceeded values are clamped, the velocity on
        that axis zeroed, and a :class:`LimitEvent` recorded.
    """

    gains: AdmittanceGains
    period: float
    limits: np.ndarray | None = None
    events: list[LimitEvent] = field(default_factory=list)

    def __post_init__(self) -> None:
        self._set_matrices(self.gains)
        self.state = np.zeros(12)
        self.steps = 0
        if self.limits is not None:
            self.limits = _vec6("limits", self.limits)
            if np.any(self.limits <= 0):
                raise AdmittanceError(f"admittance limits must be > 0, got {self.limits.tolist()}")

    def _set_matrices(self, gains: AdmittanceGains) -> None:
        sysd = admittance_discrete(gains, self.period)
        self._a, self._b = np.asarray(sysd.A), np.asarray(sysd.B)

    def set_gains(self, gains: AdmittanceGains) -> None:
        """Switch the gains (parameter drift); the state carries over."""
        self.gains = gains
        self._set_matrices(gains)

    def step(self, wrench: np.ndarray) -> np.ndarray:
        """Advance one period with the force deviation dF (6,) held; returns the new q_c (6,)."""
        self.state = self._a @ self.state + self._b @ np.asarray(wrench, dtype=float)
        self.steps += 1
        if self.limits is not None:
            over = np.abs(self.state[:6]) > self.limits
            for axis in np.flatnonzero(over):
                self.events.append(LimitEvent(self.steps, int(axis), float(self.state[axis])))
                self.state[axis] = np.sign(self.state[axis]) * self.limits[axis]
                self.state[6 + axis] = 0.0
        return self.state[:6].copy()
