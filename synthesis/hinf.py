"""H-infinity synthesis: LMIs (cvxpy + Clarabel) with a Riccati (SLICOT) cross-check.

Two routes give an :class:`HinfResult` for a generalized plant ``P``:

``lmi``
    1. *Scaling.* Frequency scaling ``s = w0 s'`` (w0 the geometric mean of the
       plant's pole magnitudes), a state transform that balances the Gramians of
       the (shifted, if needed) scaled plant, unit-norm scaling of the control
       and measurement channels, and the performance outputs scaled by one over a
       gamma estimate (every later LMI then has gamma near 1). The H-infinity norm
       is invariant under the first three and scales with the last.
    2. *gamma_opt.* The projected LMIs of Gahinet & Apkarian (1994) in (R, S), in
       several coordinate systems (scaled, re-balanced on the LMIs' own solution
       up to three times, raw): a ladder from the estimate, a descent below it and
       a bisection find the least gamma whose fixed-gamma LMIs solve to ``optimal``
       and pass a numpy re-check. On a regular problem the least closed-loop norm
       verified for SLICOT's central controller also bounds gamma_opt, which is the
       lesser of the two (docs/readings.md §28).
    3. *Controller.* Scherer's change-of-variables LMI at the relaxed level
       ``gamma_d = gamma_opt (1 + relaxation)``, centred by minimising a bound on
       the H2 norm of the weighted outputs (this picks, among the gamma_d-suboptimal
       controllers, one with good low-frequency behaviour, and keeps I - XY
       invertible with ``[[X, I], [I, Y]] >= tau I``); explicit reconstruction. In
       each coordinate system in turn, then SLICOT's central controller: the first
       candidate that passes step 5 is delivered.
    4. Poles far above the plant's band (``|p| > far_factor * w_max``) are
       residualised (their DC contribution kept) when the bound still holds, as are
       those of the Riccati route.
    5. The delivered controller is checked independently: closed-loop poles and the
       H-infinity norm of ``lft(P, K)`` by :func:`synthesis.norms.hinf_norm` (SLICOT
       ab13dd confirmed by a Hamiltonian test).

``riccati``
    SLICOT sb10ad's gamma as the start, the least closed-loop norm verified for SLICOT
    sb10fd's central controller by bisection as gamma_opt, sb10fd's controller at
    gamma_d. Problems that violate the Glover-Doyle assumptions are refused with the
    violated assumption named, before SLICOT runs.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Literal

import control as ct
import numpy as np
import scipy.linalg as sla
import slycot

from ..models.errors import HexalignError
from .bilinear import is_stable, to_continuous, to_discrete
from .norms import hinf_norm
from .plant import Partition, check_assumptions, mixed_sensitivity_plant, partition

__all__ = ["HinfError", "HinfResult", "hinf_synthesis", "mixed_sensitivity", "closed_loop",
           "hinf_norm", "remove_far_poles", "tidy_realization", "optimal_gamma", "bilinear_to_continuous",
           "bilinear_to_discrete"]

# what numpy, scipy and SLICOT raise on a numerically hopeless candidate (caught per candidate, recorded)
_NUMERIC_ERRORS = (np.linalg.LinAlgError, ValueError, ArithmeticError, slycot.exceptions.SlycotError)

# Clarabel settings: tight first, the defaults as a second try
_TIGHT = dict(tol_gap_abs=1e-10, tol_gap_rel=1e-10, tol_feas=1e-10, tol_ktratio=1e-8, max_iter=500)


class HinfError(HexalignError):
    """A synthesis problem that cannot be solved as asked; the message says why."""


@dataclass(frozen=True)
class HinfResult:
    """Outcome of an H-infinity synthesis.

    Attributes
    ----------
    controller : control.StateSpace
        Continuous-time controller ``u = K y`` (far poles removed).
    gamma_opt : float
        The optimal (infimal) gamma the method reached.
    relaxation : float
        The delivered controller was designed for ``gamma_opt * (1 + relaxation)``.
    closed_loop_norm : float
        H-infinity norm of ``lft(P, controller)``, computed independently of the synthesis.
    closed_loop_poles : ndarray
        Poles of the closed loop with the delivered controller.
    method : str
    status : str
        Solver status of the gamma minimisation (``optimal`` for the LMI route).
    solve_time : float
        Wall time of the whole synthesis, s.
    scaling : dict
        Scalings used (frequency w0 in rad/s, state transform, channel scales).
    singular : bool
        The problem violates a regularity assumption (D12/D21 rank, jw-axis zeros):
        gamma_opt is an infimum that no controller attains.
    notes : tuple of str
        What was done on the way (removed poles, fallbacks, violated assumptions).
    """

    controller: ct.StateSpace
    gamma_opt: float
    relaxation: float
    closed_loop_norm: float
    closed_loop_poles: np.ndarray
    method: str
    status: str
    solve_time: float
    scaling: dict[str, Any] = field(default_factory=dict)
    singular: bool = False
    notes: tuple[str, ...] = ()

    @property
    def stable(self) -> bool:
        """The closed loop is stable (continuous: left half-plane; discrete: inside the unit circle)."""
        return is_stable(self.closed_loop_poles, self.controller.dt or 0.0)


# --------------------------------------------------------------------------- helpers


def closed_loop(P: ct.StateSpace, K: ct.StateSpace) -> ct.StateSpace:
    """Lower LFT ``F_l(P, K)`` (python-control's ``StateSpace.lft``)."""
    return ct.ss(P).lft(ct.ss(K))


def bilinear_to_continuous(P: ct.StateSpace) -> ct.StateSpace:
    """The continuous system whose bilinear (Tustin) transform at ``P.dt`` is the discrete ``P``
    (:func:`synthesis.bilinear.to_continuous`): stability, the H-infinity norm and the lower LFT with a
    controller mapped alike are the same on both sides.

    Raises
    ------
    HinfError
        When ``P`` has a pole at z = -1 (it maps to s = infinity).
    """
    a, b, c, d = (np.asarray(m, dtype=float) for m in (P.A, P.B, P.C, P.D))
    if a.shape[0] and np.linalg.cond(a + np.eye(a.shape[0])) > 1e12:
        raise HinfError("the discrete plant has a pole at z = -1 (the Nyquist frequency), which has no "
                        "bilinear continuous equivalent")
    return ct.ss(*to_continuous((a, b, c, d), P.dt))


def bilinear_to_discrete(K: ct.StateSpace, dt: float) -> ct.StateSpace:
    """The bilinear (Tustin) transform of the continuous ``K`` at ``dt`` s, the exact inverse of
    :func:`bilinear_to_continuous` (same transfer function as python-control's ``c2d(K, dt, "bilinear")``)."""
    return ct.ss(*to_discrete(tuple(np.asarray(m, dtype=float) for m in (K.A, K.B, K.C, K.D)), dt), dt)


def _nullspace(m: np.ndarray) -> np.ndarray:
    _, s, vt = np.linalg.svd(m)
    rank = int(np.sum(s > 1e-12 * max(1.0, s.max(initial=0.0))))
    return vt[rank:].T


def remove_far_poles(K: ct.StateSpace, limit: float) -> tuple[ct.StateSpace, np.ndarray]:
    """Residualise the controller poles with ``|p| > limit`` (rad/s).

    The controller is split into a slow and a fast modal part (ordered real Schur
    form and a Sylvester equation); the fast part is replaced by its DC gain.

    Returns
    -------
    controller, removed : control.StateSpace, ndarray
    """
    a, b, c, d = (np.asarray(m, dtype=float) for m in (K.A, K.B, K.C, K.D))
    if a.shape[0] == 0:
        return K, np.array([])
    eig = np.linalg.eigvals(a)
    fast = np.abs(eig) > limit
    if not np.any(fast):
        return K, np.array([])
    t, z, k = sla.schur(a, output="real", sort=lambda re, im: abs(complex(re, im)) <= limit)
    a11, a12, a22 = t[:k, :k], t[:k, k:], t[k:, k:]
    # decouple: T = [[I, X], [0, I]] with a11 X - X a22 + a12 = 0
    x = sla.solve_sylvester(a11, -a22, -a12)
    bz, cz = z.T @ b, c @ z
    b1 = bz[:k] - x @ bz[k:]
    b2 = bz[k:]
    c1 = cz[:, :k]
    c2 = cz[:, :k] @ x + cz[:, k:]
    d_new = d - c2 @ np.linalg.solve(a22, b2)
    return ct.ss(a11, b1, c1, d_new), eig[fast]


def tidy_realization(K: ct.StateSpace) -> ct.StateSpace:
    """A well-scaled realization of the same controller.

    LMI reconstructions can come out with B ~ 1e9 and C ~ 1e-5; a balanced
    realization (stable K) or a diagonal scaling that equalises each state's
    input and output gains (otherwise) keeps later interconnections accurate.
    """
    K = ct.ss(K)
    if K.nstates == 0:
        return K
    a, b, c, d = (np.asarray(m, dtype=float) for m in (K.A, K.B, K.C, K.D))
    if not K.isdtime(strict=True) and np.max(np.linalg.eigvals(a).real) < 0:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                return ct.balred(K, K.nstates, method="truncate")
        except (ValueError, np.linalg.LinAlgError, ArithmeticError):
            pass
    t = np.sqrt(np.maximum(np.linalg.norm(c, axis=0), 1e-300) / np.maximum(np.linalg.norm(b, axis=1), 1e-300))
    a, b, c = a * t[None, :] / t[:, None], b / t[:, None], c * t[None, :]
    _, (sc, _) = sla.matrix_balance(a, permute=False, separate=True)
    return ct.ss(a * sc[None, :] / sc[:, None], b / sc[:, None], c * sc[None, :], d, K.dt)


def _band_limit(P: ct.StateSpace) -> float:
    """Largest natural frequency among the plant's poles and zeros-of-weights, rad/s."""
    eig = np.abs(np.linalg.eigvals(np.asarray(P.A)))
    return float(max(eig.max(initial=0.0), 1.0))


# --------------------------------------------------------------------------- scaling


@dataclass(frozen=True)
class _Scaled:
    p: Partition
    w0: float
    su: np.ndarray
    sy: np.ndarray

    def unscale(self, ak, bk, ck, dk) -> ct.StateSpace:
        # controller for the scaled plant: u_s = K_s y_s with u = su u_s, y_s = sy y, s = w0 s'
        su, sy = np.diag(self.su), np.diag(self.sy)
        return ct.ss(ak * self.w0, bk @ sy * self.w0, su @ ck, su @ dk @ sy)


def _scale(p: Partition) -> tuple[_Scaled, dict[str, Any]]:
    eig = np.linalg.eigvals(p.A)
    mags = np.abs(eig)[np.abs(eig) > 1e-12]
    w0 = float(np.exp(np.mean(np.log(mags)))) if mags.size else 1.0
    a = p.A / w0
    b1, b2 = p.B1 / w0, p.B2 / w0
    # channel scaling: unit-norm control columns and measurement rows
    su = 1.0 / np.maximum(np.linalg.norm(np.vstack([b2, p.D12]), axis=0), 1e-300)
    sy = 1.0 / np.maximum(np.linalg.norm(np.hstack([p.C2, p.D21]), axis=1), 1e-300)
    b2, d12, d22 = b2 * su, p.D12 * su, (p.D22 * su) * sy[:, None]
    c2, d21 = p.C2 * sy[:, None], p.D21 * sy[:, None]
    # state transform that balances the Gramians of the (shifted) scaled plant
    max_re = float(np.max(np.linalg.eigvals(a).real))
    a_s = a - (max_re + 1.0) * np.eye(p.n) if max_re > -1e-6 else a  # Gramians need a stable A
    bb = np.hstack([b1, b2])
    cc = np.vstack([p.C1, c2])
    how = "gramian-balanced"
    try:
        wc = sla.solve_continuous_lyapunov(a_s, -bb @ bb.T)
        wo = sla.solve_continuous_lyapunov(a_s.T, -cc.T @ cc)
        lc = np.linalg.cholesky((wc + wc.T) / 2)
        u, sv, _ = np.linalg.svd(lc.T @ wo @ lc)
        t = lc @ u @ np.diag(np.maximum(sv, 1e-12 * sv.max()) ** -0.25)
        if not np.all(np.isfinite(t)) or np.linalg.cond(t) > 1e12:
            raise np.linalg.LinAlgError("ill-conditioned balancing transform")
    except (np.linalg.LinAlgError, ValueError):
        how = "diagonally balanced"
        _, (sc, _perm) = sla.matrix_balance(a, permute=False, separate=True)
        t = np.diag(sc)
    ti = np.linalg.inv(t)
    scaled = Partition(ti @ a @ t, ti @ b1, ti @ b2, p.C1 @ t, c2 @ t, p.D11, d12, d21, d22)
    info = {"frequency_rad_s": w0, "state": how, "state_condition": float(np.linalg.cond(t)),
            "control_scale": su.tolist(), "measurement_scale": sy.tolist()}
    return _Scaled(scaled, w0, su, sy), info


# --------------------------------------------------------------------------- LMIs


def _solve(problem: cp.Problem) -> str:
    """Tight settings first, then Clarabel's defaults; the last status."""
    import cvxpy as cp  # noqa: PLC0415 (cvxpy loads only when an LMI is solved: a cached controller needs none)
    from .sdp import solve_clarabel  # noqa: PLC0415 (it imports cvxpy)
    status = "not run"
    for settings in (_TIGHT, {}):
        status = solve_clarabel(problem, settings)
        if status == cp.OPTIMAL:
            break
    return status


def _projected_lmis(p: Partition, r, s, g):
    """The two projected matrices of Gahinet-Apkarian (affine in r, s, g; numpy or cvxpy)."""
    import cvxpy as cp  # noqa: PLC0415 (cvxpy loads only when an LMI is solved: a cached controller needs none)
    nw, nz = p.B1.shape[1], p.C1.shape[0]
    stack = cp.bmat if isinstance(r, cp.Expression) else np.block
    lr = stack([[p.A @ r + r @ p.A.T, r @ p.C1.T, p.B1],
                [p.C1 @ r, -g * np.eye(nz), p.D11],
                [p.B1.T, p.D11.T, -g * np.eye(nw)]])
    ls = stack([[p.A.T @ s + s @ p.A, s @ p.B1, p.C1.T],
                [p.B1.T @ s, -g * np.eye(nw), p.D11.T],
                [p.C1, p.D11, -g * np.eye(nz)]])
    e_r = sla.block_diag(_nullspace(np.hstack([p.B2.T, p.D12.T])), np.eye(nw))
    e_s = sla.block_diag(_nullspace(np.hstack([p.C2, p.D21])), np.eye(nz))
    out = []
    for e, m in ((e_r, lr), (e_s, ls)):
        if e.shape[1]:
            q = e.T @ m @ e
            out.append((q + q.T) / 2)
    return out


def _ga_problem(p: Partition, gamma: float | None):
    """Projected LMIs in (R, S); minimise gamma (``gamma=None``) or test a fixed gamma."""
    import cvxpy as cp  # noqa: PLC0415 (cvxpy loads only when an LMI is solved: a cached controller needs none)
    n = p.n
    r = cp.Variable((n, n), symmetric=True)
    s = cp.Variable((n, n), symmetric=True)
    g = cp.Variable() if gamma is None else gamma
    cons = [cp.bmat([[r, np.eye(n)], [np.eye(n), s]]) >> 0]
    cons += [m << 0 for m in _projected_lmis(p, r, s, g)]
    prob = cp.Problem(cp.Minimize(g if gamma is None else cp.Constant(0)), cons)
    return prob, r, s, g


def _ga_estimate(p: Partition) -> tuple[float | None, np.ndarray | None, np.ndarray | None]:
    """gamma minimising the projected LMIs, whatever the solver's confidence (an estimate only)."""
    from .sdp import solve_clarabel  # noqa: PLC0415 (it imports cvxpy)
    prob, r, s, g = _ga_problem(p, None)
    for settings in (_TIGHT, {}):
        solve_clarabel(prob, settings)
        if g.value is not None and np.isfinite(g.value):
            return float(g.value), r.value, s.value
    return None, None, None


def _ga_recheck(p: Partition, r: np.ndarray, s: np.ndarray, g: float, tol: float = 0.0) -> bool:
    """Feasibility of (R, S, gamma) re-verified with numpy eigenvalues (relative tolerance)."""
    n = p.n
    coupling = np.block([[r, np.eye(n)], [np.eye(n), s]])
    worst = np.linalg.eigvalsh((coupling + coupling.T) / 2).min() / max(1.0, np.abs(coupling).max())
    for m in _projected_lmis(p, r, s, g):
        worst = min(worst, -np.linalg.eigvalsh(m).max() / max(1.0, np.abs(m).max()))
    return bool(worst >= -tol)


class _FixedGamma:
    """The fixed-gamma feasibility problem of one coordinate system, canonicalised once: gamma is a cvxpy
    Parameter (the LMIs are affine in it), so each new gamma costs only Clarabel's solve."""

    def __init__(self, p: Partition):
        import cvxpy as cp  # noqa: PLC0415 (cvxpy loads only when an LMI is solved: a cached controller needs none)

        self.p = p
        self.gamma = cp.Parameter(nonneg=True)
        self.problem, self.r, self.s, _ = _ga_problem(p, self.gamma)

    def feasible(self, gamma: float) -> bool:
        """gamma is achievable: the LMIs solve to ``optimal`` and pass the numpy re-check."""
        import cvxpy as cp  # noqa: PLC0415 (cvxpy loads only when an LMI is solved: a cached controller needs none)
        from .sdp import solve_clarabel  # noqa: PLC0415 (it imports cvxpy)

        self.gamma.value = gamma
        return (solve_clarabel(self.problem, {}) == cp.OPTIMAL
                and _ga_recheck(self.p, self.r.value, self.s.value, gamma))


def _rebalancings(p: Partition, r: np.ndarray | None, s: np.ndarray | None,
                  rounds: int = 3) -> dict[str, tuple[Partition, float | None]]:
    """Up to ``rounds`` successive re-balancings of ``p`` on the gamma minimisation's solution (R, S),
    each on the previous one's: ``{"rebalanced": (plant, its estimate), "rebalanced 2x": ...}``.

    A solution from ill-conditioned coordinates is itself poor, and so are the coordinates it
    balances; balancing again on the solution in those coordinates improves them (on the
    ``six_decades`` problem the third round verifies gamma within 1e-6 where the first fails at 1e-4).
    """
    out: dict[str, tuple[Partition, float | None]] = {}
    for k in range(rounds):
        if r is None:
            break
        nxt = _rebalanced(p, r, s)
        if nxt is None:
            break
        g, r, s = _ga_estimate(nxt)
        out["rebalanced" if k == 0 else f"rebalanced {k + 1}x"] = (nxt, g)
        p = nxt
    return out


def _floored(m: np.ndarray, floor: float) -> np.ndarray:
    """The symmetric ``m`` with its eigenvalues raised to at least ``floor``."""
    w, v = np.linalg.eigh(m)
    return (v * np.maximum(w, floor)) @ v.T


def _rebalanced(p: Partition, r: np.ndarray, s: np.ndarray) -> Partition | None:
    """The plant in coordinates where the LMI solution is balanced: T^-1 R T^-T = T^T S T.

    An inaccurate solution (the gamma minimisation stops on the boundary) can leave R with an eigenvalue a
    rounding error below zero, which flips with the BLAS kernel; R is then repaired with what its coupling
    ``[[R, I], [I, S]] >= 0`` implies, ``R >= S^-1 >= I / lambda_max(S)`` (docs/readings.md §28)."""
    r = (r + r.T) / 2
    try:
        np.linalg.cholesky(r)
    except np.linalg.LinAlgError:
        r = _floored(r, 1.0 / max(np.linalg.eigvalsh((s + s.T) / 2).max(), 1e-300))
    try:
        lr = np.linalg.cholesky(r)
        u, sv, _ = np.linalg.svd(lr.T @ s @ lr)
        t = lr @ u @ np.diag(sv ** -0.25)
        ti = np.linalg.inv(t)
    except np.linalg.LinAlgError:
        return None
    return Partition(ti @ p.A @ t, ti @ p.B1, ti @ p.B2, p.C1 @ t, p.C2 @ t, p.D11, p.D12, p.D21, p.D22)


# relative steps above the estimate at which feasibility is verified, in order
_LADDER = (-1e-5, 0.0, 1e-6, 5e-6, 2e-5, 5e-5, 1e-4, 3e-4, 1e-3, 1e-2, 1e-1)
# relative steps below the estimate, tried when even the ladder's lowest step is feasible (the
# estimate's solver stopped above the optimum, as it does on the boundary of the feasible set)
_DESCENT = (-3e-5, -1e-4, -3e-4, -1e-3, -1e-2, -0.1, -0.5, -0.9)
# the LMIs search this far (relative) above a gamma verified otherwise, so that their own gamma is on
# record whenever it is within it
_CEILING_MARGIN = 1e-5
# the bracket [last infeasible, first feasible] is bisected down to this relative width
_BRACKET = 1e-6


def _performance_scaled(p: Partition, c: float) -> Partition:
    """The plant with its performance outputs z scaled by ``c``: every closed-loop norm, gamma_opt
    included, scales by ``c``; the controllers are the same."""
    return Partition(p.A, p.B1, p.B2, p.C1 * c, p.C2, p.D11 * c, p.D12 * c, p.D21, p.D22)


# performance scales tried, in order, when the plant as scaled gives the gamma minimisation no estimate
_PERFORMANCE_SCALES = (1.0, 1e-3, 1e3, 1e-6, 1e6)


def _gamma_lmi(scaled: Partition, raw: Partition, outside: float | None = None,
               ceiling: float = float("inf")) -> tuple[float, dict[str, Any], dict[str, Partition], float]:
    """Optimal gamma of the projected LMIs (Gahinet-Apkarian), verified.

    The gamma minimisation sits on the boundary of the feasible set, where the
    solver is often unsure (``optimal_inaccurate``) and stops a little above or below
    the optimum. Its value is therefore only an estimate. The performance outputs are
    then scaled by one over it, so that every later LMI has gamma near 1 whatever the
    problem's gains (a first estimate is sought at several performance scales when the
    plant as given has none). gamma_opt is the least gamma at which the fixed-gamma
    feasibility problem solves to ``optimal`` and passes the numpy re-check: a ladder
    above the estimate finds the first verified step, tried in three coordinate systems
    (scaled, re-balanced on the estimate's solution, raw); when the ladder's lowest step
    is already verified, steps below the estimate look for one that is not; the bracket
    between the last unverified and the first verified gamma is then bisected to a
    relative width of ``_BRACKET``. It is an upper bound on the true optimum (a verified
    feasible point).

    ``outside`` is an estimate from elsewhere (SLICOT's gamma iteration on a regular problem), used as
    one more starting point and for the normalisation: the LMIs alone can return a poor estimate, or
    none, on a problem whose dynamics span many decades. ``ceiling`` is a gamma already verified
    otherwise: the ladder stops ``_CEILING_MARGIN`` above it, as verifying more would not lower gamma_opt
    (gamma_opt is then inf, and the coordinates are returned for the controller LMI).

    Returns
    -------
    gamma_opt, info, coords, performance_scale
        ``coords`` are the coordinate systems (in a fixed order, the last re-balancing first), each with its
        performance outputs scaled by ``performance_scale``: their gamma is ``performance_scale *
        gamma_opt``.
    """
    first_estimate = outside
    for c in _PERFORMANCE_SCALES if outside is None else ():
        found = [g for g in (_ga_estimate(_performance_scaled(q, c))[0] for q in (scaled, raw))
                 if g is not None and g > 0]
        if found:
            first_estimate = min(found) / c
            break
    if first_estimate is None:
        raise HinfError("the H-infinity LMIs could not be solved (no estimate of gamma in any "
                        "coordinates or performance scaling): the plant may not be stabilisable "
                        "through these channels")
    # normalise: gamma near 1 (an LMI estimate is re-estimated, as one far from the optimum is possible;
    # the outside estimate is trusted over the LMIs')
    c = 1.0 / first_estimate
    for attempt in range(4):
        g_scaled, r, s = _ga_estimate(_performance_scaled(scaled, c))
        if (outside is not None or g_scaled is None or g_scaled <= 0 or abs(g_scaled - 1.0) < 1e-2
                or attempt == 3):
            break                       # the estimate (and R, S) belong to the scale c in use
        c /= g_scaled
    scaled, raw = _performance_scaled(scaled, c), _performance_scaled(raw, c)
    rebalanced = _rebalancings(scaled, r, s)
    # the last re-balancing first: its LMI solutions are the best conditioned
    coords = {k: rebalanced[k][0] for k in reversed(list(rebalanced))} | {"scaled": scaled, "raw": raw}
    estimates = [g for g in [g_scaled, _ga_estimate(raw)[0], outside * c if outside else None]
                 + [g for _, g in rebalanced.values()] if g is not None and g > 0]
    if not estimates:
        raise HinfError("the H-infinity LMIs could not be solved (no estimate of gamma in any "
                        "coordinates): the plant may not be stabilisable through these channels")
    estimate = min(estimates)
    fixed = {name: _FixedGamma(q) for name, q in coords.items()}
    below = None                            # the last ladder step verified infeasible in every coordinates
    for step in _LADDER:
        gamma = estimate * (1 + step)
        top = ceiling * c * (1 + _CEILING_MARGIN)
        if below is not None and estimate * (1 + below) >= top:
            # nothing verified up to the ceiling: the coordinates still serve the controller LMI
            return float("inf"), {"gamma_estimate": estimate / c, "performance_scale": c}, coords, c
        gamma = min(gamma, top)
        name = _feasible_in(fixed, gamma)
        if name is None:
            below = gamma / estimate - 1
            continue
        if below is not None:
            lo = estimate * (1 + below)
        else:
            lo, gamma, name = _descend(fixed, estimate, gamma, name)
        if lo is not None:
            gamma, name = _bisect(fixed, lo, gamma, name)
        # the coordinates go back in their fixed order (the last re-balancing first), not led by the one
        # that happened to verify gamma: which one that is flips with the last digit of a ceiling, and the
        # delivered controller with it; the re-balancings on the verified solution come last
        coords = coords | _verified_rebalancings(fixed[name], gamma, name)
        return gamma / c, {"gamma_estimate": estimate / c, "verified_step": gamma / estimate - 1,
                           "verified_in": name, "performance_scale": c}, coords, c
    raise HinfError(f"the LMI route could not verify any gamma up to {estimate * (1 + _LADDER[-1]) / c:.6g} "
                    f"(estimate {estimate / c:.6g}); the problem is numerically too hard for it")


def _verified_rebalancings(fixed: _FixedGamma, gamma: float, name: str, rounds: int = 3) -> dict[str, Partition]:
    """Up to ``rounds`` re-balancings on the solution (R, S) that verified ``gamma`` in the coordinates
    ``name``, each on the previous one's solution, re-verified at ``gamma``. These coordinates are fitted to
    the problem at gamma_opt itself, not to the gamma minimisation's inaccurate solution (which can be missing,
    or flip with the BLAS kernel): on ill-conditioned problems Scherer's controller LMI solves in them when it
    does not in the others (docs/readings.md §28). Keyed ``"<name> rebalanced at gamma_opt[ kx]"``."""
    out: dict[str, Partition] = {}
    if not fixed.feasible(gamma):
        return out
    q, r, s = fixed.p, fixed.r.value, fixed.s.value
    for k in range(rounds):
        nxt = _rebalanced(q, r, s)
        if nxt is None:
            break
        out[f"{name} rebalanced at gamma_opt" + ("" if k == 0 else f" {k + 1}x")] = nxt
        again = _FixedGamma(nxt)
        if k == rounds - 1 or not again.feasible(gamma):
            break
        q, r, s = nxt, again.r.value, again.s.value
    return out


def _feasible_in(fixed: dict[str, _FixedGamma], gamma: float, first: str | None = None) -> str | None:
    """The first coordinate system (``first`` tried first) in which ``gamma`` is verified feasible, or None."""
    order = ([first] if first else []) + [k for k in fixed if k != first]
    return next((name for name in order if fixed[name].feasible(gamma)), None)


def _descend(fixed: dict[str, _FixedGamma], estimate: float, verified: float,
             name: str) -> tuple[float | None, float, str]:
    """Down the ``_DESCENT`` steps below the estimate from the ``verified`` gamma (verified in ``name``):
    (the first gamma not verified feasible or None, the least verified one, where it was verified)."""
    for step in _DESCENT:
        gamma = estimate * (1 + step)
        found = _feasible_in(fixed, gamma, name)
        if found is None:
            return gamma, verified, name
        verified, name = gamma, found
    return None, verified, name


def _bisect(fixed: dict[str, _FixedGamma], lo: float, hi: float, name: str) -> tuple[float, str]:
    """Least verified gamma in ``(lo, hi]`` to a relative width ``_BRACKET``; ``hi`` is verified in
    ``name``. Returns the gamma and the coordinates that verified it."""
    while hi - lo > _BRACKET * hi:
        mid = 0.5 * (lo + hi)
        found = _feasible_in(fixed, mid, name)
        if found is None:
            lo = mid
        else:
            hi, name = mid, found
    return hi, name


def _controller_lmi(p: Partition, gamma: float) -> tuple[np.ndarray, ...]:
    """Scherer's LMI at fixed gamma, H2-centred; returns (AK, BK, CK, DK) for p."""
    import cvxpy as cp  # noqa: PLC0415 (cvxpy loads only when an LMI is solved: a cached controller needs none)
    n, nw, nz = p.n, p.B1.shape[1], p.C1.shape[0]
    nu, ny = p.B2.shape[1], p.C2.shape[0]
    x = cp.Variable((n, n), symmetric=True)
    y = cp.Variable((n, n), symmetric=True)
    ah = cp.Variable((n, n))
    bh = cp.Variable((n, ny))
    ch = cp.Variable((nu, n))
    dh = cp.Variable((nu, ny))
    eye = np.eye(n)
    m11 = p.A @ x + x @ p.A.T + p.B2 @ ch + (p.B2 @ ch).T
    m21 = ah + (p.A + p.B2 @ dh @ p.C2).T
    m22 = p.A.T @ y + y @ p.A + bh @ p.C2 + (bh @ p.C2).T
    m31 = (p.B1 + p.B2 @ dh @ p.D21).T
    m32 = (y @ p.B1 + bh @ p.D21).T
    m41 = p.C1 @ x + p.D12 @ ch
    m42 = p.C1 + p.D12 @ dh @ p.C2
    m43 = p.D11 + p.D12 @ dh @ p.D21
    lmi = cp.bmat([[m11, m21.T, m31.T, m41.T], [m21, m22, m32.T, m42.T],
                   [m31, m32, -gamma * np.eye(nw), m43.T], [m41, m42, m43, -gamma * np.eye(nz)]])
    # H2 bound of the weighted outputs (needs no feedthrough from w to z through D)
    w = cp.Variable((nz, nz), symmetric=True)
    h2 = cp.bmat([[w, m41, m42], [m41.T, x, eye], [m42.T, eye, y]])
    coupling = cp.bmat([[x, eye], [eye, y]])
    base = [(lmi + lmi.T) / 2 << 0]
    attempts = []
    if np.allclose(p.D11, 0):
        attempts += [([coupling >> tau * np.eye(2 * n), (h2 + h2.T) / 2 >> 0, m43 == 0], cp.trace(w))
                     for tau in (1e-3, 1e-4, 1e-5)]
    attempts.append(([coupling >> 0], 0))
    status = "not run"
    for extra, objective in attempts:
        prob = cp.Problem(cp.Minimize(objective), base + extra)
        status = _solve(prob)
        if status == cp.OPTIMAL:
            break
    else:
        raise HinfError(f"no controller LMI solution at gamma = {gamma:.6g} (Clarabel status "
                        f"{status!r}); raise the relaxation")
    xv, yv, ahv, bhv, chv, dhv = (v.value for v in (x, y, ah, bh, ch, dh))
    mm = eye - xv @ yv  # M N^T = I - X Y with N = I
    dk = dhv
    ck = np.linalg.solve(mm, (chv - dk @ p.C2 @ xv).T).T
    bk = bhv - yv @ p.B2 @ dk
    ak = ahv - bk @ p.C2 @ xv - yv @ p.B2 @ ck @ mm.T - yv @ (p.A + p.B2 @ dk @ p.C2) @ xv
    ak = np.linalg.solve(mm, ak.T).T
    return ak, bk, ck, dk, float(np.linalg.cond(mm))


# --------------------------------------------------------------------------- routes


def _riccati_estimate(P: ct.StateSpace, nmeas: int, ncon: int) -> float | None:
    """SLICOT sb10ad's gamma (an estimate: its iteration's own tolerance, no check); None when it fails.

    Only for a plant that meets the Glover-Doyle assumptions (SLICOT can hang on the others). sb10ad
    bisects down from an admissible gamma; python-control's ``hinfsyn`` starts it at 1e100 and adds a scan
    to zero, which takes seconds on some plants, so the start here is the first admissible power of ten
    (a suboptimal controller exists there, sb10ad's job 4) and the search a bisection alone (job 1).
    """
    args = (P.nstates, P.ninputs, P.noutputs, ncon, nmeas)
    mats = tuple(np.asarray(m, dtype=float) for m in (P.A, P.B, P.C, P.D))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for exponent in range(-6, 16):
            try:
                slycot.sb10ad(*args, 10.0**exponent, *mats, job=4)
            except (ValueError, slycot.exceptions.SlycotError):
                continue
            try:
                estimate = float(slycot.sb10ad(*args, 10.0**exponent, *mats, job=1)[0])
            except (ValueError, slycot.exceptions.SlycotError):
                return None
            return estimate if np.isfinite(estimate) and estimate > 0 else None
    return None


def _riccati_gamma(P: ct.StateSpace, nmeas: int, ncon: int, gamma_tol: float,
                   with_design: bool = False) -> float | tuple[float, float]:
    """Verified Riccati gamma_opt; refuses, before SLICOT runs, a plant that violates
    the Glover-Doyle assumptions (SLICOT can hang on those)."""
    violations = check_assumptions(partition(P, nmeas, ncon)).violations
    if violations:
        raise HinfError("the Riccati route needs the Glover-Doyle assumptions, and this plant "
                        f"violates: {'; '.join(violations)}; use method='lmi', which solves it")
    estimate = _riccati_estimate(P, nmeas, ncon)
    if estimate is None:
        raise HinfError("SLICOT sb10ad found no admissible gamma up to 1e15")
    return _riccati_verified_gamma(P, nmeas, ncon, estimate, gamma_tol, with_design)


def _loop_shift(K0: ct.StateSpace, d22: np.ndarray) -> ct.StateSpace:
    """Controller for a plant with feedthrough D22 from one designed for D22 = 0."""
    if not np.any(d22):
        return K0
    return ct.feedback(K0, ct.ss(np.zeros((0, 0)), np.zeros((0, d22.shape[1])), np.zeros((d22.shape[0], 0)), d22), sign=-1)


# relative steps above SLICOT's estimate at which the central controller's verified norm is also tried
_JUST_ABOVE = (1e-6, 3e-6, 1e-5)


def _lmi_route(P: ct.StateSpace, nmeas: int, ncon: int, relaxation: float, gamma_tol: float):
    """gamma_opt by the LMIs and, on a regular problem, by SLICOT's central controller's verified closed
    loop, whichever is less; the controller candidates at the relaxed level."""
    import cvxpy as cp  # noqa: PLC0415 (cvxpy loads only when an LMI is solved: a cached controller needs none)
    p = partition(P, nmeas, ncon)
    violations = check_assumptions(p).violations
    stabilizable = [v for v in violations if "stabilizable" in v or "detectable" in v]
    if stabilizable:
        raise HinfError(f"no stabilising controller exists: {'; '.join(stabilizable)}")
    scaled, info = _scale(p)
    notes = [f"singular problem: {v}" for v in violations]
    # on a regular problem, the least closed-loop norm verified for SLICOT's central controller (poles and
    # norm by ab13dd) bounds gamma_opt too: near the optimum the LMIs' solutions can need a conditioning
    # beyond the solver's accuracy, and the controller's check does not; the LMIs then only search below it
    outside = None if violations else _riccati_estimate(P, nmeas, ncon)
    by_controller, design = float("inf"), float("nan")
    if outside is not None:
        try:
            by_controller, design = _riccati_verified_gamma(P, nmeas, ncon, outside, 1e-4, with_design=True)
        except (HinfError,) + _NUMERIC_ERRORS:
            pass
        # sb10fd's closed-loop norm is not monotone in its design gamma just above SLICOT's estimate, and the
        # bisection can step over the designs there that reach the least norm (which ones do moves with the
        # BLAS kernel): a few are tried as well, each norm verified like the others
        for step in _JUST_ABOVE:
            try:
                norm = _riccati_norm(P, nmeas, ncon, outside * (1 + step))
            except _NUMERIC_ERRORS:
                continue
            if norm < by_controller:
                by_controller, design = norm, outside * (1 + step)
    regularised = _regularised_controllers(P, nmeas, ncon, scaled, violations)
    if regularised:
        by_controller = min(norm for norm, _ in regularised)
    info["gamma_central_controller"] = by_controller if np.isfinite(by_controller) else None
    try:
        gamma_opt, verified, coords, performance_scale = _gamma_lmi(scaled.p, p, outside, by_controller)
        info.update(verified)
    except HinfError as exc:
        if not np.isfinite(by_controller):
            raise
        gamma_opt, coords, performance_scale = float("inf"), {}, 1.0
        notes.append(f"the LMIs: {exc}")
    if regularised:
        # a singular problem: the LMIs' own estimate can be far off, so they are also normalised by the
        # regularised problems' certificate, and the better of the two searches is kept
        try:
            again = _gamma_lmi(scaled.p, p, by_controller, by_controller)
        except HinfError:
            again = None
        if again is not None and again[0] < gamma_opt:
            gamma_opt, verified, coords, performance_scale = again
            info.update(verified)
    info["gamma_lmi"] = gamma_opt if np.isfinite(gamma_opt) else None
    if not np.isfinite(gamma_opt) and np.isfinite(by_controller):
        notes.append(f"gamma {by_controller:.7g} verified by SLICOT's central controller's closed loop; the "
                     "LMIs verify no gamma below it")
    info["gamma_verified_by"] = "LMIs (numpy re-check)"
    designs: tuple[float, ...] = ()
    if by_controller < gamma_opt:
        gamma_opt = by_controller
        info["gamma_verified_by"] = ("SLICOT central controller of the regularised problem (closed loop "
                                     "checked on this plant)" if regularised else
                                     "SLICOT central controller (closed-loop poles, norm by ab13dd)")
        designs = (design,)
    fallbacks = sorted(regularised, key=lambda item: item[0])
    return (gamma_opt, cp.OPTIMAL,
            _lmi_candidates(P, nmeas, ncon, p, scaled, coords, gamma_opt * (1 + relaxation), performance_scale,
                            () if violations else (gamma_opt * (1 + relaxation),) + designs,
                            [K for _, K in fallbacks]),
            info, bool(violations), notes)


# relative sizes of the penalty added to a rank-deficient D12 or D21 (the regularised problems tried)
_REGULARISATION = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8)


