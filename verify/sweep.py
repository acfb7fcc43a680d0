"""Design sweeps: the variants of a grid or a Latin hypercube, run as tasks, one record each, resumable.

A sweep varies some keys of a design (named by their key paths, :mod:`design.variants`) over a
full grid (:func:`grid`: every combination, the first key slowest) or a Latin hypercube
(:func:`latin_hypercube`: ``n`` points, each key's range cut into ``n`` strata and every stratum
used once, scipy's ``qmc.LatinHypercube`` drawn from ``seed``). A variant is identified by its
overrides (:func:`variant_id`), not by its place in the grid: a grid that grows keeps the variants
it already has.

:func:`run_sweep` runs one task per variant through :func:`verify.scheduling.run_tasks` (this
process, local processes, a Dask ``LocalCluster`` or a scheduler) and writes each variant's record
as it finishes to ``variant_<id>.json`` in the store (a temporary name, then a rename; the store's
manifest, :mod:`verify.store`, names the base design and the options the records belong to). A
killed sweep leaves whole records only; the same command again skips every variant whose record
is there and recomputes nothing of it.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..models.errors import HexalignError
from ..models.fingerprint import fingerprint
from .files import atomic_write_text, to_json
from .scheduling import run_tasks
from .store import StoreKey, StoreKind, check_records, open_store

__all__ = ["SweepError", "Axis", "grid", "latin_hypercube", "variant_id", "sweep_key", "run_sweep", "read_records",
           "SWEEP_STORE", "RECORD_SCHEMA"]

RECORD_SCHEMA = "hexalign.sweep-record/1"
SWEEP_STORE = StoreKind("sweep", "variant_*.json", "hexalign.sweep-store/1",
                        "the variants' steps (certificate options)", "the campaign (conditions, seeds, plant)")
"""The sweep's store: one ``variant_<id>.json`` per variant beside the manifest."""


class SweepError(HexalignError):
    """A sweep request that cannot run (no keys, a Latin hypercube of non-numbers, bad counts)."""


@dataclass(frozen=True)
class Axis:
    """One varied key: its path text, its values (file units) and, for a Latin hypercube, whether it is
    an integer key (its samples are rounded)."""

    key: str
    values: tuple[Any, ...]
    integer: bool = False


def grid(axes: Sequence[Axis]) -> list[dict[str, Any]]:
    """Every combination of the axes' values, the first axis slowest: ``[{key: value, ...}, ...]``."""
    if not axes:
        raise SweepError("a sweep needs at least one --vary KEY=V1,V2,...")
    return [dict(zip((a.key for a in axes), combo)) for combo in itertools.product(*(a.values for a in axes))]


def latin_hypercube(axes: Sequence[Axis], n: int, seed: int) -> list[dict[str, Any]]:
    """``n`` points of a Latin hypercube over the axes' ranges ``[min(values), max(values)]``.

    Each axis gives two values (its range); integer axes are rounded to the nearest integer after the
    scaling. Drawn by ``scipy.stats.qmc.LatinHypercube`` from ``numpy.random.default_rng(seed)``.

    Raises
    ------
    SweepError
        ``n`` < 1, an axis without exactly two numeric values.
    """
    from scipy.stats import qmc  # noqa: PLC0415

    if n < 1:
        raise SweepError(f"--lhs must be >= 1, got {n}")
    if not axes:
        raise SweepError("a sweep needs at least one --vary KEY=LOW,HIGH")
    for a in axes:
        if len(a.values) != 2 or not all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in a.values):
            raise SweepError(f"--vary {a.key}: with --lhs give the range as two numbers LOW,HIGH, got "
                             f"{', '.join(map(str, a.values))}")
    unit = qmc.LatinHypercube(d=len(axes), rng=np.random.default_rng(seed)).random(n)
    lo = np.array([min(a.values) for a in axes], dtype=float)
    hi = np.array([max(a.values) for a in axes], dtype=float)
    points = lo + unit * (hi - lo)
    return [{a.key: (int(round(p[j])) if a.integer else float(p[j])) for j, a in enumerate(axes)} for p in points]


