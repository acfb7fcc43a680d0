"""The report's "beyond the paper" studies: the leg-force observer against the bushing, the
certified tuning of the admittance gains, and the delay margins of both gain sets."""

from __future__ import annotations

import dataclasses
import time
from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .design.spec import Design
from .tuning import tune_design
from .models.geometry import WorkpieceGeometry
from .synthesis.admittance import AdmittanceGains
from .synthesis.certificate import loop_parts_from_design, max_certified_delay
from .verify.campaign import run_specs
from .verify.loop import LoopModel, RunRecord, simulate
from .verify.metrics import COMPONENTS, mean_abs_internal, suppression, tracking_error

__all__ = ["observer_study", "delay_study", "extensions_markdown", "run_extensions"]

OBSERVER_BAND_HZ = 10.0


def observer_study(design: Design, controller: Any, condition: int = 6) -> tuple[dict[str, Any], RunRecord]:
    """One condition (seed 0), admittance driven by the leg-force observer, by the bushing, and none."""
    specs = run_specs(design, [condition], 1)
    ad = design.admittance
    noise = ad.leg_force_noise_fraction
    legs = dataclasses.replace(specs[0], label="legs", force_source="legs", sensor_noise=noise,
                               sensor_seed=ad.leg_force_noise_seed)
    bushing = dataclasses.replace(specs[0], force_source="bushing")
    start = time.perf_counter()
    rec_legs, rec_bushing, rec_none = simulate(LoopModel.from_design(design, controller), [legs, bushing, specs[1]])
    wall = time.perf_counter() - start
    period = design.simulation.control_period
    raw = tracking_error(rec_legs.internal_force_estimate, rec_legs.internal_force, period)
    band = tracking_error(rec_legs.internal_force_estimate, rec_legs.internal_force, period, OBSERVER_BAND_HZ)
    without = mean_abs_internal(rec_none)
    return {
        "condition": condition, "noise_fraction": noise, "band_hz": OBSERVER_BAND_HZ,
        "tracking_error_percent": dict(zip(COMPONENTS, (raw * 100).tolist())),
        "tracking_error_band_percent": dict(zip(COMPONENTS, (band * 100).tolist())),
        "suppression_legs_percent": dict(zip(COMPONENTS, (suppression(mean_abs_internal(rec_legs), without)
                                                          * 100).tolist())),
        "suppression_bushing_percent": dict(zip(COMPONENTS, (suppression(mean_abs_internal(rec_bushing), without)
                                                             * 100).tolist())),
        "resultant_mean": rec_legs.resultant_estimate.mean(axis=0).tolist(),
        "expected_weight_N": float(design.condition(condition).mass * 9.80665),
        "wall_s": wall,
    }, rec_legs


def _robust_delay(args: tuple[Any, ...]) -> dict[str, Any]:
    design, matrices, dt, gains, home, limit = args
    import control as ct  # noqa: PLC0415

    # python-control systems do not pickle: the worker rebuilds the controller from its matrices
    parts = loop_parts_from_design(design, ct.ss(*matrices, dt), home, gains=gains)
    drift = design.disturbances.drift.fraction
    start = time.perf_counter()
    found, first = max_certified_delay(parts, drift, limit)
    return {"robust_samples": found, "first_failure": first.reason if first else "",
            "wall_s": time.perf_counter() - start}


def delay_study(design: Design, controller: Any, gains: dict[str, AdmittanceGains],
                limit: int = 30, workers: int = 2) -> dict[str, Any]:
    """Largest wrench delay (samples) certified robust to the design's drift, for each gain set (at home),
    the gain sets on ``workers`` processes.

    Robust only: the drift is part of the spec, and each delay costs one certificate (seconds).
    """
    workpiece = WorkpieceGeometry.from_design(design)
    _, home = workpiece.platform_poses(workpiece.home_pose)
    matrices = tuple(np.asarray(m) for m in (controller.A, controller.B, controller.C, controller.D))
    jobs = [(design, matrices, controller.dt, g, home, limit) for g in gains.values()]
    if workers > 1 and len(jobs) > 1:
        # spawn, not fork: Clarabel's worker threads in this process would deadlock a forked child
        with ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=get_context("spawn")) as pool:
            found = list(pool.map(_robust_delay, jobs))
    else:
        found = [_robust_delay(job) for job in jobs]
    out: dict[str, Any] = {"limit": limit, "period_s": design.simulation.control_period}
    out.update(dict(zip(gains, found)))
    return out


def run_extensions(design: Design, controller: Any, out_dir: Path, seeds: int | None, workers: int,
                   say: Callable[[str], None]) -> tuple[dict[str, Any], RunRecord]:
    """The three studies; the tuned design file is written into ``out_dir`` when accepted."""
    say("leg-force observer on the headline condition (legs vs bushing)")
    obs, rec = observer_study(design, controller)
    say("certified tuning of the admittance gains (hexalign tune)")
    tuned = tune_design(design, controller, out_dir / f"{design.name}_tuned.toml", seeds=seeds, workers=workers,
                        progress=lambda m: say(f"  tune: {m}"))
    say("delay margins of the paper's and the tuned gains")
    gains = {"design": AdmittanceGains.from_design(design)}
    if tuned["accepted"]:
        gains["tuned"] = AdmittanceGains(**{k: np.asarray(v) for k, v in tuned["gains_tuned_si"].items()})
    delays = delay_study(design, controller, gains, workers=workers)
    return {"observer": obs, "tuning": tuned, "delay": delays}, rec


