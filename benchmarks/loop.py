"""The closed loop as users run it: ``hexalign simulate --condition 6`` (the two 4 s runs, rigid-drive and
multibody), ``hexalign campaign --seeds 8`` (the 144-run study) and ``campaign --fidelity multibody --seeds 1``,
each as a CLI command in its own process: wall, the loop's own wall per run (``sim_wall_s`` of the JSON),
real-time factor and peak resident memory.

Run: ``.venv/bin/python benchmarks/loop.py [--repeats 3] [--multibody-campaign]``
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import time

from record import machine, record


def _run(args: list[str]) -> tuple[float, dict, float]:
    """Wall s, the JSON printed and the peak RSS (MiB) of one CLI command (and the processes it waited for)."""
    # a wrapper process of its own, so that its children's peak is this command's alone
    wrapper = ("import resource, subprocess, sys; r = subprocess.run(sys.argv[1:]); "
               "sys.stderr.write(f'MAXRSS {resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}\\n'); "
               "sys.exit(r.returncode)")
    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-c", wrapper, sys.executable, "-m", "hexalign.cli", *args, "--json"],
                         capture_output=True, text=True, check=True)
    wall = time.perf_counter() - start
    peak = int(out.stderr.rsplit("MAXRSS ", 1)[1].split()[0]) / 1024
    return wall, json.loads(out.stdout), peak


def _simulate_row(fidelity: str, repeats: int) -> str:
    walls, loops, peak = [], [], 0.0
    for _ in range(repeats):
        wall, data, rss = _run(["simulate", "--condition", "6", "--fidelity", fidelity])
        walls.append(wall)
        loops += [(r["sim_wall_s"], r["duration_s"]) for r in data["runs"]]
        peak = max(peak, rss)
    loop = statistics.median(w for w, _ in loops)
    duration = loops[0][1]
    return (f"| `hexalign simulate --condition 6 --fidelity {fidelity} --json` ({len(data['runs'])} runs of "
            f"{duration:g} s) | {statistics.median(walls):.1f} s | {loop:.2f} s | {duration / loop:.2f}× | {peak:.0f} |")


def _campaign_row(args: list[str], repeats: int) -> str:
    walls, peak, runs = [], 0.0, 0
    for _ in range(repeats):
        wall, data, rss = _run(["campaign", *args])
        walls.append(wall)
        peak = max(peak, rss)
        runs = data["runs"]
    wall = statistics.median(walls)
    return (f"| `hexalign campaign {' '.join(args)} --json` ({runs} runs of 4 s, 2 processes) | {wall:.1f} s | "
            f"{data['wall_s']:.1f} s (campaign) | {runs * 4.0 / data['wall_s']:.1f}× | {peak:.0f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--multibody-campaign", action="store_true", help="also the 18-run multibody campaign (minutes)")
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()
    rows = [_simulate_row("rigid-drive", args.repeats), _simulate_row("multibody", 1),
            _campaign_row(["--seeds", "8"], args.repeats)]
    if args.multibody_campaign:
        rows.append(_campaign_row(["--fidelity", "multibody", "--seeds", "1"], 1))
    body = f"""## Closed loop as users run it (benchmarks/loop.py)

Command: `.venv/bin/python benchmarks/loop.py --repeats {args.repeats}{' --multibody-campaign' if args.multibody_campaign else ''}`
({machine()}; medians; multibody once). Each row is the CLI command in its own process: "wall" includes
start-up and synthesis, "loop" is the JSON's own `sim_wall_s` per run (the campaign: its `wall_s`), the
real-time factor is simulated time over loop wall, and the memory is the largest peak resident set among
the command's process and the worker processes it waited for. There is no compiled loop yet, so the peer of issue 14 (the numpy
loop) is what is measured.

| command | wall | loop | real-time factor | peak RSS (MiB) |
|---|---|---|---|---|
{chr(10).join(rows)}

Targets of issue 14: multibody >= 2x, rigid-drive >= 50x per run, the 144-run study <= 5 s on two cores,
under 2 GiB. Where the time goes: a rigid-drive step is about 0.7 ms of Python and numpy around one batched
FK call, whatever the batch; a multibody substep about 1 ms (constraint dynamics, its derivatives, the
bushing), four per period.
"""
    print(body)
    if not args.no_record:
        record("loop", body)


if __name__ == "__main__":
    main()
