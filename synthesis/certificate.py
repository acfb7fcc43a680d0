"""Stability certificates of the secondary platform's compensation loop (LMIs, re-checked by numpy).

The loop (paper Fig. 4, linearised about an operating pose of the secondary):

    F_in -> admittance (exact ZOH, eq. 15) -> q_c -> dl = (dl/dq) q_c -> six discrete
    per-leg position loops (H-infinity controller + ZOH cylinder) -> leg extensions and
    rates -> platform deviation (dl/dq)^-1 -> bushing wrench (Table 2 stiffness and
    damping, in the bushing frame) -> generalised force on the pose coordinates -> F_in

with the one-sample delay of the strictly proper admittance and ``delay`` more
samples of measurement delay. It is one discrete state-space matrix, wired by
:func:`synthesis.compensation.sampled_loop` from the blocks the simulation steps
(admittance, controller bank, cylinder bank).

Certificates (:class:`Certificate`):

- nominal: P > 0 with A^T P A - rho^2 P < 0;
- robust to drift: one common P for the 8 vertices of the box where M, D and K are each
  scaled by their own factor in [1 - delta, 1 + delta]. The claim: stability under
  arbitrary switching among those vertex gain sets. The sampled loop is not affine in
  (M, D, K), so for gains strictly inside the box the same P is *checked* (numpy) on a
  grid, which is evidence, not proof; the certificate says so.
- passivity of the continuous admittance dF -> q_c' (KYP lemma), environment-independent.

Every "certified" is re-checked after the solver with numpy alone: eigenvalues of P,
the largest eigenvalue of every vertex inequality, and the spectral radius of every
vertex closed loop. Any solver status but ``optimal`` or a failed re-check gives
"not certified" with the reason.

Numerics: the position controller keeps a slow pole (W1's corner at 0.05 rad/s, z = 1 - 5e-5)
but the closed loop's spectral radius is 0.985 (the admittance's slowest mode, ~68 ms); the
reported decay rate is bisected toward it (``steps``), not the first rung of the ladder that
passes (which was (1 + rho) / 2). The LMIs are posed in coordinates
where the nominal loop is in real Schur form with a diagonal balancing, P is
normalised (I <= P), and the margin is measured relative to ||P|| ||A||^2 against a tolerance
scaled to the rounding of the re-check itself (:func:`recheck_tolerance`). The position controller
enters in its canonical realisation (:func:`synthesis.realisation.canonical_controller`), so verdict
and rate do not depend on its state coordinates; a single loop (no drift) takes the Stein equation's
P first and poses the LMI only when that P fails the re-check (docs/readings.md §36).
"""

from __future__ import annotations

import itertools
import json
import time
from dataclasses import asdict, dataclass, field
from typing import Any

import control as ct
import cvxpy as cp
import numpy as np
import scipy.linalg as sla
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components

from ..models.geometry import StewartGeometry, WorkpieceGeometry
from ..models.actuator import cylinder_physical_discrete
from ..models.kinematics import pose_jacobian
from ..models.sensors import SensorError
from .realisation import canonical_controller
from .sdp import lyapunov_lmi, solve_clarabel
from .admittance import AdmittanceGains, admittance_ss
from .compensation import (AdmittanceBlock, BushingBlock, ControllerBank, CylinderBank, WrenchDelay,
                           bushing_map, sampled_loop)

__all__ = ["LoopParts", "cell_loop_parts", "vertex_loops", "compensation_blocks", "compensation_loop", "bushing_map", "Certificate", "certify",
           "max_certified_drift", "bisect_drift", "max_certified_delay", "max_stable_delay", "blend_from_home", "lyapunov_margins", "certify_passivity", "loop_parts",
           "spectral_radius", "VERDICTS", "verdict_of", "combined_verdict"]


def spectral_radius(a: np.ndarray) -> float:
    """Largest eigenvalue magnitude of a square matrix."""
    return float(np.max(np.abs(np.linalg.eigvals(a)))) if a.size else 0.0


