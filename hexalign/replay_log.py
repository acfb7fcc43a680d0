"""``hexalign replay``: a logged run's leg commands drive the design's model; measured against simulated.

The validation a user does before trusting a certificate: does the model of the cell (the per-leg
position controllers, the cylinders of eq. 16, the platforms, the workpiece and the bushing) turn
the commands their cell was given into the leg lengths and the bushing wrench their cell measured?

The log is a trace in :mod:`hexalign.traces`'s column schema (CSV or Parquet): ``t_s``, the twelve
leg commands ``primary_leg_command_mm_1`` ... ``secondary_leg_command_mm_6`` (required), and the
measured channels to compare, any of the twelve ``*_leg_length_mm_*`` and the six ``bushing_*``
wrench components; a ``run`` column may hold several runs (each replayed). The model runs at the
design's control period from rest at the workpiece's home pose (the platforms' home lengths): each
period, as the loop of :mod:`hexalign.verify.loop` does, the plant's legs are read, the plant observed
(poses, bushing wrench; :class:`hexalign.verify.plants.Plant`'s public methods), the per-leg
controllers stepped on the logged command minus the model's extension, and the plant advanced with
their outputs. The admittance is not simulated: the logged commands already hold its compensation
(and whatever else the cell's controller did), so the replay checks the plant, open loop in the
commands and closed in the position loops, the part of the model a certificate rests on.

The load the run carried comes from ``--condition N`` (its mass), or from a run label
``c{N}/...``. Per channel the report gives the NRMSE (RMS of simulated - measured over the measured
channel's range) and the largest error, in the channel's unit.
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .design.cell import build_cell
from .plan import build_plan
from .design.spec import Design
from .models.errors import HexalignError
from .position import discrete_controller
from .synthesis.compensation import ControllerBank
from .traces import Traces, check_trace_path, read_trace, save_png
from .verify.fidelities import PLANTS
from .verify.files import JsonResult
from .verify.model import RunSpec, loop_model

__all__ = ["COMMAND_COLUMNS", "LENGTH_COLUMNS", "WRENCH_COLUMNS", "ReplayError", "ReplayResult", "replay"]

_PLATFORMS = ("primary", "secondary")
COMMAND_COLUMNS = tuple(f"{p}_leg_command_mm_{i}" for p in _PLATFORMS for i in range(1, 7))
LENGTH_COLUMNS = tuple(f"{p}_leg_length_mm_{i}" for p in _PLATFORMS for i in range(1, 7))
WRENCH_COLUMNS = tuple(f"bushing_{w}" for w in ("Fx_N", "Fy_N", "Fz_N", "Mx_Nm", "My_Nm", "Mz_Nm"))
PERIOD_TOLERANCE = 1e-6
"""The log's sample interval may differ from the control period by this fraction."""


class ReplayError(HexalignError):
    """A log that cannot be replayed (a column missing, the wrong sample rate, no load)."""


@dataclass(frozen=True)
class ReplayResult(JsonResult):
    """Measured against simulated, per run and channel.

    Attributes
    ----------
    log : str
    fidelity : str
    runs : tuple of dict
        Per run: ``label``, ``samples``, ``load_kg``, and ``channels``: channel -> ``{"nrmse": fraction,
        "max_error": in the channel's unit}``.
    simulated : dict of str to Traces
        Per run, the model's channels (same names, file units); not in the JSON.
    warnings : tuple of str
    """

    SCHEMA = "hexalign.replay/1"
    log: str
    fidelity: str
    runs: tuple[dict[str, Any], ...]
    simulated: dict[str, Traces]
    warnings: tuple[str, ...] = ()

    def worst(self, columns: tuple[str, ...]) -> float:
        """The largest NRMSE over the runs and the ``columns`` present (fraction; NaN if none)."""
        values = [c["nrmse"] for r in self.runs for name, c in r["channels"].items() if name in columns]
        return float(max(values)) if values else float("nan")

    def _payload(self) -> dict[str, Any]:
        return {"log": self.log, "fidelity": self.fidelity,
                "runs": [{"label": r["label"], "samples": r["samples"], "load_kg": r["load_kg"],
                          "channels": {k: {"nrmse_percent": v["nrmse"] * 100, "max_error": v["max_error"],
                                           "unit": _unit(k)} for k, v in r["channels"].items()}}
                         for r in self.runs],
                "warnings": list(self.warnings)}


