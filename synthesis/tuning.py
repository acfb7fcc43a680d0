"""Certified tuning of the diagonal admittance gains M, D, K (paper Sect. 5).

Goal: the largest worst-case suppression of the internal force over the disturbance seeds, per
pose axis, with the compensation loop certified robust to the ``+-delta`` gain drift.

Method and why
--------------
- **Surrogate.** In pose coordinates the secondary's six leg loops are the same SISO loop P(z)
  (controller and cylinder), since ``l = P l_c`` and ``l_c = J (q_c + Delta q)`` give
  ``J^-1 l = P (q_c + Delta q)`` at any pose; the bushing is isotropic per group, so each pose
  axis closes its own loop ``F = -(k_b P_pos + d_b P_vel)(q_c + Delta q)``, ``q_c = A_j(z) F``
  (exact at home; off home the rotation axes couple through the Euler-rate matrix). The
  surrogate runs this sampled SISO loop on the design's own seeded asynchrony draws and returns
  ``1 - mean|F| / mean|F without admittance|`` per seed: the time-domain quantity of Table 7,
  not a frequency-domain proxy, at ~10 ms a seed set. It is validated against the nonlinear
  loop by :func:`tune` itself (the campaign on the tuned gains) and by the tests.
- **Robustness margin inside the search.** Each candidate must keep the SISO loop stable at all
  8 drift vertices and its sensitivity ``|1 / (1 + L)|`` below ``1 / modulus_margin`` (a
  distance of at least ``modulus_margin`` from -1 on the Nyquist plot): without it the
  optimum sits on the stability boundary, where the lightly damped admittance mode amplifies
  the fast part of the asynchrony and the certificate's LMI becomes ill-conditioned.
- **Optimizer.** The objective is the minimum over seeds of mean absolute values of a simulated
  response: nonsmooth, cheap, three variables per axis. A gradient NLP (CasADi/IPOPT) would need
  a smooth surrogate of a max-min and of the margin; a derivative-free simplex in log-gains
  (scipy Nelder-Mead, bounded to a box around the starting gains) is the right tool for three
  variables. cvxpy enters where it is exact: the final robust LMI certificate
  (:func:`synthesis.certificate.certify`, numpy re-check), which the caller requires before the
  gains are accepted.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Callable, Sequence

import control as ct
import numpy as np
from scipy import optimize

from ..models.errors import HexalignError
from .admittance import AdmittanceGains
from .compensation import AdmittanceBlock, BushingBlock, ControllerBank, CylinderBank, WrenchDelay, sampled_loop

__all__ = ["TUNED_GAIN_RTOL", "TUNED_SUPPRESSION_ATOL", "TuningError", "AxisLoop", "axis_loops", "surrogate_suppression", "position_response", "axis_margins",
           "TuningResult", "tune_gains"]

AXES = ("x", "y", "z", "phi", "theta", "psi")

# What a re-tune may move on another machine (docs/readings.md §32). The simplex stops at its evaluation
# budget, not at its tolerances, so its path, and the gains it ends on, follow the surrogate's last bits;
# relative noise of 1e-12 .. 1e-10 on every objective and margin evaluation left the gains unchanged,
# 1e-8 moved them by up to 1.4e-3, 1e-6 by up to 0.53, while the predicted worst-seed suppression
# moved by at most 0.04 points. Gains are compared within 1 %, the predicted suppression within 0.05
# points; what a user relies on is that the re-tuned gains are certified and validated, which ``tune``
# requires before it writes them.
TUNED_GAIN_RTOL = 1e-2
TUNED_SUPPRESSION_ATOL = 5e-4


class TuningError(HexalignError):
    """A tuning request that cannot be run (bad bounds, margin, or no stable start)."""


@dataclass(frozen=True)
class AxisLoop:
    """The per-axis pieces (SI): per-leg controller and cylinder (discrete), bushing k and d."""

    controller: tuple[np.ndarray, ...]   # (A, B, C, D)
    cylinder: tuple[np.ndarray, ...]     # (A, B): state [extension, rate]
    stiffness: float
    damping: float
    period: float

    @cached_property
    def blocks(self) -> dict[str, Any]:
        """The controller, cylinder and bushing blocks of this axis (J = T = 1), for
        :func:`synthesis.compensation.sampled_loop`."""
        return {"controllers": ControllerBank.of(self.controller, 1), "cylinders": CylinderBank.of(self.cylinder, 1),
                "bushing": BushingBlock.axis(self.stiffness, self.damping)}


def axis_loops(controller: ct.StateSpace, cylinder: ct.StateSpace, bushing_stiffness: np.ndarray,
               bushing_damping: np.ndarray, period: float) -> list[AxisLoop]:
    """The six axis loops of a design's compensation loop (translation x, y, z; rotation)."""
    ctrl = tuple(np.asarray(m, dtype=float) for m in (controller.A, controller.B, controller.C, controller.D))
    cyl = (np.asarray(cylinder.A, dtype=float), np.asarray(cylinder.B, dtype=float))
    return [AxisLoop(ctrl, cyl, float(bushing_stiffness[j]), float(bushing_damping[j]), period) for j in range(6)]


