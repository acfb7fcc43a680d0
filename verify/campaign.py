"""The nine working conditions of Table 5, with and without admittance, over disturbance seeds.

Every (condition, admittance on/off, seed) is one run; the runs are simulated as batches
(:func:`verify.loop.simulate`), split over local worker processes. Seed s draws the
asynchrony and the drift schedule from the design's seeds plus s; the same draw is used
for every condition (the paper keeps Delta q fixed across conditions). Suppression depends
on the draw: the mean and the worst over the seeds are reported, never a picked seed.
"""

from __future__ import annotations

import sys
import threading
import time
from collections import Counter
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..models.errors import HexalignError
from .disturbance import asynchrony, drift_schedule, leg_step
from .pools import process_pool, threads_after_first
from .fidelities import PLANTS
from .loop import LoopModel, RunRecord, RunSpec, compiled_covers, simulate
from .files import POSE_AXES, WRENCH_AXES, JsonResult, keyed
from .metrics import Acceptance, acceptance, final_leg_error, final_pose_error, mean_abs_internal, suppression
from .trajectory import rest_to_rest

__all__ = ["run_specs", "run_campaign", "condition_table", "summarize_condition", "CampaignError", "disturbance_draw",
           "RunSummary", "ConditionSummary", "CampaignSummary", "simulate_runs", "CampaignPlan", "ConditionSpec"]


class CampaignError(HexalignError):
    """A campaign request that cannot be run (unknown condition, bad seed count, fidelity)."""


@dataclass(frozen=True)
class ConditionSpec:
    """One working condition of Table 5: its load (kg) and its target workpiece pose (6,) in {W}."""

    id: int
    load: str
    mass: float
    target: str
    target_pose: np.ndarray


@dataclass(frozen=True)
class CampaignPlan:
    """What a campaign runs and judges, SI (built from a design by ``hexalign.design.cell.build_plan``).

    Attributes
    ----------
    conditions : tuple of ConditionSpec
    workpiece_home : ndarray (6,)
        Workpiece pose in {W} at rest before the motion.
    period, duration, motion_time : float
        Control period, run length and rest-to-rest motion time, s.
    asynchrony, drift, step, acceptance : spec objects
        ``asynchrony``: ``mean_abs`` (6,), ``knot_interval``, ``noise_fraction``, ``seed``;
        ``drift``: ``segments``, ``fraction``, ``seed``; ``step``: ``leg`` (1-6), ``size`` (m),
        ``time`` (s); ``acceptance``: Table 1 (``position``, ``orientation``, ``leg_length``,
        ``suppression``).
    force_source : str
        What drives the admittance: ``"bushing"`` or ``"legs"``.
    sensor_noise : float
        Leg-force noise, fraction of the reading; ``sensor_seed`` its seed.
    seeds : int
        Default number of disturbance draws.
    fidelity : str
        Default plant fidelity.
    """

    conditions: tuple[ConditionSpec, ...]
    workpiece_home: np.ndarray
    period: float
    duration: float
    motion_time: float
    asynchrony: Any
    drift: Any
    step: Any
    acceptance: Any
    force_source: str
    sensor_noise: float
    sensor_seed: int
    seeds: int
    fidelity: str

    @property
    def time(self) -> np.ndarray:
        """Sample times (N,) of a run, s."""
        return np.arange(int(round(self.duration / self.period)) + 1) * self.period

    @property
    def condition_ids(self) -> list[int]:
        return [c.id for c in self.conditions]

    def condition(self, condition_id: int) -> ConditionSpec:
        """The condition numbered ``condition_id``."""
        for c in self.conditions:
            if c.id == condition_id:
                return c
        raise CampaignError(f"no condition {condition_id} in the design (it has {self.condition_ids})")