def _regularised_controllers(P: ct.StateSpace, nmeas: int, ncon: int, scaled: _Scaled,
                             violations: list[str]) -> list[tuple[float, ct.StateSpace]]:
    """For a problem singular only in D12 or D21: SLICOT's central controllers of the regularised problems
    (an output ``eps u`` added to z, an input ``eps v`` to y, in the scaled coordinates where the control
    and measurement channels have unit norm), each with its closed-loop norm verified on ``P`` itself.
    Adding an output or an input can only raise a closed-loop norm, so each regularised gamma bounds the
    singular one from above, and the least verified norm is a certificate of its own. Empty for a regular
    problem, or one with other violations (jw-axis zeros, not stabilisable)."""
    rank = [v for v in violations if v.startswith(("D12", "D21"))]
    if not rank or len(rank) != len(violations):
        return []
    p = scaled.p
    nz, nw = p.C1.shape[0], p.B1.shape[1]
    out = []
    for eps in _REGULARISATION:
        # z' = [z; eps u], y = C2 x + D21 w + eps v: inputs [w; v; u], outputs [z; eps u; y]
        b = np.hstack([p.B1, np.zeros((p.n, nmeas)), p.B2])
        c = np.vstack([p.C1, np.zeros((ncon, p.n)), p.C2])
        d = np.block([[p.D11, np.zeros((nz, nmeas)), p.D12],
                      [np.zeros((ncon, nw + nmeas)), eps * np.eye(ncon)],
                      [p.D21, eps * np.eye(nmeas), p.D22]])
        Preg = ct.ss(p.A, b, c, d)
        estimate = _riccati_estimate(Preg, nmeas, ncon)
        if estimate is None:
            continue
        try:
            _, design = _riccati_verified_gamma(Preg, nmeas, ncon, estimate, 1e-4, with_design=True)
        except (HinfError,) + _NUMERIC_ERRORS:
            continue
        ak, bk, ck, dk = _sb10fd(Preg, nmeas, ncon, design)
        if ak is None:
            continue
        try:
            # sb10fd's controller already accounts for D22 (no loop shift)
            K = scaled.unscale(ak, bk, ck, dk)
            norm = hinf_norm(closed_loop(P, K))
        except _NUMERIC_ERRORS:
            continue
        if np.isfinite(norm):
            out.append((norm, K))
    return out