def variant_id(overrides: dict[str, Any]) -> str:
    """16 hex digits naming a variant by its overrides (key path -> value, canonical JSON)."""
    text = json.dumps(overrides, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()[:16]


def _record_file(store: Path, vid: str) -> Path:
    return store / f"variant_{vid}.json"


def sweep_key(design_name: str, design_sha256: str, source: str, steps: dict[str, Any],
              campaign: dict[str, Any]) -> StoreKey:
    """The store key of a sweep's records: the base design (name, SHA-256 of its file, the file), the
    options of the per-variant steps and of the campaign (plain data)."""
    options = {"record_schema": RECORD_SCHEMA, "steps": steps, "campaign": campaign}
    parts = {"design_sha256": design_sha256, "model": fingerprint(steps), "plan": fingerprint(campaign),
             "options": options}
    return StoreKey(fingerprint(parts), design_name, design_sha256, parts["model"], parts["plan"], options, source,
                    SWEEP_STORE)


def read_records(store: str | Path) -> dict[str, dict[str, Any]]:
    """The records of a sweep store, by variant id."""
    out = {}
    for path in sorted(Path(store).glob(SWEEP_STORE.record_glob)):
        rec = json.loads(path.read_text())
        out[rec["variant"]] = rec
    return out


def run_sweep(task: Callable[..., dict[str, Any]], variants: Sequence[dict[str, Any]],
              args: Callable[[dict[str, Any], str], tuple[Any, ...]], store: str | Path, key: StoreKey,
              workers: int | None = None, scheduler: str | None = None, processes: int = 1,
              overwrite: bool = False,
              progress: Callable[[str], None] | None = None) -> tuple[list[dict[str, Any]], int]:
    """Run (or resume) the variants' tasks into ``store``; return their records in the variants' order and
    how many of them this call computed (the others were in the store).

    Parameters
    ----------
    task : callable
        Module-level; ``task(*args(overrides, key.key))`` returns the variant's record (JSON-ready), which
        gets ``variant``, ``overrides``, ``key``, ``schema``, ``finished_unix_s`` and ``task_wall_s``.
    variants : sequence of dict
        Key path -> value of each variant (:func:`grid`, :func:`latin_hypercube`).
    args : callable
        The task's arguments of one variant.
    store : str or Path
        The store folder (``--out``).
    key : StoreKey
        :func:`sweep_key`; a store of another key is refused (:class:`verify.store.StoreMismatch`).
    workers, scheduler, processes :
        Where the tasks run (:func:`verify.scheduling.run_tasks`).
    overwrite : bool
        Clear the store's records first.

    Raises
    ------
    SweepError, StoreError
    """
    store = open_store(store, key, overwrite)
    stored = read_records(store)
    check_records(store, list(stored.values()), key, name=lambda r: _record_file(store, r["variant"]).name)
    ids = [variant_id(v) for v in variants]
    if len(set(ids)) != len(ids):
        raise SweepError("the sweep lists a variant twice (repeated --vary values?): give each value once")
    todo = [(vid, v) for vid, v in zip(ids, variants) if vid not in stored]
    finished = len(variants) - len(todo)
    if progress:
        progress(f"{finished}/{len(variants)} variants already in {store}")

    def write(record: dict[str, Any]) -> None:
        nonlocal finished
        atomic_write_text(_record_file(store, record["variant"]), to_json(record))
        finished += 1
        if progress:
            progress(f"{finished}/{len(variants)} variants ({record['variant']}: {record.get('status', '')})")

    jobs = [(task, vid, v, key.key, args(v, key.key)) for vid, v in todo]
    run_tasks(_stamped, jobs, write, processes, workers, scheduler, SweepError)
    records = read_records(store)
    return [records[vid] for vid in ids], len(todo)


def _stamped(task: Callable[..., dict[str, Any]], vid: str, overrides: dict[str, Any], key: str,
             args: tuple[Any, ...]) -> dict[str, Any]:
    """One variant's record with its identity and when it was computed (wall time, s)."""
    started = time.perf_counter()
    record = task(*args)
    return {"schema": RECORD_SCHEMA, "variant": vid, "overrides": overrides, "key": key, **record,
            "finished_unix_s": time.time(), "task_wall_s": time.perf_counter() - started}

