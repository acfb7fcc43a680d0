"""Stability of a sampled loop while the drift switches its gains (docs/readings.md §40).

The drift schedule of the simulation (:func:`verify.disturbance.drift_schedule`) holds the M, D, K
factors and makes them jump, once per segment, to a new point anywhere in the box: the largest change
per sample is the box's whole width, so a parameter-dependent Lyapunov function for *slowly* varying
gains has nothing to work with; what the schedule does bound is how often it jumps. Two proofs, tried
in this order, from Lyapunov functions of the frozen loops (each re-checked by the caller's numpy check):

- **common quadratic**: one P with ``A_i^T P A_i < rho^2 P`` for every gain set: stable under arbitrary
  switching (any rate, any dwell);
- **average dwell time** (Hespanha and Morse 1999, in discrete time): each gain set i with its own
  ``P_i`` (``A_i^T P_i A_i < rho^2 P_i``) and ``mu = max_(i != j) lambda_max(P_j, P_i)`` (the most one
  function can exceed another). A schedule with at most ``N0 + k / tau_a`` jumps in any k samples keeps
  ``V_(sigma_k)(x_k) <= mu^N0 (mu^(1/tau_a) rho^2)^k V_(sigma_0)(x_0)``: exponentially stable at the rate
  ``rho mu^(1 / (2 tau_a))`` when ``tau_a > ln mu / (-2 ln rho)``.

The functions here take the matrices and the Lyapunov functions' solver from the caller (the multibody
certificate's Stein equations) and return the claim with its numbers, never a claim the numbers do not
carry.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable

import numpy as np
import scipy.linalg as sla

__all__ = ["SwitchingRate", "common_rate", "mode_change", "bounded_by", "certify_switching", "recheck_switching"]


@dataclass(frozen=True)
class SwitchingRate:
    """How the drift moves the gains.

    Attributes
    ----------
    largest_step : float
        The largest change of an M, D or K factor from one sample to the next (a fraction of the
        nominal; ``2 delta`` for a schedule that jumps across the box).
    dwell : float or None
        Average dwell time tau_a, samples: at most ``chatter + k / dwell`` jumps in any k samples.
        None: arbitrary switching (a jump at every sample).
    chatter : int
        N0, the jumps a window may have beyond ``k / dwell``.
    """

    largest_step: float
    dwell: float | None = None
    chatter: int = 0

    def describe(self) -> str:
        """The rate in words, e.g. ``at most 2 + k/400 jumps in any k samples, each up to 0.1``."""
        if self.dwell is None:
            return f"a jump at any sample (arbitrary switching), each up to {self.largest_step:g} of a factor"
        return (f"at most {self.chatter} + k/{self.dwell:g} jumps in any k samples (average dwell "
                f"{self.dwell:g} samples), each up to {self.largest_step:g} of a factor per sample")


def common_rate(mats: list[np.ndarray], p: np.ndarray) -> float:
    """The decay rate one P proves for every matrix: ``max_i ||L^T A_i L^-T||_2`` with ``P = L L^T``
    (inf when P is not positive definite). Below 1: a common quadratic Lyapunov function (the caller
    re-checks it)."""
    try:
        low = np.linalg.cholesky((p + p.T) / 2)
    except np.linalg.LinAlgError:
        return float("inf")
    return max(float(np.linalg.norm(sla.solve_triangular(low, a.T @ low, lower=True).T, 2)) for a in mats)


def mode_change(ps: list[np.ndarray]) -> float:
    """mu = max over ordered pairs i != j of ``lambda_max(P_j, P_i)`` = max_x x^T P_j x / x^T P_i x.

    Each generalised eigenvalue is computed by ``scipy.linalg.eigh`` (Cholesky of P_i, backward stable)
    and raised by a bound of its rounding, ``100 n eps cond(P_i)`` relative, so the mu returned is not
    below the true one (mu only ever makes the dwell needed longer).
    """
    stack = np.array(ps)
    return max([1.0] + [_exceedance(i, stack) for i in range(len(ps))])


def _exceedance(i: int, stack: np.ndarray) -> float:
    """max over j != i of ``lambda_max(P_j, P_i)``, raised by its rounding bound (:func:`mode_change`)."""
    pi, n = stack[i], stack.shape[1]
    eig_i = np.linalg.eigvalsh(pi)
    slack = 1 + 100 * n * np.finfo(float).eps * eig_i.max() / eig_i.min()
    w = sla.solve_triangular(np.linalg.cholesky(pi), np.eye(n), lower=True)     # L_i^-1
    pencil = w @ np.delete(stack, i, axis=0) @ w.T                               # L_i^-1 P_j L_i^-T
    return float(np.linalg.eigvalsh((pencil + pencil.transpose(0, 2, 1)) / 2)[:, -1].max() * slack)


def _dominates(mu: float, pi: np.ndarray, pj: np.ndarray) -> bool:
    """Whether ``mu P_i - P_j`` is positive definite, proven by one Cholesky factorisation: after the exact
    congruence by powers of two near ``diag(P_i)^-1/2``, the matrix is shifted down by c, twice a bound of
    the rounding of forming it (2.01 eps (|mu P_i| + |P_j|), Frobenius) and of the factorisation
    (``gamma_(n+1) / (1 - gamma_(n+1))`` times its trace, Higham Thm 10.3 with Cauchy-Schwarz); a completed
    factorisation of the shifted matrix then leaves at least c / 2 of its smallest eigenvalue. False when
    it does not complete (the caller falls back to the eigenvalues)."""
    n = pi.shape[0]
    eps = np.finfo(float).eps
    gamma = (n + 1) * eps / (1 - (n + 1) * eps)
    d = 2.0 ** -np.round(0.5 * np.log2(np.diag(pi)))
    if not (np.all(np.isfinite(d)) and np.all(np.diag(pi) > 0)):
        return False
    a, b = mu * (pi * d[:, None] * d[None, :]), pj * d[:, None] * d[None, :]
    s = a - b
    c = 2 * (gamma / (1 - gamma) * float(np.abs(np.diag(s)).sum()) + 2.01 * eps * float(np.linalg.norm(np.abs(a) + np.abs(b)))
             + eps * float(np.abs(np.diag(s)).max()))
    try:
        np.linalg.cholesky(s - c * np.eye(n))
    except np.linalg.LinAlgError:
        return False
    return True


def bounded_by(mu: float, ps: list[np.ndarray]) -> bool:
    """Whether ``P_j <= mu P_i`` for every ordered pair i != j (a stored :func:`mode_change` re-checked):
    each pair by one Cholesky factorisation with its rounding bound (:func:`_dominates`), and a row whose
    pair is too close to call by :func:`mode_change`'s eigenvalues, which must not exceed ``mu``."""
    stack = np.array(ps)
    for i, pi in enumerate(ps):
        if not all(_dominates(mu, pi, pj) for j, pj in enumerate(ps) if j != i) and not _exceedance(i, stack) <= mu:
            return False
    return True