def _lmi_candidates(P: ct.StateSpace, nmeas: int, ncon: int, p: Partition, scaled: _Scaled,
                    coords: dict[str, Partition], gamma: float, performance_scale: float,
                    designs: tuple[float, ...], fallbacks: list[ct.StateSpace] = ()):
    """Controllers at ``gamma``, best first: Scherer's LMI in each coordinate system, then (regular
    problems) SLICOT's central controller at each of ``designs``. Yields ``(K, info, notes)``, or a
    string saying why a candidate could not be formed; the caller delivers the first controller that
    passes the independent check.

    Scherer's LMI can fail, or its reconstruction through ``I - X Y`` lose the gamma bound, on problems
    whose time constants span many decades although the LMIs' gamma is verified; the next candidate then
    takes over.
    """
    identity = _Scaled(p, 1.0, np.ones(p.B2.shape[1]), np.ones(p.C2.shape[0]))
    for name, q in coords.items():
        try:
            ak, bk, ck, dk, conditioning = _controller_lmi(q, gamma * performance_scale)
        except HinfError as exc:
            yield f"controller LMI in {name} coordinates: {exc}"
            continue
        except _NUMERIC_ERRORS as exc:
            yield f"controller LMI in {name} coordinates: the reconstruction failed ({exc})"
            continue
        # a state transform of the raw plant (re-balanced) keeps its channels unscaled
        K = _loop_shift((identity if name.startswith("raw") else scaled).unscale(ak, bk, ck, dk), p.D22)
        # cond(I - X Y): how hard the reconstruction's inversion was
        yield K, {"controller_in": name, "reconstruction_condition": conditioning}, []
    for candidate in _riccati_candidates(P, nmeas, ncon, designs):
        if not isinstance(candidate, str):
            candidate = (candidate[0], candidate[1],
                         ["the controller LMI did not deliver a controller that passes the check in any "
                          "coordinates, so the controller is SLICOT's central one (sb10fd)"])
        yield candidate
    for K in fallbacks:
        yield (K, {"controller_in": "SLICOT sb10fd on the regularised problem"},
               ["the controller LMI did not deliver a controller that passes the check in any coordinates, so "
                "the controller is SLICOT's central one of the regularised problem, checked on this plant"])