@dataclass(frozen=True)
class LoopParts:
    """The pieces of the compensation loop at one operating pose (SI).

    Attributes
    ----------
    gains : AdmittanceGains
    period : float
        Control period, s.
    controller : control.StateSpace
        Discrete per-leg position controller (``dt = period``), u = K e.
    cylinder : control.StateSpace
        Discrete (ZOH) cylinder with state and outputs ``[extension, extension rate]``.
    leg_jacobian : ndarray (6, 6)
        dl/dq of the secondary at the operating pose.
    bushing_map : ndarray (6, 6)
        T: pose-coordinate deviation -> relative pose in the bushing frame.
    bushing_stiffness, bushing_damping : ndarray (6,)
        Table 2, in the bushing frame.
    delay : int
        Extra samples of measurement delay.
    """

    gains: AdmittanceGains
    period: float
    controller: ct.StateSpace
    cylinder: ct.StateSpace
    leg_jacobian: np.ndarray
    bushing_map: np.ndarray
    bushing_stiffness: np.ndarray
    bushing_damping: np.ndarray
    delay: int = 0


def loop_parts(geometry: StewartGeometry, actuator: Any, bushing_stiffness: np.ndarray, bushing_damping: np.ndarray,
               gains: AdmittanceGains, controller: ct.StateSpace, period: float, secondary_pose: np.ndarray,
               delay: int = 0) -> LoopParts:
    """The loop parts at a secondary pose (6,) in its base frame.

    ``geometry``: the secondary platform's (its leg Jacobian; the loop is the secondary's alone);
    ``actuator``: the cylinder of eq. (16) (``a0 .. b0``), sampled here by ZOH at ``period`` s;
    ``controller``: the discrete per-leg controller, taken in its canonical realisation
    (:func:`synthesis.realisation.canonical_controller`: the certificates do not depend on its state
    coordinates); ``delay``: extra samples of wrench delay.
    """
    return LoopParts(
        gains=gains, period=period, controller=canonical_controller(controller),
        cylinder=cylinder_physical_discrete(actuator, period),
        leg_jacobian=pose_jacobian(geometry, secondary_pose), bushing_map=bushing_map(secondary_pose),
        bushing_stiffness=np.asarray(bushing_stiffness), bushing_damping=np.asarray(bushing_damping), delay=delay)


def cell_loop_parts(cell: Any, controller: ct.StateSpace, secondary_pose: np.ndarray | None = None,
                    gains: AdmittanceGains | None = None, delay: int = 0) -> LoopParts:
    """The compensation loop's parts of a cell (:class:`hexalign.design.cell.Cell`) at a secondary pose
    (default: home) for the rigid-drive LMI certificates and the tuning surrogate; ``delay`` samples of
    wrench delay beyond the bushing sensor's own.

    Raises
    ------
    SensorError
        When the bushing sensor has a filter, or the cell is in shared impedance or predicts the wrench
        over a delay: the secondary's loop alone does not model them (the multibody certificate does,
        and the rigid-drive certificate of the period map).
    """
    sensor = cell.sensors.bushing
    if cell.shared or (cell.wrench_prediction and (sensor.delay_samples or cell.prediction_horizon)):
        what = "shared impedance" if cell.shared else "the wrench prediction"
        raise SensorError(f"{cell.source}: {what} is not in the rigid-drive LMI loop model (the secondary's loop "
                          "alone): certify with hexalign certify (either fidelity: the period map wires it)")
    if sensor.filter_order:
        raise SensorError(f"{cell.source}: the bushing sensor's filter ({sensor.describe()}) is not in the rigid-drive "
                          "loop model: certify on the multibody linearisation (hexalign certify, its default "
                          "fidelity), or set [sensors.bushing] filter_order = 0")
    pose = cell.secondary_home if secondary_pose is None else secondary_pose
    return loop_parts(cell.secondary_geometry, cell.actuator, cell.bushing_stiffness, cell.bushing_damping,
                      gains if gains is not None else cell.gains, controller, cell.period, pose,
                      delay + sensor.delay_samples)


def blend_from_home(workpiece: WorkpieceGeometry, target_pose: np.ndarray, samples: int) -> np.ndarray:
    """Workpiece poses (samples, 6) along the straight blend from home to a target, both ends included."""
    s = np.linspace(0.0, 1.0, samples)[:, None]
    return workpiece.home_pose + s * (np.asarray(target_pose) - workpiece.home_pose)


