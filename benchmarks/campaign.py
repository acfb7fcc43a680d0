"""Wall time of `hexalign reproduce` and Monte-Carlo throughput with 1 and 2 Dask workers.

Run: ``.venv/bin/python benchmarks/campaign.py [--seeds 6]``
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path


from hexalign import synthesize
from hexalign import load_design
from record import machine, record
from hexalign.verify.montecarlo import run_monte_carlo
from hexalign.design.cell import build_cell
from hexalign.plan import build_plan
from hexalign.verify.model import loop_model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=6)
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()
    root = Path(__file__).resolve().parent.parent
    with tempfile.TemporaryDirectory() as tmp:
        start = time.perf_counter()
        subprocess.run([sys.executable, "-m", "hexalign.cli", "reproduce", "--out", tmp], check=True,
                       capture_output=True, cwd=root)
        t_repro = time.perf_counter() - start
    design = load_design()
    controller = synthesize(design).discrete
    rates = {}
    for workers in (1, 2):
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            out = run_monte_carlo(build_plan(design), loop_model(build_cell(design), controller), args.seeds, tmp, workers=workers)
            wall = time.perf_counter() - start
        runs = out["records"] * 2
        rates[workers] = (runs / wall, wall)
    eff = rates[2][0] / (2 * rates[1][0])
    body = f"""## Main job and Monte-Carlo (benchmarks/campaign.py)

Command: `.venv/bin/python benchmarks/campaign.py --seeds {args.seeds}` ({machine()}).

| what | wall | throughput |
|---|---|---|
| `hexalign reproduce` (paper's design, 8 seeds: kinematics, identification, H∞, certificates on both plants, stability map, campaigns on both plants, fixed-structure H∞, observer, certified tuning, delay study, admittance modes, figures, report) | {t_repro:.1f} s | |
| Monte-Carlo, {args.seeds} seeds × 9 conditions × with/without, Dask LocalCluster 1 worker | {rates[1][1]:.1f} s | {rates[1][0]:.2f} runs/s |
| the same, 2 workers | {rates[2][1]:.1f} s | {rates[2][0]:.2f} runs/s |

Efficiency from 1 to 2 workers: {eff:.0%} (target ≥ 80 %); `reproduce` target < 60 s. Each task is one seed
(18 runs batched in one simulation); cluster start-up is included in the wall times.
"""
    print(body)
    if not args.no_record:
        record("campaign", body)


if __name__ == "__main__":
    main()
