"""Design sweeps: scaling from 1 to 2 Dask workers on a 12-variant sweep, and memory per worker.

Run: ``.venv/bin/python benchmarks/sweep.py [--repeats 1] [--no-record]``

Each measurement runs ``hexalign sweep`` as a user does (a fresh process, a fresh ``--out``): 4 bushing
stiffnesses x 3 masses of the medium load on the paper's design, condition 6, 1 seed, the rigid-drive
plant in CasADi's VM, the multibody certificate at home and one sample per motion with the delay search
up to 5 samples. The whole command's wall time is timed (cluster start-up, every worker's first
synthesis and the report included); the resident set of every process under the command is sampled
every 0.2 s and the largest of a worker's is the memory per worker.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import psutil

from record import machine, record

VARY = ["--vary", "bushing.stiffness_translation_N_per_mm=2e4,3e4,4e4,5e4", "--vary",
        "loads.medium.mass_kg=500,693.5706,900"]
OPTIONS = ["--conditions", "6", "--seeds", "1", "--fidelity", "rigid-drive", "--engine", "casadi", "--along", "1",
           "--delay-limit", "5"]


def one(workers: int) -> tuple[float, float, float]:
    """Wall time (s), the largest worker's peak resident set (MiB) and the command's own (MiB)."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "hexalign.cli", "sweep", *VARY, *OPTIONS, "--workers", str(workers),
               "--out", str(Path(tmp) / "out"), "--json"]
        start = time.perf_counter()
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        parent = psutil.Process(proc.pid)
        peaks: dict[int, float] = {}
        own = 0.0
        while proc.poll() is None:
            try:
                own = max(own, parent.memory_info().rss)
                for child in parent.children(recursive=True):
                    try:
                        peaks[child.pid] = max(peaks.get(child.pid, 0.0), child.memory_info().rss)
                    except psutil.Error:
                        pass
            except psutil.Error:
                pass
            time.sleep(0.2)
        wall = time.perf_counter() - start
        if proc.returncode != 0:
            raise SystemExit(f"{' '.join(cmd)} failed (exit {proc.returncode})")
    return wall, max(peaks.values(), default=0.0) / 2**20, own / 2**20


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()
    results = {w: [one(w) for _ in range(args.repeats)] for w in (1, 2)}
    wall = {w: statistics.median(r[0] for r in rs) for w, rs in results.items()}
    worker = max(r[1] for rs in results.values() for r in rs)
    driver = max(r[2] for rs in results.values() for r in rs)
    eff = wall[1] / (2 * wall[2])
    runs = ", ".join(f"{w} worker(s): " + ", ".join(f"{r[0]:.1f}" for r in rs) + " s" for w, rs in results.items())
    load = ", ".join(f"{v:.1f}" for v in psutil.getloadavg())
    body = f"""## Design sweeps (issue 32)

Command: `.venv/bin/python benchmarks/sweep.py --repeats {args.repeats}` ({machine()}; load average before the
last run {load} on the two cores). A 12-variant sweep, `hexalign sweep {' '.join(VARY)} {' '.join(OPTIONS)}
--workers K --out DIR`, run as a user runs it (a fresh process and `--out` each time; cluster start-up, every
worker's first synthesis and the report included); medians of {args.repeats} run(s) ({runs}).

| workers | wall (median) |
|---|---|
| 1 | {wall[1]:.1f} s |
| 2 | {wall[2]:.1f} s |

Efficiency from 1 to 2 workers: **{eff:.0%}** (wall(1) / (2 wall(2)); target ≥ 80 %). Memory: the largest
resident set of a worker process **{worker:.0f} MiB** (target < 2 GiB); the command's own process {driver:.0f} MiB.
"""
    print(body)
    if not args.no_record:
        record("sweep", body)


if __name__ == "__main__":
    main()