def secondary_poses_along(workpiece: WorkpieceGeometry, target_pose: np.ndarray, samples: int) -> np.ndarray:
    """Secondary platform poses (samples, 6) along the straight blend from home to a target."""
    return workpiece.platform_poses(blend_from_home(workpiece, target_pose, samples))[1]


def compensation_blocks(parts: LoopParts, gains: AdmittanceGains | None = None) -> dict[str, Any]:
    """The blocks of :func:`synthesis.compensation.sampled_loop` for ``parts`` (six coupled axes),
    with ``gains`` in place of ``parts.gains`` when given."""
    return {"controllers": ControllerBank.of(parts.controller, 6), "cylinders": CylinderBank.of(parts.cylinder, 6),
            "bushing": BushingBlock(np.asarray(parts.bushing_stiffness, dtype=float),
                                    np.asarray(parts.bushing_damping, dtype=float), parts.leg_jacobian,
                                    parts.bushing_map),
            "admittance": AdmittanceBlock.from_gains(gains or parts.gains, parts.period),
            "delay": WrenchDelay(parts.delay, 6)}


def compensation_loop(parts: LoopParts, gains: AdmittanceGains | None = None) -> np.ndarray:
    """State matrix (n, n) of the autonomous sampled compensation loop.

    State: admittance (12), cylinders (6 x 2), controllers (6 x nk), delay line (6 x delay), as
    wired by :func:`synthesis.compensation.sampled_loop`.
    """
    return sampled_loop(**compensation_blocks(parts, gains)).a


def _vertex_factors(delta: float) -> list[tuple[float, float, float]]:
    return [tuple(1 + delta * s for s in signs) for signs in itertools.product((-1, 1), repeat=3)]


def vertex_loops(loop: Any, gains: AdmittanceGains, drift: float
                 ) -> tuple[list[tuple[float, float, float]], list[np.ndarray], list[float]]:
    """The (M, D, K) factors of the drift box's vertices (the nominal alone at zero drift), the loop
    matrices ``loop(gains)`` at them and their spectral radii."""
    factors = [(1.0, 1.0, 1.0)] if drift == 0 else _vertex_factors(drift)
    mats = [loop(gains.scaled(*f)) for f in factors]
    return factors, mats, [spectral_radius(a) for a in mats]


VERDICTS = ("certified", "not stable", "not proven")
"""What a verdict can say: the proof holds (re-checked by numpy); an eigenvalue on or outside the unit
circle shows the loop unstable; or neither: a solver or a re-check failed, so nothing is claimed
either way (docs/readings.md §32)."""


def verdict_of(certified: bool, spectral_radii: list[float]) -> str:
    """The verdict word of a certificate: ``certified``, ``not stable`` (a spectral radius >= 1 among
    ``spectral_radii``) or ``not proven``."""
    if certified:
        return "certified"
    return "not stable" if spectral_radii and max(spectral_radii) >= 1 else "not proven"


def combined_verdict(verdicts: list[str]) -> str:
    """The verdict of several certificates together: certified when all are, not stable when one is,
    otherwise not proven."""
    if all(v == "certified" for v in verdicts):
        return "certified"
    return "not stable" if "not stable" in verdicts else "not proven"


@dataclass(frozen=True)
class Certificate:
    """A stability verdict and what backs it.

    ``claim`` says exactly what is certified; ``reason`` why not, when not.
    ``vertex_spectral_radii`` and ``lmi_margins`` (largest eigenvalue of each vertex
    inequality A^T P A - rho^2 P, relative to ||P|| ||A||^2, in the LMI's coordinates;
    must be below ``-recheck_tolerance(n)``) are the numpy re-checks.
    """

    kind: str
    certified: bool
    claim: str
    reason: str
    drift: float
    decay_rate: float | None
    vertex_spectral_radii: list[float]
    lmi_margins: list[float]
    p_min_eig: float | None
    grid_checked: int
    grid_max_margin: float | None
    solver_status: str
    solve_time_s: float
    extra: dict[str, Any] = field(default_factory=dict)
    verdict: str = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "verdict", verdict_of(self.certified, self.vertex_spectral_radii))

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2, default=float)

    def summary(self) -> str:
        lines = [f"{self.kind}: {self.verdict.upper()}" + (f" (decay rate {self.decay_rate:.9f})" if self.decay_rate else ""),
                 f"  claim: {self.claim}"]
        if self.reason:
            lines.append(f"  reason: {self.reason}")
        radius = (f"worst vertex spectral radius {max(self.vertex_spectral_radii):.9f}, "
                  if self.vertex_spectral_radii else "")
        lines.append(f"  {radius}solver {self.solver_status}, {self.solve_time_s:.2f} s")
        return "\n".join(lines)


