"""The position problem's sampled closed loop on plain matrices: what re-checks a stored controller
without python-control.

The synthesis builds the mixed-sensitivity generalized plant with python-control (``augw``, in
:func:`synthesis.plant.mixed_sensitivity_plant`), samples it (``c2d``) and closes it (``lft``). A
command that only simulates with a cached controller needs those three steps once, for the
controller's re-check (:mod:`hexalign.controller_cache`), and python-control would cost it most of
its start (with matplotlib, about 1 s). This module writes them on numpy matrices from the transfer
functions' coefficients: the same input-output maps in other state coordinates (canonical forms), so
the closed loop's poles and H-infinity norm are python-control's to rounding (a test compares them).
Every system is SISO, as the per-leg position problem is.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from ..models.zoh import zoh
from .bilinear import Matrices
from .norms import matrices_hinf_norm_peak

__all__ = ["Coefficients", "realisation", "mixed_sensitivity_matrices", "lower_lft", "sampled_closed_loop"]

Coefficients = tuple[Sequence[float], Sequence[float]]
"""(numerator, denominator) of a transfer function, descending powers of s (s in rad/s)."""


def realisation(coefficients: Coefficients) -> Matrices:
    """A state-space realisation (controllable canonical form) of a proper SISO transfer function.

    Parameters
    ----------
    coefficients : (numerator, denominator)
        Descending powers of s; leading zeros are dropped; ``deg num <= deg den``.

    Returns
    -------
    (A (n, n), B (n, 1), C (1, n), D (1, 1)), n = deg den
    """
    num = np.trim_zeros(np.asarray(coefficients[0], dtype=float), "f")
    den = np.trim_zeros(np.asarray(coefficients[1], dtype=float), "f")
    if den.size == 0 or num.size > den.size:
        raise ValueError(f"not a proper transfer function: numerator {num}, denominator {den}")
    num, den = np.concatenate([np.zeros(den.size - num.size), num]) / den[0], den / den[0]
    n = den.size - 1
    a = np.zeros((n, n))
    if n:
        a[0] = -den[1:]
        a[1:, :-1] = np.eye(n - 1)
    b = np.zeros((n, 1))
    b[:1] = 1.0
    c = (num[1:] - num[0] * den[1:]).reshape(1, n)
    return a, b, c, np.array([[num[0]]])


def mixed_sensitivity_matrices(G: Matrices, W1: Matrices, W2: Matrices | None = None,
                               W3: Matrices | None = None) -> Matrices:
    """The generalized plant of :func:`synthesis.plant.mixed_sensitivity_plant` for SISO systems given
    as matrices: inputs ``[w; u]``, outputs ``[z1; z2; z3; y]`` with ``z1 = W1 (w - G u)``,
    ``z2 = W2 u``, ``z3 = W3 G u``, ``y = w - G u`` (z2, z3 absent without W2, W3).

    Returns
    -------
    (A (n, n), B (n, 2), C (p, n), D (p, 2)); states in the order G, W1, W2, W3.
    """
    blocks = [(name, m) for name, m in (("G", G), ("W1", W1), ("W2", W2), ("W3", W3)) if m is not None]
    sizes = [m[0].shape[0] for _, m in blocks]
    offsets = dict(zip((name for name, _ in blocks), np.cumsum([0] + sizes[:-1])))
    n = sum(sizes)

    def on_states(name: str, m: np.ndarray) -> np.ndarray:   # rows of m acting on block `name`'s states
        out = np.zeros((m.shape[0], n + 2))
        out[:, offsets[name]:offsets[name] + m.shape[1]] = m
        return out

    w, u = np.eye(n + 2)[n:n + 1], np.eye(n + 2)[n + 1:n + 2]     # signals as rows over [x; w; u]
    _, _, cg, dg = G
    yg = on_states("G", cg) + dg @ u
    error = w - yg
    inputs = {"G": u, "W1": error, "W2": u, "W3": yg}
    dynamics, outputs = [], []
    for name, (a, b, c, d) in blocks:
        dynamics.append(on_states(name, a) + b @ inputs[name])
        if name != "G":
            outputs.append(on_states(name, c) + d @ inputs[name])
    dynamics, outputs = np.vstack(dynamics), np.vstack(outputs + [error])
    return dynamics[:, :n], dynamics[:, n:], outputs[:, :n], outputs[:, n:]


def lower_lft(P: Matrices, K: Matrices, nmeas: int = 1, ncon: int = 1) -> Matrices:
    """The lower LFT ``F_l(P, K)``: ``P`` from ``[w; u]`` to ``[z; y]`` (the last ``nmeas`` outputs and
    ``ncon`` inputs) closed by ``u = K y``; states ``[x_P; x_K]``.

    Raises
    ------
    numpy.linalg.LinAlgError
        When ``I - D_K D_22`` is singular (the loop is ill-posed).
    """
    a, b, c, d = P
    ak, bk, ck, dk = K
    nw, nz = b.shape[1] - ncon, c.shape[0] - nmeas
    b1, b2, c1, c2 = b[:, :nw], b[:, nw:], c[:nz], c[nz:]
    d11, d12, d21, d22 = d[:nz, :nw], d[:nz, nw:], d[nz:, :nw], d[nz:, nw:]
    e = np.linalg.inv(np.eye(ncon) - dk @ d22)             # u = e (D_K C_2 x + C_K x_K + D_K D_21 w)
    u_x, u_k, u_w = e @ dk @ c2, e @ ck, e @ dk @ d21
    y_x, y_k, y_w = c2 + d22 @ u_x, d22 @ u_k, d21 + d22 @ u_w
    return (np.block([[a + b2 @ u_x, b2 @ u_k], [bk @ y_x, ak + bk @ y_k]]),
            np.vstack([b1 + b2 @ u_w, bk @ y_w]),
            np.hstack([c1 + d12 @ u_x, d12 @ u_k]),
            d11 + d12 @ u_w)


def sampled_closed_loop(problem: Sequence[Coefficients | None], K: Matrices, dt: float) -> tuple[float, float]:
    """The generalized plant of ``problem`` = (G, W1, W2, W3) ZOH-sampled at ``dt`` s and closed by the
    discrete controller ``K`` (``u = K e``, period ``dt``).

    Returns
    -------
    spectral_radius : float
        Of the closed loop's state matrix (the weights' states included: they are stable and outside the
        loop, so this is below 1 exactly when the sampled loop of G and K is stable).
    norm : float
        Its H-infinity norm (:func:`synthesis.norms.matrices_hinf_norm_peak`), inf when unstable.
    """
    G, W1, W2, W3 = (None if x is None else realisation(x) for x in problem)
    a, b, c, d = mixed_sensitivity_matrices(G, W1, W2, W3)
    ad, bd = zoh(a, b, dt)
    closed = lower_lft((ad, bd, c, d), tuple(np.asarray(m, dtype=float) for m in K))
    rho = float(np.max(np.abs(np.linalg.eigvals(closed[0])))) if closed[0].size else 0.0
    return rho, matrices_hinf_norm_peak(closed, dt)[0]
