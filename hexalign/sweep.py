"""Design sweeps (``hexalign sweep``): how the certificate and the campaign move with the design's keys.

Every ``--vary KEY=V1,V2,...`` names a key of the design file by its path (:mod:`design.variants`),
checked against the schema with each of its values before anything runs. The variants are the full
grid of the values, or ``--lhs N`` points of a Latin hypercube over each key's range
(:mod:`verify.sweep`). Each variant, as one task (on a Dask ``LocalCluster`` of ``workers`` or at a
``scheduler``'s address), goes through:

1. ``check``: the design validated as a file would be, its position controller synthesised and
   cross-checked, its cylinder re-identified (:func:`hexalign.validation.validated_synthesis`);
2. ``certificate``: :func:`hexalign.certify` with the sweep's options (the verdict, the decay rate,
   the delay margin in samples and the stable boundary);
3. ``campaign``: the conditions over ``seeds`` draws (worst-seed suppression per axis, the worst
   final pose error, the peak |F_in| and the end-stop touches of the runs with admittance).

A step that refuses the variant (a :class:`~hexalign.models.errors.HexalignError`) makes it a row
with the step and the reason, and the sweep goes on. Records are written per variant as they
finish (:func:`verify.sweep.run_sweep`): the same command resumes a killed sweep. The table
(``sweep.parquet``, ``sweep.csv``) has a row per variant in the grid's order; ``report.html`` shows
it with a heat map over two keys, the Pareto front and the certified region.

The ``check`` step's synthesis depends on the cylinder, the weights, the control period, the
synthesis route, the leg step and its acceptance only (:data:`SYNTHESIS_INPUTS`): a worker
computes it once for the variants that share those and reuses it for the others.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from .design.spec import Design, load_design, read_design_file
from .design.variants import KeyPath, VaryError, parse_values, resolve_key, variant_design
from .models.errors import HexalignError
from .models.fingerprint import fingerprint
from .sweep_output import TABLE_SCHEMA, write_outputs
from .verify.files import JsonResult, WRENCH_AXES

__all__ = ["SweepResult", "SweepRow", "sweep", "variant_task", "parse_vary", "SYNTHESIS_INPUTS", "TABLE_SCHEMA",
           "pareto_front"]

STEPS = ("check", "certificate", "campaign")
SYNTHESIS_INPUTS = ("actuator", "weights", "position_route", "simulation.control_period", "disturbances.step",
                    "acceptance.leg_length")
"""What of a design the ``check`` step's synthesis and identification read (dotted attribute paths)."""

_CHECKED: dict[str, tuple[dict[str, Any], Any]] = {}


def _synthesis_key(design: Design) -> str:
    parts = []
    for path in SYNTHESIS_INPUTS:
        value: Any = design
        for name in path.split("."):
            value = getattr(value, name)
        parts.append(value)
    return fingerprint(parts)


def _checked(design: Design) -> tuple[dict[str, Any], Any]:
    """The check step: :func:`validated_synthesis`, once per distinct :data:`SYNTHESIS_INPUTS` in this process."""
    from .validation import validated_synthesis  # noqa: PLC0415

    key = _synthesis_key(design)
    if key not in _CHECKED:
        if len(_CHECKED) >= 16:
            _CHECKED.clear()
        _CHECKED[key] = validated_synthesis(design)
    return _CHECKED[key]


def parse_vary(texts: Sequence[str], raw: dict[str, Any], source: str | Path) -> list[tuple[KeyPath, tuple[Any, ...]]]:
    """The ``--vary KEY=V1,V2,...`` options, each key path and value checked against the schema.

    Raises
    ------
    VaryError
        No ``=``, an unknown key, a key given twice, a value of the wrong type or out of its bound.
    """
    if not texts:
        raise VaryError("--vary: give at least one KEY=V1,V2,... (e.g. bushing.stiffness_translation_N_per_mm=2e4,3.5e4)")
    out: list[tuple[KeyPath, tuple[Any, ...]]] = []
    for text in texts:
        if "=" not in text:
            raise VaryError(f"--vary {text}: write KEY=V1,V2,... (no '=' found)")
        path, values = text.split("=", 1)
        kp = resolve_key(path, raw)
        if any(kp.text == k.text for k, _ in out):
            raise VaryError(f"--vary {kp.text}: the key is given twice; give all its values in one --vary")
        out.append((kp, parse_values(kp, values.split(","), raw, source)))
    return out