def certify_switching(mats: list[np.ndarray], factors: list[tuple[float, float, float]], nominal: int,
                      radius: float, rate: SwitchingRate,
                      lyapunov: Callable[[np.ndarray, float], np.ndarray | None],
                      check: Callable[[list[np.ndarray], np.ndarray, float], bool]
                      ) -> tuple[dict[str, Any], list[np.ndarray]]:
    """The switching claim for the loop at the gain sets ``factors`` (every vertex of the drift box and the
    interior points the caller chose), switched at ``rate``.

    Parameters
    ----------
    mats : list of ndarray (n, n)
        The loop's matrix at each gain set, in the coordinates of the proof.
    factors : list of (float, float, float)
        The gain sets' M, D, K factors (reported).
    nominal : int
        Index of the nominal gain set (its Lyapunov function is the first candidate for a common one).
    radius : float
        The largest spectral radius of ``mats`` (< 1).
    rate : SwitchingRate
    lyapunov : callable
        ``lyapunov(A, rho) -> P`` with ``A^T P A < rho^2 P`` (or None).
    check : callable
        ``check(mats, P, rho) -> bool``: the numpy re-check that P proves rate rho for every matrix.

    Returns
    -------
    claim : dict
        ``certified``, ``kind`` (``common quadratic``, ``average dwell time`` or ``none``), ``text`` (the claim
        or the reason, with its numbers), ``decay_rate`` (per sample under the switching, or None),
        ``mode_rate`` (rho of the frozen gain sets' functions), ``mu``, ``required_dwell_samples``,
        ``dwell_samples``, ``chatter``, ``largest_step``, ``common_rate`` (the best rate a common candidate
        reached), ``gain_sets``.
    lyapunov_functions : list of ndarray (n, n)
        What the claim rests on, in the coordinates of ``mats``: the common P, or each gain set's P_i in
        the order of ``mats`` (for an independent re-check); empty when nothing is claimed.
    """
    out: dict[str, Any] = {"certified": False, "kind": "none", "decay_rate": None, "mode_rate": None, "mu": None,
                           "required_dwell_samples": None, "dwell_samples": rate.dwell, "chatter": rate.chatter,
                           "largest_step": rate.largest_step, "common_rate": None,
                           "gain_sets": [list(map(float, f)) for f in factors]}
    for gap in (0.05, 0.25, 0.5):           # a common function: the looser the rate, the likelier
        rho = 1 - gap * (1 - radius)
        p0 = lyapunov(mats[nominal], rho)
        if p0 is None:
            continue
        common = common_rate(mats, p0)
        out["common_rate"] = common if out["common_rate"] is None else min(out["common_rate"], common)
        proven = min(1.0, common * (1 + 1e-9))
        if common < 1 and check(mats, p0, proven):
            out.update(certified=True, kind="common quadratic", decay_rate=proven, text=_common_text(len(mats), proven))
            return out, [p0]
    best: dict[str, Any] | None = None
    for gap in (0.5, 0.25, 0.05):           # a dwell time: tighter rates keep the functions closer (smaller mu)
        rho = 1 - gap * (1 - radius)
        ps = [lyapunov(a, rho) for a in mats]
        if any(p is None or not check([a], p, rho) for a, p in zip(mats, ps)):
            continue
        mu = mode_change(ps)
        need = float(np.log(mu) / (-2 * np.log(rho)))
        effective = None if rate.dwell is None or rate.dwell <= need else float(rho * mu ** (1 / (2 * rate.dwell)))
        if best is None or need < best["required_dwell_samples"]:
            best = {"mode_rate": rho, "mu": mu, "required_dwell_samples": need, "decay_rate": effective}
            functions = ps
        if effective is not None:
            break
    no_common = _no_common(out["common_rate"])
    if best is None:
        out["text"] = (f"switching: not proven: {no_common}, and the frozen gain sets' Lyapunov functions did not "
                       "pass the re-check at a common rate")
        return out, []
    out.update(best)
    if best["decay_rate"] is None:
        out["text"] = (f"switching: not proven at the schedule's rate ({rate.describe()}): {no_common}; "
                       f"{_dwell_text(len(mats), best)}, which the schedule does not keep")
        return out, []
    out.update(certified=True, kind="average dwell time", text=_dwell_claim(len(mats), rate, best, out["common_rate"]))
    return out, functions


