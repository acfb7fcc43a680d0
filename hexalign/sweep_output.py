"""The files of a design sweep: the table (Parquet and CSV) and ``report.html``.

The table (schema ``hexalign.sweep-table/1``) has one row per variant in the sweep's order: the
variant's id, each varied key (its column named by the key path, file units), the status (``ok`` or
``refused``, the step and the reason), then the certificate's and the campaign's numbers
(:meth:`hexalign.sweep.SweepRow.flat`) and whether the row is on the Pareto front. In the Parquet
file's key-value metadata: ``hexalign.schema``, the base design and its SHA-256, the varied keys;
in the CSV file's first line, a ``#`` comment with the same. Floats are written exactly (CSV: the
shortest decimal that reads back to the same double); an empty CSV cell is a value that does not
exist (a step that did not run). Every file is written under a temporary name and renamed.

The report: the table, a heat map of worst-seed suppression over the first two keys (a grid; a
scatter over them for a Latin hypercube), the certified region outlined; the Pareto front of
worst-seed suppression against the delay margin, coloured by the worst final position error.
"""

from __future__ import annotations

import csv
import io
import json
from pathlib import Path
from typing import Any

import numpy as np

from .verify.files import atomic_target, atomic_write_text

__all__ = ["TABLE_SCHEMA", "write_outputs", "write_table", "heat_map_figure", "pareto_figure"]

TABLE_SCHEMA = "hexalign.sweep-table/1"


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "1" if value else "0"
    if isinstance(value, float):
        return repr(value) if np.isfinite(value) else ""
    return str(value)


def write_table(result: Any, out: Path) -> list[Path]:
    """``sweep.parquet`` and ``sweep.csv`` of ``result`` (a :class:`hexalign.sweep.SweepResult`) in ``out``."""
    import pyarrow as pa  # noqa: PLC0415
    import pyarrow.parquet as pq  # noqa: PLC0415

    rows = result.table()
    columns = list(rows[0]) if rows else ["variant"]
    meta = {"hexalign.schema": TABLE_SCHEMA, "design": result.design["name"], "design_source": result.design["source"],
            "design_file_sha256": result.design["sha256"], "keys": json.dumps(result.key_names),
            "options": json.dumps(result.options)}
    table = pa.table({c: [r[c] for r in rows] for c in columns}).replace_schema_metadata(meta)
    parquet, text = out / "sweep.parquet", out / "sweep.csv"
    with atomic_target(parquet) as tmp:
        pq.write_table(table, tmp)
    buf = io.StringIO()
    buf.write("# " + json.dumps(meta) + "\n")
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(columns)
    for r in rows:
        writer.writerow([_cell(r[c]) for c in columns])
    atomic_write_text(text, buf.getvalue())
    return [parquet, text]


def _value(row: dict[str, Any], column: str) -> float:
    v = row.get(column)
    return float("nan") if v is None or isinstance(v, str) else float(v)


def heat_map_figure(rows: list[dict[str, Any]], keys: list[str], sampling: str) -> bytes:
    """Worst-seed suppression (least over axes and conditions, %) over the first two keys; certified
    variants outlined (grid) or filled (scatter), refused ones crossed."""
    from .report.figures import _png, plt  # noqa: PLC0415

    fig, ax = plt.subplots(figsize=(6.8, 4.6), layout="constrained")
    kx = keys[0]
    ky = keys[1] if len(keys) > 1 else None
    metric = np.array([_value(r, "suppression_worst_min_percent") for r in rows])
    certified = [bool(r.get("certified")) for r in rows]
    refused = [r["status"] != "ok" for r in rows]
    if sampling == "grid" and all(not isinstance(r[kx], str) for r in rows) and \
            (ky is None or all(not isinstance(r[ky], str) for r in rows)):
        xs = sorted({r[kx] for r in rows})
        ys = sorted({r[ky] for r in rows}) if ky else [0]
        grid = np.full((len(ys), len(xs)), np.nan)
        for r, m in zip(rows, metric):
            grid[ys.index(r[ky]) if ky else 0, xs.index(r[kx])] = m        # a later row of the same cell wins
        image = ax.imshow(grid, origin="lower", aspect="auto", cmap="viridis")
        fig.colorbar(image, ax=ax, label="worst-seed suppression, least over axes and conditions (%)")
        for r, m, c, bad in zip(rows, metric, certified, refused):
            i, j = (ys.index(r[ky]) if ky else 0), xs.index(r[kx])
            if c:
                ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, ec="white", lw=2.5))
            label = "refused" if bad else (f"{m:.1f}" + ("" if c else "\nnot cert."))
            ax.text(j, i, label, ha="center", va="center", fontsize=7, color="white" if not c else "black",
                    bbox=None if not c else {"fc": "white", "alpha": 0.6, "lw": 0})
        ax.set_xticks(range(len(xs)), [f"{x:g}" for x in xs])
        ax.set_yticks(range(len(ys)), [f"{y:g}" for y in ys] if ky else [""])
    else:
        x = np.array([_value(r, kx) for r in rows])
        y = np.array([_value(r, ky) for r in rows]) if ky else np.zeros(len(rows))
        sc = ax.scatter(x, y, c=metric, cmap="viridis", s=70, edgecolors=["k" if c else "none" for c in certified],
                        linewidths=2.0)
        fig.colorbar(sc, ax=ax, label="worst-seed suppression, least over axes and conditions (%)")
        for xi, yi, bad in zip(x, y, refused):
            if bad:
                ax.plot(xi, yi, "rx", ms=10)
    ax.set_xlabel(kx)
    ax.set_ylabel(ky or "")
    ax.set_title("Worst-seed suppression over the sweep (outlined: certified; not cert.: the certificate refuses)",
                 fontsize=8)
    return _png(fig)


