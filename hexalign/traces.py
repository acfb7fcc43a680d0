"""A run's time series as a table: one row per control sample per run (``hexalign simulate --trace``).

What a trace holds is what a run's record (:class:`hexalign.verify.record.RunRecord`) holds, plus
what follows from it without the loop: the primary's pose from the welded workpiece's
(:meth:`~hexalign.models.geometry.WorkpieceGeometry.platform_poses`), the legs' measured lengths from
both platforms' recorded poses by inverse kinematics (on the rigid-drive plant less the U-joint
clearance the recorded leg forces take up, as the plant adds it; on the multibody plants plus the
run's leg-step disturbance, which the loop adds to the reading), the leg commands as measured
extension + the recorded error (``leg_error`` = command - measured), ``F_sync = F_mea - F_in``
(eq. 18), and per-sample flags from the record's event lists (end-stop touches, faults detected,
injected faults, the protective stop).

The schema is :data:`TRACE_SCHEMA` (``hexalign.trace/1``); :func:`trace_columns` lists every column
with its unit and meaning, and README's "Traces" section shows them. Column names carry their unit
(``t_s``, ``primary_leg_length_mm_3``, ``F_in_Fy_N``, ``q_c_phi_deg``); the leg-length, leg-command,
bushing-wrench, pose and flag names are those of the FMI interface of issue 30
(``secondary_leg_command_mm_1``, ``bushing_Mx_Nm``, ``primary_psi_deg``, ``protective_stop``). A
Parquet file carries the schema and the design in its key-value metadata (``hexalign.schema``, ...),
a CSV file in its first line, a comment (``# hexalign.trace/1 ...``). Writes are atomic: a file is
written under a temporary name in the same folder and renamed, so a failed write leaves nothing.

SI inside (:class:`Traces` holds the file's numbers: mm, deg, N, N m, s as the names say; the
columns are built from SI records and converted once here).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from .models.errors import HexalignError
from .models.geometry import rotation_zyx
from .models.kinematics import inverse_kinematics
from .verify.disturbance import clearance_offset
from .verify.files import atomic_target
from .verify.model import LoopModel, RunSpec
from .verify.record import RunRecord

__all__ = ["TRACE_SCHEMA", "TRACE_FORMATS", "TraceError", "Traces", "TraceWriter", "trace_columns", "run_columns",
           "build_traces", "read_trace", "check_trace_path", "plot_traces", "save_png", "END_STOP_TOLERANCE"]

TRACE_SCHEMA = "hexalign.trace/1"
TRACE_FORMATS = {".csv": "csv", ".parquet": "parquet"}
"""File extension -> format of a trace file."""
END_STOP_TOLERANCE = 1e-9
"""m: a leg whose command or measured extension lies this close to an end of the stroke window, at a
time its run's end-stop log covers, is flagged on its stop."""

_AXES = ("x", "y", "z", "phi", "theta", "psi")
_WRENCH = ("Fx_N", "Fy_N", "Fz_N", "Mx_Nm", "My_Nm", "Mz_Nm")
_PLATFORMS = ("primary", "secondary")


class TraceError(HexalignError):
    """A trace that cannot be written or read (path, extension, a column missing or bad)."""


def _pose_names(prefix: str) -> list[str]:
    return [f"{prefix}_{a}_mm" for a in _AXES[:3]] + [f"{prefix}_{a}_deg" for a in _AXES[3:]]


def _leg_names(what: str) -> list[str]:
    return [f"{p}_{what}_{i}" for p in _PLATFORMS for i in range(1, 7)]