def variant_task(raw: dict[str, Any], source: str, base_sha256: str, overrides: dict[str, Any],
                 options: dict[str, Any]) -> dict[str, Any]:
    """One variant through check, certificate and campaign: its record (JSON-ready, units in the keys).

    Pure in its arguments (the file's parsed TOML, its path and SHA-256, the overrides in file units,
    the sweep's options); a step's refusal ends the variant's record with ``status = "refused"``.
    """
    from .certification import certify  # noqa: PLC0415
    from .design.cell import build_cell  # noqa: PLC0415
    from .plan import build_plan  # noqa: PLC0415
    from .verify.campaign import run_campaign  # noqa: PLC0415
    from .verify.model import loop_model  # noqa: PLC0415

    record: dict[str, Any] = {"status": "ok", "refused_by": None, "reason": ""}
    step = "check"
    try:
        design = variant_design(raw, source, base_sha256, {resolve_key(k, raw): v for k, v in overrides.items()})
        found, synthesis = _checked(design)
        record["gamma"] = found["gamma"]
        step = "certificate"
        cell = build_cell(design)           # the variant's cell, built once for its certificate and campaign
        cert = certify(design, synthesis.discrete, along=options["along"], max_drift=False, cell=cell,
                       delay=options["delay_limit"] > 0, fidelity=options["certificate"],
                       delay_limit=options["delay_limit"])
        record.update({"certified": bool(cert.certified), "verdict": cert.verdict, "decay_rate": cert.decay_rate,
                       "delay_margin_samples": cert.max_delay_samples,
                       "stable_delay_samples": cert.stable_delay_samples, "certificate_reason": cert.reason})
        step = "campaign"
        runs: list[Any] = []
        summary = run_campaign(loop_model(cell, synthesis.discrete), build_plan(design),
                               options["conditions"], options["seeds"], 1, options["fidelity"],
                               records_to=lambda records, specs: runs.extend(records), engine=options["engine"])
        record.update(_campaign_metrics(summary, runs))
    except HexalignError as exc:
        record.update({"status": "refused", "refused_by": step, "reason": str(exc)})
    return record


def _campaign_metrics(summary: Any, runs: list[Any]) -> dict[str, Any]:
    """The campaign's numbers of a row: worst-seed suppression (least over the conditions, per axis), the
    worst final pose error, and over the runs with admittance the peak |F_in| and the end-stop touches."""
    worst = np.array([c.suppression_worst for c in summary.conditions]) * 100
    pose = np.array([c.final_error_worst for c in summary.conditions])
    adm = [r for r in runs if "/adm/" in r.label]
    return {"suppression_worst_percent": {a: float(v) for a, v in zip(WRENCH_AXES, worst.min(axis=0))},
            "suppression_worst_min_percent": float(worst.min()),
            "final_position_error_worst_mm": float(np.abs(pose[:, :3]).max() * 1e3),
            "final_orientation_error_worst_deg": float(np.rad2deg(np.abs(pose[:, 3:]).max())),
            "internal_force_peak_N": float(max(r.info.get("internal_force_peak_N", 0.0) for r in adm)),
            "end_stop_touches": int(sum(len(r.info.get("end_stops", ())) for r in adm)),
            "accepted": bool(summary.accepted), "runs": int(summary.runs)}


# --------------------------------------------------------------------------- the table

OBJECTIVES = (("suppression_worst_min_percent", +1), ("delay_margin_samples", +1), ("final_position_error_worst_mm", -1))
"""The Pareto front's objectives (column, +1 to maximise, -1 to minimise)."""


def pareto_front(values: np.ndarray, rtol: float = 1e-6) -> np.ndarray:
    """Which rows of ``values`` (n, k), every column to be maximised, no other row dominates (bool (n,)).

    A row dominates another when it is at least as good in every column and better in one, "better"
    meaning by more than ``rtol`` times the column's largest magnitude: numbers from iterative solvers
    that differ in their last bits are ties, not a ranking. Rows with a NaN are on no front.
    """
    values = np.asarray(values, dtype=float)
    ok = ~np.isnan(values).any(axis=1)
    front = ok.copy()
    if not ok.any():
        return front
    others = values[ok]
    tol = rtol * np.max(np.abs(others), axis=0)
    for i in np.flatnonzero(ok):
        dominated = np.any(np.all(others >= values[i] - tol, axis=1) & np.any(others > values[i] + tol, axis=1))
        front[i] = not dominated
    return front