def _common_text(gain_sets: int, proven: float) -> str:
    return (f"switching: a common quadratic Lyapunov function for all {gain_sets} gain sets "
            f"(rate {proven:.6f} per sample): stable under arbitrary switching, at any rate")


def _no_common(common: float | None) -> str:
    return ("no common quadratic Lyapunov function was found (the nominal loop's gives "
            + (f"rate {common:.3f} at best" if common is not None else "none") + ")")


def _dwell_text(gain_sets: int, best: dict[str, Any]) -> str:
    return (f"each of the {gain_sets} gain sets has its own (rate {best['mode_rate']:.6f}), and none exceeds "
            f"another by more than mu = {best['mu']:.4g}, so an average dwell of "
            f"{best['required_dwell_samples']:.1f} samples suffices")


def _dwell_claim(gain_sets: int, rate: SwitchingRate, best: dict[str, Any], common: float | None) -> str:
    return (f"switching: stable under the drift schedule's switching ({rate.describe()}) at rate "
            f"{best['decay_rate']:.6f} per sample (average dwell time: {_no_common(common)}; "
            f"{_dwell_text(gain_sets, best)}; the schedule dwells {rate.dwell:g}), with at most "
            f"mu^(N0/2) = {best['mu'] ** (rate.chatter / 2):.3g} of transient growth from the jumps")