def trace_columns(estimate: bool = False) -> list[tuple[str, str, str]]:
    """The columns of a trace, in order: (name, type, meaning).

    Parameters
    ----------
    estimate : bool
        Include the leg-force observer's F_in estimate (runs whose admittance the legs drive).

    Returns
    -------
    list of (str, str, str)
        Name (unit in it), type (``str``, ``bool``, ``float``) and a one-line meaning.
    """
    cols: list[tuple[str, str, str]] = [
        ("run", "str", "run label c{condition}/{adm|none}/s{seed}"),
        ("admittance", "bool", "the run has the admittance on"),
        ("t_s", "float", "time of the control sample, s")]
    cols += [(n, "float", "workpiece pose in {W} planned (the motion of the condition)") for n in _pose_names("workpiece_planned")]
    cols += [(n, "float", "workpiece pose in {W}, actual") for n in _pose_names("workpiece")]
    cols += [(n, "float", "primary {P} in its {B}, planned") for n in _pose_names("primary_planned")]
    cols += [(n, "float", "primary {P} in its {B}, actual") for n in _pose_names("primary")]
    cols += [(n, "float", "secondary {P} in its {B}, planned: the synchronized plan plus the run's asynchrony "
              "(before the compensation)") for n in _pose_names("secondary_planned")]
    cols += [(n, "float", "secondary {P} in its {B}, actual") for n in _pose_names("secondary")]
    cols += [(n, "float", "leg command, mm: home length + commanded extension (after the end-stop limit)")
             for n in _leg_names("leg_command_mm")]
    cols += [(n, "float", "measured leg length, mm: home length + the extension the position loop reads")
             for n in _leg_names("leg_length_mm")]
    cols += [(n, "float", "axial leg force, N (rigid-drive: quasi-static; multibody: the servo's)")
             for n in _leg_names("leg_force_N")]
    cols += [(f"bushing_{w}", "float", "measured bushing wrench F_mea in the bushing frame") for w in _WRENCH]
    cols += [(f"F_sync_{w}", "float", "the bushing wrench at the planned (synchronized) poses, F_mea - F_in")
             for w in _WRENCH]
    cols += [(f"F_in_{w}", "float", "internal force F_in = F_mea - F_sync (eq. 18)") for w in _WRENCH]
    if estimate:
        cols += [(f"F_in_estimate_{w}", "float", "the leg-force observer's F_in (NaN where it does not drive)")
                 for w in _WRENCH]
    cols += [(n, "float", "compensation q_c the admittance adds to the secondary's pose")
             for n in _pose_names("q_c")]
    cols += [(n, "bool", "the leg is on an end stop (its command or measured extension on the window's edge "
              "while its run's end-stop log has a touch)") for n in _leg_names("end_stop")]
    cols += [("fault_injected", "bool", "an injected fault (design [[faults]]) is active"),
             ("fault_detected", "bool", "the loop's monitor holds the bushing reading invalid"),
             ("protective_stop", "bool", "the protective stop has tripped (from its trip on)")]
    return cols


def _pose_file(pose: np.ndarray) -> np.ndarray:
    """(N, 6) m, rad -> mm, deg."""
    return np.concatenate([pose[:, :3] * 1e3, np.rad2deg(pose[:, 3:])], axis=1)


def _intervals(t: np.ndarray, spans: Iterable[tuple[float, float | None]]) -> np.ndarray:
    """(N,) bool: t within any [start, end) (end None: for ever)."""
    out = np.zeros(t.size, dtype=bool)
    for start, end in spans:
        out |= (t >= start - 1e-12) & (t < (np.inf if end is None else end) - 1e-12)
    return out