def disturbance_draw(plan: CampaignPlan, time_s: np.ndarray, seed: int):
    """Asynchrony (N, 6) and drift schedule of draw ``seed`` (added to the plan's seeds)."""
    a, dr = plan.asynchrony, plan.drift
    dq = asynchrony(a.mean_abs, a.knot_interval, a.noise_fraction, time_s, a.seed + seed)
    sched = drift_schedule(time_s.size, dr.segments, dr.fraction, dr.seed + seed)
    return dq, sched


def run_specs(plan: CampaignPlan, condition_ids: list[int], seeds: int, admittance: tuple[bool, ...] = (True, False),
              with_step: bool = False, seed_offset: int = 0) -> list[RunSpec]:
    """The runs of a campaign, labelled ``c{id}/{adm|none}/s{seed}``."""
    t = plan.time
    specs = []
    for s in range(seed_offset, seed_offset + seeds):
        dq, sched = disturbance_draw(plan, t, s)
        step = None
        if with_step:
            st = plan.step
            step = np.concatenate([leg_step(t, st.leg, st.size, st.time)] * 2, axis=1)
        for cid in condition_ids:
            cond = plan.condition(cid)
            traj = rest_to_rest(plan.workpiece_home, cond.target_pose, plan.motion_time, plan.duration, plan.period)
            for adm in admittance:
                specs.append(RunSpec(f"c{cid}/{'adm' if adm else 'none'}/s{s}", traj.position, dq, adm,
                                     cond.mass, sched if adm else None, step, plan.force_source,
                                     plan.sensor_noise, plan.sensor_seed + s))
    return specs


def _simulate_chunk(args: tuple[LoopModel, list[RunSpec], str]) -> list[RunRecord]:
    model, specs, fidelity = args
    return simulate(model, specs, fidelity)


PIECES_PER_THREAD = 4
"""Pieces of a compiled batch per thread after the first (:func:`_pieces`): enough that the threads' last
pieces end close together, few enough that each piece's planning is a batch."""

MIN_PIECE = 8
"""Fewest runs in a piece: a batch too small to give every thread a piece this size runs as one call."""