def recheck_switching(mats: list[np.ndarray], factors: list[tuple[float, float, float]], rate: SwitchingRate,
                      claim: dict[str, Any], functions: list[np.ndarray],
                      check: Callable[[list[np.ndarray], np.ndarray, float], bool],
                      radii: list[float] | None = None) -> dict[str, Any] | None:
    """A stored certified switching claim (:func:`certify_switching`'s dict and functions) re-checked for
    ``mats`` (the loop at the gain sets ``factors``, in the proof's coordinates) switched at ``rate``: the
    claim rebuilt from the numbers that re-check (its text and rates written here, as the search writes
    them, never read from the store), or None.

    A common quadratic claim: its one P passes ``check`` at the claimed rate for every matrix. An average
    dwell time claim: each P_i passes ``check`` at the mode rate for its own matrix, the stored mu must bound
    every pair of P_i (:func:`bounded_by`), and the dwell it needs (recomputed) must be shorter than the
    schedule's; the rate under the switching is recomputed from them. What the claim reports of the search
    (``common_rate``, the best rate a common candidate reached, in the text of a dwell claim) is carried over,
    not re-checked (a finite number or None). ``radii`` (the spectral radii of ``mats``) must lie below the
    rate each function proves.
    """
    radius = max(radii) if radii else 0.0
    out: dict[str, Any] = {"certified": True, "kind": "none", "decay_rate": None, "mode_rate": None, "mu": None,
                           "required_dwell_samples": None, "dwell_samples": rate.dwell, "chatter": rate.chatter,
                           "largest_step": rate.largest_step, "common_rate": None,
                           "gain_sets": [list(map(float, f)) for f in factors]}
    try:
        if (claim["certified"] is not True or claim["gain_sets"] != out["gain_sets"]
                or claim["dwell_samples"] != rate.dwell or claim["chatter"] != rate.chatter
                or claim["largest_step"] != rate.largest_step):
            return None
        if any(p.shape != mats[0].shape or not np.all(np.isfinite(p)) for p in functions):
            return None
        common = claim["common_rate"]
        out["common_rate"] = None if common is None else float(common)
        if out["common_rate"] is not None and not np.isfinite(out["common_rate"]):
            return None
        if claim["kind"] == "common quadratic":
            rho = float(claim["decay_rate"])
            if not (len(functions) == 1 and radius < rho <= 1.0 and check(mats, functions[0], rho)):
                return None
            out.update(kind="common quadratic", decay_rate=rho, text=_common_text(len(mats), rho))
            return out
        if claim["kind"] != "average dwell time" or len(functions) != len(mats) or rate.dwell is None:
            return None
        rho = float(claim["mode_rate"])
        if not (radius < rho < 1) or not all(check([a], p, rho) for a, p in zip(mats, functions)):
            return None
        mu = float(claim["mu"])
        if not (np.isfinite(mu) and mu >= 1 and bounded_by(mu, functions)):
            return None
        need = float(np.log(mu) / (-2 * np.log(rho)))
        if not rate.dwell > need:
            return None
        best = {"mode_rate": rho, "mu": mu, "required_dwell_samples": need,
                "decay_rate": float(rho * mu ** (1 / (2 * rate.dwell)))}
        out.update(best, kind="average dwell time", text=_dwell_claim(len(mats), rate, best, out["common_rate"]))
        return out
    except (KeyError, TypeError, ValueError, np.linalg.LinAlgError):
        return None