def run_columns(model: LoopModel, record: RunRecord, spec: RunSpec,
                plans: dict[bytes, tuple[np.ndarray, np.ndarray]] | None = None) -> dict[str, np.ndarray]:
    """The trace columns of one run (see the module docstring for what is derived and how).

    Parameters
    ----------
    model : LoopModel
        The model the run was simulated with (geometry, workpiece, clearance, stroke window).
    record : RunRecord
        Its record (N samples).
    spec : RunSpec
        Its spec (asynchrony (N, 6), leg step (N, 12) or None).
    plans : dict, optional
        A cache of the platforms' planned poses per workpiece path, shared by the runs of one call
        (the runs of a condition share its path).

    Returns
    -------
    dict of str to ndarray (N,)
        Every column of :func:`trace_columns` (with the estimate only when the record has one), in
        the file's units.
    """
    if record.secondary_pose is None:
        raise TraceError(f"run '{record.label}': its record has no secondary pose (an engine that does not fill it)")
    (g1, g2), wp = model.geometries, model.workpiece
    n = record.time.size
    # the primary's {P} carries the welded workpiece's primary attachment frame (aligned with the
    # workpiece): what WorkpieceGeometry.platform_poses gives, for the primary only
    rot = rotation_zyx(record.workpiece_pose[:, 3:])
    p1 = np.concatenate([record.workpiece_pose[:, :3] + rot @ wp.primary_attachment - wp.primary_base,
                         record.workpiece_pose[:, 3:]], axis=1)
    p2 = record.secondary_pose
    plans = {} if plans is None else plans
    key = record.workpiece_target.tobytes()
    if key not in plans:
        plans[key] = wp.platform_poses(record.workpiece_target)
    p1_plan, p2_sync = plans[key]
    p2_plan = p2_sync + spec.asynchrony
    home = np.concatenate([g1.home_lengths, g2.home_lengths])
    ext = np.concatenate([inverse_kinematics(g1, p1), inverse_kinematics(g2, p2)], axis=1) - home
    if record.info.get("fidelity", "rigid-drive") == "rigid-drive":
        # the rigid plant's legs are home + extension (with the step) + the clearance its forces take up
        ext = ext - clearance_offset(record.leg_force, model.clearance)
    elif spec.leg_step is not None:       # the assembly has its own legs; the loop adds the step to the reading
        ext = ext + spec.leg_step
    command = ext + record.leg_error
    t = record.time
    cols: dict[str, np.ndarray] = {"run": np.full(n, record.label, dtype=object),
                                   "admittance": np.full(n, bool(spec.admittance)), "t_s": t.copy()}
    for prefix, pose in (("workpiece_planned", record.workpiece_target), ("workpiece", record.workpiece_pose),
                         ("primary_planned", p1_plan), ("primary", p1), ("secondary_planned", p2_plan),
                         ("secondary", p2)):
        cols.update(zip(_pose_names(prefix), _pose_file(pose).T))
    cols.update(zip(_leg_names("leg_command_mm"), ((home + command) * 1e3).T))
    cols.update(zip(_leg_names("leg_length_mm"), ((home + ext) * 1e3).T))
    cols.update(zip(_leg_names("leg_force_N"), record.leg_force.T))
    cols.update(zip([f"bushing_{w}" for w in _WRENCH], record.bushing_wrench.T))
    cols.update(zip([f"F_sync_{w}" for w in _WRENCH], (record.bushing_wrench - record.internal_force).T))
    cols.update(zip([f"F_in_{w}" for w in _WRENCH], record.internal_force.T))
    if record.internal_force_estimate is not None:
        cols.update(zip([f"F_in_estimate_{w}" for w in _WRENCH], record.internal_force_estimate.T))
    cols.update(zip(_pose_names("q_c"), _pose_file(record.compensation).T))
    low, high = g1.stroke_min, g1.stroke_max       # one window for all 12 legs (LoopModel)
    on_edge = ((np.abs(command - low) <= END_STOP_TOLERANCE) | (np.abs(command - high) <= END_STOP_TOLERANCE)
               | (np.abs(ext - low) <= END_STOP_TOLERANCE) | (np.abs(ext - high) <= END_STOP_TOLERANCE))
    logged = np.zeros((n, 12), dtype=bool)
    for e in record.info.get("end_stops", ()):
        leg = e["leg"] - 1 + (6 if e["platform"] == "secondary" else 0)
        logged[:, leg] |= (t >= e["first_s"] - 1e-9) & (t <= e["last_s"] + 1e-9)
    cols.update(zip(_leg_names("end_stop"), (on_edge & logged).T))
    injected = [(f["start_s"], None if f.get("duration_s") is None else f["start_s"] + f["duration_s"])
                for f in record.info.get("faults_injected", ())]
    detected = [(f["detected_at_s"], f.get("cleared_at_s")) for f in record.info.get("faults_detected", ())]
    stop = record.info.get("protective_stop")
    cols["fault_injected"] = _intervals(t, injected)
    cols["fault_detected"] = _intervals(t, detected)
    cols["protective_stop"] = _intervals(t, [(stop["tripped_at_s"], None)] if stop else [])
    return cols