def _sb10fd(P: ct.StateSpace, nmeas: int, ncon: int, gamma: float):
    """SLICOT's central controller at gamma, or Nones when gamma is not achievable."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return slycot.sb10fd(P.nstates, P.ninputs, P.noutputs, ncon, nmeas, gamma,
                                 np.asarray(P.A), np.asarray(P.B), np.asarray(P.C), np.asarray(P.D))[:4]
        except (slycot.exceptions.SlycotError, ValueError):
            return None, None, None, None


def _sb10dd(P: ct.StateSpace, nmeas: int, ncon: int, gamma: float):
    """SLICOT's discrete-time controller at gamma, or Nones when gamma is not achievable."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        try:
            return slycot.sb10dd(P.nstates, P.ninputs, P.noutputs, ncon, nmeas, gamma,
                                 np.asarray(P.A), np.asarray(P.B), np.asarray(P.C), np.asarray(P.D))[1:5]
        except (slycot.exceptions.SlycotError, ValueError):
            return None, None, None, None


def _riccati_norm(P: ct.StateSpace, nmeas: int, ncon: int, gamma: float) -> float:
    """Closed-loop norm (ab13dd) of SLICOT's central controller at ``gamma``; inf when there is none
    or its loop is unstable."""
    discrete = bool(P.dt)
    ak, bk, ck, dk = (_sb10dd if discrete else _sb10fd)(P, nmeas, ncon, gamma)
    if ak is None:
        return float("inf")
    return hinf_norm(closed_loop(P, ct.ss(ak, bk, ck, dk, P.dt) if discrete else ct.ss(ak, bk, ck, dk)))