def pareto_figure(rows: list[dict[str, Any]]) -> bytes:
    """Worst-seed suppression against the delay margin, coloured by the worst final position error; the
    Pareto front ringed and joined, certified variants filled, others hollow."""
    from .report.figures import _png, plt  # noqa: PLC0415

    fig, ax = plt.subplots(figsize=(6.8, 4.4), layout="constrained")
    ok = [r for r in rows if r["status"] == "ok"]
    delay = np.array([_value(r, "delay_margin_samples") for r in ok])
    sup = np.array([_value(r, "suppression_worst_min_percent") for r in ok])
    err = np.array([_value(r, "final_position_error_worst_mm") for r in ok])
    if np.isnan(delay).all():
        delay = np.zeros(len(ok))
        ax.set_xlabel("delay margin: not searched (--delay-limit 0)")
    else:
        ax.set_xlabel("certified delay margin (extra samples of wrench delay)")
    certified = np.array([bool(r.get("certified")) for r in ok], dtype=bool)
    sc = ax.scatter(delay[certified], sup[certified], c=err[certified], cmap="plasma", s=60, edgecolors="k",
                    label="certified")
    ax.scatter(delay[~certified], sup[~certified], facecolors="none", edgecolors="gray", s=60, label="not certified")
    front = np.array([bool(r.get("pareto")) for r in ok], dtype=bool)
    if front.any():
        order = np.argsort(delay[front])
        ax.plot(delay[front][order], sup[front][order], "o--", color="C3", mfc="none", ms=13, mew=1.8, lw=1.0,
                label="Pareto front")
    if certified.any():
        bar = fig.colorbar(sc, ax=ax, label="worst final position error (mm)")
        bar.formatter.set_useOffset(False)
        bar.update_ticks()
    ax.set_ylabel("worst-seed suppression, least cell (%)")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("Pareto front: suppression against delay margin (and the position error, colour)", fontsize=9)
    return _png(fig)


def _markdown(result: Any) -> str:
    rows = result.table()
    keys = result.key_names
    ok = [r for r in rows if r["status"] == "ok"]
    cert = [r for r in rows if r.get("certified")]
    lines = [f"# Design sweep of {result.design['name']}", "",
             f"Base design `{result.design['source']}` (sha256 {result.design['sha256'][:12]}); "
             f"{'a full grid' if result.sampling == 'grid' else 'a Latin hypercube'} of {len(rows)} variants over "
             + ", ".join(f"`{k['key']}` ({', '.join(f'{v:g}' if not isinstance(v, str) else v for v in k['values'])})"
                         for k in result.keys) + ".",
             f"Each variant: check, the {result.options['certificate']} certificate ({result.options['along']} poses "
             f"per motion, delay search up to {result.options['delay_limit']} samples), the campaign of conditions "
             f"{', '.join(map(str, result.options['conditions']))} over {result.options['seeds']} seed(s) on the "
             f"{result.options['fidelity']} plant.", "",
             "## Summary", "",
             f"{len(ok)} variants ran every step, {len(rows) - len(ok)} were refused by a step; {len(cert)} are "
             f"certified; {sum(bool(r['pareto']) for r in rows)} are on the Pareto front.", "",
             "## Heat map and certified region", "", "![worst-seed suppression over the keys](sweep_heat_map.png)", "",
             "## Pareto front", "", "![Pareto front](sweep_pareto.png)", "",
             "## Table", "",
             "| " + " | ".join(["variant", *keys, "status", "certified", "decay rate", "delay margin",
                                "worst suppression %", "worst position error mm", "peak F_in N", "end stops",
                                "Pareto"]) + " |",
             "|" + "---|" * (len(keys) + 10)]
    for r in rows:
        def num(name: str, fmt: str) -> str:
            v = r.get(name)
            return "-" if v is None else format(v, fmt)
        status = r["status"] if r["status"] == "ok" else f"refused by {r['refused_by']}: {r['reason'][:160]}"
        lines.append("| " + " | ".join([r["variant"], *(f"{r[k]:g}" if not isinstance(r[k], str) else r[k] for k in keys),
                                        status.replace("|", "/"),
                                        "-" if r.get("certified") is None else ("yes" if r["certified"] else "no"),
                                        num("decay_rate", ".6f"), num("delay_margin_samples", "d"),
                                        num("suppression_worst_min_percent", ".2f"),
                                        num("final_position_error_worst_mm", ".4f"), num("internal_force_peak_N", ".1f"),
                                        num("end_stop_touches", "d"), "yes" if r["pareto"] else ""]) + " |")
    return "\n".join(lines) + "\n"


def write_outputs(result: Any, out: Path) -> list[Path]:
    """The table and the report of ``result`` in ``out``; the paths written."""
    from .report.html import write_report  # noqa: PLC0415

    files = write_table(result, out)
    rows = result.table()
    images = {"sweep_heat_map.png": heat_map_figure(rows, result.key_names, result.sampling),
              "sweep_pareto.png": pareto_figure(rows)}
    files += write_report(out, _markdown(result), images, f"hexalign sweep: {result.design['name']}")
    return files