def extensions_markdown(design: Design, ext: dict[str, Any], paper_cells: np.ndarray) -> list[str]:
    """Markdown of the studies; ``paper_cells`` (9, 6) the main campaign's mean suppression, %."""
    obs, tun, dl = ext["observer"], ext["tuning"], ext["delay"]
    lines = ["## Beyond the paper", "",
             "### Internal force from the legs' own force sensors", "",
             f"Condition {obs['condition']}, seed 0: the admittance is driven by the leg-force observer "
             f"(12 axial forces with {obs['noise_fraction']:.0%} Gaussian noise of the reading; platform and leg "
             "dynamics removed by closed-chain inverse dynamics; the split of the two platforms' wrenches uses the "
             "plant's own load share, see models/coupling.py) instead of the bushing reading. Tracking error = "
             "RMS(estimate − bushing F_in) / RMS(bushing F_in); the band-limited one compares both below "
             f"{obs['band_hz']:g} Hz (zero-phase low-pass), where the admittance acts.", "",
             "| | " + " | ".join(COMPONENTS) + " |", "|---|" + "---|" * 6,
             "| tracking error, raw (%) | " + " | ".join(f"{v:.2f}" for v in obs["tracking_error_percent"].values())
             + " |",
             f"| tracking error below {obs['band_hz']:g} Hz (%) | "
             + " | ".join(f"{v:.2f}" for v in obs["tracking_error_band_percent"].values()) + " |",
             "| suppression, legs-driven (%) | "
             + " | ".join(f"{v:.2f}" for v in obs["suppression_legs_percent"].values()) + " |",
             "| suppression, bushing-driven (%) | "
             + " | ".join(f"{v:.2f}" for v in obs["suppression_bushing_percent"].values()) + " |", "",
             f"Mean resultant of the two platforms' wrenches on the workpiece (should be its weight "
             f"{obs['expected_weight_N']:.1f} N up): Fz {obs['resultant_mean'][2]:.1f} N. "
             "The raw moment error is the sensors' noise floor: 1 % of legs that carry kilonewtons of force is "
             "several N m on moments of tens of N m; the admittance filters it (suppression is unchanged).", "",
             "![Internal force: bushing reading and the leg-force observer](observer.png)", "",
             "### Certified tuning of the admittance gains", ""]
    verdict = "accepted" if tun["accepted"] else f"NOT accepted ({tun['reason']})"
    cert = tun["certificates"]
    lines += [f"`hexalign tune`: {verdict}. Per-axis search on the design's {tun['seeds']} asynchrony draws "
              f"(modulus margin {tun['modulus_margin']:g} at every drift vertex and every wrench delay up to "
              f"{cert['min_delay_samples']} samples), {tun['evaluations']} surrogate evaluations in "
              f"{tun['search_wall_s']:.1f} s; certificates of the tuned gains: "
              f"{'certified' if cert['certified'] else 'NOT certified'} at drift {cert['drift']:g}, "
              f"{cert['along_motion_certified']}/{cert['along_motion_total']} poses along the motions, delay "
              f"certified up to {cert['certified_delay_samples']} samples."
              + (f" Tuned design file: `{Path(tun['written']).name}`." if tun["written"] else ""), "",
              "| key (design-file units) | design | tuned |", "|---|---|---|"]
    for key, before in tun["gains_start"].items():
        lines.append(f"| {key} | {', '.join(f'{v:.4g}' for v in before)} | "
                     f"{', '.join(f'{v:.4g}' for v in tun['gains_tuned'][key])} |")
    lines += ["", "| axis | surrogate worst seed, design (%) | surrogate worst seed, tuned (%) | "
              "sensitivity peak (tuned) |", "|---|---|---|---|"]
    for a, b, c, p in zip(tun["axes"], tun["surrogate_worst_percent_start"], tun["surrogate_worst_percent_tuned"],
                          tun["sensitivity_peak"]):
        lines.append(f"| {a} | {b:.2f} | {c:.2f} | {p:.2f} |")
    cells = np.array(tun["campaign_suppression_percent"])
    worst = np.array(tun["campaign_suppression_percent_worst"])
    lines += ["", "Table 7 with the design's gains and with the tuned ones (nonlinear loop, mean over seeds; "
              "tuned worst seed in brackets), %:", "",
              "| id | " + " | ".join(COMPONENTS) + " |", "|---|" + "---|" * 6]
    for i, cid in enumerate(tun["condition_ids"]):
        lines.append(f"| {cid} | " + " | ".join(f"{p:.1f} → {t:.1f} ({w:.1f})" for p, t, w in
                                               zip(paper_cells[i], cells[i], worst[i])) + " |")
    lines += ["", f"Lowest cell: design {paper_cells.min():.2f} %, tuned {cells.min():.2f} % "
              f"(worst seed {worst.min():.2f} %); positioning within spec with the tuned gains: "
              f"{tun['positioning_within_spec']}.", "",
              "### Delay margin of the admittance loop", "",
              f"Most extra samples ({dl['period_s'] * 1e3:g} ms each) of wrench-measurement delay for which the "
              "LMI certificate holds at every delay up to it (state augmentation, numpy re-check), at home; the "
              f"search stops at {dl['limit']}.", "",
              f"| gains | certified delay, robust to ±{design.disturbances.drift.fraction:g} drift | first failure |",
              "|---|---|---|"]
    for name in ("design", "tuned"):
        if name in dl:
            lines.append(f"| {name} | {dl[name]['robust_samples']} samples "
                         f"({dl[name]['robust_samples'] * dl['period_s'] * 1e3:g} ms) | {dl[name]['first_failure']} |")
    lines += ["", "The tuned gains buy suppression with speed: their admittance loop is faster and tolerates less "
              "delay; `hexalign tune --min-delay-samples` sets the delay it must keep.", ""]
    return lines