def _pieces(specs: list[RunSpec], workers: int) -> list[list[RunSpec]]:
    """``specs`` in contiguous pieces, order kept: a first piece of ``workers`` runs (it runs alone, one
    run a thread of the chain) and the rest in pieces of about equal size (at most one run apart),
    :data:`PIECES_PER_THREAD` a worker, none smaller than :data:`MIN_PIECE`; ``[specs]`` when the rest
    cannot give every worker such a piece (a ``simulate`` of two runs, a one-seed campaign)."""
    workers = max(1, workers)
    first, rest = specs[:workers], specs[workers:]
    count = min(workers * PIECES_PER_THREAD, len(rest) // MIN_PIECE)
    if count < workers:
        return [specs]
    edges = [len(rest) * i // count for i in range(count + 1)]
    return [first] + [rest[lo:hi] for lo, hi in zip(edges, edges[1:])]


def _simulate_pieces(model: LoopModel, specs: list[RunSpec], workers: int,
                     progress: Callable[[str], None] | None, fidelity: str) -> list[RunRecord]:
    """Runs the compiled chain covers, in pieces (:func:`_pieces`), each piece planned, chained and
    checked by one call of :func:`verify.loop.simulate` on one of ``workers`` threads. The chain runs in C
    without the GIL, so one thread's planning and checks (Python) overlap the other's chain, and only
    the pieces in flight hold the chain's output arrays (the 144-run campaign: two pieces of about 18
    runs, not 144 runs at once). The first piece runs alone (on ``workers`` threads of the chain's own) so that
    every cache the engine keeps in a plain dict (period maps, FK functions, the chain) is built before
    the threads share it; a piece whose runs need a map the first did not build runs with it. Each
    run is independent of the others in its batch, so the records are those of one call with every
    run (their ``wall_time`` counts from their piece's start)."""
    from .compiled_loop import observed  # noqa: PLC0415 (it builds on verify.loop)

    pieces = _pieces(specs, workers)
    done, lock = 0, threading.Lock()

    def piece(runs: list[RunSpec], threads: int = 1) -> list[RunRecord]:
        nonlocal done
        out = simulate(model, runs, fidelity, threads=threads)
        with lock:
            done += len(runs)
            if progress:
                progress(f"{done}/{len(specs)} runs")
        return out

    built = {observed(r) for r in pieces[0]}
    if any(observed(r) not in built for p in pieces[1:] for r in p):   # a map the first piece does not build
        pieces = [specs]
    jobs = [(pieces[0], workers)] + [(p, 1) for p in pieces[1:]]
    return [rec for out in threads_after_first(lambda job: piece(*job), jobs, workers) for rec in out]


def simulate_runs(model: LoopModel, specs: list[RunSpec], workers: int = 1,
                  progress: Callable[[str], None] | None = None,
                  fidelity: str = "rigid-drive", engine: str = "auto") -> list[RunRecord]:
    """Simulate ``specs`` in ``workers`` local processes (batches split evenly); order kept. Runs the
    compiled chain covers stay in this process, on ``workers`` threads, in pieces (:func:`_simulate_pieces`;
    the chain runs in C without the GIL; a process pool would only add its start-up and the records'
    pickling). An ``engine`` other than ``auto`` (:data:`verify.loop.ENGINES`) runs every spec on it in
    this process."""
    if engine != "auto":
        out = simulate(model, specs, fidelity, engine=engine)
        if progress:
            progress(f"{len(specs)}/{len(specs)} runs")
        return out
    if compiled_covers(model, specs, fidelity):
        return _simulate_pieces(model, specs, workers, progress, fidelity)
    if workers <= 1 or len(specs) < 2:
        out = simulate(model, specs, fidelity)
        if progress:
            progress(f"{len(specs)}/{len(specs)} runs")
        return out
    chunks = [specs[i::workers] for i in range(workers)]
    records: dict[str, RunRecord] = {}
    with process_pool(workers) as pool:
        done = 0
        for chunk_records in pool.map(_simulate_chunk, [(model, c, fidelity) for c in chunks if c]):
            for rec in chunk_records:
                records[rec.label] = rec
            done += len(chunk_records)
            if progress:
                progress(f"{done}/{len(specs)} runs")
    return [records[s.label] for s in specs]


@dataclass(frozen=True)
class RunSummary(JsonResult):
    """The end of one run (SI): final pose error, legs, mean internal force, stroke events, and the
    faulty force readings the loop detected (when, what, how it reacted)."""

    SCHEMA = "hexalign.run/1"
    label: str
    admittance: bool
    final_error: np.ndarray          # (6,) workpiece pose at the end minus the target, m and rad
    leg_error_final_max: float       # m, largest |commanded - actual| extension at the end, 12 legs
    internal_force_mean_abs: np.ndarray  # (6,) N and N m
    duration: float                  # s
    sim_wall: float                  # s
    stroke_events: int
    faults_detected: tuple[dict[str, Any], ...] = ()   # the loop's detections of faulty readings
    faults_injected: tuple[dict[str, Any], ...] = ()   # what the design injected (verify.faults)
    end_stops: tuple[dict[str, Any], ...] = ()         # every touch of an end stop (verify.endstops)
    protective_stop: dict[str, Any] | None = None      # when and why the run stopped (verify.protective)
    internal_force_peak: float = 0.0                   # N, the largest |F_in| force magnitude of the run
    internal_force_limit: float | None = None          # N, the protective stop's trip level
    engine: str = ""                                   # the engine that ran it (verify.loop.ENGINES)
    engine_reason: str = ""                            # why the numpy loop ran it ("" when the map did)

    @classmethod
    def of(cls, record: RunRecord, admittance: bool) -> "RunSummary":
        return cls(record.label, admittance, final_pose_error(record),
                   float(np.abs(final_leg_error(record)).max()), mean_abs_internal(record),
                   float(record.time[-1]), float(record.wall_time), int(record.info["stroke_events"]),
                   tuple(record.info.get("faults_detected", ())), tuple(record.info.get("faults_injected", ())),
                   tuple(record.info.get("end_stops", ())),
                   record.info.get("protective_stop"), float(record.info.get("internal_force_peak_N", 0.0)),
                   record.info.get("internal_force_limit_N"), str(record.info.get("engine", "")),
                   str(record.info.get("engine_reason", "")))

    def _payload(self) -> dict[str, Any]:
        return {"label": self.label, "admittance": self.admittance,
                "final_position_error_mm": keyed(POSE_AXES[:3], self.final_error[:3], 1e3),
                "final_orientation_error_deg": keyed(POSE_AXES[3:], np.rad2deg(self.final_error[3:])),
                "leg_error_final_max_mm": self.leg_error_final_max * 1e3,
                "internal_force_mean_abs_N_Nm": keyed(WRENCH_AXES, self.internal_force_mean_abs),
                "duration_s": self.duration, "sim_wall_s": self.sim_wall, "stroke_events": self.stroke_events,
                "faults_injected": list(self.faults_injected), "faults_detected": list(self.faults_detected),
                "end_stops": list(self.end_stops),
                "protective_stop": self.protective_stop, "internal_force_peak_N": self.internal_force_peak,
                "internal_force_limit_N": self.internal_force_limit, "engine": self.engine,
                "engine_reason": self.engine_reason}


@dataclass(frozen=True)
class ConditionSummary(JsonResult):
    """One working condition over its seeds (Tables 6 and 7 as data, SI).

    The pose and leg errors are those of the runs with admittance (without, when the condition
    was run without admittance only); ``suppression`` and its worst seed are None unless both
    runs of every seed exist. ``acceptance`` judges the worst seed against Table 1 (the leg spec
    on the primary: at the end the secondary still follows a moving Delta q, so its legs are
    reported, not judged).
    """

    SCHEMA = "hexalign.condition/1"
    id: int
    load: str
    mass: float                         # kg
    target: str
    seeds: int
    final_error: np.ndarray             # (6,) mean over seeds, m and rad
    final_error_worst: np.ndarray       # (6,) the largest |error| over seeds, signed
    leg_error_final_max: float          # m, primary legs, over seeds
    leg_error_final_max_secondary: float
    internal_force_with: np.ndarray | None     # (6,) mean |F_in| with admittance, N and N m
    internal_force_without: np.ndarray | None  # (6,) without
    suppression: np.ndarray | None      # (6,) fraction, mean over seeds
    suppression_worst: np.ndarray | None
    acceptance: Acceptance
    duration: float
    sim_wall: float
    stroke_events: int
    end_stops: dict[str, dict[str, Any]] = field(default_factory=dict)   # per mode, :func:`end_stop_summary`
    engines: dict[str, int] = field(default_factory=dict)  # runs per engine that ran them (verify.loop.ENGINES)

    @property
    def accepted(self) -> bool:
        """Every judged cell within Table 1."""
        return self.acceptance.all

    def _payload(self) -> dict[str, Any]:
        def wrench(values: np.ndarray | None, scale: float = 1.0) -> dict[str, float] | None:
            return None if values is None else keyed(WRENCH_AXES, values, scale)

        return {
            "id": self.id, "load": self.load, "mass_kg": self.mass, "target": self.target, "seeds": self.seeds,
            "final_position_error_mm": keyed(POSE_AXES[:3], self.final_error[:3], 1e3),
            "final_orientation_error_deg": keyed(POSE_AXES[3:], np.rad2deg(self.final_error[3:])),
            "final_position_error_worst_mm": keyed(POSE_AXES[:3], self.final_error_worst[:3], 1e3),
            "final_orientation_error_worst_deg": keyed(POSE_AXES[3:], np.rad2deg(self.final_error_worst[3:])),
            "leg_error_final_max_mm": self.leg_error_final_max * 1e3,
            "leg_error_final_max_secondary_mm": self.leg_error_final_max_secondary * 1e3,
            "suppression_percent": wrench(self.suppression, 100.0),
            "suppression_percent_worst": wrench(self.suppression_worst, 100.0),
            "internal_force_mean_abs_with_N_Nm": wrench(self.internal_force_with),
            "internal_force_mean_abs_without_N_Nm": wrench(self.internal_force_without),
            "acceptance": self.acceptance.to_dict(),
            "duration_s": self.duration, "sim_wall_s": self.sim_wall, "stroke_events": self.stroke_events,
            "end_stops": self.end_stops, "engines": self.engines,
        }


def end_stop_summary(records: list[RunRecord]) -> dict[str, Any]:
    """The end-stop touches of some runs (``info["end_stops"]``, :mod:`verify.endstops`): how many runs
    touched a stop, the leg-periods spent on one, the first touch (s), the legs and sides, and the
    largest command beyond the window (mm)."""
    touches = [e for r in records for e in r.info.get("end_stops", ())]
    return {"runs_touching": sum(1 for r in records if r.info.get("end_stops")),
            "runs": len(records),
            "leg_periods": sum(e["periods"] for e in touches),
            "first_s": min((e["first_s"] for e in touches), default=None),
            "legs": sorted({f"{e['platform']} {e['leg']} {e['side']}" for e in touches}),
            "command_beyond_max_mm": max((e["command_beyond_mm"] for e in touches), default=0.0)}


def summarize_condition(plan: CampaignPlan, records: list[RunRecord], condition_id: int, seeds: range) -> ConditionSummary:
    """:class:`ConditionSummary` of one condition from its runs (labels ``c{id}/{adm|none}/s{seed}``)."""
    by_label = {r.label: r for r in records}
    runs = {mode: [by_label.get(f"c{condition_id}/{mode}/s{s}") for s in seeds] for mode in ("adm", "none")}
    complete = {mode: all(r is not None for r in found) for mode, found in runs.items()}
    if not (complete["adm"] or complete["none"]):
        raise CampaignError(f"condition {condition_id}: runs missing for seeds {list(seeds)}")
    judged = runs["adm"] if complete["adm"] else runs["none"]
    pose_err = np.array([final_pose_error(r) for r in judged])
    legs = np.array([final_leg_error(r) for r in judged])
    pose_worst = pose_err[np.argmax(np.abs(pose_err), axis=0), np.arange(6)]
    leg_worst = legs[np.argmax(np.abs(legs), axis=0), np.arange(12)]
    with_, without = (np.array([mean_abs_internal(r) for r in runs[mode]]) if complete[mode] else None
                      for mode in ("adm", "none"))
    sup = suppression(with_, without) if complete["adm"] and complete["none"] else None
    sup_worst = None if sup is None else np.min(sup, axis=0)
    acc = acceptance(plan.acceptance, pose_worst, leg_worst[:6],
                     sup_worst if sup_worst is not None else np.zeros(0))
    cond = plan.condition(condition_id)
    first = [runs[mode][0] for mode in ("adm", "none") if complete[mode]]
    return ConditionSummary(
        cond.id, cond.load, cond.mass, cond.target, len(seeds), np.mean(pose_err, axis=0), pose_worst,
        float(np.abs(legs[:, :6]).max()), float(np.abs(legs[:, 6:]).max()),
        None if with_ is None else np.mean(with_, axis=0), None if without is None else np.mean(without, axis=0),
        None if sup is None else np.mean(sup, axis=0), sup_worst, acc, float(first[0].time[-1]),
        float(max(r.wall_time for r in first)),
        int(sum(r.info["stroke_events"] for mode in runs.values() for r in mode if r is not None)),
        {mode: end_stop_summary(found) for mode, found in runs.items() if complete[mode]},
        dict(Counter(str(r.info.get("engine", "")) for mode in runs.values() for r in mode if r is not None)))


def condition_table(plan: CampaignPlan, records: list[RunRecord], condition_ids: list[int], seeds: int,
                    seed_offset: int = 0) -> tuple[ConditionSummary, ...]:
    """Tables 6 and 7 as data: one :class:`ConditionSummary` per condition."""
    span = range(seed_offset, seed_offset + seeds)
    return tuple(summarize_condition(plan, records, cid, span) for cid in condition_ids)


@dataclass(frozen=True)
class CampaignSummary(JsonResult):
    """A campaign: the conditions over the seeds, the fidelity, the run count and the wall time (s)."""

    SCHEMA = "hexalign.campaign/1"
    fidelity: str
    seeds: int
    runs: int
    wall: float
    conditions: tuple[ConditionSummary, ...]

    @property
    def accepted(self) -> bool:
        """Every cell of every condition within Table 1 in the worst seed."""
        return all(c.accepted for c in self.conditions)

    def condition(self, condition_id: int) -> ConditionSummary:
        """The summary of one condition id."""
        for c in self.conditions:
            if c.id == condition_id:
                return c
        raise KeyError(f"condition {condition_id} is not in this campaign ({[c.id for c in self.conditions]})")

    def suppression_cells(self, worst: bool = False) -> np.ndarray:
        """Suppression (conditions, 6) as fractions, mean over seeds or the worst seed."""
        return np.array([c.suppression_worst if worst else c.suppression for c in self.conditions])

    def _payload(self) -> dict[str, Any]:
        return {"fidelity": self.fidelity, "seeds": self.seeds, "runs": self.runs, "wall_s": self.wall,
                "accepted": self.accepted, "conditions": [c.to_dict() for c in self.conditions]}


def run_campaign(model: LoopModel, plan: CampaignPlan, condition_ids: list[int] | None = None,
                 seeds: int | None = None, workers: int = 2, fidelity: str | None = None, seed_offset: int = 0,
                 progress: Callable[[str], None] | None = None,
                 records_to: Callable[[list[RunRecord], list[RunSpec]], None] | None = None,
                 engine: str = "auto") -> CampaignSummary:
    """Run the nine-condition study (or a subset) of ``plan`` on ``model`` and return the tables.

    ``records_to``, when given, is handed the runs' records and specs (in the same order) before the
    tables are made (``hexalign campaign --trace`` writes them). ``engine``: see :func:`simulate_runs`.

    Raises
    ------
    CampaignError
        Unknown condition ids, a seed count < 1, or a fidelity this build cannot simulate.
    """
    ids = plan.condition_ids if condition_ids is None else list(condition_ids)
    unknown = [i for i in ids if i not in plan.condition_ids]
    if unknown:
        raise CampaignError(f"--conditions: no condition {unknown} in the design (it has {plan.condition_ids})")
    seeds = plan.seeds if seeds is None else seeds
    if seeds < 1:
        raise CampaignError(f"--seeds must be >= 1, got {seeds}")
    fidelity = fidelity or plan.fidelity
    if fidelity not in PLANTS:
        raise CampaignError(f"fidelity must be one of {', '.join(repr(k) for k in PLANTS)}, got {fidelity!r}")
    start = time.perf_counter()
    specs = run_specs(plan, ids, seeds, seed_offset=seed_offset)
    records = simulate_runs(model, specs, workers, progress, fidelity, engine)
    wall = time.perf_counter() - start
    if records_to is not None:
        records_to(records, specs)
    return CampaignSummary(fidelity, seeds, len(records), wall, condition_table(plan, records, ids, seeds, seed_offset))


def stderr_progress(message: str) -> None:
    """A progress line on stderr."""
    print(f"  campaign: {message}", file=sys.stderr, flush=True)

