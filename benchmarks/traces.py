"""Traces of the 144-run campaign as Parquet (time, size, memory); identify and replay as a user runs them.

The design's campaign (9 conditions x 8 seeds x with/without admittance, rigid-drive, 4 s at 1 kHz) is
simulated, then its traces are written to Parquet by :func:`hexalign.simulation.write_traces` (what
``hexalign campaign --trace FILE.parquet`` does after the runs): the write's wall time, the file's
size, and the memory the write takes (the process's resident peak over the write, reset before it via
``/proc/self/clear_refs``, and its growth over the resident set before it). One condition's traces as
CSV for comparison. Then ``hexalign identify`` on six legs' step logs (10 kHz, three steps each) and
``hexalign replay`` of one condition's two runs, each as a whole command.

Run: ``.venv/bin/python benchmarks/traces.py [--repeats 3] [--no-record]``
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from record import cli_json as _cli, machine, record

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "app"))


def _status(key: str) -> float:
    """A /proc/self/status memory line (VmRSS, VmHWM), MiB."""
    for line in Path("/proc/self/status").read_text().splitlines():
        if line.startswith(key + ":"):
            return int(line.split()[1]) / 1024
    return float("nan")


def _reset_peak() -> bool:
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="writes timed (the median is recorded)")
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()

    import hexalign
    from hexalign.design.cell import build_cell
    from hexalign.plan import build_plan
    from hexalign.verify.model import loop_model
    from hexalign.simulation import trace_metadata, write_traces
    from hexalign.verify.campaign import run_specs, simulate_runs

    design = hexalign.load_design()
    plan = build_plan(design)
    model = loop_model(build_cell(design), hexalign.synthesize(design).discrete)
    specs = run_specs(plan, plan.condition_ids, plan.seeds)
    started = time.perf_counter()
    records = simulate_runs(model, specs, workers=2, fidelity="rigid-drive")
    t_sim = time.perf_counter() - started
    rows = sum(r.time.size for r in records)
    meta = trace_metadata(design, "rigid-drive", f"campaign, {len(records)} runs")
    times, peaks, growth = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp, "campaign.parquet")
        for _ in range(max(1, args.repeats)):
            path.unlink(missing_ok=True)
            before = _status("VmRSS")
            reset = _reset_peak()
            start = time.perf_counter()
            write_traces(path, model, records, specs, meta)
            times.append(time.perf_counter() - start)
            peaks.append(_status("VmHWM") if reset else float("nan"))
            growth.append(peaks[-1] - before)
        size = path.stat().st_size / 2**20
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        assert table.num_rows == rows
        columns = table.num_columns
        del table
        one = [i for i, s in enumerate(specs) if s.label.startswith("c6/")]
        csv_path = Path(tmp, "c6.csv")
        start = time.perf_counter()
        write_traces(csv_path, model, [records[i] for i in one], [specs[i] for i in one], meta)
        t_csv = time.perf_counter() - start
        csv_size = csv_path.stat().st_size / 2**20
        csv_rows = sum(records[i].time.size for i in one)

        import test_identify as ti       # the tests' seeded machine and its logs (scipy's ZOH)

        truth = ti._machine(design, seed=31)
        log = Path(tmp, "steps.csv")
        ti._write(log, ti._log_rows(truth, list(range(1, 7)), seed=32))
        t_identify, report = _cli("identify", "--measurements", str(log), "--out", str(Path(tmp, "id.toml")))
        fitted = np.array([report["fit"][k] for k in ("a0", "a1_per_s", "a2_per_s2", "b0_per_s2")])
        run_log = hexalign.simulate(design, 6, fidelity="rigid-drive").to_parquet(Path(tmp, "c6.parquet"))
        t_replay, replayed = _cli("replay", "--log", str(run_log), "--fidelity", "rigid-drive")
        worst = max(c["nrmse_percent"] for r in replayed["runs"] for c in r["channels"].values())
    t_write = float(np.median(times))
    print(f"{len(records)} runs, {rows} rows x {columns} columns: simulated in {t_sim:.1f} s; Parquet written in "
          f"{t_write:.2f} s (median of {len(times)}: {', '.join(f'{t:.2f}' for t in times)}), {size:.0f} MiB; "
          f"peak resident {max(peaks):.0f} MiB, growth over the write {max(growth):.0f} MiB")
    print(f"CSV of condition 6 ({len(one)} runs, {csv_rows} rows): {t_csv:.2f} s, {csv_size:.0f} MiB")
    print(f"identify: {t_identify:.2f} s, relative error {fitted / truth - 1}; replay: {t_replay:.2f} s, worst "
          f"NRMSE {worst:.2g} %")
    if args.no_record:
        return
    body = f"""## Traces, identification and replay (benchmarks/traces.py)

`.venv/bin/python benchmarks/traces.py` ({machine()}; two cores shared with other work). The design's
campaign, {len(records)} runs (9 conditions x {plan.seeds} seeds x with/without admittance, rigid-drive, 4 s at 1 kHz),
written as `hexalign campaign --trace FILE.parquet` writes it (`hexalign.simulation.write_traces`:
8 runs per row group, zstd). Memory: the process's resident peak over the write (VmHWM, reset before it)
and its growth over the resident set before the write (which holds the 144 records).

| quantity | value |
|---|---|
| rows x columns | {rows} x {columns} |
| the campaign's simulation (2 threads, not part of the write) | {t_sim:.1f} s |
| Parquet write, median of {len(times)} (all) | **{t_write:.2f} s** ({', '.join(f'{t:.2f}' for t in times)} s; acceptance 5 s) |
| file size | {size:.0f} MiB |
| resident peak during the write / growth over the write | **{max(peaks):.0f} MiB** / {max(growth):.0f} MiB (acceptance 2 GiB) |
| CSV of condition 6 ({len(one)} runs, {csv_rows} rows), for comparison | {t_csv:.2f} s, {csv_size:.0f} MiB |
| `hexalign identify` (6 legs x 900 samples at 10 kHz, whole command) | {t_identify:.2f} s; a1, a2, b0 within {np.max(np.abs(fitted[1:] / truth[1:] - 1)) * 100:.2f} % of a machine 22-47 % off |
| `hexalign replay` of condition 6's two runs (whole command, with the synthesis) | {t_replay:.2f} s; worst channel NRMSE {worst:.2g} % |
"""
    record("traces", body)


if __name__ == "__main__":
    main()
