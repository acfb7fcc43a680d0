"""Monte-Carlo campaigns: N disturbance seeds x the conditions, resumable, local or on Dask.

One task simulates every condition (with and without admittance) for one seed — the draw of
the asynchrony and the drift schedule — and returns one record per condition. Records go to an
append-only store, a folder of JSON files named by (seed, condition), each written to a
temporary name and renamed: a killed campaign leaves only whole records, and rerunning the same
command skips the seeds whose records are all there and never writes a record twice.

The records belong to their design (:mod:`verify.store`): the store's manifest names the design and
the fingerprints of the model, the plan and the options, and every record carries their key. A run
of another design (or other options) is refused, not merged; ``overwrite`` starts the store again.

The same task function runs on local processes (default), on a Dask ``LocalCluster``
(``workers``) or on an existing Dask cluster (``scheduler``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .files import atomic_write_text, to_json
from ..models.errors import HexalignError
from .campaign import CampaignPlan, run_specs
from .scheduling import run_tasks
from .store import RECORD_GLOB, check_records, open_store, record_path, store_key
from .loop import LoopModel, compiled_covers, simulate
from .pools import threads_after_first
from .metrics import COMPONENTS, final_leg_error, final_pose_error, mean_abs_internal

__all__ = ["MonteCarloError", "seed_task", "run_monte_carlo", "read_store", "statistics"]


class MonteCarloError(HexalignError):
    """A Monte-Carlo request that cannot run (bad counts, a scheduler that does not answer)."""


FIDELITY = "rigid-drive"
"""The plant of every Monte-Carlo record (part of the store's key)."""


def seed_task(plan: CampaignPlan, model: LoopModel, conditions: list[int], seed: int,
              key: str | None = None, threads: int = 1) -> list[dict[str, Any]]:
    """Records (one per condition) of one disturbance seed, each carrying the store's ``key``; pure
    function of its arguments (``threads``: of the compiled chain, :func:`verify.loop.simulate`)."""
    specs = run_specs(plan, conditions, 1, seed_offset=seed)
    by = {r.label: r for r in simulate(model, specs, FIDELITY, threads=threads)}
    out = []
    for cid in conditions:
        w, wo = by[f"c{cid}/adm/s{seed}"], by[f"c{cid}/none/s{seed}"]
        mw, mwo = mean_abs_internal(w), mean_abs_internal(wo)
        err = final_pose_error(w)
        out.append({"seed": seed, "condition": cid, "key": key,
                    "final_error_mm": (err[:3] * 1e3).tolist(), "final_error_deg": np.rad2deg(err[3:]).tolist(),
                    "leg_error_final_max_mm": float(np.abs(final_leg_error(w)[:6]).max() * 1e3),
                    "suppression_percent": ((1 - mw / mwo) * 100).tolist(),
                    "internal_force_mean_abs_with": mw.tolist(), "internal_force_mean_abs_without": mwo.tolist()})
    return out


def read_store(store: str | Path) -> list[dict[str, Any]]:
    """Every record in a store, ordered by (seed, condition)."""
    records = [json.loads(p.read_text()) for p in sorted(Path(store).glob(RECORD_GLOB))]
    return sorted(records, key=lambda r: (r["seed"], r["condition"]))


def _write(store: Path, records: list[dict[str, Any]]) -> None:
    for rec in records:
        atomic_write_text(record_path(store, rec["seed"], rec["condition"]), to_json(rec))


def run_monte_carlo(plan: CampaignPlan, model: LoopModel, seeds: int, store: str | Path,
                    conditions: list[int] | None = None, processes: int = 1, workers: int | None = None,
                    scheduler: str | None = None, progress: Callable[[str], None] | None = None,
                    design: Any = None, overwrite: bool = False) -> dict[str, Any]:
    """Run (or resume) a Monte-Carlo campaign into ``store`` and return its statistics.

    Parameters
    ----------
    plan : CampaignPlan
        The conditions, timing and disturbances (``hexalign.design.cell.build_plan``).
    model : LoopModel
        The loop with its controller (``Cell.loop_model``).
    seeds : int
        Disturbance draws 0 .. seeds-1 (each added to the design's seeds).
    processes : int
        Local processes, when neither ``workers`` nor ``scheduler`` is given; where the compiled chain
        covers the runs, threads of this process instead (the chain runs in C without the GIL: a
        process would add its start-up, imports and chain load, to a task of one or two seconds).
    workers : int, optional
        Start a Dask ``LocalCluster`` with this many single-threaded workers.
    scheduler : str, optional
        Address of a running Dask scheduler.
    design : Design, optional
        The design ``plan`` and ``model`` come from: its name and SHA-256 go into the store's key
        (:mod:`verify.store`), so that a store of another design file is refused.
    overwrite : bool
        Clear the store's records (and manifest) and start again.

    Raises
    ------
    MonteCarloError
        Bad counts, Dask not installed, or a scheduler that does not answer.
    StoreError
        The store holds records of another design or other options (:class:`verify.store.StoreMismatch`),
        or records without a manifest.
    """
    if seeds < 1:
        raise MonteCarloError(f"--monte-carlo must be >= 1, got {seeds}")
    conditions = plan.condition_ids if conditions is None else list(conditions)
    key = store_key(model, plan, FIDELITY, design)
    store = open_store(store, key, overwrite)
    stored = read_store(store)
    check_records(store, stored, key)
    done = {(r["seed"], r["condition"]) for r in stored}
    todo = [s for s in range(seeds) if not all((s, c) in done for c in conditions)]
    if progress:
        progress(f"{seeds - len(todo)}/{seeds} seeds already in {store}")
    finished = seeds - len(todo)

    def write(records: list[dict[str, Any]]) -> None:
        nonlocal finished
        _write(store, records)
        finished += 1
        if progress:
            progress(f"{finished}/{seeds} seeds")

    jobs = [(plan, model, conditions, s, key.key) for s in todo]
    local = workers is None and scheduler is None and processes > 1
    if local and todo and compiled_covers(model, run_specs(plan, conditions, 1, seed_offset=todo[0]), FIDELITY):
        # the first seed alone, on the chain's own threads (it builds the engine's caches), the others a seed a thread
        threaded = [job + (processes if i == 0 else 1,) for i, job in enumerate(jobs)]
        for records in threads_after_first(lambda job: seed_task(*job), threaded, processes):
            write(records)
    else:
        run_tasks(seed_task, jobs, write, processes, workers, scheduler, MonteCarloError)
    records = [r for r in read_store(store) if r["seed"] < seeds and r["condition"] in conditions]
    return {"schema": "hexalign.montecarlo/1", "seeds": seeds, "records": len(records), "store": str(store),
            "design": key.manifest()["design"], "key": key.key, "conditions": statistics(records, conditions)}


def statistics(records: list[dict[str, Any]], conditions: list[int]) -> list[dict[str, Any]]:
    """Mean, worst, 5th and 95th percentile of every metric, per condition."""
    out = []
    for cid in conditions:
        rows = [r for r in records if r["condition"] == cid]
        if not rows:
            continue
        entry: dict[str, Any] = {"id": cid, "seeds": len(rows)}
        # stored key, reported key (the names of hexalign.condition/1), components, worst
        for key, shown, names, worst in (
                ("suppression_percent", "suppression_percent", COMPONENTS, np.min),
                ("final_error_mm", "final_position_error_mm", ("x", "y", "z"), None),
                ("final_error_deg", "final_orientation_error_deg", ("phi", "theta", "psi"), None),
                ("internal_force_mean_abs_without", "internal_force_mean_abs_without_N_Nm", COMPONENTS, np.max),
                ("internal_force_mean_abs_with", "internal_force_mean_abs_with_N_Nm", COMPONENTS, np.max)):
            values = np.array([r[key] for r in rows])
            worst_values = (worst(values, axis=0) if worst is not None
                            else values[np.argmax(np.abs(values), axis=0), np.arange(values.shape[1])])
            entry[shown] = {name: {"mean": float(np.mean(values[:, i])), "worst": float(worst_values[i]),
                                 "p5": float(np.percentile(values[:, i], 5)),
                                 "p95": float(np.percentile(values[:, i], 95))}
                          for i, name in enumerate(names)}
        legs = np.array([r["leg_error_final_max_mm"] for r in rows])
        entry["leg_error_final_max_mm"] = {"mean": float(legs.mean()), "worst": float(legs.max()),
                                           "p5": float(np.percentile(legs, 5)), "p95": float(np.percentile(legs, 95))}
        out.append(entry)
    return out
