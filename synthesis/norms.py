"""The H-infinity norm of a stable system, computed so that a missed peak cannot pass unseen.

SLICOT's ab13dd (python-control ``linfnorm``) can return a level below the true peak: on
Skogestad & Postlethwaite's Example 2.11 with a residualised H-infinity controller it reports the
high-frequency level 1.36866 while the closed loop peaks at 1.36953 near 30 rad/s. Every check in
hexalign that compares a closed-loop norm with a bound therefore uses :func:`hinf_norm_peak`:

1. a lower bound, the largest singular value at ab13dd's peak frequency, at DC, at infinite
   frequency and on a log grid spanning the system's poles;
2. the Boyd-Balakrishnan iteration: at ``gamma = lower (1 + RELATIVE_GAP)`` the Hamiltonian has an
   eigenvalue ``j w`` exactly when ``gamma`` is a singular value of ``G(j w)``; the midpoints
   between consecutive crossings raise the lower bound; with no crossing left, ``gamma`` is an
   upper bound, and the norm returned.

A discrete system is mapped onto its bilinear continuous equivalent (the same norm) first.
"""

from __future__ import annotations

import warnings
from typing import TYPE_CHECKING, Callable

import numpy as np
import scipy.linalg as sla

from .bilinear import Matrices, is_stable, to_continuous

if TYPE_CHECKING:
    import control as ct

__all__ = ["hinf_norm", "hinf_norm_peak", "matrices_hinf_norm_peak", "RELATIVE_GAP"]

# the returned norm is a verified upper bound, within this (relative) of a singular value the system reaches
RELATIVE_GAP = 5e-10
# an eigenvalue of the Hamiltonian counts as imaginary when |Re| is below this times (1 + |lambda|), or
# below _IMAGINARY_NORM times the Hamiltonian's norm (its eigenvalues carry errors of that size; a
# spurious crossing only costs an evaluation, a missed one would let gamma pass below the peak)
_IMAGINARY = 1e-7
_IMAGINARY_NORM = 1e-9


def _sigma_max(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, w: float) -> float:
    """Largest singular value of ``C (j w I - A)^-1 B + D``."""
    n = a.shape[0]
    g = c @ np.linalg.solve(1j * w * np.eye(n) - a, b) + d
    return float(np.linalg.svd(g, compute_uv=False)[0])


def _crossings(a: np.ndarray, b: np.ndarray, c: np.ndarray, d: np.ndarray, gamma: float) -> np.ndarray:
    """Frequencies w >= 0 (rad/s, sorted) at which ``gamma`` is a singular value of ``G(j w)``: the
    imaginary eigenvalues of the Hamiltonian of the bounded-real lemma (``gamma`` above sigma_max(D))."""
    r = gamma**2 * np.eye(d.shape[1]) - d.T @ d
    s = gamma**2 * np.eye(d.shape[0]) - d @ d.T
    ri = np.linalg.inv(r)
    a_r = a + b @ ri @ d.T @ c
    ham = np.block([[a_r, gamma * b @ ri @ b.T], [-gamma * c.T @ np.linalg.solve(s, c), -a_r.T]])
    eig = np.linalg.eigvals(ham)
    tolerance = np.maximum(_IMAGINARY * (1.0 + np.abs(eig)), _IMAGINARY_NORM * np.linalg.norm(ham, 1))
    imaginary = eig[np.abs(eig.real) < tolerance]
    return np.unique(np.round(np.abs(imaginary.imag), 12))


def _continuous(matrices: Matrices, dt: float) -> tuple[np.ndarray, ...]:
    """(A, B, C, D) of the system, or of its bilinear continuous equivalent when discrete (``dt`` > 0),
    with A balanced (a diagonal similarity: the frequency responses are then evaluated accurately)."""
    a, b, c, d = matrices
    if dt:
        a, b, c, d = to_continuous((a, b, c, d), dt)
    _, (scale, _) = sla.matrix_balance(a, permute=False, separate=True)
    return a * scale[None, :] / scale[:, None], b / scale[:, None], c * scale[None, :], d