@dataclass(frozen=True)
class Traces:
    """The time series of one or more runs, a row per control sample per run (file units).

    Attributes
    ----------
    columns : dict of str to ndarray (rows,)
        Every column of :func:`trace_columns`, in its order; ``run`` holds str, flags bool, the rest
        float64 in the unit its name says.
    metadata : dict of str to str
        What the file's metadata holds besides the schema and the column list (design name and
        sha256, fidelity, seed, ...).
    """

    columns: dict[str, np.ndarray]
    metadata: dict[str, str] = field(default_factory=dict)

    @property
    def rows(self) -> int:
        """Number of rows (samples x runs)."""
        return int(self.columns["t_s"].size)

    @property
    def names(self) -> list[str]:
        """Column names in order."""
        return list(self.columns)

    @property
    def runs(self) -> list[str]:
        """Run labels in the order they appear."""
        return list(dict.fromkeys(self.columns["run"].tolist()))

    def __getitem__(self, name: str) -> np.ndarray:
        return self.columns[name]

    def run(self, label: str) -> dict[str, np.ndarray]:
        """The columns of one run (its rows only)."""
        rows = self.columns["run"] == label
        if not np.any(rows):
            raise KeyError(f"no run {label!r} in this trace (it has {self.runs})")
        return {k: v[rows] for k, v in self.columns.items()}

    def stack(self, names: Sequence[str], label: str | None = None) -> np.ndarray:
        """Columns side by side (rows, len(names)), of one run or all."""
        cols = self.run(label) if label is not None else self.columns
        return np.column_stack([cols[n] for n in names])

    def write(self, path: str | Path) -> Path:
        """Write to ``path``: Parquet or CSV by its extension (:data:`TRACE_FORMATS`); atomic."""
        with TraceWriter(path, self.metadata, estimate="F_in_estimate_Fx_N" in self.columns) as writer:
            writer.write(self)
        return Path(path)

    def to_parquet(self, path: str | Path) -> Path:
        """Write as Parquet (pyarrow); the schema and metadata in the file's key-value metadata."""
        _require_extension(path, ".parquet")
        return self.write(path)

    def to_csv(self, path: str | Path) -> Path:
        """Write as CSV, the schema in a first comment line; each float as the shortest decimal that reads
        back to the same double (exact)."""
        _require_extension(path, ".csv")
        return self.write(path)


def _require_extension(path: str | Path, ext: str) -> None:
    if Path(path).suffix.lower() != ext:
        raise TraceError(f"{path}: a {ext[1:]} trace needs the extension {ext}")


def check_trace_path(path: str | Path, option: str = "--trace",
                     formats: dict[str, str] = TRACE_FORMATS) -> str:
    """The format of a path to write a trace (or figure) to, before anything runs.

    Parameters
    ----------
    path : str or Path
    option : str
        The option named in the message.
    formats : dict
        Allowed extensions (lower case, with the dot) -> format.

    Returns
    -------
    str
        The format.

    Raises
    ------
    TraceError
        An extension not in ``formats``, a folder that does not exist, or one that cannot be written.
    """
    import os  # noqa: PLC0415

    p = Path(path)
    fmt = formats.get(p.suffix.lower())
    if fmt is None:
        raise TraceError(f"{option} {p}: the extension must be one of {', '.join(formats)} (it chooses the format)")
    if fmt == "parquet":
        try:
            import pyarrow  # noqa: F401, PLC0415
        except ImportError:
            raise TraceError(f"{option} {p}: Parquet needs pyarrow (pip install pyarrow), or write .csv") from None
    folder = p.parent
    if not folder.is_dir():
        raise TraceError(f"{option} {p}: the folder {folder} does not exist; create it or choose another")
    if not os.access(folder, os.W_OK | os.X_OK):
        raise TraceError(f"{option} {p}: cannot write in {folder}")
    if p.is_dir():
        raise TraceError(f"{option} {p}: is a folder; give a file name")
    return fmt


