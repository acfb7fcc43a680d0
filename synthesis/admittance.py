"""The admittance controller of eqs. (13)-(15): ``M q_c'' + D q_c' + K q_c = dF``.

Diagonal M, D, K in SI (kg and kg m^2/rad; N s/m and N m s/rad; N/m and N m/rad),
axes (x, y, z, phi, theta, psi). The continuous model is eq. (15) with an extra
output for q_c'; its discretisation at the control period is exact for an input
held constant over each period (zero-order hold). The loop's admittance block
(:class:`synthesis.compensation.AdmittanceBlock`) holds that discretisation.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from ..models.gains import AdmittanceError, AdmittanceGains
from ..models.zoh import zoh

if TYPE_CHECKING:
    import control as ct

__all__ = ["AdmittanceError", "AdmittanceGains", "admittance_axes_ss", "admittance_ss", "admittance_axes_discrete",
           "admittance_axes_zoh", "admittance_discrete"]


def _axes_matrices(mass: Any, damping: Any, stiffness: Any) -> tuple[np.ndarray, np.ndarray]:
    """(A (2n, 2n), B (2n, n)) of eq. (15) for n decoupled axes."""
    mass, damping, stiffness = (np.atleast_1d(np.asarray(v, dtype=float)) for v in (mass, damping, stiffness))
    n = mass.shape[0]
    a = np.block([[np.zeros((n, n)), np.eye(n)],
                  [np.diag(-stiffness / mass), np.diag(-damping / mass)]])
    return a, np.vstack([np.zeros((n, n)), np.diag(1.0 / mass)])


def admittance_axes_ss(mass: Any, damping: Any, stiffness: Any) -> ct.StateSpace:
    """Continuous eq. (15) for n decoupled axes with diagonal gains (n,) each (SI; scalars: one axis).

    State and outputs ``[q_c (n); q_c' (n)]`` (m or rad, and their rates), input dF (n,) in N or N m.
    """
    import control as ct  # noqa: PLC0415  (python-control and matplotlib: only where an LTI object is made)

    a, b = _axes_matrices(mass, damping, stiffness)
    n = b.shape[1]
    return ct.ss(a, b, np.eye(2 * n), np.zeros((2 * n, n)))


def admittance_ss(gains: AdmittanceGains) -> ct.StateSpace:
    """Continuous eq. (15): state ``[q_c; q_c']`` (12), input dF (6), outputs ``[q_c; q_c']`` (12)."""
    return admittance_axes_ss(gains.mass, gains.damping, gains.stiffness)


def admittance_axes_zoh(mass: Any, damping: Any, stiffness: Any, period: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact (zero-order-hold) discretisation of :func:`admittance_axes_ss` at ``period`` s: the one
    discretisation of the admittance, for any number of axes, in numpy (``models.zoh``, the arithmetic
    of ``control.c2d``). Returns (A_d (2n, 2n), B_d (2n, n)); state and outputs ``[q_c; q_c']``.

    Raises
    ------
    AdmittanceError
        A period that is not > 0.
    """
    if not period > 0:
        raise AdmittanceError(f"control period must be > 0 s, got {period}")
    return zoh(*_axes_matrices(mass, damping, stiffness), period)


def admittance_axes_discrete(mass: Any, damping: Any, stiffness: Any, period: float) -> ct.StateSpace:
    """:func:`admittance_axes_zoh` as a python-control StateSpace (``dt`` = ``period``)."""
    import control as ct  # noqa: PLC0415

    a, b = admittance_axes_zoh(mass, damping, stiffness, period)
    n = b.shape[1]
    return ct.ss(a, b, np.eye(2 * n), np.zeros((2 * n, n)), period)


def admittance_discrete(gains: AdmittanceGains, period: float) -> ct.StateSpace:
    """Exact (zero-order-hold) discretisation of :func:`admittance_ss` at ``period`` s."""
    return admittance_axes_discrete(gains.mass, gains.damping, gains.stiffness, period)
