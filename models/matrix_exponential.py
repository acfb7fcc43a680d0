"""The matrix exponential written out in CasADi (MX), so that generated C can compute it.

CasADi's own ``expm`` is a plugin without code generation; the compiled plant
(:class:`models.pose_dynamics.AssemblyStepper`) refreshes the exponential of its stiff linear part
inside the generated step, so it is written here as Higham's scaling and squaring with the
[13/13] Padé approximant (N. J. Higham, "The scaling and squaring method for the matrix
exponential revisited", SIAM J. Matrix Anal. Appl. 26, 2005; the method of ``scipy.linalg.expm``),
with a fixed number of squarings chosen by the caller and a fixed diagonal balance (the states of a
mechanical system mix metres and metres per second: unbalanced, the norm is ~1/T times larger than
the spectral radius and needs many more squarings).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np

__all__ = ["PADE13_THETA", "squarings_for", "expm_mx"]

PADE13_THETA = 5.371920351148152
"""Largest 1-norm of the scaled matrix for which the [13/13] Padé approximant is accurate to the
unit round-off in double precision (Higham 2005, Table 2.3)."""

_B13 = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0, 129060195264000.0,
        10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0, 40840800.0, 960960.0, 16380.0, 182.0, 1.0)


def squarings_for(norm: float, margin: int = 1) -> int:
    """The squarings (int >= 0) that bring a matrix of 1-norm ``norm`` below :data:`PADE13_THETA`,
    plus ``margin`` (for matrices that move away from the one measured)."""
    if not np.isfinite(norm):
        raise ValueError(f"squarings_for: the norm must be finite, got {norm}")
    return max(0, math.ceil(math.log2(max(norm, 1e-300) / PADE13_THETA))) + margin


def expm_mx(a: ca.MX, squarings: int, balance: np.ndarray | None = None) -> ca.MX:
    """``exp(a)`` for a square MX matrix ``a`` (n, n).

    Parameters
    ----------
    a : casadi.MX (n, n)
    squarings : int
        s: the approximant is taken of ``a / 2^s`` and squared s times (:func:`squarings_for`).
    balance : ndarray (n,), optional
        Positive d: the exponential is computed of ``D a D^-1`` (D = diag(d)) and transformed back,
        ``exp(a) = D^-1 exp(D a D^-1) D``.
    """
    n = a.shape[0]
    if balance is not None:
        d = np.asarray(balance, dtype=float)
        a = a * ca.DM(np.outer(d, 1.0 / d))
    a = a / 2.0**squarings
    b, eye = _B13, ca.DM.eye(n)
    a2 = ca.mtimes(a, a)
    a4 = ca.mtimes(a2, a2)
    a6 = ca.mtimes(a4, a2)
    u = ca.mtimes(a, ca.mtimes(a6, b[13] * a6 + b[11] * a4 + b[9] * a2) + b[7] * a6 + b[5] * a4 + b[3] * a2 + b[1] * eye)
    v = ca.mtimes(a6, b[12] * a6 + b[10] * a4 + b[8] * a2) + b[6] * a6 + b[4] * a4 + b[2] * a2 + b[0] * eye
    e = ca.solve(v - u, v + u, "qr")
    for _ in range(squarings):
        e = ca.mtimes(e, e)
    if balance is not None:
        e = e * ca.DM(np.outer(1.0 / d, d))
    return e