def _balancing(a: np.ndarray) -> np.ndarray:
    """Coordinates for an LMI: real Schur vectors of the nominal loop, then diagonal balancing."""
    t, z = sla.schur(a, output="real")
    _, (sc, _) = sla.matrix_balance(t, permute=False, separate=True)
    return z @ np.diag(sc)


def _lyapunov_lmi(mats: list[np.ndarray], rho: float) -> tuple[str, np.ndarray | None]:
    """Common P with I <= P <= kappa I and A^T P A - rho^2 P <= -I for every A, kappa minimised
    (:func:`synthesis.sdp.lyapunov_lmi`).

    Minimising the condition bound kappa keeps the problem bounded and P well
    conditioned, which is what the numpy re-check needs.
    """
    return lyapunov_lmi(mats, rho)


def recheck_tolerance(n: int) -> float:
    """Least margin (relative to ||P|| ||A||^2) the numpy re-check of an n-state LMI must see.

    Forming M = A^T P A - rho^2 P in floating point and computing its largest eigenvalue with a
    backward-stable symmetric solver errs by at most a small multiple of n eps ||A||^2 ||P||
    (Higham, Accuracy and Stability of Numerical Algorithms, 3.5 and 4.2): a margin 100 times
    that bound cannot be rounding. A fixed 1e-9 (the earlier rule) was 10^4 times stricter than
    rounding at 100 states and refused valid certificates whose P is merely large (near the
    delay margin the slow loop needs ||P|| ~ 1e9 with the normalisation I <= P).
    """
    return 100.0 * n * np.finfo(float).eps


def lyapunov_margins(mats: list[np.ndarray], p: np.ndarray, rho: float,
                     norms: list[float] | None = None) -> tuple[float, list[float]]:
    """numpy re-check of a Lyapunov function: min eigenvalue of P and, per matrix, the largest
    eigenvalue of A^T P A - rho^2 P relative to ||P|| (and to max(1, ||A||^2) when the matrices'
    2-norms ``norms`` are given, the scale :func:`recheck_tolerance` is stated in)."""
    p = (p + p.T) / 2
    eig_p = np.linalg.eigvalsh(p)
    scale = float(np.abs(eig_p).max())
    margins = []
    for i, a in enumerate(mats):
        m = a.T @ p @ a - rho**2 * p
        relative = float(np.linalg.eigvalsh((m + m.T) / 2).max() / scale)
        margins.append(relative if norms is None else relative / max(1.0, norms[i] ** 2))
    return float(eig_p.min()), margins