def _riccati_verified_gamma(P: ct.StateSpace, nmeas: int, ncon: int, estimate: float,
                            gamma_tol: float, with_design: bool = False) -> float | tuple[float, float]:
    """The least closed-loop norm verified for SLICOT's central controller (poles and norm by ab13dd),
    over a bisection from SLICOT's own estimate for the least design gamma whose controller achieves it.
    With ``with_design`` also the design gamma of the controller that reached it."""
    best, best_design = float("inf"), float("nan")

    def achieves(gamma: float) -> bool:
        nonlocal best, best_design
        norm = _riccati_norm(P, nmeas, ncon, gamma)
        if norm < best:
            best, best_design = norm, gamma
        return norm <= gamma * (1 + 1e-9)

    hi = estimate
    for _ in range(30):
        if achieves(hi):
            break
        hi *= 1 + 1e-3
    else:
        raise HinfError(f"SLICOT's gamma {estimate:.6g} could not be verified: no central controller "
                        "up to 3 % above it achieves it")
    # the lower end: SLICOT's estimate can stand above the optimum by more than its tolerance
    lo = estimate * (1 - 1e-3)
    for _ in range(6):
        if not achieves(lo):
            break
        hi, lo = lo, lo * (1 - 1e-2)
    while hi - lo > gamma_tol / 100 * hi:
        mid = 0.5 * (lo + hi)
        if achieves(mid):
            hi = mid
        else:
            lo = mid
    return (best, best_design) if with_design else best


