"""Time-domain evidence of a design: one working condition (``hexalign.simulate``) or the campaign
of the nine (``hexalign.campaign``), both described by the same
:class:`~hexalign.verify.campaign.ConditionSummary`."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

import numpy as np

from .design.cell import Cell, cell_of
from .plan import build_plan
from .design.spec import Design
from . import controller_cache
from .traces import TraceWriter, Traces, build_traces, check_trace_path, trace_columns
from .verify.campaign import (CampaignError, CampaignSummary, ConditionSummary, RunSummary, run_campaign, run_specs,
                              simulate_runs, summarize_condition)
from .verify.files import WRENCH_AXES, JsonResult, keyed
from .models.fidelities import SIMULATED
from .verify.loop import RunRecord, compiled_covers
from .verify.metrics import tracking_error
from .verify.model import loop_model

if TYPE_CHECKING:
    import control as ct

__all__ = ["SimulationResult", "simulate", "campaign", "fault_campaign", "write_traces", "trace_metadata", "FIDELITIES",
           "delivered_controller"]

FIDELITIES = SIMULATED
"""Plants a run can be simulated on: ``multibody`` in pose coordinates (compiled), and the Pinocchio
assembly it is tested against, ``multibody-pinocchio`` (the reference; about 20x slower)."""


@dataclass(frozen=True)
class SimulationResult(JsonResult):
    """One working condition at one disturbance draw.

    Attributes
    ----------
    condition : ConditionSummary
        The same summary a campaign gives for this condition (one seed).
    fidelity : str
    seed : int
        Offset added to the design's disturbance seeds.
    runs : tuple of RunSummary
        The run with admittance (when simulated) and the run without.
    records : tuple of RunRecord
        The time series (SI), in the order of ``runs``; not in the JSON.
    observer_tracking_error, observer_tracking_error_band : ndarray (6,) or None
        RMS error of the leg-force observer's F_in against the bushing's, raw and below 10 Hz
        (fraction), when the design's force source is the legs.
    traces : Traces or None
        The runs' time series as a table, a row per control sample per run, in the file units the
        column names say (:mod:`hexalign.traces`; README "Traces"); not in the JSON. Written by
        :meth:`to_parquet` and :meth:`to_csv`.
    """

    SCHEMA = "hexalign.simulation/1"
    condition: ConditionSummary
    fidelity: str
    seed: int
    runs: tuple[RunSummary, ...]
    records: tuple[RunRecord, ...]
    observer_tracking_error: np.ndarray | None = None
    observer_tracking_error_band: np.ndarray | None = None
    traces: Traces | None = field(default=None, compare=False, repr=False)

    def to_parquet(self, path: str | Path) -> Path:
        """Write :attr:`traces` as Parquet (pyarrow; the schema in the file's metadata), atomically."""
        return self._traces().to_parquet(path)

    def to_csv(self, path: str | Path) -> Path:
        """Write :attr:`traces` as CSV (the schema in a first comment line), atomically."""
        return self._traces().to_csv(path)

    def _traces(self) -> Traces:
        if self.traces is None:
            raise CampaignError("this result has no traces (it was not made by hexalign.simulate)")
        return self.traces

    def _payload(self) -> dict[str, Any]:
        out: dict[str, Any] = {"fidelity": self.fidelity, "seed": self.seed, "condition": self.condition.to_dict(),
                               "runs": [r.to_dict() for r in self.runs]}
        if self.observer_tracking_error is not None:
            out["observer_tracking_error_percent"] = keyed(WRENCH_AXES, self.observer_tracking_error, 100.0)
            out["observer_tracking_error_below_10Hz_percent"] = keyed(WRENCH_AXES, self.observer_tracking_error_band,
                                                                      100.0)
        return out


def delivered_controller(design: Design, controller: Any = None) -> Any:
    """What the loop runs: ``controller`` when given, else the design's discrete controller from the
    cache as matrices (:func:`hexalign.controller_cache.lookup`, re-checked; python-control is not
    imported), else :func:`hexalign.position.discrete_controller` (synthesised and kept).

    Returns
    -------
    control.StateSpace or controller_cache.ControllerMatrices
        Either has ``A, B, C, D`` and ``dt`` (s).
    """
    if controller is not None:
        return controller
    cached = controller_cache.lookup(design)
    if cached is not None:
        return cached
    from .position import discrete_controller  # noqa: PLC0415  (python-control, the synthesis)

    return discrete_controller(design)


def _fidelity(design: Design, fidelity: str | None) -> str:
    chosen = fidelity or design.simulation.fidelity
    if chosen not in FIDELITIES:
        raise CampaignError(f"fidelity must be one of {FIDELITIES}, got {chosen!r}")
    return chosen


def _model(design: Design, controller: ct.StateSpace | None, cell: Cell | None) -> Any:
    """The loop model of the design's cell and controller as the caller made them (the controller
    synthesised, the cell built, when not given)."""
    return loop_model(cell_of(design, cell), delivered_controller(design, controller))


def simulate(design: Design, condition: int, fidelity: str | None = None, admittance: bool = True, seed: int = 0,
             controller: ct.StateSpace | None = None, workers: int | None = None,
             cell: Cell | None = None) -> SimulationResult:
    """One condition of the design's Table 5 in the primary-secondary loop (4 s at the control rate).

    Parameters
    ----------
    design : Design
    condition : int
        Condition id.
    fidelity : {"rigid-drive", "multibody", "multibody-pinocchio"}, optional
        Default: the design's ``[simulation] fidelity``.
    admittance : bool
        True: the run with admittance and the run without (for the suppression); False: without only.
    seed : int
        Added to the design's disturbance seeds.
    controller : control.StateSpace, optional
        Discrete per-leg controller; synthesized from the design when omitted.
    workers : int, optional
        Processes, or threads of the compiled chain (default: 2 where the compiled chain covers the runs
        and on multibody-pinocchio, else 1).
    cell : Cell, optional
        The design's cell as the calling command built it; built from ``design`` when omitted.
    """
    cond = design.condition(condition)
    fidelity = _fidelity(design, fidelity)
    model = _model(design, controller, cell)
    plan = build_plan(design)
    modes = (True, False) if admittance else (False,)
    specs = run_specs(plan, [cond.id], 1, admittance=modes, seed_offset=seed)
    if workers is None:      # two threads on the compiled chain, two processes for the Pinocchio assembly
        workers = 2 if fidelity == "multibody-pinocchio" or compiled_covers(model, specs, fidelity) else 1
    records = simulate_runs(model, specs, workers=workers, fidelity=fidelity)
    summary = summarize_condition(plan, records, cond.id, range(seed, seed + 1))
    raw = band = None
    legs = [r for r in records if r.internal_force_estimate is not None]
    if legs:
        raw = tracking_error(legs[0].internal_force_estimate, legs[0].internal_force, model.period)
        band = tracking_error(legs[0].internal_force_estimate, legs[0].internal_force, model.period, band=10.0)
    runs = tuple(RunSummary.of(r, mode) for r, mode in zip(records, modes))
    traces = build_traces(model, records, specs, trace_metadata(design, fidelity, f"condition {cond.id}, seed {seed}"))
    return SimulationResult(summary, fidelity, seed, runs, tuple(records), raw, band, traces)


def trace_metadata(design: Design, fidelity: str, what: str) -> dict[str, str]:
    """What a trace file records of where it came from: the design (name, source, sha256 of the file
    and of its contents), the fidelity and what was run."""
    return {"design": design.name, "design_source": str(design.source), "design_file_sha256": design.sha256,
            "design_sha256": design.design_sha256, "fidelity": fidelity, "runs": what}


def campaign(design: Design, conditions: list[int] | None = None, seeds: int | None = None,
             fidelity: str | None = None, workers: int = 2, controller: ct.StateSpace | None = None,
             progress: Callable[[str], None] | None = None, trace: str | Path | None = None,
             cell: Cell | None = None) -> CampaignSummary:
    """The working conditions (default: all), with and without admittance, over ``seeds`` draws.

    Parameters
    ----------
    trace : str or Path, optional
        Also write every run's time series there (``.parquet`` or ``.csv``; :func:`write_traces`).
    controller, cell : optional
        The design's discrete controller and cell as the calling command made them (synthesised and
        built from ``design`` when omitted).

    Returns
    -------
    CampaignSummary
        One :class:`ConditionSummary` per condition (mean and worst over the seeds), ``accepted``.
    """
    if workers < 1:
        raise CampaignError(f"workers must be >= 1, got {workers}")
    if trace is not None:
        check_trace_path(trace)
    model = _model(design, controller, cell)
    plan = build_plan(design)

    def write(records: list[RunRecord], specs: list) -> None:
        write_traces(trace, model, records, specs,
                     trace_metadata(design, records[0].info.get("fidelity", ""), f"campaign, {len(records)} runs"))

    return run_campaign(model, plan, conditions, seeds, workers, fidelity, progress=progress,
                        records_to=write if trace is not None else None)


def fault_campaign(design: Design, count: int, seed: int | None = None, fidelity: str | None = None,
                   workers: int = 2, controller: ct.StateSpace | None = None,
                   progress: Callable[[str], None] | None = None, cell: Cell | None = None) -> Any:
    """``count`` random fault scenarios (:func:`verify.fault_campaign.run_fault_campaign`) of the design,
    drawn from ``seed`` (default: the design's asynchrony seed), on ``fidelity`` (default the design's), in
    ``cell`` with ``controller`` (the design's, built and synthesised when omitted).

    Returns
    -------
    verify.fault_campaign.FaultCampaign
        The survival table per kind and every scenario's outcome.
    """
    from .verify.fault_campaign import run_fault_campaign  # noqa: PLC0415

    if workers < 1:
        raise CampaignError(f"workers must be >= 1, got {workers}")
    if fidelity is not None and fidelity not in SIMULATED:
        raise CampaignError(f"fidelity must be one of {', '.join(repr(k) for k in SIMULATED)}, got {fidelity!r}")
    model = _model(design, controller, cell)
    plan = build_plan(design)
    return run_fault_campaign(model, plan, count, plan.asynchrony.seed if seed is None else seed, fidelity, workers,
                              progress)


def write_traces(path: str | Path, model: Any, records: list[RunRecord], specs: list, metadata: dict[str, str],
                 runs_per_chunk: int = 8) -> Path:
    """Write the traces of many runs to ``path`` (Parquet or CSV by its extension), ``runs_per_chunk``
    runs at a time (a Parquet row group each): the table of all runs is never held at once.

    Parameters
    ----------
    path : str or Path
    model : LoopModel
        The runs' model.
    records, specs : list of RunRecord, RunSpec
    metadata : dict
        See :func:`trace_metadata`.

    Returns
    -------
    Path
        Written atomically: the whole file or nothing.
    """
    estimate = any(r.internal_force_estimate is not None for r in records)
    plans: dict[bytes, Any] = {}           # the planned poses of each distinct path, computed once
    with TraceWriter(path, metadata, estimate=estimate) as writer:
        for i in range(0, len(records), runs_per_chunk):
            chunk = build_traces(model, records[i:i + runs_per_chunk], specs, plans=plans)
            if estimate and "F_in_estimate_Fx_N" not in chunk.columns:
                chunk.columns.update({n: np.full(chunk.rows, np.nan) for n, _, _ in trace_columns(True)
                                      if n not in chunk.columns})
            writer.write(chunk)
    return Path(path)
