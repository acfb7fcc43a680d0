"""The nine working conditions of Table 5, with and without admittance, over disturbance seeds.

Every (condition, admittance on/off, seed) is one run; the runs are simulated as batches
(:func:`verify.loop.simulate`), split over local worker processes. Seed s draws the
asynchrony and the drift schedule from the design's seeds plus s; the same draw is used
for every condition (the paper keeps Delta q fixed across conditions). Suppression depends
on the draw: the mean and the worst over the seeds are reported, never a picked seed.
"""

from __future__ import annotations

import sys
import time
from concurrent.futures import ProcessPoolExecutor
from typing import Any, Callable

import numpy as np

from ..models.errors import HexalignError
from .disturbance import asynchrony, drift_schedule, leg_step
from .loop import LoopModel, RunRecord, RunSpec, simulate
from .metrics import (COMPONENTS, acceptance, final_leg_error, final_pose_error, mean_abs_internal,
                            suppression)
from .trajectory import rest_to_rest

__all__ = ["run_specs", "run_campaign", "condition_table", "CampaignError", "disturbance_draw"]


class CampaignError(HexalignError):
    """A campaign request that cannot be run (unknown condition, bad seed count, fidelity)."""


def disturbance_draw(design: Any, time_s: np.ndarray, seed: int):
    a, dr = design.disturbances.asynchrony, design.disturbances.drift
    dq = asynchrony(a.mean_abs, a.knot_interval, a.noise_fraction, time_s, a.seed + seed)
    sched = drift_schedule(time_s.size, dr.segments, dr.fraction, dr.seed + seed)
    return dq, sched


def run_specs(design: Any, condition_ids: list[int], seeds: int, admittance: tuple[bool, ...] = (True, False),
              with_step: bool = False, seed_offset: int = 0) -> list[RunSpec]:
    """The runs of a campaign, labelled ``c{id}/{adm|none}/s{seed}``."""
    sim = design.simulation
    workpiece_home = np.concatenate([design.workpiece.home_centre, np.zeros(3)])
    specs = []
    for s in range(seed_offset, seed_offset + seeds):
        t = np.arange(int(round(sim.duration / sim.control_period)) + 1) * sim.control_period
        dq, sched = disturbance_draw(design, t, s)
        step = None
        if with_step:
            st = design.disturbances.step
            step = np.concatenate([leg_step(t, st.leg, st.size, st.time)] * 2, axis=1)
        for cid in condition_ids:
            cond = design.condition(cid)
            traj = rest_to_rest(workpiece_home, cond.target.pose, sim.motion_time, sim.duration,
                                sim.control_period)
            ad = design.admittance
            for adm in admittance:
                specs.append(RunSpec(f"c{cid}/{'adm' if adm else 'none'}/s{s}", traj.position, dq, adm,
                                     cond.mass, sched if adm else None, step, ad.force_source,
                                     ad.leg_force_noise_fraction, ad.leg_force_noise_seed + s))
    return specs


def _simulate_chunk(args: tuple[LoopModel, list[RunSpec], str]) -> list[RunRecord]:
    model, specs, fidelity = args
    return simulate(model, specs, fidelity)


def simulate_runs(model: LoopModel, specs: list[RunSpec], workers: int = 1,
                  progress: Callable[[str], None] | None = None,
                  fidelity: str = "rigid-drive") -> list[RunRecord]:
    """Simulate ``specs`` in ``workers`` local processes (batches split evenly); order kept."""
    if workers <= 1 or len(specs) < 2:
        out = simulate(model, specs, fidelity)
        if progress:
            progress(f"{len(specs)}/{len(specs)} runs")
        return out
    chunks = [specs[i::workers] for i in range(workers)]
    records: dict[str, RunRecord] = {}
    with ProcessPoolExecutor(max_workers=workers) as pool:
        done = 0
        for chunk_records in pool.map(_simulate_chunk, [(model, c, fidelity) for c in chunks if c]):
            for rec in chunk_records:
                records[rec.label] = rec
            done += len(chunk_records)
            if progress:
                progress(f"{done}/{len(specs)} runs")
    return [records[s.label] for s in specs]