def _riccati_route(P: ct.StateSpace, nmeas: int, ncon: int, relaxation: float, gamma_tol: float):
    gamma_opt, design = _riccati_gamma(P, nmeas, ncon, gamma_tol, with_design=True)
    return (gamma_opt, "verified", _riccati_candidates(P, nmeas, ncon, (gamma_opt * (1 + relaxation), design)),
            {"frequency_rad_s": 1.0, "state": "none"}, False, [])


def _riccati_candidates(P: ct.StateSpace, nmeas: int, ncon: int, designs: tuple[float, ...]):
    """SLICOT's central controllers at the design gammas, in order (the relaxed gamma, then the design
    gamma of the controller whose norm verified gamma_opt: sb10fd is not monotone near the optimum)."""
    for gamma in designs:
        ak, bk, ck, dk = _sb10fd(P, nmeas, ncon, gamma)
        yield (f"SLICOT sb10fd found no controller at gamma = {gamma:.6g}" if ak is None
               else (ct.ss(ak, bk, ck, dk), {"controller_in": f"SLICOT sb10fd at gamma {gamma:.7g}"}, []))


def hinf_synthesis(P: ct.StateSpace, nmeas: int, ncon: int,
                   method: Literal["lmi", "riccati"] = "lmi", gamma_tol: float = 1e-4,
                   relaxation: float = 0.005, far_factor: float = 100.0,
                   gamma_max: float | None = None) -> HinfResult:
    """H-infinity synthesis on a generalized plant.

    Parameters
    ----------
    P : control.StateSpace
        Inputs ``[w; u]``, outputs ``[z; y]``; continuous, or discrete (``dt`` > 0 s): then the
        synthesis is at that period and the controller discrete with the same ``dt``.
    nmeas, ncon : int
        Number of measurements y (last outputs) and controls u (last inputs).
    method : {"lmi", "riccati"}
    gamma_tol : float
        Relative tolerance accepted between the delivered controller's closed-loop
        norm and ``gamma_opt * (1 + relaxation)``.
    relaxation : float
        gamma margin of the delivered controller (default 0.5 %; at most 1 % is the intended use).
    far_factor : float
        Controller poles with ``|p| > far_factor * w_max`` (w_max the largest pole
        magnitude of P) are residualised, if the gamma bound still holds without them.
    gamma_max : float, optional
        The specification: the closed-loop norm required (1 for a mixed-sensitivity
        design whose weights are the specs). A larger gamma_opt is an error.

    Returns
    -------
    HinfResult

    Raises
    ------
    ValueError
        A bad argument: an unknown method, a relaxation out of range, a discrete plant without its
        sampling period, measurement and control counts that leave no performance channel.
    HinfError
        The problem is infeasible, not stabilisable, refused by the Riccati route, or the
        delivered controller fails the independent check.
    """
    if method not in ("lmi", "riccati"):
        raise ValueError(f"method must be 'lmi' or 'riccati', got {method!r}")
    if not 0 < relaxation <= 0.5:
        raise ValueError(f"relaxation must be in (0, 0.5], got {relaxation}")
    P = _plant(P, nmeas, ncon)
    if P.isdtime(strict=True):
        return _discrete_synthesis(P, nmeas, ncon, method, gamma_tol, relaxation, far_factor, gamma_max)
    start = time.perf_counter()
    route = _lmi_route if method == "lmi" else _riccati_route
    gamma_opt, status, candidates, scaling, singular, notes = route(P, nmeas, ncon, relaxation, gamma_tol)
    if gamma_max is not None and gamma_opt * (1 + relaxation) > gamma_max:
        raise HinfError(f"the specification is infeasible: the best achievable gamma is {gamma_opt:.6g} "
                        f"(with the {relaxation:.1%} relaxation {gamma_opt * (1 + relaxation):.6g}), more "
                        f"than the required {gamma_max:.6g}; relax the weights")
    bound = gamma_opt * (1 + relaxation) * (1 + gamma_tol)
    failures = []
    for candidate in candidates:
        if isinstance(candidate, str):
            failures.append(candidate)
            continue
        K, info, candidate_notes = candidate
        try:
            K, poles, norm, delivery_notes, failure = _deliver(P, K, bound, far_factor)
        except _NUMERIC_ERRORS as exc:
            failures.append(f"{info.get('controller_in', method)}: the check failed numerically ({exc})")
            continue
        if failure:
            failures.append(f"{info.get('controller_in', method)}: {failure}")
            continue
        scaling.update(info)
        if K.nstates:
            scaling["fastest_controller_pole_rad_s"] = float(np.abs(np.linalg.eigvals(np.asarray(K.A))).max())
        notes += candidate_notes + delivery_notes
        if len(failures):
            notes.append("passed over: " + "; ".join(failures))
        return HinfResult(K, gamma_opt, relaxation, norm, poles, method, status, time.perf_counter() - start,
                          scaling, singular, tuple(notes))
    raise HinfError(f"{method}: no controller at gamma_opt (1 + relaxation) = {gamma_opt * (1 + relaxation):.6g} "
                    "passed the independent check (closed-loop poles, norm by ab13dd): " + "; ".join(failures))