@dataclass(frozen=True)
class SweepRow:
    """One variant: its overrides (key path -> value, file units) and its record (:func:`variant_task`)."""

    variant: str
    overrides: dict[str, Any]
    record: dict[str, Any]
    pareto: bool = False

    def flat(self, keys: Sequence[str]) -> dict[str, Any]:
        """The row of the table: the keys, then the steps' numbers (None where a step did not run)."""
        r = self.record
        sup = r.get("suppression_worst_percent") or {}
        row: dict[str, Any] = {"variant": self.variant, **{k: self.overrides[k] for k in keys},
                               "status": r["status"], "refused_by": r["refused_by"], "reason": r["reason"]}
        for name in ("gamma", "certified", "verdict", "decay_rate", "delay_margin_samples", "stable_delay_samples",
                     "suppression_worst_min_percent"):
            row[name] = r.get(name)
        row.update({f"suppression_worst_{a}_percent": sup.get(a) for a in WRENCH_AXES})
        for name in ("final_position_error_worst_mm", "final_orientation_error_worst_deg", "internal_force_peak_N",
                     "end_stop_touches", "accepted"):
            row[name] = r.get(name)
        row["pareto"] = self.pareto
        row["computed_unix_s"] = r.get("finished_unix_s")
        return row


@dataclass(frozen=True)
class SweepResult(JsonResult):
    """A design sweep: the varied keys, one row per variant (the grid's order), the files written.

    Attributes
    ----------
    design : dict
        The base design's ``name``, ``source`` and ``sha256``.
    keys : tuple of dict
        ``{"key": path, "values": [...]}`` of each ``--vary`` (file units).
    sampling : str
        ``grid`` or ``lhs``.
    rows : tuple of SweepRow
    computed : int
        Variants computed by this run (the others were in the store).
    files : tuple of Path
    wall : float
        s.
    options : dict
        The steps' options (certificate, along, delay limit, conditions, seeds, fidelity).
    """

    SCHEMA = "hexalign.sweep/1"
    design: dict[str, Any]
    keys: tuple[dict[str, Any], ...]
    sampling: str
    rows: tuple[SweepRow, ...]
    computed: int
    files: tuple[Path, ...]
    wall: float
    options: dict[str, Any]

    @property
    def key_names(self) -> list[str]:
        return [k["key"] for k in self.keys]

    def table(self) -> list[dict[str, Any]]:
        """The table's rows as dicts (column -> value)."""
        return [r.flat(self.key_names) for r in self.rows]

    def _payload(self) -> dict[str, Any]:
        return {"design": self.design, "keys": list(self.keys), "sampling": self.sampling,
                "variants": len(self.rows), "computed": self.computed,
                "certified": sum(bool(r.record.get("certified")) for r in self.rows),
                "refused": sum(r.record["status"] != "ok" for r in self.rows), "options": self.options,
                "files": [str(f) for f in self.files], "wall_s": self.wall, "table_schema": TABLE_SCHEMA,
                "rows": self.table()}


def _with_front(rows: list[SweepRow]) -> list[SweepRow]:
    values = np.array([[np.nan if r.record.get(c) is None else sign * float(r.record[c]) for c, sign in OBJECTIVES]
                       for r in rows], dtype=float).reshape(len(rows), len(OBJECTIVES))
    if len(rows) and np.isnan(values[:, 1]).all():        # no delay search: the front of the other two
        values = values[:, [0, 2]]
    front = pareto_front(values) if len(rows) else np.zeros(0, bool)
    return [SweepRow(r.variant, r.overrides, r.record, bool(f)) for r, f in zip(rows, front)]


# --------------------------------------------------------------------------- the command