def hinf_norm_peak(sys: ct.StateSpace) -> tuple[float, float]:
    """H-infinity norm and peak frequency of a stable system, continuous or discrete.

    Returns
    -------
    norm : float
        An upper bound the Hamiltonian test verifies, within :data:`RELATIVE_GAP` (relative) of a
        singular value the system reaches; inf for an unstable system. "Verifies" is to floating-point
        accuracy: the eigenvalues of the Hamiltonian and the frequency responses carry rounding errors
        that grow with the system's conditioning (an independent review found a stiff 14-state system
        with poles from 4e-4 to 1e5 rad/s 6e-8 below its exact peak before A was balanced).
    frequency : float
        rad/s where it is reached (inf: at infinite frequency, or Nyquist for a discrete system);
        nan for an unstable system.
    """
    import control as ct  # noqa: PLC0415  (python-control and slycot: only for ab13dd's starting point)
    import slycot  # noqa: PLC0415

    sys = ct.ss(sys)

    def ab13dd_frequency() -> float:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return float(ct.linfnorm(sys)[1])
        except (slycot.exceptions.SlycotError, ValueError, ArithmeticError):
            return float("nan")             # only a starting point: the grid and the iteration remain

    return matrices_hinf_norm_peak(tuple(np.asarray(m, dtype=float) for m in (sys.A, sys.B, sys.C, sys.D)),
                                   float(sys.dt or 0.0), ab13dd_frequency)


def matrices_hinf_norm_peak(matrices: Matrices, dt: float = 0.0,
                            start: Callable[[], float] | None = None) -> tuple[float, float]:
    """:func:`hinf_norm_peak` of the system ``(A, B, C, D)`` (continuous for ``dt`` = 0, else discrete
    at ``dt`` s), in numpy only; ``start()``, when given, proposes a frequency (rad/s, nan: none) the
    lower bound starts from besides its grid (:func:`hinf_norm_peak` passes ab13dd's). The
    Boyd-Balakrishnan iteration makes the result an upper bound within :data:`RELATIVE_GAP` of a
    reached singular value whatever the start: a start only saves iterations."""
    a0, _, _, d0 = matrices
    if d0.size == 0:
        return 0.0, 0.0
    if a0.shape[0] == 0:
        return float(np.linalg.svd(np.atleast_2d(d0), compute_uv=False)[0]), 0.0
    if not is_stable(np.linalg.eigvals(a0), dt):
        return float("inf"), float("nan")
    ab13dd_frequency = start() if start is not None else float("nan")
    a, b, c, d = _continuous(matrices, dt)
    # the peak frequency of the continuous equivalent: w_c = (2 / T) tan(w_d T / 2)
    to_continuous = (lambda w: 2.0 / dt * np.tan(min(w * dt, np.pi * (1 - 1e-12)) / 2.0)) if dt else (lambda w: w)
    poles = np.abs(np.linalg.eigvals(a))
    poles = poles[poles > 0]
    span = (np.log10(poles.min()) - 2, np.log10(poles.max()) + 2) if poles.size else (-3.0, 3.0)
    candidates = [w for w in [0.0, to_continuous(float(ab13dd_frequency))] + list(np.logspace(*span, 200))
                  if np.isfinite(w)]
    values = [_sigma_max(a, b, c, d, w) for w in candidates]
    at_infinity = float(np.linalg.svd(d, compute_uv=False)[0])
    lower = max(max(values), at_infinity)
    peak_at = candidates[int(np.argmax(values))] if max(values) >= at_infinity else float("inf")
    if lower <= 0.0:
        return 0.0, 0.0                              # the zero system
    for _ in range(50):
        gamma = lower * (1 + RELATIVE_GAP)
        crossings = _crossings(a, b, c, d, gamma)
        if crossings.size == 0:
            break
        edges = np.concatenate([crossings, [2 * crossings[-1] + 1.0]]) if crossings.size == 1 else crossings
        mids = np.sqrt(edges[:-1] * edges[1:]) if edges[0] > 0 else 0.5 * (edges[:-1] + edges[1:])
        mids = np.concatenate([mids, crossings])
        sigma = np.array([_sigma_max(a, b, c, d, w) for w in mids])
        if sigma.max() <= gamma:
            break                                   # the crossings touch the peak: gamma bounds it
        lower, peak_at = float(sigma.max()), float(mids[int(np.argmax(sigma))])
    else:
        gamma = lower * (1 + RELATIVE_GAP)          # not converged: at least the level the system reaches
    if dt and np.isfinite(peak_at):
        peak_at = 2.0 / dt * np.arctan(peak_at * dt / 2.0)
    elif dt:
        peak_at = np.pi / dt
    return gamma, float(peak_at)


def hinf_norm(sys: ct.StateSpace) -> float:
    """H-infinity norm of a stable system, continuous or discrete (:func:`hinf_norm_peak`); inf for an
    unstable one."""
    return hinf_norm_peak(sys)[0]