def _deliver(P: ct.StateSpace, K: ct.StateSpace, bound: float, far_factor: float):
    """Tidy ``K``, residualise its far poles if the bound still holds, and check the closed loop
    independently. Returns ``(K, poles, norm, notes, failure)``; ``failure`` says why it missed ('' if not).

    The tidied realization is tried first; when it misses the check the controller as given is checked
    too (a balanced truncation of a controller with poles over many decades can change it)."""
    failure = ""
    for realization in (tidy_realization(K), ct.ss(K)):
        notes = []
        K_reduced, removed = remove_far_poles(realization, far_factor * _band_limit(P))
        if removed.size:
            K_reduced = tidy_realization(K_reduced)
            if hinf_norm(closed_loop(P, K_reduced)) <= bound:
                realization = K_reduced
                notes.append("removed far controller poles at " + ", ".join(f"{r:.3g}" for r in removed)
                             + " rad/s (residualised)")
            else:
                notes.append("kept far controller poles at " + ", ".join(f"{r:.3g}" for r in removed)
                             + " rad/s: residualising them would break the gamma bound")
        cl = closed_loop(P, realization)
        poles = np.linalg.eigvals(np.asarray(cl.A)) if cl.nstates else np.array([])
        norm = hinf_norm(cl)
        if not np.all(poles.real < 0):
            failure = (f"the controller does not stabilise the plant (closed-loop pole at "
                       f"{poles[np.argmax(poles.real)]:.4g})")
        elif norm > bound:
            failure = f"its closed-loop norm {norm:.6g} exceeds the bound {bound:.6g}"
        else:
            return realization, poles, norm, notes, ""
    return realization, poles, norm, notes, failure