def scaled_lyapunov_check(mats: list[np.ndarray], p: np.ndarray, rho: float) -> tuple[float, float]:
    """Floating-point-aware re-check of a Lyapunov function whose P spans many decades.

    The sign of ``M = A^T P A - rho^2 P`` is checked after the congruence ``S = D^-1 M D^-1``,
    ``D = diag(sqrt(P_ii))`` (a congruence keeps the inertia: S < 0 iff M < 0), against an
    elementwise bound of the rounding made in forming M, ``|E| <= gamma (|A|^T |P| |A| + rho^2 |P|)``
    with ``gamma = (2n + 4) eps / (1 - (2n + 4) eps)`` (Higham, 3.5), moved through the same
    congruence, plus the backward error of the symmetric eigensolver (``10 n eps ||S||``) and of
    the scaling. P > 0 is checked the same way. A relative tolerance against ``||P||`` (as
    :func:`lyapunov_margins` with :func:`recheck_tolerance`) refuses a valid P whose eigenvalues
    span ten decades: its decrease sits below ``n eps ||P||`` in absolute terms although it is far
    above the rounding of the entries it comes from.

    Returns
    -------
    (pmin, worst) : (float, float)
        ``lambda_min(D^-1 P D^-1)`` minus its error bound, and over the matrices the largest
        ``lambda_max(S)`` plus its error bound: the certificate holds when ``pmin > 0`` and
        ``worst < 0``.
    """
    p = (p + p.T) / 2
    n = p.shape[0]
    eps = np.finfo(float).eps
    gamma = (2 * n + 4) * eps / (1 - (2 * n + 4) * eps)
    diag = np.diag(p)
    if not np.all(diag > 0):
        return -np.inf, np.inf
    inv_d = 1.0 / np.sqrt(diag)
    scale = inv_d[:, None] * inv_d[None, :]
    p_s = p * scale
    eig_p = np.linalg.eigvalsh(p_s)
    pmin = float(eig_p.min() - (gamma + 3 * eps) * np.linalg.norm(p_s, "fro") - 10 * n * eps * np.abs(eig_p).max())
    worst = -np.inf
    abs_p = np.abs(p)
    for a in mats:
        m = a.T @ p @ a - rho**2 * p
        s = (m + m.T) / 2 * scale
        bound = gamma * (np.abs(a).T @ abs_p @ np.abs(a) + rho**2 * abs_p) * scale
        eig = np.linalg.eigvalsh(s)
        err = np.linalg.norm(bound, "fro") + 3 * eps * np.linalg.norm(s, "fro") + 10 * n * eps * np.abs(eig).max()
        worst = max(worst, float(eig.max() + err))
    return pmin, worst


def axis_transform(parts: LoopParts) -> tuple[np.ndarray, list[np.ndarray]]:
    """S with x_axis = S x, and the state indices of each pose axis in x_axis.

    The six leg loops are identical SISO systems, so they commute with the leg
    Jacobian: in the coordinates ``(dl/dq)^-1 x_legs`` each pose axis has its own copy
    of the leg loop, driven by its own q_c. The loop then couples the axes only through
    the bushing wrench; with an isotropic bushing and admittance, not at all.
    """
    nk = parts.controller.nstates
    jq_inv = np.linalg.inv(parts.leg_jacobian)
    s = sla.block_diag(np.eye(12), np.kron(jq_inv, np.eye(2)), np.kron(jq_inv, np.eye(nk)),
                       np.eye(6 * parts.delay))
    order, axes = [], []
    for j in range(6):
        idx = [j, 6 + j] + [12 + 2 * j, 12 + 2 * j + 1] + [24 + nk * j + i for i in range(nk)] \
            + [24 + 6 * nk + 6 * d + j for d in range(parts.delay)]
        axes.append(np.arange(len(order), len(order) + len(idx)))
        order += idx
    return s[order], axes


def _components(mats: list[np.ndarray], axes: list[np.ndarray], tol: float = 1e-9) -> list[np.ndarray]:
    """Groups of pose axes the loop couples (entries above tol * ||A|| between their states)."""
    coupled = np.zeros((6, 6), dtype=bool)
    for a in mats:
        scale = np.abs(a).max()
        for i in range(6):
            for j in range(6):
                coupled[i, j] |= i != j and np.abs(a[np.ix_(axes[i], axes[j])]).max() > tol * scale
    count, label = connected_components(csr_matrix(coupled), directed=False)
    return [np.concatenate([axes[i] for i in np.flatnonzero(label == g)]) for g in range(count)]


def _stein(a: np.ndarray, rho: float) -> tuple[str, np.ndarray | None]:
    """P of (A / rho)^T P (A / rho) - P = -I (scipy), for one loop with spectral radius below ``rho``;
    status ``optimal`` when P is finite and symmetric positive definite to the eye, else why not (the
    caller re-checks P with numpy either way)."""
    try:
        p = sla.solve_discrete_lyapunov((a / rho).T, np.eye(a.shape[0]))
    except (np.linalg.LinAlgError, ValueError) as exc:
        return f"Stein equation failed ({exc})", None
    if not np.all(np.isfinite(p)):
        return "Stein equation gave a non-finite P", None
    return cp.OPTIMAL, (p + p.T) / 2