def _unit(column: str) -> str:
    """The unit of a compared channel: ``mm`` (leg lengths), ``N`` or ``N m`` (bushing wrench)."""
    return {"N": "N", "Nm": "N m"}.get(column.rsplit("_", 1)[1], "mm")


def _load(plan: Any, label: str, condition: int | None) -> float:
    """The mass (kg) the run carried: ``condition``'s, or that of the condition its label names."""
    if condition is None:
        found = re.match(r"^c(\d+)/", label)
        if not found:
            raise ReplayError(f"replay: run {label!r}: give --condition N (the condition whose load the run carried)")
        condition = int(found.group(1))
    try:
        return float(plan.condition(condition).mass)
    except HexalignError as exc:
        raise ReplayError(f"replay: {exc}") from None


def replay(design: Design, log: str | Path, fidelity: str | None = None, condition: int | None = None,
           run: str | None = None, controller: Any = None, plot: str | Path | None = None) -> ReplayResult:
    """Replay a logged run on the design's model (module docstring).

    Parameters
    ----------
    design : Design
    log : str or Path
        ``.csv`` or ``.parquet`` in the trace schema.
    fidelity : {"rigid-drive", "multibody", "multibody-pinocchio"}, optional
        Default: the design's.
    condition : int, optional
        The load's condition (default: from the run labels).
    run : str, optional
        Replay only this run of the log.
    controller : control.StateSpace, optional
        The discrete per-leg controller (default: synthesised from the design).
    plot : str or Path, optional
        A PNG of measured against simulated (the first run replayed).

    Raises
    ------
    ReplayError
        A missing column, a sample interval other than the control period, an unknown run or load.
    """
    if plot is not None:
        check_trace_path(plot, "--plot", {".png": "png"})
    fidelity = fidelity or design.simulation.fidelity
    if fidelity not in PLANTS:
        raise ReplayError(f"replay: fidelity must be one of {sorted(PLANTS)}, got {fidelity!r}")
    traces = read_trace(log)
    missing = [c for c in ("t_s", *COMMAND_COLUMNS) if c not in traces.columns]
    if missing:
        raise ReplayError(f"--log {log}: missing column(s) {', '.join(missing[:4])}"
                          f"{' ...' if len(missing) > 4 else ''}: the replay needs t_s and the twelve leg commands")
    measured = [c for c in (*LENGTH_COLUMNS, *WRENCH_COLUMNS) if c in traces.columns]
    if not measured:
        raise ReplayError(f"--log {log}: no measured channel to compare (*_leg_length_mm_*, bushing_*)")
    if "run" not in traces.columns:
        traces = Traces({**traces.columns, "run": np.full(traces.rows, "log", dtype=object)}, traces.metadata)
    labels = traces.runs
    if run is not None:
        if run not in labels:
            raise ReplayError(f"replay: --run {run!r}: the log has the runs {labels}")
        labels = [run]
    cell, plan = build_cell(design), build_plan(design)
    period = plan.period
    home = np.concatenate([g.home_lengths for g in cell.geometries])
    p1_home, p2_home = cell.workpiece.platform_poses(plan.workpiece_home)
    runs, simulated, warnings = [], {}, []
    specs, commands = {}, {}
    for label in labels:
        cols = traces.run(label)
        t = cols["t_s"]
        dt = np.diff(t)
        off = np.flatnonzero(np.abs(dt - period) > PERIOD_TOLERANCE * period)
        if t.size < 2 or off.size:
            bad = int(off[0]) + 2 if off.size else 1
            raise ReplayError(f"--log {log}: run {label!r}, its sample {bad}, column t_s: the replay runs at the "
                              f"design's control period {period:g} s; resample the log to it")
        load = _load(plan, label, condition)
        specs[label] = RunSpec(label, np.tile(plan.workpiece_home, (t.size, 1)), np.zeros((t.size, 6)), False, load)
        commands[label] = np.column_stack([cols[c] for c in COMMAND_COLUMNS]) * 1e-3 - home
        have = [i for i, c in enumerate(LENGTH_COLUMNS) if c in cols]
        if have:
            first = np.array([cols[LENGTH_COLUMNS[i]][0] for i in have]) * 1e-3
            if np.max(np.abs(first - home[have])) > 1e-6:
                warnings.append(f"run {label!r}: its first measured lengths are up to "
                                f"{np.max(np.abs(first - home[have])) * 1e3:.4g} mm from home; the model starts at home")
    # the log is usable: the controller given, else the design's synthesised
    model = loop_model(cell, discrete_controller(design) if controller is None else controller)
    by_length: dict[int, list[str]] = {}
    for label in labels:                  # runs of one length advance together
        by_length.setdefault(commands[label].shape[0], []).append(label)
    for group in by_length.values():
        t = traces.run(group[0])["t_s"]
        sims = _simulate(model, fidelity, [specs[g] for g in group], np.stack([commands[g] for g in group], axis=1),
                         p1_home, p2_home, home, t)
        simulated.update(zip(group, (Traces(s) for s in sims)))
    for label in labels:
        cols, sim = traces.run(label), simulated[label]
        channels = {}
        for c in measured:
            err = sim[c] - cols[c]
            span = float(np.ptp(cols[c]))
            channels[c] = {"nrmse": float(np.sqrt(np.mean(err**2)) / span) if span > 0 else float("nan"),
                           "max_error": float(np.max(np.abs(err)))}
        runs.append({"label": label, "samples": int(cols["t_s"].size), "load_kg": specs[label].load_mass,
                     "channels": channels})
    result = ReplayResult(str(log), fidelity, tuple(runs), simulated, tuple(warnings))
    if plot is not None:
        _plot(traces.run(labels[0]), simulated[labels[0]], plot, f"replay of {Path(log).name}, run {labels[0]} "
                                                                   f"({fidelity})")
    return result


