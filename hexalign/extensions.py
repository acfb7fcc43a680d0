"""The report's "beyond the paper" studies: the leg-force observer against the bushing, the
certified tuning of the admittance gains, and the delay margins of both gain sets."""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .design.spec import Design
from .tuning import TuneResult, tune
from .design.cell import Cell, admittance_gains
from .plan import build_plan
from .models.dynamics import STANDARD_GRAVITY
from .synthesis.admittance import AdmittanceGains
from .synthesis.certificate import max_certified_delay, max_stable_delay
from .verify.campaign import run_specs
from .verify.loop import RunRecord, simulate
from .verify.pools import process_pool
from .outputs import pose_keyed
from .verify.metrics import COMPONENTS, final_pose_error, mean_abs_internal, suppression, tracking_error
from .verify.model import loop_model
from .synthesis.certificate import cell_loop_parts

__all__ = ["observer_study", "delay_study", "run_extensions"]

OBSERVER_BAND_HZ = 10.0


def _observer_entries(legs: RunRecord, bushing: RunRecord, none: RunRecord, period: float) -> dict[str, Any]:
    """Tracking error (raw and below the band, %) of a legs-driven run against its true internal force,
    the suppression (%) of the legs- and the bushing-driven runs against the run without admittance,
    each run's mean |F_in| (N, N m) and final pose error (mm, deg), keyed by component."""
    raw = tracking_error(legs.internal_force_estimate, legs.internal_force, period)
    band = tracking_error(legs.internal_force_estimate, legs.internal_force, period, OBSERVER_BAND_HZ)
    runs = {"legs": legs, "bushing": bushing, "none": none}
    return {"tracking_error_percent": dict(zip(COMPONENTS, (raw * 100).tolist())),
            "tracking_error_band_percent": dict(zip(COMPONENTS, (band * 100).tolist())),
            **{f"suppression_{k}_percent": dict(zip(COMPONENTS, (suppression(mean_abs_internal(runs[k]),
                                                                              mean_abs_internal(none)) * 100).tolist()))
               for k in ("legs", "bushing")},
            "mean_internal": {k: dict(zip(COMPONENTS, mean_abs_internal(r).tolist())) for k, r in runs.items()},
            "final_pose_error": {k: pose_keyed(final_pose_error(r)) for k, r in runs.items()}}


def observer_study(design: Design, cell: Cell, controller: Any, condition: int = 6) -> tuple[dict[str, Any], RunRecord]:
    """One condition (seed 0), admittance driven by the leg-force observer, by the bushing, and none, on
    the rigid-drive plant and again on the multibody plant (the legs' force channels filtered and delayed as ``[sensors.legs]`` says), and the multibody
    certificate of the observer-driven loop."""
    from .certification import certify  # noqa: PLC0415

    specs = run_specs(build_plan(design), [condition], 1)
    ad = design.admittance
    noise = ad.leg_force_noise_fraction
    legs = dataclasses.replace(specs[0], label="legs", force_source="legs", sensor_noise=noise,
                               sensor_seed=ad.leg_force_noise_seed)
    bushing = dataclasses.replace(specs[0], force_source="bushing")
    model = loop_model(cell, controller)
    start = time.perf_counter()
    rec_legs, rec_bushing, rec_none = simulate(model, [legs, bushing, specs[1]])
    wall = time.perf_counter() - start
    period = design.simulation.control_period
    start = time.perf_counter()
    mb_legs, mb_bushing, mb_none = simulate(model, [legs, bushing, specs[1]], "multibody")
    mb_wall = time.perf_counter() - start
    observed = dataclasses.replace(design, admittance=dataclasses.replace(ad, force_source="legs"))
    cert = certify(observed, controller, along=1, max_drift=False, cell=cell)     # the force source is not in the cell
    return {
        "condition": condition, "noise_fraction": noise, "band_hz": OBSERVER_BAND_HZ,
        "leg_sensor": design.sensors.legs.describe(),
        **_observer_entries(rec_legs, rec_bushing, rec_none, period),
        "resultant_mean": rec_legs.resultant_estimate.mean(axis=0).tolist(),
        "expected_weight_N": float(design.condition(condition).mass * STANDARD_GRAVITY),
        "wall_s": wall,
        "multibody": {**_observer_entries(mb_legs, mb_bushing, mb_none, period), "wall_s": mb_wall},
        "certificate_multibody": {"certified": cert.certified, "decay_rate": cert.decay_rate,
                                  "reason": cert.reason, "covers": cert.covers},
    }, rec_legs


def _robust_delay(args: tuple[Any, ...]) -> dict[str, Any]:
    cell, matrices, dt, gains, drift, limit = args
    import control as ct  # noqa: PLC0415

    # python-control systems do not pickle: the worker rebuilds the controller from its matrices
    parts = cell_loop_parts(cell, ct.ss(*matrices, dt), gains=gains)
    start = time.perf_counter()
    found, first = max_certified_delay(parts, drift, limit)
    return {"robust_samples": found, "stable_samples": max_stable_delay(parts, drift, limit),
            "first_failure": first.reason if first else "", "first_failure_verdict": first.verdict if first else "",
            "wall_s": time.perf_counter() - start}


def delay_study(design: Design, cell: Cell, controller: Any, gains: dict[str, AdmittanceGains],
                limit: int = 30, workers: int = 2) -> dict[str, Any]:
    """Largest wrench delay (samples) certified robust to the design's drift, for each gain set (at home),
    the gain sets on ``workers`` processes.

    Robust only: the drift is part of the spec, and each delay costs one certificate (seconds).
    """
    drift = design.disturbances.drift.fraction
    matrices = tuple(np.asarray(m) for m in (controller.A, controller.B, controller.C, controller.D))
    jobs = [(cell, matrices, controller.dt, g, drift, limit) for g in gains.values()]
    if workers > 1 and len(jobs) > 1:
        with process_pool(min(workers, len(jobs))) as pool:
            found = list(pool.map(_robust_delay, jobs))
    else:
        found = [_robust_delay(job) for job in jobs]
    out: dict[str, Any] = {"limit": limit, "period_s": design.simulation.control_period}
    out.update(dict(zip(gains, found)))
    return out


def run_extensions(design: Design, cell: Cell, controller: Any, out_dir: Path, seeds: int | None, workers: int,
                   say: Callable[[str], None], delay_limit: int = 30
                   ) -> tuple[dict[str, Any], TuneResult, dict[str, Any], RunRecord]:
    """The three studies: observer (dict), tuning, delay margins (dict), and the observer run's record.

    The tuned design file is written into ``out_dir`` when the tuning is accepted. ``cell`` and
    ``controller``: the design's, as the command built them.
    """
    say("leg-force observer on the headline condition (legs vs bushing)")
    obs, rec = observer_study(design, cell, controller)
    say("certified tuning of the admittance gains (hexalign tune)")
    tuned = tune(design, controller, out_dir / f"{design.name}_tuned.toml", seeds=seeds, workers=workers,
                 delay_limit=delay_limit, cell=cell,
                 progress=lambda m: say(f"  tune: {m}"))
    say("delay margins of the paper's and the tuned gains")
    gains = {"design": admittance_gains(design)}
    if tuned.accepted:
        gains["tuned"] = tuned.gains
    return obs, tuned, delay_study(design, cell, controller, gains, limit=delay_limit, workers=workers), rec