def _certify_block(mats: list[np.ndarray], worst: float,
                   steps: int = 0) -> tuple[float | None, np.ndarray | None, str]:
    """Common P for one block of all vertex matrices: the first decay rate of a ladder that the LMI
    (for one matrix: the Stein equation, then the LMI) and its re-check pass, then ``steps`` bisections
    toward the worst spectral radius (the tightest rate proven, to (1 - worst) / 2^steps)."""
    t = _balancing(mats[0])
    ti = np.linalg.inv(t)
    mats_t = [ti @ a @ t for a in mats]
    reason = ""

    tried: list[str] = []

    def checked(p: np.ndarray | None, rho: float, what: str) -> np.ndarray | None:
        nonlocal reason
        pmin, margins = lyapunov_margins(mats_t, p, rho)
        if pmin > 0 and max(margins) < 0:
            return p
        tried.append(f"{what} at rho = {rho:.9f} solved but the numpy re-check failed "
                     f"(min eig P {pmin:.3g}, worst vertex margin {max(margins):.3g})")
        reason = "; ".join(tried)
        return None

    def attempt(rho: float) -> np.ndarray | None:
        nonlocal reason
        if len(mats_t) == 1:
            # one loop (no drift): its Lyapunov function needs no solver, the Stein equation of A / rho
            # gives it (A^T P A - rho^2 P = -rho^2 I), re-checked like the LMI's; the LMI only when it fails
            status, p = _stein(mats_t[0], rho)
            if status == cp.OPTIMAL and p is not None and checked(p, rho, "Stein equation") is not None:
                return p
            if status != cp.OPTIMAL:
                tried.append(f"Stein equation at rho = {rho:.9f}: {status}")
        status, p = _lyapunov_lmi(mats_t, rho)
        if status != cp.OPTIMAL or p is None:
            tried.append(f"LMI at rho = {rho:.9f}: solver status {status!r}")
            reason = "; ".join(tried)
            return None
        return checked(p, rho, "LMI")

    lo = worst
    for rho in (1 - 0.5 * (1 - worst), 1 - 0.1 * (1 - worst), 1.0):
        p = attempt(rho)
        if p is None:
            lo = rho
            continue
        for _ in range(steps):
            mid = 0.5 * (lo + rho)
            tighter = attempt(mid)
            if tighter is None:
                lo = mid
            else:
                rho, p = mid, tighter
        return rho, (p, t), cp.OPTIMAL  # P in the balanced coordinates of the block, and t
    return None, None, reason


