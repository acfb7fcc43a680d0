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
from .design.cell import Cell
from .studies import DelayRow, DelayStudy, ObserverCertificate, ObserverRuns, ObserverStudy
from .plan import build_plan
from .models.dynamics import STANDARD_GRAVITY
from .synthesis.admittance import AdmittanceGains
from .synthesis.certificate import max_certified_delay, max_stable_delay
from .verify.campaign import run_specs
from .verify.loop import RunRecord, simulate
from .verify.pools import process_pool
from .verify.metrics import final_pose_error, mean_abs_internal, suppression, tracking_error
from .verify.model import loop_model
from .synthesis.certificate import cell_loop_parts

__all__ = ["observer_study", "delay_study", "run_extensions"]

OBSERVER_BAND_HZ = 10.0


def _observer_runs(legs: RunRecord, bushing: RunRecord, none: RunRecord, period: float,
                   wall: float | None = None) -> ObserverRuns:
    """Tracking error (raw and below the band) of a legs-driven run against its true internal force, the
    suppression of the legs- and the bushing-driven runs against the run without admittance, each run's
    mean |F_in| (N, N m) and final pose error (m, rad)."""
    runs = {"legs": legs, "bushing": bushing, "none": none}
    return ObserverRuns(tracking_error(legs.internal_force_estimate, legs.internal_force, period),
                        tracking_error(legs.internal_force_estimate, legs.internal_force, period, OBSERVER_BAND_HZ),
                        *(suppression(mean_abs_internal(runs[k]), mean_abs_internal(none)) for k in ("legs", "bushing")),
                        {k: mean_abs_internal(r) for k, r in runs.items()},
                        {k: final_pose_error(r) for k, r in runs.items()}, wall)


def observer_study(design: Design, cell: Cell, controller: Any, condition: int = 6) -> tuple[ObserverStudy, RunRecord]:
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
    return ObserverStudy(condition, noise, OBSERVER_BAND_HZ, design.sensors.legs.describe(),
                         _observer_runs(rec_legs, rec_bushing, rec_none, period),
                         rec_legs.resultant_estimate.mean(axis=0),
                         float(design.condition(condition).mass * STANDARD_GRAVITY), wall,
                         _observer_runs(mb_legs, mb_bushing, mb_none, period, mb_wall),
                         ObserverCertificate(cert.certified, cert.decay_rate, cert.reason, cert.covers)), rec_legs


def _robust_delay(args: tuple[Any, ...]) -> DelayRow:
    cell, matrices, dt, gains, drift, limit = args
    import control as ct  # noqa: PLC0415

    # python-control systems do not pickle: the worker rebuilds the controller from its matrices
    parts = cell_loop_parts(cell, ct.ss(*matrices, dt), gains=gains)
    start = time.perf_counter()
    found, first = max_certified_delay(parts, drift, limit)
    return DelayRow(found, max_stable_delay(parts, drift, limit), first.reason if first else "",
                    first.verdict if first else "", time.perf_counter() - start)


def delay_study(design: Design, cell: Cell, controller: Any, tuned: AdmittanceGains | None = None,
                limit: int = 30, workers: int = 2) -> DelayStudy:
    """Largest wrench delay (samples) certified robust to the design's drift, for the design's gains and
    the ``tuned`` ones (when given), at home, the gain sets on ``workers`` processes.

    Robust only: the drift is part of the spec, and each delay costs one certificate (seconds).
    """
    drift = design.disturbances.drift.fraction
    matrices = tuple(np.asarray(m) for m in (controller.A, controller.B, controller.C, controller.D))
    gains = [cell.gains] + ([tuned] if tuned is not None else [])
    jobs = [(cell, matrices, controller.dt, g, drift, limit) for g in gains]
    if workers > 1 and len(jobs) > 1:
        with process_pool(min(workers, len(jobs))) as pool:
            found = list(pool.map(_robust_delay, jobs))
    else:
        found = [_robust_delay(job) for job in jobs]
    return DelayStudy(limit, design.simulation.control_period, *found)


def run_extensions(design: Design, cell: Cell, controller: Any, out_dir: Path, seeds: int | None, workers: int,
                   say: Callable[[str], None], delay_limit: int = 30
                   ) -> tuple[ObserverStudy, TuneResult, DelayStudy, RunRecord]:
    """The three studies: observer, tuning, delay margins, and the observer run's record.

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
    return obs, tuned, delay_study(design, cell, controller, tuned.gains if tuned.accepted else None,
                                   limit=delay_limit, workers=workers), rec