def _discrete_synthesis(P: ct.StateSpace, nmeas: int, ncon: int, method: str, gamma_tol: float,
                        relaxation: float, far_factor: float, gamma_max: float | None) -> HinfResult:
    """Synthesis at the plant's sampling period ``P.dt``.

    The route (LMI or Riccati) runs on the bilinear-equivalent continuous plant
    (:func:`bilinear_to_continuous`: the H-infinity norm and closed-loop stability are invariant under
    the map, so its gamma is the sampled problem's), and the controller is mapped back exactly. The
    Riccati route also asks SLICOT's discrete routine sb10dd for the least gamma its own controller
    reaches (on the paper's sampled plant it stops 0.05 % above the optimum, its Riccati solutions
    ill-conditioned there). The delivered discrete controller is checked on the discrete plant itself:
    poles inside the unit circle and the discrete H-infinity norm (:func:`synthesis.norms.hinf_norm`) within
    the bound.
    """
    start = time.perf_counter()
    Pc = bilinear_to_continuous(P)
    inner = hinf_synthesis(Pc, nmeas, ncon, method, gamma_tol, relaxation, far_factor, gamma_max)
    gamma_opt, status, scaling, singular = inner.gamma_opt, inner.status, dict(inner.scaling), inner.singular
    K = bilinear_to_discrete(inner.controller, P.dt)
    notes = list(inner.notes) + ["synthesised on the bilinear-equivalent continuous plant, the controller "
                                 "mapped back by the exact inverse (Tustin)"]
    if method == "riccati":
        # SLICOT's own discrete routine, as a third opinion: the least gamma its controller reaches
        try:
            reached = _riccati_verified_gamma(P, nmeas, ncon, gamma_opt, gamma_tol)
            notes.append(f"SLICOT's discrete routine sb10dd reaches gamma {reached:.6g} on the sampled plant")
            scaling["gamma_sb10dd"] = reached
        except HinfError as exc:
            notes.append(f"SLICOT's discrete routine sb10dd: {exc}")
    bound = gamma_opt * (1 + relaxation) * (1 + gamma_tol)
    cl = closed_loop(P, K)
    poles = np.linalg.eigvals(np.asarray(cl.A)) if cl.nstates else np.array([])
    norm = hinf_norm(cl)
    if not is_stable(poles, P.dt):
        raise HinfError(f"{method}: the delivered discrete controller does not stabilise the sampled plant "
                        f"(closed-loop pole of modulus {np.abs(poles).max():.6g}); synthesis failed")
    if norm > bound:
        raise HinfError(f"{method}: the delivered discrete controller's closed-loop norm {norm:.6g} exceeds "
                        f"gamma_opt (1 + relaxation) = {gamma_opt * (1 + relaxation):.6g}")
    scaling["sampling_period_s"] = float(P.dt)
    return HinfResult(K, gamma_opt, relaxation, norm, poles, method, status, time.perf_counter() - start,
                      scaling, singular, tuple(notes))


def _plant(P: ct.LTI, nmeas: int, ncon: int) -> ct.StateSpace:
    """``P`` as a StateSpace (continuous, or discrete with ``dt`` > 0), refused (ValueError) when its
    time base is unspecified or when nmeas and ncon leave no performance channel."""
    P = ct.ss(P)
    if P.dt is True:
        raise ValueError("the plant is discrete with an unspecified sampling period (dt = True): give dt in s")
    if not (0 < nmeas < P.noutputs and 0 < ncon < P.ninputs):
        raise ValueError(f"nmeas and ncon must leave performance channels: the plant has {P.noutputs} outputs "
                         f"and {P.ninputs} inputs, got nmeas = {nmeas}, ncon = {ncon}")
    return P


def optimal_gamma(P: ct.StateSpace, nmeas: int, ncon: int,
                  method: Literal["lmi", "riccati"] = "lmi", gamma_tol: float = 1e-4) -> float:
    """The optimal gamma alone (no controller), verified as in :func:`hinf_synthesis` (the LMI route's:
    the least of the LMIs' and, on a regular problem, SLICOT's central controller's verified gamma); a
    discrete plant's on its bilinear-equivalent continuous plant (the same gamma)."""
    P = _plant(P, nmeas, ncon)
    if P.isdtime(strict=True):
        if method == "riccati":
            return _discrete_synthesis(P, nmeas, ncon, method, gamma_tol, 0.005, 100.0, None).gamma_opt
        P = bilinear_to_continuous(P)
    if method == "lmi":
        return _lmi_route(P, nmeas, ncon, 0.005, gamma_tol)[0]
    if method != "riccati":
        raise ValueError(f"method must be 'lmi' or 'riccati', got {method!r}")
    return _riccati_gamma(P, nmeas, ncon, gamma_tol)


def mixed_sensitivity(G: ct.LTI, W1: ct.LTI, W2: ct.LTI | None = None, W3: ct.LTI | None = None,
                      method: Literal["lmi", "riccati"] = "lmi", **kwargs: Any) -> HinfResult:
    """Mixed-sensitivity synthesis ``|| [W1 S; W2 K S; W3 T] ||_inf -> min`` (eq. 12).

    ``G`` and the weights are continuous. With ``dt`` (s, a keyword) the problem is the sampled one:
    the continuous generalized plant (G with its weights) sampled by ZOH at ``dt``, which is how the
    cell exists (a controller at the control period, the cylinder and the weighted outputs between the
    samples held), and a discrete controller synthesised for it. ``kwargs`` go to
    :func:`hinf_synthesis`. The controller acts on ``e = r - y``.

    Raises
    ------
    ValueError
        When ``G`` or a weight is discrete (give them continuous, and ``dt`` for the sampled problem),
        or ``dt`` is not positive.
    """
    dt = kwargs.pop("dt", None)
    for name, sys in (("G", G), ("W1", W1), ("W2", W2), ("W3", W3)):
        if sys is not None and ct.ss(sys).isdtime(strict=True):
            raise ValueError(f"mixed_sensitivity: {name} is discrete (dt = {ct.ss(sys).dt:g} s); give G and "
                             "the weights in continuous time and the sampling period as dt=")
    if dt is not None and not dt > 0:
        raise ValueError(f"mixed_sensitivity: dt must be > 0 s, got {dt}")
    P = mixed_sensitivity_plant(G, W1, W2, W3)
    if dt is not None:
        P = ct.c2d(P, dt, method="zoh")
    G = ct.ss(G)
    return hinf_synthesis(P, G.noutputs, G.ninputs, method=method, **kwargs)