def sweep(design_path: str | Path | None, vary: Sequence[str], out: str | Path, lhs: int | None = None, seed: int = 0,
          seeds: int = 1, conditions: list[int] | None = None, fidelity: str | None = None,
          certificate: str = "multibody", along: int = 2, delay_limit: int = 20, engine: str = "auto",
          workers: int | None = 2,
          scheduler: str | None = None, overwrite: bool = False,
          progress: Callable[[str], None] | None = None) -> SweepResult:
    """Run (or resume) a design sweep into ``out`` and write its table and report.

    Parameters
    ----------
    design_path : str or Path, optional
        The base design file (None: the paper's).
    vary : sequence of str
        ``KEY=V1,V2,...`` (file units); with ``lhs`` ``KEY=LOW,HIGH``.
    out : str or Path
        The folder of the store, the table (``sweep.parquet``, ``sweep.csv``) and ``report.html``.
    lhs : int, optional
        A Latin hypercube of this many points instead of the full grid, drawn from ``seed``.
    seeds : int
        Disturbance draws of each variant's campaign (>= 1).
    conditions : list of int, optional
        The campaign's conditions (default: all of the design's).
    fidelity : str, optional
        The campaign's plant (default: the design's).
    certificate : {"multibody", "rigid-drive"}
        The plant the certificate covers (:func:`hexalign.certify`).
    along : int
        Poses per target motion of the certificate (>= 1).
    delay_limit : int
        Most samples of the delay-margin search (0: no delay margin).
    engine : str
        The campaign's loop engine (:data:`verify.loop.ENGINES`): ``auto`` compiles each variant's loop
        (seconds), worth it for long campaigns; ``casadi`` runs the same map in CasADi's virtual machine
        without compiling, quicker for a few runs per variant.
    workers : int, optional
        Dask ``LocalCluster`` workers (default 2); ignored with ``scheduler``; None (and no ``scheduler``):
        every variant in this process, one after the other.
    scheduler : str, optional
        A running Dask scheduler's address.
    overwrite : bool
        Clear the store's records in ``out`` first.

    Raises
    ------
    VaryError, DesignError
        A bad ``--vary`` or base design: before any variant runs.
    SweepError, StoreError, OutputError
    """
    from .models.fidelities import CERTIFIED, SIMULATED  # noqa: PLC0415
    from .outputs import prepare_output_dir  # noqa: PLC0415
    from .verify.sweep import Axis, SweepError, grid, latin_hypercube, run_sweep, sweep_key  # noqa: PLC0415

    started = time.perf_counter()
    base = load_design(design_path)
    source, raw, sha = read_design_file(design_path)
    axes = [Axis(kp.text, values, kp.integer) for kp, values in parse_vary(vary, raw, source)]
    if lhs is not None:
        for kp_axis in axes:
            if not all(isinstance(v, (int, float)) for v in kp_axis.values):
                raise VaryError(f"--vary {kp_axis.key}: --lhs samples numbers; this key takes strings")
    variants = latin_hypercube(axes, lhs, seed) if lhs is not None else grid(axes)
    if seeds < 1:
        raise SweepError(f"--seeds must be >= 1, got {seeds}")
    if along < 1:
        raise SweepError(f"--along must be >= 1, got {along}")
    if delay_limit < 0:
        raise SweepError(f"--delay-limit must be >= 0, got {delay_limit}")
    from .verify.loop import ENGINES  # noqa: PLC0415

    if engine not in ENGINES:
        raise SweepError(f"--engine must be one of {', '.join(ENGINES)}, got {engine!r}")
    if certificate not in CERTIFIED:
        raise SweepError(f"--certificate must be one of {', '.join(CERTIFIED)}, got {certificate!r}")
    fidelity = fidelity or base.simulation.fidelity
    if fidelity not in SIMULATED:
        raise SweepError(f"--fidelity must be one of {', '.join(SIMULATED)}, got {fidelity!r}")
    ids = [c.id for c in base.conditions]
    conditions = list(ids) if conditions is None else list(conditions)
    unknown = [c for c in conditions if c not in ids]
    if unknown:
        raise SweepError(f"--conditions: no condition {unknown} in {source} (it has {ids})")
    if workers is not None and workers < 1 and scheduler is None:
        raise SweepError(f"--workers must be >= 1, got {workers}")
    out = prepare_output_dir(out)
    steps = {"certificate": certificate, "along": along, "delay_limit": delay_limit}
    camp = {"conditions": conditions, "seeds": seeds, "fidelity": fidelity, "engine": engine}
    options = {**steps, **camp}
    key = sweep_key(base.name, sha, str(source), steps, camp)
    records, computed = run_sweep(variant_task, variants, lambda v, _k: (raw, str(source), sha, v, options), out, key,
                        workers=None if scheduler else workers, scheduler=scheduler, overwrite=overwrite,
                        progress=progress)
    rows = _with_front([SweepRow(r["variant"], r["overrides"], r) for r in records])
    keys = tuple({"key": a.key, "values": list(a.values)} for a in axes)
    result = SweepResult({"name": base.name, "source": str(source), "sha256": sha}, keys,
                         "lhs" if lhs is not None else "grid", tuple(rows), computed, (), 0.0, options)
    files = write_outputs(result, out)
    return SweepResult(result.design, keys, result.sampling, result.rows, computed, tuple(files),
                       time.perf_counter() - started, options)

