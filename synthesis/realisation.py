"""A canonical state-space realisation of a position controller, for the certificates.

A certificate's verdict and decay rate are properties of the loop's transfer functions, but the LMIs
and Lyapunov equations that prove them are solved in state coordinates, and their conditioning
depends on those coordinates: an equally valid controller realised in other coordinates can bring a
solver to ``AlmostSolved`` where the shipped one passes (docs/readings.md §36). The certificates
therefore take the controller in one realisation computed from its transfer function alone: the
modal form (python-control), then the square-root balanced realisation (equal, diagonal
controllability and observability Gramians, Hankel singular values in decreasing order), each
state's sign fixed by its output row. Two realisations of one controller give the same canonical
one to rounding (cond(T) eps); nothing is truncated, so the canonical realisation has the
controller's own order and poles.
"""

from __future__ import annotations

import control as ct
import numpy as np
import scipy.linalg as sla

__all__ = ["canonical_controller", "RealisationError"]


class RealisationError(ValueError):
    """A controller the canonical realisation cannot take (not finite)."""


def _balanced(a: np.ndarray, b: np.ndarray, c: np.ndarray, discrete: bool) -> tuple[np.ndarray, np.ndarray] | None:
    """(T, T^-1) of the square-root balancing of a stable, minimal (A, B, C); None when it does not exist
    (an unstable or uncontrollable/unobservable mode: its Gramians are not positive definite)."""
    solve = sla.solve_discrete_lyapunov if discrete else sla.solve_continuous_lyapunov
    try:
        if discrete:
            wc, wo = solve(a, b @ b.T), solve(a.T, c.T @ c)
        else:
            wc, wo = solve(a, -b @ b.T), solve(a.T, -c.T @ c)
        lc = np.linalg.cholesky((wc + wc.T) / 2)
        lo = np.linalg.cholesky((wo + wo.T) / 2)
    except (np.linalg.LinAlgError, ValueError):
        return None
    u, hankel, vt = np.linalg.svd(lo.T @ lc)
    if not np.all(np.isfinite(hankel)) or hankel.min() <= 1e-12 * hankel.max():
        return None
    root = np.sqrt(hankel)
    return lc @ vt.T / root, (u / root).T @ lo.T


def canonical_controller(controller: ct.StateSpace) -> ct.StateSpace:
    """The controller in a realisation that depends on its transfer function only.

    Parameters
    ----------
    controller : control.StateSpace
        A SISO or MIMO position controller (discrete or continuous), any state coordinates.

    Returns
    -------
    control.StateSpace
        The same transfer function (same order, same ``dt``): modal form, then balanced when the
        controller is stable and minimal (otherwise the modal form, sign-normalised), each state's sign
        chosen so that the largest entry of its column of C (of its row of B when that column is zero)
        is positive.

    Raises
    ------
    RealisationError
        When the controller's matrices are not finite.
    """
    sys = ct.ss(controller)
    if sys.nstates == 0:
        return sys
    mats = [np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D)]
    if not all(np.all(np.isfinite(m)) for m in mats):
        raise RealisationError("canonical_controller: the controller's matrices are not finite")
    try:
        modal, _ = ct.modal_form(sys)
        a, b, c, d = (np.asarray(m, dtype=float) for m in (modal.A, modal.B, modal.C, modal.D))
    except (np.linalg.LinAlgError, ValueError):
        a, b, c, d = mats                     # a defective A has no modal form: the balancing alone
    if not all(np.all(np.isfinite(m)) for m in (a, b, c)):
        a, b, c, d = mats
    transform = _balanced(a, b, c, sys.isdtime(strict=True))
    if transform is not None:
        t, ti = transform
        a, b, c = ti @ a @ t, ti @ b, c @ t
    # the sign of each state: its output column's largest entry (its input row's when the column is zero)
    cols = np.arange(c.shape[1])
    lead = np.where(np.abs(c).max(axis=0) > 0, c[np.argmax(np.abs(c), axis=0), cols],
                    b[cols, np.argmax(np.abs(b), axis=1)])
    sign = np.where(lead < 0, -1.0, 1.0)
    return ct.ss(sign[:, None] * a * sign[None, :], sign[:, None] * b, c * sign[None, :], d, sys.dt)
