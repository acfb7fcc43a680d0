"""The one place hexalign calls an SDP solver: Clarabel, status returned, never trusted.

Two routes: any cvxpy problem (:func:`solve_clarabel`), and the discrete Lyapunov LMI of the
certificates written straight in Clarabel's conic form (:func:`lyapunov_lmi`), which skips cvxpy's
canonicalisation (two thirds of the time of a small LMI through cvxpy). Every caller checks the
status (anything but ``optimal`` is a failure, ``optimal_inaccurate`` included) and re-verifies
the solution with numpy before using it.
"""

from __future__ import annotations

import warnings
from typing import Any

import clarabel
import cvxpy as cp
import numpy as np
import scipy.sparse as sp

__all__ = ["solve_clarabel", "lyapunov_lmi"]


def solve_clarabel(problem: cp.Problem, settings: dict[str, Any] | None = None) -> str:
    """Solve ``problem`` with Clarabel (``settings`` passed to it); return the cvxpy status.

    ``"solver_error"`` when Clarabel gives up. cvxpy's warnings about inaccurate solutions are
    silenced here because the status carries the same news and the caller acts on it.
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        try:
            problem.solve(solver=cp.CLARABEL, **(settings or {}))
        except cp.error.SolverError:
            return "solver_error"
    return problem.status


def _upper(n: int) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices (i <= j) of an n x n upper triangle, column by column (Clarabel's
    order for its PSD triangle cone)."""
    cols = np.concatenate([np.full(j + 1, j) for j in range(n)])
    rows = np.concatenate([np.arange(j + 1) for j in range(n)])
    return rows, cols


def _congruence_svec(a: np.ndarray, rho: float, rows: np.ndarray, cols: np.ndarray,
                     scale: np.ndarray) -> np.ndarray:
    """The matrix (m, m) of ``P -> svec(A^T P A - rho^2 P)`` on the upper-triangle entries of P.

    ``(A^T E_ij A)_kl = A_ik A_jl``; an off-diagonal unknown p_ij stands for E_ij + E_ji. svec
    scales the off-diagonal entries of the result by sqrt(2) (``scale``).
    """
    ak_i, al_j = a[rows][:, rows], a[cols][:, cols]          # [c, r]: A[i_c, k_r], A[j_c, l_r]
    ak_j, al_i = a[cols][:, rows], a[rows][:, cols]
    out = (ak_i * al_j + np.where(rows != cols, 1.0, 0.0)[:, None] * ak_j * al_i).T
    out[np.arange(rows.size), np.arange(rows.size)] -= rho**2
    return out * scale[:, None]


def lyapunov_lmi(mats: list[np.ndarray], rho: float) -> tuple[str, np.ndarray | None]:
    """Common P with ``I <= P <= kappa I`` and ``A^T P A - rho^2 P <= -I`` for every A, kappa minimised.

    Written directly as Clarabel's conic problem: unknowns the upper triangle of P and kappa;
    one PSD triangle cone per inequality.

    Parameters
    ----------
    mats : list of ndarray (n, n)
        The vertex matrices.
    rho : float
        Decay rate per sample.

    Returns
    -------
    status : str
        ``"optimal"`` only when Clarabel reports ``Solved``; its own status name otherwise
        (``AlmostSolved`` included: an inaccurate solution is a failure).
    P : ndarray (n, n) or None
        The solver's P (for the caller's numpy re-check); None unless solved.
    """
    n = mats[0].shape[0]
    rows, cols = _upper(n)
    m = rows.size
    scale = np.where(rows == cols, 1.0, np.sqrt(2.0))
    eye = np.where(rows == cols, 1.0, 0.0)                    # svec(I)
    svec_p = sp.diags(scale)                                  # svec(P) of the unknowns
    blocks_a = [sp.hstack([-svec_p, sp.csc_matrix((m, 1))]),                    # s = P - I
                sp.hstack([svec_p, sp.csc_matrix(-eye[:, None])])]              # s = kappa I - P
    blocks_b = [-eye, np.zeros(m)]
    for a in mats:
        lin = _congruence_svec(np.asarray(a, dtype=float), rho, rows, cols, scale)
        blocks_a.append(sp.hstack([sp.csc_matrix(lin), sp.csc_matrix((m, 1))]))  # s = -(A^T P A - rho^2 P) - I
        blocks_b.append(-eye)
    q = np.zeros(m + 1)
    q[-1] = 1.0
    settings = clarabel.DefaultSettings()
    settings.verbose = False
    solver = clarabel.DefaultSolver(sp.csc_matrix((m + 1, m + 1)), q, sp.vstack(blocks_a).tocsc(),
                                    np.concatenate(blocks_b), [clarabel.PSDTriangleConeT(n)] * len(blocks_b),
                                    settings)
    solution = solver.solve()
    if str(solution.status) != "Solved":
        return str(solution.status), None
    p = np.zeros((n, n))
    p[rows, cols] = solution.x[:m]
    p[cols, rows] = solution.x[:m]
    return cp.OPTIMAL, p