def certify(parts: LoopParts, drift: float = 0.0, grid: int = 3, kind: str | None = None,
            steps: int = 0) -> Certificate:
    """Certify the compensation loop, nominally (``drift=0``) or robustly to M, D, K drift.

    The LMIs are solved per group of coupled pose axes (:func:`axis_transform`), with a
    block-diagonal P; the re-check then uses the full loop matrices, untouched.

    Parameters
    ----------
    parts : LoopParts
    drift : float
        delta: each of M, D, K scaled by a factor in [1 - delta, 1 + delta].
    grid : int
        Points per parameter of the interior grid on which the common P is re-checked.
    steps : int
        Bisections of the decay rate after the first rate that passes (0: that rate; 10 brings it
        within (1 - spectral radius) / 1024 of the tightest rate the LMI proves).
    """
    start = time.perf_counter()
    factors, mats, radii = vertex_loops(lambda g: compensation_loop(parts, g), parts.gains, drift)
    kind = kind or ("nominal" if drift == 0 else "robust")
    claim = ("the nominal sampled loop is exponentially stable with the reported decay rate"
             if drift == 0 else
             f"one quadratic Lyapunov function for all 8 gain sets with M, D, K each scaled by "
             f"1 +- {drift:g}: stable under arbitrary switching among them; re-checked (numpy, not a "
             f"proof) at {grid ** 3} gain sets inside the box")

    def verdict(ok: bool, reason: str, rho=None, margins=(), pmin=None, status="", checked=0,
                grid_margin=None, extra=None) -> Certificate:
        return Certificate(kind, ok, claim, reason, drift, rho, radii, list(margins), pmin, checked,
                           grid_margin, status, time.perf_counter() - start, extra or {})

    worst = max(radii)
    if worst >= 1:
        i = int(np.argmax(radii))
        eig = np.linalg.eigvals(mats[i])
        lam = eig[np.argmax(np.abs(eig))]
        return verdict(False, f"gain set (M, D, K factors) {factors[i]} is unstable: eigenvalue "
                              f"{lam:.6g} (|lambda| = {abs(lam):.9f} >= 1)")
    s, axes = axis_transform(parts)
    s_inv = np.linalg.inv(s)
    mats_axis = [s @ a @ s_inv for a in mats]
    blocks = _components(mats_axis, axes)
    n = mats[0].shape[0]
    p_lmi, w = np.zeros((n, n)), np.zeros((n, n))  # P and x_lmi = w x_axis, block by block
    rho = 0.0
    # blocks equal to rounding (axes with equal gains) share one LMI solve; the re-check below is
    # on the assembled P and the full matrices, so sharing cannot hide a failure
    solved: list[tuple[list[np.ndarray], tuple]] = []
    for idx in blocks:
        sub = [a[np.ix_(idx, idx)] for a in mats_axis]
        scale = max(np.abs(a).max() for a in sub)
        match = next((res for other, res in solved if other[0].shape == sub[0].shape and all(
            np.allclose(x, y, rtol=0, atol=1e-12 * scale) for x, y in zip(other, sub))), None)
        if match is None:
            match = _certify_block(sub, max(spectral_radius(a) for a in sub), steps)
            solved.append((sub, match))
        rho_b, found, why = match
        if rho_b is None:
            return verdict(False, f"pose axes block of {idx.size} states: {why}", status=why)
        p_b, t_b = found
        p_lmi[np.ix_(idx, idx)] = p_b / np.linalg.norm(p_b, 2)
        w[np.ix_(idx, idx)] = np.linalg.inv(t_b)
        rho = max(rho, rho_b)
    # the re-check: every full vertex matrix (couplings the blocks dropped included), in the
    # LMI's coordinates x_lmi = W S x, with a margin far above the rounding of W S A (W S)^-1
    to_lmi = w @ s
    from_lmi = np.linalg.inv(to_lmi)
    mats_lmi = [to_lmi @ a @ from_lmi for a in mats]
    pmin, margins = lyapunov_margins(mats_lmi, p_lmi, rho, [float(np.linalg.norm(a, 2)) for a in mats_lmi])
    cond = float(np.linalg.cond(to_lmi))
    tol = recheck_tolerance(p_lmi.shape[0])
    if pmin <= 0 or max(margins) >= -tol:
        return verdict(False, f"numpy re-check of the assembled P failed (min eig P {pmin:.3g}, worst "
                              f"vertex margin {max(margins):.3g}, needed < {-tol:g})", status="recheck_failed")
    p = p_lmi
    mats = mats_lmi
    grid_margin, checked = None, 0
    if drift > 0 and grid > 1:
        levels = np.linspace(1 - drift, 1 + drift, grid)
        inner = [to_lmi @ compensation_loop(parts, parts.gains.scaled(*f)) @ from_lmi
                 for f in itertools.product(levels, repeat=3)]
        grid_margin = max(lyapunov_margins(inner, p, rho, [float(np.linalg.norm(a, 2)) for a in inner])[1])
        checked = len(inner)
    return verdict(True, "", rho, margins, pmin, cp.OPTIMAL, checked, grid_margin,
                   {"blocks": [int(b.size) for b in blocks], "states": int(p.shape[0]),
                    "transform_condition": cond})


def max_certified_drift(parts: LoopParts, upper: float = 0.9, tol: float = 0.005) -> float:
    """Largest drift delta (to ``tol``) for which :func:`certify` certifies, by bisection."""
    return bisect_drift(lambda delta: certify(parts, delta, grid=1).certified, upper, tol)


