"""Fixed-structure H-infinity synthesis (what MATLAB's ``hinfstruct`` does): a PID with derivative
roll-off, or a controller of a given order, tuned to minimise the closed-loop H-infinity norm of a
generalized plant, with the achieved norm verified twice and certified by a bounded-real LMI.

The closed-loop norm is a nonsmooth function of the controller's parameters (the max over frequency
of the largest singular value). It is minimised from several starts: Nelder-Mead to find the basin,
then BFGS on its subgradient at the peak frequency (``d sigma_max = Re(u^H dT v)`` with the singular
vectors u, v of the closed loop T at the peak), which converges where the peak is isolated and stops
where several peaks tie; the better end is kept (Lewis & Overton's observation that BFGS copes with
nonsmooth max functions). An unstable closed loop is scored by how far its rightmost pole is from
stability, so a start in the unstable region is walked out of it.

The result is checked after the solver: the closed loop's poles, its norm by SLICOT (ab13dd) and by a
dense frequency sweep, and a bounded-real LMI (continuous or discrete) solved by Clarabel and
re-verified with numpy eigenvalues at ``gamma (1 + margin)``. The full-order optimum of
:func:`synthesis.hinf.optimal_gamma` is the lower bound no structured controller can beat.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import control as ct
import cvxpy as cp
import numpy as np
import scipy.optimize as so
import slycot

from ..models.errors import HexalignError
from .bilinear import Matrices, to_discrete
from .hinf import bilinear_to_continuous, bilinear_to_discrete, closed_loop, optimal_gamma
from .norms import hinf_norm
from .sdp import solve_clarabel

__all__ = ["StructuredResult", "BoundedRealCertificate", "hinfstruct", "pid_controller", "bounded_real_certificate"]


class StructuredError(HexalignError):
    """A fixed-structure problem that could not be solved or certified; the message says why."""


def _tustin(k: Matrices, dt: float | None) -> Matrices:
    """The bilinear (Tustin) transform of the continuous (A, B, C, D) at ``dt`` (unchanged when None)."""
    return to_discrete(k, dt) if dt else k


def _pid_matrices(kp: float, ki: float, kd: float, tau: float, dt: float | None) -> Matrices:
    a = np.diag([0.0, -1.0 / tau])
    b = np.array([[1.0], [1.0 / tau]])
    c = np.array([[ki, -kd / tau]])
    d = np.array([[kp + kd / tau]])
    return _tustin((a, b, c, d), dt)


def pid_controller(kp: float, ki: float, kd: float, tau: float, dt: float | None = None) -> ct.StateSpace:
    """``K(s) = kp + ki / s + kd s / (tau s + 1)`` (states: the integral and the derivative filter);
    with ``dt`` its bilinear (Tustin) transform, a discrete PID at that period."""
    a, b, c, d = _pid_matrices(kp, ki, kd, tau, dt)
    return ct.ss(a, b, c, d, dt) if dt else ct.ss(a, b, c, d)


def _order_matrices(theta: np.ndarray, order: int, ny: int, nu: int, dt: float | None) -> Matrices:
    n = order
    a = theta[:n * n].reshape(n, n)
    b = theta[n * n:n * n + n * ny].reshape(n, ny)
    c = theta[n * n + n * ny:n * n + n * ny + nu * n].reshape(nu, n)
    d = theta[n * n + n * ny + nu * n:].reshape(nu, ny)
    return _tustin((a, b, c, d), dt)


class _Loop:
    """The generalized plant split once, and its lower LFT with a controller's matrices in numpy
    (the optimisation evaluates thousands of closed loops; python-control's objects cost most of it)."""

    def __init__(self, P: ct.StateSpace, nmeas: int, ncon: int):
        a, b, c, d = (np.asarray(m, dtype=float) for m in (P.A, P.B, P.C, P.D))
        nz, nw = c.shape[0] - nmeas, b.shape[1] - ncon
        self.a, self.b1, self.b2 = a, b[:, :nw], b[:, nw:]
        self.c1, self.c2 = c[:nz], c[nz:]
        self.d11, self.d12, self.d21, self.d22 = d[:nz, :nw], d[:nz, nw:], d[nz:, :nw], d[nz:, nw:]
        self.dt = float(P.dt) if P.isdtime(strict=True) else 0.0

    def closed_loop(self, k: Matrices) -> Matrices:
        """(A, B, C, D) of F_l(P, K); raises LinAlgError when I - Dk D22 is singular."""
        ak, bk, ck, dk = k
        n = np.linalg.inv(np.eye(dk.shape[0]) - dk @ self.d22)
        ndk, nck = n @ dk, n @ ck
        y_x = self.c2 + self.d22 @ ndk @ self.c2
        a = np.block([[self.a + self.b2 @ ndk @ self.c2, self.b2 @ nck],
                      [bk @ y_x, ak + bk @ self.d22 @ nck]])
        b = np.vstack([self.b1 + self.b2 @ ndk @ self.d21, bk @ (self.d21 + self.d22 @ ndk @ self.d21)])
        c = np.hstack([self.c1 + self.d12 @ ndk @ self.c2, self.d12 @ nck])
        d = self.d11 + self.d12 @ ndk @ self.d21
        return a, b, c, d

    def response(self, cl: Matrices, w: float) -> np.ndarray:
        """The closed loop's frequency response at ``w`` rad/s (on the unit circle when discrete)."""
        a, b, c, d = cl
        point = np.exp(1j * w * self.dt) if self.dt else 1j * w
        return c @ np.linalg.solve(point * np.eye(a.shape[0]) - a, b) + d


@dataclass(frozen=True)
class BoundedRealCertificate:
    """``X > 0`` with the bounded-real LMI of the closed loop at ``gamma`` (continuous or discrete),
    re-verified: ``worst_eigenvalue`` < 0 is the LMI's largest eigenvalue (relative to its scale),
    ``x_min_eigenvalue`` > 0 X's smallest."""

    gamma: float
    x: np.ndarray
    worst_eigenvalue: float
    x_min_eigenvalue: float

    @property
    def holds(self) -> bool:
        return bool(self.worst_eigenvalue < 0 and self.x_min_eigenvalue > 0)


def _brl(a, b, c, d, x, gamma, discrete):
    nw, nz = b.shape[1], c.shape[0]
    stack = cp.bmat if isinstance(x, cp.Expression) else np.block
    if discrete:
        return stack([[a.T @ x @ a - x, a.T @ x @ b, c.T],
                      [b.T @ x @ a, b.T @ x @ b - gamma * np.eye(nw), d.T],
                      [c, d, -gamma * np.eye(nz)]])
    return stack([[a.T @ x + x @ a, x @ b, c.T],
                  [b.T @ x, -gamma * np.eye(nw), d.T],
                  [c, d, -gamma * np.eye(nz)]])


def bounded_real_certificate(system: ct.StateSpace, gamma: float) -> BoundedRealCertificate:
    """Certify ``||system||_inf < gamma`` by the bounded-real LMI (Clarabel, then numpy).

    The system is balanced first (the LMI of a loop with poles from 1 to 1e4 rad/s is otherwise
    badly scaled); the certificate's X is for the balanced coordinates.

    Raises
    ------
    StructuredError
        When the LMI does not solve to ``optimal`` or its solution fails the numpy re-check.
    """
    if system.nstates and system.dt:
        # balanced through the bilinear-equivalent continuous system, mapped back exactly
        sys_b = bilinear_to_discrete(ct.balred(bilinear_to_continuous(system), system.nstates, method="truncate"),
                                     system.dt)
    elif system.nstates:
        sys_b = ct.balred(system, system.nstates, method="truncate")
    else:
        sys_b = system
    a, b, c, d = (np.asarray(m, dtype=float) for m in (sys_b.A, sys_b.B, sys_b.C, sys_b.D))
    discrete = bool(system.dt)
    n = a.shape[0]
    x = cp.Variable((n, n), symmetric=True)
    m = _brl(a, b, c, d, x, gamma, discrete)
    eps = 1e-9
    problem = cp.Problem(cp.Minimize(0), [x >> eps * np.eye(n), (m + m.T) / 2 << -eps * np.eye(m.shape[0])])
    status = solve_clarabel(problem)
    if status != cp.OPTIMAL or x.value is None:
        raise StructuredError(f"the bounded-real LMI at gamma = {gamma:.6g} did not solve (Clarabel status "
                              f"{status!r})")
    xv = (x.value + x.value.T) / 2
    mv = _brl(a, b, c, d, xv, gamma, discrete)
    worst = float(np.linalg.eigvalsh((mv + mv.T) / 2).max() / max(1.0, np.abs(mv).max()))
    cert = BoundedRealCertificate(gamma, xv, worst, float(np.linalg.eigvalsh(xv).min()))
    if not cert.holds:
        raise StructuredError(f"the bounded-real LMI's solution at gamma = {gamma:.6g} fails the numpy "
                              f"re-check (largest eigenvalue {worst:.3g}, X's smallest {cert.x_min_eigenvalue:.3g})")
    return cert


@dataclass(frozen=True)
class StructuredResult:
    """A fixed-structure controller and the evidence for its closed-loop norm.

    Attributes
    ----------
    controller : control.StateSpace
        ``u = K y`` (discrete with the plant's ``dt``).
    parameters : dict
        The tuned parameters, which rebuild ``controller``: PID: ``kp``, ``ki``, ``kd``, ``tau``
        (:func:`pid_controller`, with the plant's ``dt`` when discrete); order k: the continuous
        realization's entries ``theta_0 ...``, A (k x k), B (k x nmeas), C (ncon x k), D (ncon x nmeas),
        each row by row (its bilinear transform at ``dt`` when discrete).
    gamma : float
        The achieved closed-loop H-infinity norm (:func:`synthesis.norms.hinf_norm`: ab13dd checked by the
        Hamiltonian test; a dense frequency sweep agrees).
    lower_bound : float
        The full-order optimum (no structured controller does better).
    certificate : BoundedRealCertificate
        The bounded-real LMI at ``gamma (1 + 1e-4)``, re-verified.
    sweep_peak : float
        The largest singular value over the dense frequency sweep.
    starts : int
    """

    controller: ct.StateSpace
    parameters: dict[str, float]
    gamma: float
    lower_bound: float
    certificate: BoundedRealCertificate
    sweep_peak: float
    starts: int


def _score(loop: _Loop, k: Matrices) -> tuple[float, Matrices | None, float]:
    """Closed-loop norm (SLICOT ab13dd: fast, for the search), or (for an unstable loop) 1e6 plus the
    distance of the rightmost pole from stability; the closed loop when stable (else None) and the
    peak's frequency (rad/s; nan if unstable)."""
    try:
        cl = loop.closed_loop(k)
    except (ValueError, np.linalg.LinAlgError):
        return 1e12, None, np.nan
    if not all(np.all(np.isfinite(m)) for m in cl):
        return 1e12, None, np.nan
    poles = np.linalg.eigvals(cl[0])
    unstable = (np.abs(poles).max() - 1 + 1e-9) if loop.dt else (poles.real.max() + 1e-9)
    if unstable >= 0:
        return 1e6 * (1 + unstable), None, np.nan
    a, b, c, d = cl
    n, m, p = a.shape[0], b.shape[1], c.shape[0]
    try:
        peak, frequency = slycot.ab13dd("D" if loop.dt else "C", "I", "S", "D", n, m, p, a, np.eye(n), b, c, d,
                                        1e-10)
    except slycot.exceptions.SlycotError:
        return 1e12, None, np.nan
    return float(peak), cl, float(frequency / loop.dt if loop.dt else frequency)


def _peak_gradient(loop: _Loop, build, theta: np.ndarray, h: float = 1e-7) -> tuple[float, np.ndarray]:
    """The norm and its (sub)gradient in theta at the peak frequency: d sigma = Re(u^H dT v)."""
    value, cl, wpeak = _score(loop, build(theta))
    if cl is None or not np.isfinite(wpeak):
        return value, np.zeros_like(theta)            # unstable, or the peak at infinite frequency
    t0 = loop.response(cl, wpeak)
    if not np.all(np.isfinite(t0)):
        return value, np.zeros_like(theta)
    u, _, vh = np.linalg.svd(t0)
    grad = np.zeros_like(theta)
    for i in range(theta.size):
        step = h * max(1.0, abs(theta[i]))
        shifted = theta.copy()
        shifted[i] += step
        try:
            ti = loop.response(loop.closed_loop(build(shifted)), wpeak)
        except (ValueError, np.linalg.LinAlgError):
            return value, np.zeros_like(theta)
        grad[i] = np.real(u[:, 0].conj() @ (ti - t0) @ vh[0].conj()) / step
    return value, grad


def _full_order(P: ct.StateSpace, nmeas: int, ncon: int, order: int) -> tuple[float, ct.StateSpace | None]:
    """The full-order optimum gamma and the full-order H-infinity controller (continuous; of the
    bilinear equivalent for a discrete P) reduced to ``order`` states by balanced truncation (None when
    the reduction fails)."""
    from .hinf import HinfError, hinf_synthesis  # noqa: PLC0415

    Pc = bilinear_to_continuous(P) if P.isdtime(strict=True) else P
    try:
        full = hinf_synthesis(Pc, nmeas, ncon)
    except HinfError:
        return optimal_gamma(P, nmeas, ncon), None
    K = full.controller
    if order >= K.nstates:
        return full.gamma_opt, K
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            return full.gamma_opt, ct.balred(K, order, method="truncate")
    except (ValueError, np.linalg.LinAlgError, ArithmeticError):
        return full.gamma_opt, None


def hinfstruct(P: ct.StateSpace, nmeas: int, ncon: int, structure: str = "pid", order: int | None = None,
               starts: int = 0, seed: int = 0, lower_bound: float | None = None) -> StructuredResult:
    """Tune a fixed-structure controller to minimise ``||F_l(P, K)||_inf``.

    Parameters
    ----------
    P : control.StateSpace
        Generalized plant, inputs ``[w; u]`` and outputs ``[z; y]``, continuous or discrete.
    nmeas, ncon : int
        Measurements (last outputs) and controls (last inputs); ``structure="pid"`` needs one of each.
    structure : {"pid", "order"}
        A PID with derivative roll-off (Tustin at the plant's period when discrete), or (with
        ``order``) a k-th order controller with free realization.
    order : int, optional
        The controller order for ``structure="order"``.
    starts : int
        Random starts (seeded by ``seed``) besides the deterministic ones.
    lower_bound : float, optional
        The full-order optimum of ``P`` when the caller has it (:func:`synthesis.hinf.optimal_gamma`);
        computed otherwise.

    Raises
    ------
    ValueError
        A bad argument.
    StructuredError
        When no start reaches a stabilising controller, or the certificate fails.
    """
    P = ct.ss(P)
    dt = P.dt if P.isdtime(strict=True) else None
    if structure not in ("pid", "order"):
        raise ValueError(f"structure must be 'pid' or 'order', got {structure!r}")
    if structure == "pid" and (nmeas, ncon) != (1, 1):
        raise ValueError(f"a PID has one measurement and one control, got nmeas = {nmeas}, ncon = {ncon}")
    if structure == "order" and (order is None or order < 0):
        raise ValueError(f"structure='order' needs order >= 0, got {order}")
    reduced = None
    if structure == "order":
        lower, reduced = _full_order(P, nmeas, ncon, order)
    else:
        lower = optimal_gamma(P, nmeas, ncon) if lower_bound is None else lower_bound
    rng = np.random.default_rng(seed)
    eig = np.abs(np.linalg.eigvals(np.asarray((P if dt is None else bilinear_to_continuous(P)).A)))
    w0 = float(np.exp(np.mean(np.log(eig[eig > 1e-9])))) if np.any(eig > 1e-9) else 1.0
    if structure == "pid":
        # log-parameters (kp, ki / w0, kd w0, tau w0): positive gains, a roll-off faster than the band
        def build(theta):
            kp, ki, kd, tau = np.exp(theta)
            return _pid_matrices(kp, ki * w0, kd / w0, tau / w0, dt)
        guesses = [np.log([1.0, 1.0, 0.1, 0.1]), np.log([0.1, 0.1, 0.01, 0.05]), np.log([10.0, 1.0, 1.0, 0.2])]
        guesses += [rng.normal(np.log([1.0, 1.0, 0.1, 0.1]), 1.5) for _ in range(starts)]
    else:
        size = order * order + order * nmeas + ncon * order + ncon * nmeas

        def realization(theta):
            # the search's coordinates are A / w0 and B / w0 (a start at -I is A = -w0 I, in the plant's band)
            t = theta.copy()
            t[:order * order] *= w0
            t[order * order:order * order + order * nmeas] *= w0
            return t

        def build(theta):
            return _order_matrices(realization(theta), order, nmeas, ncon, dt)
        # a start from the full-order controller reduced to the order by balanced truncation, then random ones
        guesses = [np.concatenate([-np.eye(order).ravel(), rng.normal(0, 1, size - order * order)])
                   for _ in range(starts)]
        if reduced is not None:
            a, b, c, d = (np.asarray(m, dtype=float) for m in (reduced.A, reduced.B, reduced.C, reduced.D))
            guesses.insert(0, np.concatenate([(a / w0).ravel(), (b / w0).ravel(), c.ravel(), d.ravel()]))
        if order >= 2 and (nmeas, ncon) == (1, 1):
            # a PID is an order-2 controller: its tuned realization (padded with decoupled stable
            # states) is a start, so the free order-k result is never worse than the PID
            pid = hinfstruct(P, 1, 1, "pid", seed=seed, lower_bound=lower).controller
            pid_c = bilinear_to_continuous(pid) if dt else pid
            a = np.zeros((order, order))
            a[:2, :2] = np.asarray(pid_c.A)
            a[2:, 2:] = -np.eye(order - 2) * w0
            b = np.zeros((order, 1))
            b[:2] = np.asarray(pid_c.B)
            c = np.zeros((1, order))
            c[:, :2] = np.asarray(pid_c.C)
            guesses.insert(0, np.concatenate([(a / w0).ravel(), (b / w0).ravel(), c.ravel(),
                                              np.asarray(pid_c.D).ravel()]))
        if not guesses:
            guesses = [np.concatenate([-np.eye(order).ravel(), rng.normal(0, 1, size - order * order)])]

    loop = _Loop(P, nmeas, ncon)

    def objective(theta):
        return _score(loop, build(theta))[0]

    # the basin: a short Nelder-Mead from every start; then the best one refined by BFGS on the
    # peak's subgradient and polished by Nelder-Mead
    best_theta, best = None, np.inf
    for guess in guesses:
        nm = so.minimize(objective, guess, method="Nelder-Mead",
                         options={"xatol": 1e-6, "fatol": 1e-9, "maxfev": 300, "adaptive": True})
        if nm.fun < best:
            best_theta, best = nm.x, float(nm.fun)
    if best < 1e6:
        for _ in range(2):
            bf = so.minimize(lambda th: _peak_gradient(loop, build, th), best_theta, jac=True, method="BFGS",
                             options={"maxiter": 60, "gtol": 1e-12})
            refined = objective(bf.x)
            if refined < best:
                best_theta, best = bf.x, refined
            nm = so.minimize(objective, best_theta, method="Nelder-Mead",
                             options={"xatol": 1e-10, "fatol": 1e-12, "maxfev": 300, "adaptive": True})
            if nm.fun < best:
                best_theta, best = nm.x, float(nm.fun)
    if best >= 1e6:
        raise StructuredError("no start reached a stabilising controller of this structure")
    K = ct.ss(*build(best_theta), dt) if dt else ct.ss(*build(best_theta))
    cl = closed_loop(P, K)
    gamma = hinf_norm(cl)
    w = np.logspace(-4, np.log10(np.pi / dt) if dt else 6, 4000)
    points = np.exp(1j * w * dt) if dt else 1j * w
    sweep = max(float(np.linalg.svd(np.atleast_2d(cl(p)), compute_uv=False).max()) for p in points)
    if sweep > gamma * (1 + 1e-6):
        raise StructuredError(f"the frequency sweep peaks at {sweep:.6g}, above the norm {gamma:.6g}")
    certificate = bounded_real_certificate(cl, gamma * (1 + 1e-4))
    if structure == "pid":
        kp, ki, kd, tau = np.exp(best_theta)
        params = {"kp": float(kp), "ki": float(ki * w0), "kd": float(kd / w0), "tau": float(tau / w0)}
    else:
        params = {f"theta_{i}": float(v) for i, v in enumerate(realization(best_theta))}
    return StructuredResult(K, params, gamma, lower, certificate, sweep, len(guesses))
