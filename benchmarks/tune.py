"""Time of ``hexalign tune`` on the paper's design, by stage, against one nonlinear campaign (the
price of judging a single candidate gain set by simulation instead of by the surrogate).

Run: ``.venv/bin/python benchmarks/tune.py [--repeats 1] [--seeds 8]``
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path


from hexalign import synthesize
from hexalign import load_design
from hexalign import tune
from record import machine, median_time, record
from hexalign import campaign


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=1)
    parser.add_argument("--seeds", type=int, default=None)
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()
    design = load_design()
    seeds = args.seeds or design.simulation.seeds
    controller = synthesize(design).discrete
    stages: dict[str, list[float]] = {}
    totals, out = [], None
    for _ in range(max(1, args.repeats)):
        marks = [("start", time.perf_counter())]
        with tempfile.TemporaryDirectory() as tmp:
            start = time.perf_counter()
            out = tune(design, controller, Path(tmp) / "t.toml", seeds=seeds,
                              progress=lambda m: m.startswith("axis") or marks.append(
                                  (m.split(":")[0], time.perf_counter())))
            totals.append(time.perf_counter() - start)
        for (name, t0), (_, t1) in zip(marks[1:], marks[2:] + [("end", start + totals[-1])]):
            stages.setdefault(name, []).append(t1 - t0)
    t_campaign, _ = median_time(lambda: campaign(design, seeds=seeds, workers=2, controller=controller), 3)
    total = statistics.median(totals)
    search = out.search.wall_time
    rows = "\n".join(f"| {name} | {statistics.median(v):.1f} s |" for name, v in stages.items())
    body = f"""## Certified gain tuning (benchmarks/tune.py)

`{' '.join(['.venv/bin/python', 'benchmarks/tune.py'] + sys.argv[1:])}` — {machine()}; {seeds} seeds,
median of {len(totals)} tune run(s), campaign median of 3.

| stage (progress line) | time |
|---|---|
{rows}
| **total `hexalign.tune`** | **{total:.1f} s** |
| one nonlinear nine-condition campaign ({seeds} seeds, 2 processes), the peer | {t_campaign:.1f} s |

The surrogate search judged {out.search.evaluations} candidates in {search:.1f} s
({search / out.search.evaluations * 1e3:.0f} ms each, drift vertices and delays included); judging them by
campaign would take {out.search.evaluations * t_campaign / 3600:.1f} h ({out.search.evaluations * t_campaign / search:.0f}x).
Result: accepted = {out.accepted}, lowest cell {out.campaign.suppression_cells().min() * 100:.2f} %.
"""
    print(body)
    if not args.no_record:
        record("tune", body)


if __name__ == "__main__":
    main()