class TraceWriter:
    """Write traces chunk by chunk (each chunk a Parquet row group, or CSV rows) to a temporary file,
    renamed to ``path`` when the ``with`` block ends without an error (nothing left otherwise).

    Parameters
    ----------
    path : str or Path
        ``.parquet`` or ``.csv``.
    metadata : dict of str to str
        Written with the schema (Parquet key-value metadata ``hexalign.<key>``; CSV first line).
    estimate : bool
        Whether the chunks carry the observer's F_in estimate columns.
    compression : str
        Parquet compression (pyarrow's name; default ``"zstd"``).
    """

    def __init__(self, path: str | Path, metadata: dict[str, str] | None = None, estimate: bool = False,
                 compression: str = "zstd") -> None:
        self.path = Path(path)
        self.format = check_trace_path(self.path, "trace")
        self.metadata = dict(metadata or {})
        self.spec = trace_columns(estimate)
        self.compression = compression
        self._target: Any = None
        self._handle: Any = None
        self.rows = 0

    def __enter__(self) -> "TraceWriter":
        self._target = atomic_target(self.path)
        try:
            tmp = self._target.__enter__()
        except OSError as exc:
            raise TraceError(f"trace {self.path}: cannot write there ({exc.strerror or exc})") from None
        if self.format == "parquet":
            import pyarrow as pa  # noqa: PLC0415
            import pyarrow.parquet as pq  # noqa: PLC0415

            types = {"str": pa.dictionary(pa.int32(), pa.string()), "bool": pa.bool_(), "float": pa.float64()}
            meta = {"hexalign.schema": TRACE_SCHEMA,
                    "hexalign.columns": json.dumps([{"name": n, "type": k, "meaning": m} for n, k, m in self.spec]),
                    **{f"hexalign.{k}": str(v) for k, v in self.metadata.items()}}
            self._schema = pa.schema([(n, types[k]) for n, k, _ in self.spec], metadata=meta)
            # dictionary encoding for the labels only (a float column of distinct values would be tried
            # and dropped, at 2.5x the write's time); floats byte-stream split (zstd then packs them ~20 % better)
            self._handle = pq.ParquetWriter(str(tmp), self._schema, compression=self.compression,
                                            use_dictionary=["run"],
                                            use_byte_stream_split=[n for n, k, _ in self.spec if k == "float"])
        else:
            self._handle = open(tmp, "w", encoding="utf-8", newline="")
            meta = "; ".join(f"{k} {v}" for k, v in self.metadata.items())
            self._handle.write(f"# {TRACE_SCHEMA}; {meta}; units in the column names; flags 0/1\n"
                               if meta else f"# {TRACE_SCHEMA}; units in the column names; flags 0/1\n")
            self._handle.write(",".join(n for n, _, _ in self.spec) + "\n")
        return self

    def write(self, traces: Traces) -> None:
        """Append the rows of ``traces`` (its columns must be this writer's)."""
        names = [n for n, _, _ in self.spec]
        missing = [n for n in names if n not in traces.columns]
        if missing:
            raise TraceError(f"trace {self.path}: the rows lack the columns {missing[:4]}")
        if self.format == "parquet":
            import pyarrow as pa  # noqa: PLC0415

            arrays = []
            for name, kind, _ in self.spec:
                values = traces.columns[name]
                arrays.append(pa.array(values.tolist()).dictionary_encode() if kind == "str"
                              else pa.array(np.asarray(values, dtype=bool if kind == "bool" else np.float64)))
            self._handle.write_table(pa.Table.from_arrays(arrays, schema=self._schema))
        else:
            cells = []              # each column as text: floats by repr (the shortest exact decimal)
            for name, kind, _ in self.spec:
                values = traces.columns[name]
                if kind == "str":
                    cells.append([str(v) for v in values])
                elif kind == "bool":
                    cells.append(np.where(np.asarray(values, dtype=bool), "1", "0").tolist())
                else:
                    cells.append(list(map(repr, np.asarray(values, dtype=float).tolist())))
            self._handle.write("".join(",".join(row) + "\n" for row in zip(*cells)))
        self.rows += traces.rows

    def __exit__(self, kind: Any, exc: Any, tb: Any) -> bool:
        """Close, then rename the whole file into place, or, on an error in the block or in the close
        (a full disk's last flush), remove the temporary file; an OS error becomes a
        :class:`TraceError` naming the file."""
        failure = exc
        try:
            self._handle.close()
        except Exception as err:  # noqa: BLE001 (whatever the close raised, the file is not whole)
            failure = failure if failure is not None else err
        try:
            if failure is None:
                self._target.__exit__(None, None, None)          # the rename
                return False
            self._target.__exit__(type(failure), failure, failure.__traceback__)   # removes the temporary
        except OSError as err:
            failure = err
        if isinstance(failure, OSError):
            raise TraceError(f"trace {self.path}: could not write it ({failure.strerror or failure}); nothing was "
                             "written") from None
        if failure is not exc:
            raise failure
        return False