def _admittance(loop: AxisLoop, gains: Sequence[float]) -> AdmittanceBlock:
    """The one-axis admittance block of ``gains`` (mass, damping, stiffness; SI)."""
    return AdmittanceBlock.discretise(*gains, loop.period)


def _closed_loop(loop: AxisLoop, gains: Sequence[float] | AdmittanceBlock | None,
                 delay: int = 0) -> tuple[np.ndarray, ...]:
    """(A, B, C_force, C_error) of the sampled axis loop (:func:`synthesis.compensation.sampled_loop`
    with one axis), input Delta q; state [admittance(2), cylinder(2), controller, wrench delay line(delay)].
    ``gains`` (or their admittance block) None: no admittance (q_c = 0). C_error picks q_c (add Delta q
    for the mismatch the bushing sees)."""
    admittance = gains if gains is None or isinstance(gains, AdmittanceBlock) else _admittance(loop, gains)
    sl = sampled_loop(**loop.blocks, admittance=admittance, delay=WrenchDelay(delay, 1))
    return sl.a, sl.b, sl.c_force, sl.c_error


def _respond(a: np.ndarray, b: np.ndarray, c: np.ndarray, inputs: np.ndarray) -> np.ndarray:
    """Output (N, S) of x+ = A x + B u, y = C x from rest, for S input columns (N, S)."""
    x = np.zeros((a.shape[0], inputs.shape[1]))
    out = np.empty_like(inputs)
    for k in range(inputs.shape[0]):
        out[k] = c[0] @ x
        x = a @ x + b * inputs[k]
    return out


def surrogate_suppression(loop: AxisLoop, gains: tuple[float, float, float], asynchrony: np.ndarray,
                          without: np.ndarray | None = None, delay: int = 0) -> np.ndarray:
    """Suppression (S,) of one axis on S asynchrony series (N, S) of that axis (m or rad).

    ``without``: mean |F| (S,) without admittance, when already known; ``delay``: samples of
    wrench-measurement delay in front of the admittance.
    """
    a, b, c, _ = _closed_loop(loop, gains, delay)
    with_ = np.mean(np.abs(_respond(a, b, c, asynchrony)), axis=0)
    if without is None:
        a0, b0, c0, _ = _closed_loop(loop, None)
        without = np.mean(np.abs(_respond(a0, b0, c0, asynchrony)), axis=0)
    return 1.0 - with_ / without


def position_response(loop: AxisLoop, frequencies: np.ndarray) -> np.ndarray:
    """B(e^{jwT}) (W,): the bushing wrench per unit secondary command through the position loop
    (F = -B (q_c + Delta q)); it does not depend on the admittance gains."""
    a, b, c, _ = _closed_loop(loop, None)
    z = np.exp(1j * frequencies * loop.period)
    resolvent = np.linalg.solve(z[:, None, None] * np.eye(a.shape[0]) - a, np.broadcast_to(b, (z.size,) + b.shape))
    return -(c @ resolvent)[:, 0, 0]


def axis_margins(loop: AxisLoop, gains: tuple[float, float, float], drift: float,
                 frequencies: np.ndarray, delays: Sequence[int] = (0,),
                 response: np.ndarray | None = None) -> tuple[float, float]:
    """Worst spectral radius and worst sensitivity peak of one axis loop over the drift vertices
    and the given wrench delays (samples).

    The sensitivity ``1 / (1 + z^-d A(z) B(z))`` is the map Delta q -> q_c + Delta q (the mismatch
    the bushing sees); A is the ZOH admittance, B :func:`position_response` (pass it when known).
    """
    radius, peak = 0.0, 0.0
    z = np.exp(1j * frequencies * loop.period)
    b_resp = position_response(loop, frequencies) if response is None else response
    vertices = list(itertools.product((1 - drift, 1 + drift), repeat=3)) if drift > 0 else [(1.0, 1.0, 1.0)]
    for f in vertices:
        block = _admittance(loop, tuple(g * s for g, s in zip(gains, f)))
        adm = block.frequency_response(z)
        for delay in delays:
            a, *_ = _closed_loop(loop, block, delay)
            radius = max(radius, float(np.max(np.abs(np.linalg.eigvals(a)))))
            if radius >= 1.0:
                return radius, np.inf
            peak = max(peak, float(np.max(1.0 / np.abs(1.0 + z ** (-delay) * adm * b_resp))))
    return radius, peak