def condition_table(design: Any, records: list[RunRecord], condition_ids: list[int], seeds: int,
                    seed_offset: int = 0) -> list[dict[str, Any]]:
    """Tables 6 and 7 as data: one JSON-ready entry per condition (units in the keys)."""
    by_label = {r.label: r for r in records}
    rows = []
    for cid in condition_ids:
        sup, with_, without, pose_err, leg_err = [], [], [], [], []
        for s in range(seed_offset, seed_offset + seeds):
            rec_w, rec_wo = by_label[f"c{cid}/adm/s{s}"], by_label[f"c{cid}/none/s{s}"]
            mw, mwo = mean_abs_internal(rec_w), mean_abs_internal(rec_wo)
            with_.append(mw)
            without.append(mwo)
            sup.append(suppression(mw, mwo))
            pose_err.append(final_pose_error(rec_w))
            leg_err.append(final_leg_error(rec_w))
        sup_mean, sup_worst = np.mean(sup, axis=0), np.min(sup, axis=0)
        pose = np.mean(pose_err, axis=0)
        pose_worst = np.array(pose_err)[np.argmax(np.abs(pose_err), axis=0), np.arange(6)]
        legs = np.array(leg_err)
        leg_worst = legs[np.argmax(np.abs(legs), axis=0), np.arange(12)]
        # Table 1's leg spec is the position loop's (Fig. 7: each platform on its plan); at 4 s the
        # secondary still follows a moving Delta q, so its legs are reported but not judged
        acc = acceptance(design.acceptance, pose_worst, leg_worst[:6], sup_worst)
        cond = design.condition(cid)
        rows.append({
            "id": cid, "load": cond.load, "mass_kg": cond.mass, "target": cond.target.name,
            "final_error_mm": (pose[:3] * 1e3).tolist(),
            "final_error_deg": np.rad2deg(pose[3:]).tolist(),
            "final_error_worst_mm": (pose_worst[:3] * 1e3).tolist(),
            "final_error_worst_deg": np.rad2deg(pose_worst[3:]).tolist(),
            "leg_error_final_max_mm": float(np.abs(legs[:, :6]).max() * 1e3),
            "leg_error_final_max_secondary_mm": float(np.abs(legs[:, 6:]).max() * 1e3),
            "suppression_percent": dict(zip(COMPONENTS, (sup_mean * 100).tolist())),
            "suppression_percent_worst": dict(zip(COMPONENTS, (sup_worst * 100).tolist())),
            "internal_force_mean_abs_with": dict(zip(COMPONENTS, np.mean(with_, axis=0).tolist())),
            "internal_force_mean_abs_without": dict(zip(COMPONENTS, np.mean(without, axis=0).tolist())),
            "internal_force_units": {"Fx": "N", "Fy": "N", "Fz": "N", "Mx": "N m", "My": "N m", "Mz": "N m"},
            "acceptance": acc.to_dict(),
            "duration_s": float(records[0].time[-1]),
            "sim_wall_s": float(max(by_label[f"c{cid}/adm/s{seed_offset}"].wall_time,
                                    by_label[f"c{cid}/none/s{seed_offset}"].wall_time)),
            "seeds": seeds,
            "stroke_events": int(sum(by_label[f"c{cid}/{m}/s{s}"].info["stroke_events"]
                                     for m in ("adm", "none") for s in range(seed_offset, seed_offset + seeds))),
        })
    return rows


def run_campaign(design: Any, controller: Any, condition_ids: list[int] | None = None, seeds: int | None = None,
                 workers: int = 2, fidelity: str | None = None, seed_offset: int = 0,
                 progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the nine-condition study (or a subset) and return the tables as data.

    Raises
    ------
    CampaignError
        Unknown condition ids, a seed count < 1, or a fidelity this build cannot simulate.
    """
    ids = [c.id for c in design.conditions] if condition_ids is None else list(condition_ids)
    known = {c.id for c in design.conditions}
    unknown = [i for i in ids if i not in known]
    if unknown:
        raise CampaignError(f"--conditions: no condition {unknown} in the design (it has {sorted(known)})")
    seeds = design.simulation.seeds if seeds is None else seeds
    if seeds < 1:
        raise CampaignError(f"--seeds must be >= 1, got {seeds}")
    fidelity = fidelity or design.simulation.fidelity
    if fidelity not in ("rigid-drive", "multibody"):
        raise CampaignError(f"fidelity must be 'rigid-drive' or 'multibody', got {fidelity!r}")
    model = LoopModel.from_design(design, controller)
    start = time.perf_counter()
    records = simulate_runs(model, run_specs(design, ids, seeds, seed_offset=seed_offset), workers, progress,
                            fidelity)
    wall = time.perf_counter() - start
    return {"fidelity": fidelity, "seeds": seeds, "wall_s": wall, "runs": len(records),
            "conditions": condition_table(design, records, ids, seeds, seed_offset)}


def stderr_progress(message: str) -> None:
    """A progress line on stderr."""
    print(f"  campaign: {message}", file=sys.stderr, flush=True)

