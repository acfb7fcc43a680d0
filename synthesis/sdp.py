"""The one place hexalign calls an SDP solver: Clarabel through cvxpy, status returned, never trusted.

Every caller checks the status (anything but ``optimal`` is a failure, ``optimal_inaccurate``
included) and re-verifies the solution with numpy before using it.
"""

from __future__ import annotations

import warnings
from typing import Any

import cvxpy as cp

__all__ = ["solve_clarabel"]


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
