"""The closed loop as users run it: ``hexalign simulate --condition 6`` (the two 4 s runs) on rigid drives,
on the multibody plant and on its peer, the Pinocchio assembly (``multibody-pinocchio``, the multibody
plant before 2026-12-15), ``hexalign campaign --seeds 8`` (the 144-run study) on both plants and
``campaign --fidelity multibody --seeds 1``, each as a CLI command in its own process: wall, the loop's
own wall per run (``sim_wall_s`` of the JSON), real-time factor and peak resident memory.

Run: ``.venv/bin/python benchmarks/loop.py [--repeats 3]``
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


def _simulate_row(fidelity: str, repeats: int) -> tuple[str, float]:
    walls, loops, peak = [], [], 0.0
    for _ in range(repeats):
        wall, data, rss = _run(["simulate", "--condition", "6", "--fidelity", fidelity])
        walls.append(wall)
        loops += [(r["sim_wall_s"], r["duration_s"]) for r in data["runs"]]
        peak = max(peak, rss)
    loop = statistics.median(w for w, _ in loops)
    duration = loops[0][1]
    return (f"| `hexalign simulate --condition 6 --fidelity {fidelity} --json` ({len(data['runs'])} runs of "
            f"{duration:g} s) | {statistics.median(walls):.1f} s | {loop:.2f} s | {duration / loop:.2f}× | {peak:.0f} |",
            loop)


def _campaign_row(args: list[str], repeats: int) -> str:
    walls, peak, runs = [], 0.0, 0
    for _ in range(repeats):
        wall, data, rss = _run(["campaign", *args])
        walls.append(wall)
        peak = max(peak, rss)
        runs = data["runs"]
    wall = statistics.median(walls)
    return (f"| `hexalign campaign {' '.join(args)} --json` ({runs} runs of 4 s, two threads) | {wall:.1f} s | "
            f"{data['wall_s']:.1f} s (campaign) | {runs * 4.0 / data['wall_s']:.1f}× | {peak:.0f} |")


def _engine_rows(repeats: int) -> str:
    """The loop's two engines on both plants, in this process (compiled code already built)."""
    from hexalign import load_design, synthesize  # noqa: PLC0415
    from hexalign.design.cell import build_cell  # noqa: PLC0415
    from hexalign.verify.model import loop_model  # noqa: PLC0415
    from hexalign.plan import build_plan  # noqa: PLC0415
    from hexalign.verify.campaign import run_specs  # noqa: PLC0415
    from hexalign.verify.loop import simulate  # noqa: PLC0415

    design = load_design()
    model = loop_model(build_cell(design), synthesize(design).discrete)
    specs = run_specs(build_plan(design), [6], 1)
    cells = {}
    for engine in ("compiled", "numpy"):
        for fidelity in ("rigid-drive", "multibody"):
            simulate(model, specs, fidelity, engine=engine)          # warm: the build is not the loop
            walls = [simulate(model, specs, fidelity, engine=engine)[0].wall_time for _ in range(repeats)]
            cells[engine, fidelity] = statistics.median(walls)
    rows = []
    for engine in ("compiled", "numpy"):
        rows.append(f"| {engine} | " + " | ".join(f"{cells[engine, f]:.3f} s ({4.0 / cells[engine, f]:.1f}x)"
                                               for f in ("rigid-drive", "multibody")) + " |")
    rows.append("| numpy / compiled | " + " | ".join(f"{cells['numpy', f] / cells['compiled', f]:.1f}"
                                                    for f in ("rigid-drive", "multibody")) + " |")
    return "\n".join(rows)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()
    (rigid, t_rigid), (multibody, t_mb), (peer, t_peer) = (
        _simulate_row("rigid-drive", args.repeats), _simulate_row("multibody", args.repeats),
        _simulate_row("multibody-pinocchio", 1))
    engine_rows = _engine_rows(args.repeats)
    rows = [rigid, multibody, peer, _campaign_row(["--seeds", "8"], args.repeats),
            _campaign_row(["--fidelity", "multibody", "--seeds", "1"], args.repeats),
            _campaign_row(["--fidelity", "multibody", "--seeds", "8"], 1)]
    body = f"""## Closed loop as users run it (benchmarks/loop.py)

Command: `.venv/bin/python benchmarks/loop.py --repeats {args.repeats}`
({machine()}; medians; the Pinocchio peer and the 144-run multibody study once). Each row is the CLI command
in its own process: "wall" includes start-up and synthesis, "loop" is the JSON's own `sim_wall_s` per run
(the campaign: its `wall_s`), the real-time factor is simulated time over loop wall, and the memory is the
largest peak resident set among the command's process and the worker processes it waited for.

| command | wall | loop | real-time factor | peak RSS (MiB) |
|---|---|---|---|---|
{chr(10).join(rows)}

The peers, measured in the same run: the multibody plant in pose coordinates on the compiled chain is
{t_peer / t_mb:.0f}x faster per 4 s run than the Pinocchio assembly (`multibody-pinocchio`, what `multibody`
was before, on the numpy loop). Both plants' loops run on the compiled chain (docs/readings.md §25); the
numpy loop is timed beside it by `benchmarks/loop.py`'s engine rows below. Targets of issue 14: multibody
>= 2x real time (goal 10x), rigid-drive >= 50x per run, the 144-run study <= 5 s on two cores, under 2 GiB.
The campaigns' runs stay in the command's process, on two threads (the chain runs in C without the GIL).

| engine, `verify.loop.simulate` in-process (condition 6, 2 runs of 4 s, warm) | rigid-drive | multibody |
|---|---|---|
{engine_rows}
"""
    print(body)
    if not args.no_record:
        record("loop", body)


if __name__ == "__main__":
    main()
