"""Generalized plants for H-infinity synthesis and the standard assumptions on them.

``mixed_sensitivity_plant(G, W1, W2, W3)`` builds the plant of Fig. 5 (as MATLAB's
``augw``): inputs ``[w; u]``, outputs ``[z1; z2; z3; y]`` with
``z1 = W1 (w - G u)``, ``z2 = W2 u``, ``z3 = W3 G u``, ``y = w - G u``.
:func:`check_assumptions` tells which of the Riccati (Glover-Doyle) assumptions
a plant violates, by name.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import control as ct
import numpy as np

from .weights import check_weight

__all__ = ["Partition", "partition", "mixed_sensitivity_plant", "check_assumptions", "Assumptions"]


@dataclass(frozen=True)
class Partition:
    """State-space data of a generalized plant split by channel (w, u -> z, y)."""

    A: np.ndarray
    B1: np.ndarray
    B2: np.ndarray
    C1: np.ndarray
    C2: np.ndarray
    D11: np.ndarray
    D12: np.ndarray
    D21: np.ndarray
    D22: np.ndarray

    @property
    def n(self) -> int:
        return self.A.shape[0]


def partition(P: ct.StateSpace, nmeas: int, ncon: int) -> Partition:
    """Split ``P`` into the blocks of ``[w; u] -> [z; y]`` (the last ``nmeas`` outputs
    are measurements, the last ``ncon`` inputs are controls)."""
    A, B, C, D = (np.asarray(m, dtype=float) for m in (P.A, P.B, P.C, P.D))
    nw, nz = B.shape[1] - ncon, C.shape[0] - nmeas
    if nw < 1 or nz < 1 or ncon < 1 or nmeas < 1:
        raise ValueError(f"plant with {B.shape[1]} inputs and {C.shape[0]} outputs cannot have "
                         f"ncon={ncon} controls and nmeas={nmeas} measurements")
    return Partition(A, B[:, :nw], B[:, nw:], C[:nz], C[nz:], D[:nz, :nw], D[:nz, nw:],
                     D[nz:, :nw], D[nz:, nw:])


def mixed_sensitivity_plant(G: ct.LTI, W1: ct.LTI, W2: ct.LTI | None = None,
                            W3: ct.LTI | None = None) -> ct.StateSpace:
    """The generalized plant of mixed sensitivity for a SISO or MIMO ``G``.

    Weights are SISO transfer functions applied to every channel (or square
    MIMO weights of matching size); each is checked (:func:`check_weight`).

    Returns
    -------
    control.StateSpace
        Inputs ``[w (p); u (m)]``, outputs ``[z1 (p); z2 (m); z3 (p); y (p)]``
        (z2, z3 absent without W2, W3); ``nmeas = p`` and ``ncon = m``.
    """
    G = ct.ss(G)
    p, m = G.noutputs, G.ninputs

    def expand(w, size, name):
        if w is None:
            return None
        if w.ninputs == 1 and w.noutputs == 1:
            check_weight(ct.tf(w), name)
            return ct.append(*([ct.ss(w)] * size)) if size > 1 else ct.ss(w)
        if (w.ninputs, w.noutputs) != (size, size):
            raise ValueError(f"{name} must be SISO or {size}x{size}, got {w.noutputs}x{w.ninputs}")
        return ct.ss(w)

    w1, w2, w3 = expand(W1, p, "W1"), expand(W2, m, "W2"), expand(W3, p, "W3")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # python-control's augw uses connect()
        return ct.augw(G, w1, w2, w3)


@dataclass(frozen=True)
class Assumptions:
    """Which standard assumptions hold; ``violations`` names each one that fails."""

    violations: tuple[str, ...]

    @property
    def regular(self) -> bool:
        return not self.violations


def _pbh_uncontrollable(A: np.ndarray, B: np.ndarray, eig: complex, tol: float) -> bool:
    n = A.shape[0]
    s = np.linalg.svd(np.hstack([A - eig * np.eye(n), B]), compute_uv=False)
    return s[-1] <= tol * max(1.0, s[0]) if s.size >= n else True


def _axis_zeros(A: np.ndarray, B: np.ndarray, C: np.ndarray, D: np.ndarray, tol: float) -> list[complex]:
    """Invariant zeros on the imaginary axis of a system whose D has full column rank."""
    d_pinv = np.linalg.pinv(D)
    a_r = A - B @ d_pinv @ C
    c_r = (np.eye(D.shape[0]) - D @ d_pinv) @ C
    found = []
    for lam in np.linalg.eigvals(a_r):
        if abs(lam.real) <= 1e-8 * max(1.0, abs(lam)) and \
                _pbh_uncontrollable(a_r.conj().T, c_r.conj().T, np.conj(lam), tol):
            found.append(complex(lam))
    return found


def check_assumptions(p: Partition, tol: float = 1e-9) -> Assumptions:
    """Check the assumptions of the Riccati (Glover-Doyle) solution.

    (A, B2) stabilizable, (C2, A) detectable, D12 full column rank, D21 full
    row rank, no zeros of (A, B2, C1, D12) or of (A, B1, C2, D21) on the
    imaginary axis. The LMI route needs only the first two.
    """
    out = []
    eigs = np.linalg.eigvals(p.A)
    if any(lam.real >= -tol * max(1.0, abs(lam)) and _pbh_uncontrollable(p.A, p.B2, lam, tol)
           for lam in eigs):
        out.append("(A, B2) is not stabilizable")
    if any(lam.real >= -tol * max(1.0, abs(lam)) and _pbh_uncontrollable(p.A.T, p.C2.T, lam, tol)
           for lam in eigs):
        out.append("(C2, A) is not detectable")
    d12_ok = np.linalg.matrix_rank(p.D12, tol=tol * max(1.0, np.abs(p.D12).max(initial=0))) == p.D12.shape[1]
    d21_ok = np.linalg.matrix_rank(p.D21, tol=tol * max(1.0, np.abs(p.D21).max(initial=0))) == p.D21.shape[0]
    if not d12_ok:
        out.append("D12 does not have full column rank (the control is not penalised at high "
                   "frequency: give W2 a non-zero high-frequency gain)")
    if not d21_ok:
        out.append("D21 does not have full row rank (the measurement has no direct noise/reference term)")
    if d12_ok and _axis_zeros(p.A, p.B2, p.C1, p.D12, tol):
        out.append("[A - jwI, B2; C1, D12] loses column rank on the imaginary axis "
                   "(a zero of the control channel on the jw axis)")
    if d21_ok and _axis_zeros(p.A.T, p.C2.T, p.B1.T, p.D21.T, tol):
        out.append("[A - jwI, B1; C2, D21] loses row rank on the imaginary axis "
                   "(a zero of the measurement channel on the jw axis, e.g. a weight pole at s = 0)")
    return Assumptions(tuple(out))