def build_traces(model: LoopModel, records: Sequence[RunRecord], specs: Sequence[RunSpec],
                 metadata: dict[str, str] | None = None,
                 plans: dict[bytes, tuple[np.ndarray, np.ndarray]] | None = None) -> Traces:
    """The traces of runs, rows of each run in the order given.

    Parameters
    ----------
    model : LoopModel
    records, specs : sequence of RunRecord, RunSpec
        The runs and their specs, matched by label.
    metadata : dict, optional
        Design name and sha256, fidelity, ... for the file.
    plans : dict, optional
        The planned poses' cache of :func:`run_columns`, to share between calls.
    """
    by_label = {s.label: s for s in specs}
    plans = {} if plans is None else plans
    parts = [run_columns(model, r, by_label[r.label], plans) for r in records]
    estimate = any("F_in_estimate_Fx_N" in p for p in parts)
    names = [n for n, _, _ in trace_columns(estimate)]
    for p in parts:           # runs without an observer: NaN in its columns
        for n in names:
            if n not in p:
                p[n] = np.full(p["t_s"].size, np.nan)
    cols = {n: np.concatenate([p[n] for p in parts]) for n in names}
    return Traces(cols, dict(metadata or {}))


def read_trace(path: str | Path) -> Traces:
    """A trace file (Parquet or CSV, by its extension) back as :class:`Traces`.

    Only the columns present are returned (a measured log may have only some: ``t_s``, the leg
    commands and lengths, the bushing wrench); every value must be a number (flags 0/1, ``run``
    any text). The CSV's first line may be a ``#`` comment (the schema).

    Raises
    ------
    TraceError
        An unknown extension, an unreadable file, a cell that is not a number (row and column named).
    """
    p = Path(path)
    fmt = TRACE_FORMATS.get(p.suffix.lower())
    if fmt is None:
        raise TraceError(f"--log {p}: the extension must be one of {', '.join(TRACE_FORMATS)}")
    meta: dict[str, str] = {}
    try:
        if fmt == "parquet":
            import pyarrow.parquet as pq  # noqa: PLC0415

            table = pq.read_table(str(p))
            meta = {k.decode()[len("hexalign."):]: v.decode() for k, v in (table.schema.metadata or {}).items()
                    if k.decode().startswith("hexalign.") and k.decode() != "hexalign.columns"}
            cols = {}
            for name in table.column_names:
                col = table.column(name)
                cols[name] = (np.array(col.to_pylist(), dtype=object) if name == "run"
                              else col.to_numpy(zero_copy_only=False))
            return Traces(cols, meta)
        import csv  # noqa: PLC0415

        with p.open(newline="", encoding="utf-8-sig") as handle:
            lines = handle.read().splitlines()
    except OSError as exc:
        raise TraceError(f"--log {p}: cannot read it ({exc.strerror or exc})") from None
    except Exception as exc:             # pyarrow's errors: not a Parquet file
        raise TraceError(f"--log {p}: not a readable Parquet file ({exc})") from None
    first = 0
    while first < len(lines) and lines[first].startswith("#"):
        first += 1
    rows = list(csv.reader(lines[first:]))
    if not rows:
        raise TraceError(f"--log {p}: no header row")
    header = [h.strip() for h in rows[0]]
    data = rows[1:]
    cols: dict[str, np.ndarray] = {}
    for j, name in enumerate(header):
        if name == "run":
            cols[name] = np.array([r[j] if j < len(r) else "" for r in data], dtype=object)
            continue
        values = np.empty(len(data))
        for i, r in enumerate(data):
            text = r[j].strip() if j < len(r) else ""
            try:
                values[i] = float(text)
            except ValueError:
                raise TraceError(f"--log {p}: row {first + i + 2}, column {name}: {text!r} is not a number") from None
        cols[name] = values
    return Traces(cols, meta)