def _simulate(model: Any, fidelity: str, specs: list[RunSpec], commands: np.ndarray, p1: np.ndarray, p2: np.ndarray,
              home: np.ndarray, t: np.ndarray) -> list[dict[str, np.ndarray]]:
    """R runs of the model driven by their commanded extensions (N, R, 12), m, together: per run its
    measured lengths (mm) and bushing wrench (N, N m) at the samples ``t`` (N,), s."""
    n, nr = commands.shape[:2]
    plant = PLANTS[fidelity](model, specs, np.tile(p1, (nr, 1)), np.tile(p2, (nr, 1)))
    controllers = ControllerBank.of(model.controller, 12)
    state = controllers.rest((nr,))
    lengths, wrench = np.empty((n, nr, 12)), np.empty((n, nr, 6))
    labels = [s.label for s in specs]
    for k in range(n):
        ext, rate = plant.legs()
        _, _, f_mea, _ = plant.observe(ext, rate, float(t[k]), labels)
        lengths[k], wrench[k] = home + ext, f_mea
        u, state = controllers.step(state, commands[k] - ext)
        plant.advance(u)
    out = []
    for r in range(nr):
        cols = {"t_s": t.copy()}
        cols.update(zip(LENGTH_COLUMNS, (lengths[:, r] * 1e3).T))
        cols.update(zip(WRENCH_COLUMNS, wrench[:, r].T))
        out.append(cols)
    return out


def _plot(measured: dict[str, np.ndarray], simulated: Traces, path: str | Path, title: str) -> None:
    """Measured and simulated wrench per component, and the leg-length errors (8 axes), as PNG."""
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig = plt.figure(figsize=(13, 9), layout="constrained")
    grid = fig.add_gridspec(3, 6)
    t = measured["t_s"]
    for i, c in enumerate(WRENCH_COLUMNS):
        ax = fig.add_subplot(grid[i // 3, 2 * (i % 3):2 * (i % 3) + 2])
        if c in measured:
            ax.plot(t, measured[c], color="k", lw=1.2, label="measured")
        ax.plot(t, simulated[c], color="C1", lw=0.8, ls="--", label="model")
        ax.set_title(c, fontsize=9)
        ax.grid(alpha=0.3)
        if i == 0:
            ax.legend(fontsize=7)
    for j, platform in enumerate(_PLATFORMS):
        ax = fig.add_subplot(grid[2, 3 * j:3 * j + 3])
        for i in range(1, 7):
            c = f"{platform}_leg_length_mm_{i}"
            if c in measured:
                ax.plot(t, simulated[c] - measured[c], lw=0.8, label=f"leg {i}")
        ax.set_title(f"{platform} leg length, model - measured (mm)", fontsize=9)
        ax.set_xlabel("t (s)", fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=3)
    fig.suptitle(title, fontsize=10)
    save_png(fig, path)
