"""The per-leg H-infinity position controller of a design: synthesis, cross-check, sampling.

:func:`synthesize` is the public entry point (``hexalign.synthesize``): H-infinity mixed
sensitivity of the cylinder G(s) with the design's weights by ``method`` (LMI or Riccati),
the other route as cross-check, the controller discretised at the control period with the
margins of the sampled loop, and the recovery from the design's leg step.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import control as ct
import numpy as np

from . import controller_cache
from .problem import position_problem
from .design.spec import Design
from .synthesis.hinf import HinfError, HinfResult, closed_loop, hinf_norm, mixed_sensitivity
from .synthesis.plant import mixed_sensitivity_plant
from .synthesis.position_loop import DiscreteController, discretize, output_step_recovery
from .verify.files import JsonResult

__all__ = ["SynthesisResult", "synthesize", "discrete_controller"]

METHODS = ("lmi", "riccati")


@dataclass(frozen=True)
class SynthesisResult(JsonResult):
    """The per-leg position controller of a design and the evidence for it.

    Attributes
    ----------
    hinf : HinfResult
        The synthesis by ``method`` along the design's route (gamma, solver status, notes): on the
        ZOH-sampled problem with a discrete controller (``at-control-rate``), or continuous
        (``continuous-tustin``).
    cross_check : HinfResult or None
        The other route; None when it refused the problem (``cross_check_error`` says why).
    cross_check_error : str
    sampled : DiscreteController
        The controller at the control period (discretised by Tustin on the continuous route) and the
        sampled loop's margins.
    recovery_time : float
        s, until the design's leg step is back within the leg-length spec.
    recovery_final_error : float
        m, the error left at the end of the step response.
    at_control_rate : dict
        Both routes on the problem as the cell has it (the generalized plant ZOH-sampled at the
        control period): ``route`` (the delivered one); ``tustin_norm``, ``tustin_order``,
        ``tustin_step_recovery_s`` of the continuous synthesis then Tustin; ``discrete_gamma_opt``,
        ``discrete_norm``, ``discrete_order``, ``discrete_step_recovery_s`` of the synthesis at the
        control period; ``<route>_error`` when a route refused.
    """

    SCHEMA = "hexalign.synthesis/1"
    hinf: HinfResult
    cross_check: HinfResult | None
    cross_check_error: str
    sampled: DiscreteController
    recovery_time: float
    recovery_final_error: float
    at_control_rate: dict[str, Any] = field(default_factory=dict)

    @property
    def controller(self) -> ct.StateSpace:
        """The synthesised controller ``u = K e`` (python-control): discrete at the control period on the
        ``at-control-rate`` route, continuous on the ``continuous-tustin`` route."""
        return self.hinf.controller

    @property
    def discrete(self) -> ct.StateSpace:
        """Discrete controller at the control period (``dt`` = period), ``u = K e``."""
        return self.sampled.controller

    @property
    def gamma_opt(self) -> float:
        return self.hinf.gamma_opt

    @property
    def method(self) -> str:
        return self.hinf.method

    def _payload(self) -> dict[str, Any]:
        r, d = self.hinf, self.sampled
        out: dict[str, Any] = {
            "method": r.method, "gamma_opt": r.gamma_opt, "relaxation": r.relaxation,
            "closed_loop_norm": r.closed_loop_norm, "status": r.status, "solve_time_s": r.solve_time,
            "singular": r.singular, "notes": list(r.notes), "scaling": r.scaling,
            "controller_order": int(r.controller.nstates),
            ("controller_poles_z" if r.controller.isdtime(strict=True) else "controller_poles_rad_s"):
                [[float(p.real), float(p.imag)] for p in np.linalg.eigvals(np.asarray(r.controller.A))],
            "discrete": {"period_s": d.period, "prewarp_rad_s": d.prewarp_frequency,
                         "gain_margin": d.gain_margin, "phase_margin_deg": d.phase_margin_deg,
                         "crossover_rad_s": d.crossover_frequency, "delay_margin_s": d.delay_margin,
                         "delay_margin_samples": d.delay_margin_samples,
                         "spectral_radius": d.spectral_radius},
            "step_recovery_s": self.recovery_time,
            "step_final_error_mm": self.recovery_final_error * 1e3,
            "at_control_rate": self.at_control_rate,
        }
        if self.cross_check is not None:
            out["cross_check"] = {"method": self.cross_check.method,
                                  "gamma_opt": self.cross_check.gamma_opt,
                                  "closed_loop_norm": self.cross_check.closed_loop_norm,
                                  "gamma_gap": r.gamma_opt / self.cross_check.gamma_opt - 1}
        else:
            out["cross_check"] = {"error": self.cross_check_error}
        return out


def discrete_controller(design: Design) -> ct.StateSpace:
    """Synthesise the design's discrete controller (LMI, on the design's route): from the cache of
    synthesised controllers (:mod:`hexalign.controller_cache`, re-checked on reading) when it holds
    this problem's, else synthesised (the delivered route only: no cross-check and no comparison of
    routes, which :func:`synthesize` adds) and kept there. It is the controller
    ``synthesize(design).discrete`` delivers.

    A command calls it once and hands the controller down; the public functions that take an optional
    ``controller`` call it only when none was given.

    Raises
    ------
    HinfError, WeightError
        When the weights or the synthesis fail (the message says why).
    """
    cached = controller_cache.lookup(design)
    if cached is not None:
        return ct.ss(cached.A, cached.B, cached.C, cached.D, cached.dt)
    G, W1, W2, W3 = position_problem(design)
    period = design.simulation.control_period
    key = controller_cache.cache_key(G, W1, W2, W3, period, design.position_route, "lmi")
    sampling = {"dt": period} if design.position_route == "at-control-rate" else {}
    sampled = discretize(mixed_sensitivity(G, W1, W2, W3, method="lmi", **sampling), period, G)
    _keep(key, sampled.controller, G, W1, W2, W3)
    return sampled.controller


def _keep(key: str, controller: ct.StateSpace, G: ct.LTI, W1: ct.LTI, W2: ct.LTI | None, W3: ct.LTI | None) -> None:
    """Store a delivered discrete controller with the norm its re-check will ask for."""
    norm = controller_cache.sampled_norm(G, W1, W2, W3, controller)
    if np.isfinite(norm):
        controller_cache.store(key, controller, norm)


def synthesize(design: Design, method: str = "lmi") -> SynthesisResult:
    """Synthesize, cross-check and discretise the position controller of ``design``.

    Parameters
    ----------
    design : Design
        From :func:`hexalign.load_design`.
    method : {"lmi", "riccati"}
        The route of the delivered controller; the other one is the cross-check.

    Returns
    -------
    SynthesisResult
        ``.controller`` (as synthesised on the design's route) and ``.discrete`` (at the control period) python-control
        ``StateSpace``, ``.gamma_opt``, margins and the step recovery.

    Raises
    ------
    HinfError, WeightError
        When the method is unknown, or the weights or the synthesis fail (the message says why).
    """
    if method not in METHODS:
        raise HinfError(f"synthesize: method must be one of {METHODS}, got {method!r}")
    G, W1, W2, W3 = position_problem(design)
    period = design.simulation.control_period
    at_rate = design.position_route == "at-control-rate"
    sampling = {"dt": period} if at_rate else {}
    result = mixed_sensitivity(G, W1, W2, W3, method=method, **sampling)
    other = "riccati" if method == "lmi" else "lmi"
    try:
        cross, cross_error = mixed_sensitivity(G, W1, W2, W3, method=other, **sampling), ""
    except HinfError as exc:
        cross, cross_error = None, str(exc)
    sampled = discretize(result, period, G)
    _keep(controller_cache.cache_key(G, W1, W2, W3, period, design.position_route, method), sampled.controller,
          G, W1, W2, W3)
    recovery, final = output_step_recovery(sampled, G, design.disturbances.step.size,
                                           design.acceptance.leg_length)
    # the other route, for the side-by-side on the sampled problem (the delivered one is done above)
    routes: dict[str, tuple[HinfResult, ct.StateSpace, float] | str] = {}
    delivered, other_route = ("discrete", "tustin") if at_rate else ("tustin", "discrete")
    routes[delivered] = (result, sampled.controller, recovery)
    try:
        alternative = (mixed_sensitivity(G, W1, W2, W3, method=method) if at_rate
                       else mixed_sensitivity(G, W1, W2, W3, method=method, dt=period))
        alternative_sampled = discretize(alternative, period, G)
        routes[other_route] = (alternative, alternative_sampled.controller,
                               output_step_recovery(alternative_sampled, G, design.disturbances.step.size,
                                                    design.acceptance.leg_length)[0])
    except HinfError as exc:
        routes[other_route] = str(exc)
    return SynthesisResult(result, cross, cross_error, sampled, recovery, final,
                           _at_control_rate(G, W1, W2, W3, design, routes))


def _at_control_rate(G: ct.LTI, W1: ct.LTI, W2: ct.LTI | None, W3: ct.LTI | None, design: Design,
                     routes: dict[str, tuple[HinfResult, ct.StateSpace, float] | str]) -> dict[str, Any]:
    """Both routes on the ZOH-sampled problem: the continuous synthesis then Tustin (``tustin_*``) and the
    synthesis at the control period (``discrete_*``), each given as (result, its controller at the control
    period, its leg-step recovery in s) or the reason it refused: closed-loop norm, order, the leg step."""
    period = design.simulation.control_period
    sampled_plant = ct.c2d(mixed_sensitivity_plant(G, W1, W2, W3), period, method="zoh")
    out: dict[str, Any] = {"period_s": period, "route": design.position_route}
    for name in ("tustin", "discrete"):
        route = routes[name]
        if isinstance(route, str):
            out[f"{name}_error"] = route
            continue
        result, K, recovery = route
        out[f"{name}_norm"] = hinf_norm(closed_loop(sampled_plant, K))
        out[f"{name}_order"] = int(K.nstates)
        out[f"{name}_step_recovery_s"] = recovery
        if name == "discrete":
            out["discrete_gamma_opt"] = result.gamma_opt
    return out