def plot_traces(traces: Traces, path: str | Path, title: str = "") -> Path:
    """Fig. 8 of the paper for a simulated condition: the internal force per component, with and
    without admittance, and both platforms' leg commands (extension, mm) with the end-stop touches
    marked; written as PNG (atomic).

    Parameters
    ----------
    traces : Traces
        One condition's runs (with admittance and/or without).
    path : str or Path
        ``.png``.
    title : str
        Figure title.

    Returns
    -------
    Path
        The figure has 8 axes: 6 force components (2 x 3), then the primary's and the secondary's
        leg commands.
    """
    check_trace_path(path, "--plot", {".png": "png"})
    import matplotlib  # noqa: PLC0415

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt  # noqa: PLC0415

    fig = plt.figure(figsize=(13, 9), layout="constrained")
    grid = fig.add_gridspec(3, 6)
    force_axes = [fig.add_subplot(grid[i // 3, 2 * (i % 3):2 * (i % 3) + 2]) for i in range(6)]
    leg_axes = [fig.add_subplot(grid[2, 0:3]), fig.add_subplot(grid[2, 3:6])]
    styles = {True: ("C0", "-", "with admittance"), False: ("C3", "--", "without admittance")}
    runs = traces.runs
    marked = False
    for label in runs:
        cols = traces.run(label)
        adm = bool(cols["admittance"][0])
        colour, ls, name = styles[adm]
        t = cols["t_s"]
        for ax, w in zip(force_axes, _WRENCH):
            ax.plot(t, cols[f"F_in_{w}"], color=colour, ls=ls, lw=0.9, label=name)
        for ax, platform in zip(leg_axes, _PLATFORMS):
            for i in range(1, 7):
                command = cols[f"{platform}_leg_command_mm_{i}"]
                base = command[0]
                ax.plot(t, command - base, color=f"C{i - 1}", ls=ls, lw=0.8,
                        label=f"leg {i}" if adm or len(runs) == 1 else None)
                stops = np.flatnonzero(cols[f"{platform}_end_stop_{i}"].astype(bool))
                if stops.size:        # a marker every 20 ms on a stop
                    every = stops[np.r_[True, np.diff(stops // 20) > 0]]
                    ax.plot(t[every], (command - base)[every], "kx", ms=3, mew=0.8,
                            label=None if marked else "on an end stop")
                    marked = True
    for ax, w in zip(force_axes, _WRENCH):
        name, unit = w.split("_")
        ax.set_title(f"internal force {name}", fontsize=9)
        ax.set_ylabel(f"F_in {name} ({'N m' if unit == 'Nm' else 'N'})", fontsize=8)
        ax.grid(alpha=0.3)
    force_axes[0].legend(fontsize=7)
    for ax, platform in zip(leg_axes, _PLATFORMS):
        ax.set_title(f"{platform} leg commands (change from the start)", fontsize=9)
        ax.set_ylabel("command (mm)", fontsize=8)
        ax.set_xlabel("t (s)", fontsize=8)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=4)
    if title:
        fig.suptitle(title, fontsize=10)
    return save_png(fig, path)


def save_png(fig: Any, path: str | Path) -> Path:
    """Write a matplotlib figure as PNG to ``path`` atomically and close it.

    Raises
    ------
    TraceError
        The file cannot be written (naming ``--plot`` and the path); nothing is left behind.
    """
    import matplotlib.pyplot as plt  # noqa: PLC0415

    try:
        with atomic_target(path) as tmp:
            fig.savefig(tmp, format="png", dpi=100)
    except OSError as exc:
        raise TraceError(f"--plot {path}: could not write it ({exc.strerror or exc})") from None
    finally:
        plt.close(fig)
    return Path(path)