@dataclass
class TuningResult:
    """Tuned gains and the evidence per axis (SI gains)."""

    gains: AdmittanceGains
    start: AdmittanceGains
    predicted_worst: np.ndarray          # (6,) surrogate worst-seed suppression, tuned
    predicted_worst_start: np.ndarray    # (6,) the same for the starting gains
    sensitivity_peak: np.ndarray         # (6,) worst over the drift vertices
    spectral_radius: np.ndarray          # (6,)
    evaluations: int
    wall_time: float
    info: dict[str, Any] = field(default_factory=dict)


def tune_gains(loops: list[AxisLoop], start: AdmittanceGains, asynchrony: np.ndarray, drift: float = 0.05,
               modulus_margin: float = 0.5, box: float = 30.0, max_evaluations: int = 150,
               min_delay: int = 0, progress: Callable[[str], None] | None = None) -> TuningResult:
    """Maximize each axis's worst-seed surrogate suppression subject to the drift-robust margins.

    Parameters
    ----------
    loops : list of AxisLoop (6)
    start : AdmittanceGains
        Starting gains (the design's); the search box is ``start / box .. start * box``.
    asynchrony : ndarray (N, S, 6)
        The design's asynchrony draws, S seeds (m, rad).
    drift : float
        Relative gain drift every candidate must tolerate (all 8 vertices).
    modulus_margin : float
        Least distance of the loop's Nyquist curve from -1 (0 < margin < 1).
    max_evaluations : int
        Simplex evaluations per axis.
    min_delay : int
        The margins must hold with every wrench-measurement delay of 0 .. ``min_delay`` samples.

    Raises
    ------
    TuningError
        Bad margin, delay or box, or an axis on which the search finds no gains that meet the margin
        (a start outside it is allowed: the penalty leads the simplex back).
    """
    if not 0 < modulus_margin < 1:
        raise TuningError(f"modulus_margin must be in (0, 1), got {modulus_margin}")
    if min_delay < 0:
        raise TuningError(f"min_delay must be >= 0 samples, got {min_delay}")
    if not box > 1:
        raise TuningError(f"box must be > 1 (the search spans start/box .. start*box), got {box}")
    start_time = time.perf_counter()
    freqs = np.logspace(-2, np.log10(np.pi / loops[0].period) - 1e-3, 300)
    tuned = [np.array([start.mass[j], start.damping[j], start.stiffness[j]]) for j in range(6)]
    worst, worst0, peaks, radii = np.zeros(6), np.zeros(6), np.zeros(6), np.zeros(6)
    evaluations = 0
    delays = tuple(range(min_delay + 1))
    for j, loop in enumerate(loops):
        base = tuned[j]
        series = asynchrony[:, :, j]
        a0, b0, c0, _ = _closed_loop(loop, None)
        without = np.mean(np.abs(_respond(a0, b0, c0, series)), axis=0)
        limit = 1.0 / modulus_margin
        response = position_response(loop, freqs)

        def cost(log_factor: np.ndarray) -> float:
            gains = tuple(base * np.exp(log_factor))
            radius, peak = axis_margins(loop, gains, drift, freqs, delays, response)
            if radius >= 1.0 or peak > limit:
                return 1.0 + min(peak - limit, 10.0) if np.isfinite(peak) else 12.0
            return -float(np.min(surrogate_suppression(loop, gains, series, without)))

        c_start = cost(np.zeros(3))
        bound = np.log(box)
        res = optimize.minimize(cost, np.zeros(3), method="Nelder-Mead",
                                bounds=[(-bound, bound)] * 3,
                                options={"maxfev": max_evaluations, "xatol": 1e-3, "fatol": 1e-5,
                                         "initial_simplex": np.vstack([np.zeros(3), -0.7 * np.eye(3)])})
        evaluations += res.nfev
        if min(res.fun, c_start) > 0:
            raise TuningError(f"axis {AXES[j]}: no gains within x/{box:g} .. x{box:g} of the start meet the "
                              f"drift-robust margin (modulus margin {modulus_margin:g} at +-{drift:g} drift, "
                              f"delays up to {min_delay} samples); lower the margin or the delay, or widen the box")
        best = res.x if res.fun <= c_start else np.zeros(3)
        tuned[j] = base * np.exp(best)
        worst[j] = -min(res.fun, c_start)
        worst0[j] = float(np.min(surrogate_suppression(loop, tuple(base), series, without)))
        radii[j], peaks[j] = axis_margins(loop, tuple(tuned[j]), drift, freqs, delays, response)
        if progress:
            progress(f"axis {AXES[j]}: worst-seed suppression {worst0[j] * 100:.2f} % -> {worst[j] * 100:.2f} % "
                     f"(surrogate), sensitivity peak {peaks[j]:.2f}")
    gains = AdmittanceGains(np.array([t[0] for t in tuned]), np.array([t[1] for t in tuned]),
                            np.array([t[2] for t in tuned]))
    return TuningResult(gains, start, worst, worst0, peaks, radii, evaluations, time.perf_counter() - start_time,
                        {"drift": drift, "modulus_margin": modulus_margin, "box": box, "min_delay": min_delay})