def bisect_drift(certified: Any, upper: float = 0.9, tol: float = 0.005) -> float:
    """Largest drift delta in [0, ``upper``] (to ``tol``) with ``certified(delta)`` true, by bisection
    (0 when not even the nominal loop is certified)."""
    lo, hi = 0.0, upper
    if not certified(0.0):
        return 0.0
    if certified(hi):
        return hi
    while hi - lo > tol:
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if certified(mid) else (lo, mid)
    return lo


def max_certified_delay(parts: LoopParts, drift: float = 0.0, limit: int = 50) -> tuple[int, Certificate | None]:
    """Largest number of extra measurement-delay samples d (<= ``limit``, beyond ``parts.delay``) for
    which the robust certificate at ``drift`` holds for every extra delay 0..d, and the first failing
    certificate.

    The delay enters as a line of d wrench samples in front of the admittance (state augmentation).
    Returns -1 when the undelayed loop is not certified.
    """
    import dataclasses  # noqa: PLC0415

    for d in range(limit + 1):   # beyond the parts' own delay (the sensor's)
        cert = certify(dataclasses.replace(parts, delay=parts.delay + d), drift, grid=1)
        if not cert.certified:
            return d - 1, cert
    return limit, None


def max_stable_delay(parts: LoopParts, drift: float = 0.0, limit: int = 50) -> int:
    """Largest extra wrench delay d (<= ``limit``, beyond ``parts.delay``) for which every drift vertex of
    the loop is stable (spectral radius < 1) at every extra delay 0..d: the eigenvalue boundary a
    certified delay margin (:func:`max_certified_delay`) is measured against; -1 when the undelayed
    loop is not stable."""
    import dataclasses  # noqa: PLC0415

    stable = -1
    for d in range(limit + 1):
        delayed = dataclasses.replace(parts, delay=parts.delay + d)
        if max(vertex_loops(lambda g: compensation_loop(delayed, g), delayed.gains, drift)[2]) >= 1:
            break
        stable = d
    return stable


def certify_passivity(gains: AdmittanceGains, drift: float = 0.0) -> Certificate:
    """KYP certificate that the continuous admittance dF -> q_c' is passive at every drift vertex.

    LMI: P > 0, A^T P + P A <= 0, P B = C^T (the map has no feedthrough).
    """
    start = time.perf_counter()
    factors = [(1.0, 1.0, 1.0)] if drift == 0 else _vertex_factors(drift)
    margins, status = [], ""
    for f in factors:
        sys = admittance_ss(gains.scaled(*f))
        a, b = np.asarray(sys.A), np.asarray(sys.B)
        c = np.asarray(sys.C)[6:]   # q_c'
        p = cp.Variable((12, 12), symmetric=True)
        prob = cp.Problem(cp.Minimize(0), [p >> 1e-9 * np.eye(12), (a.T @ p + p @ a + (a.T @ p + p @ a).T) / 2 << 0,
                                           p @ b == c.T])
        status = solve_clarabel(prob)
        if status != cp.OPTIMAL:
            return Certificate("passivity", False, "dF -> q_c' passive (KYP)", f"solver status {status!r} at {f}",
                               drift, None, [], margins, None, 0, None, status, time.perf_counter() - start)
        pv = (p.value + p.value.T) / 2
        scale = np.linalg.norm(pv, 2)
        lyap = np.linalg.eigvalsh((a.T @ pv + pv @ a + (a.T @ pv + pv @ a).T) / 2).max() / scale
        eq = np.abs(pv @ b - c.T).max()
        margins.append(float(lyap))
        if np.linalg.eigvalsh(pv).min() <= 0 or lyap > 1e-9 or eq > 1e-6:
            return Certificate("passivity", False, "dF -> q_c' passive (KYP)",
                               f"numpy re-check failed at {f}: min eig P {np.linalg.eigvalsh(pv).min():.3g}, "
                               f"Lyapunov {lyap:.3g}, |PB - C^T| {eq:.3g}", drift, None, [], margins, None, 0,
                               None, status, time.perf_counter() - start)
    return Certificate("passivity", True, f"the continuous admittance dF -> q_c' is passive (KYP) at "
                       f"every vertex of the +-{drift:g} drift box", "", drift, None, [], margins, None, 0,
                       None, status, time.perf_counter() - start)
