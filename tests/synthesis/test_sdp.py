"""The Lyapunov LMI written straight in Clarabel's conic form against the same LMI through cvxpy."""

from __future__ import annotations

import cvxpy as cp
import numpy as np
import pytest

from hexalign.synthesis.sdp import lyapunov_lmi, solve_clarabel


def _through_cvxpy(mats, rho):
    n = mats[0].shape[0]
    p, kappa = cp.Variable((n, n), symmetric=True), cp.Variable()
    cons = [p >> np.eye(n), p << kappa * np.eye(n)]
    cons += [(a.T @ p @ a - rho**2 * p + (a.T @ p @ a - rho**2 * p).T) / 2 << -np.eye(n) for a in mats]
    prob = cp.Problem(cp.Minimize(kappa), cons)
    return solve_clarabel(prob), kappa.value


@pytest.mark.parametrize("n", [2, 5, 11])
def test_direct_lmi_reaches_the_cvxpy_optimum(n):
    rng = np.random.default_rng(n)
    a = rng.standard_normal((n, n))
    a *= 0.8 / np.abs(np.linalg.eigvals(a)).max()
    mats = [a, a + 0.02 * rng.standard_normal((n, n)), a - 0.02 * rng.standard_normal((n, n))]
    status, p = lyapunov_lmi(mats, 0.95)
    ref_status, kappa = _through_cvxpy(mats, 0.95)
    assert status == ref_status == cp.OPTIMAL
    eig = np.linalg.eigvalsh(p)
    # the constraints hold (to the solver's tolerance) and the bound kappa = max eig P is cvxpy's
    assert eig.min() > 1 - 1e-6
    assert max(np.linalg.eigvalsh(m.T @ p @ m - 0.95**2 * p).max() for m in mats) < -1 + 1e-6
    assert eig.max() == pytest.approx(kappa, rel=1e-6)


def test_infeasible_rate_is_not_optimal():
    a = np.diag([0.9, 0.5])
    status, _ = lyapunov_lmi([a], 0.8)        # no P proves a rate below the spectral radius
    assert status != cp.OPTIMAL
