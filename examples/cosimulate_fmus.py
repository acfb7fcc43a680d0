"""Co-simulate the exported controller and plant FMUs with fmpy and compare with hexalign simulate.

    hexalign export --out fmus
    python examples/cosimulate_fmus.py --fmus fmus --condition 6 --out fin.png

fmpy (an FMI importer independent of hexalign) loads ``<design>_controller.fmu`` and ``<design>_plant.fmu``,
connects them output to input (README "Export": the plant is read, the controller set and read, the plant
set, both stepped) over the condition's 4 s, and the internal force F_in is plotted beside the one of
``hexalign simulate --fidelity multibody`` (the run with admittance). Prints the largest difference of
each F_in component as a fraction of its range.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import hexalign  # noqa: E402
from hexalign.export.cosimulate import cosimulate  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmus", required=True, help="the folder hexalign export wrote")
    parser.add_argument("--design", default=None, help="the design exported (default: the paper's)")
    parser.add_argument("--condition", type=int, default=6)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", default="fin.png", help="the figure (PNG)")
    args = parser.parse_args()
    design = hexalign.load_design(args.design)
    folder = Path(args.fmus)
    controller = sorted(folder.glob("*_controller.fmu"))
    plant = sorted(folder.glob("*_plant.fmu"))
    if not controller or not plant:
        print(f"{folder}: no *_controller.fmu and *_plant.fmu (run hexalign export --out {folder})", file=sys.stderr)
        return 2
    period = design.simulation.control_period
    samples = int(round(design.simulation.duration / period)) + 1
    co = cosimulate(controller[0], plant[0], args.condition, args.seed, samples, period)
    sim = hexalign.simulate(design, args.condition, fidelity="multibody", seed=args.seed)
    f_in = sim.records[0].internal_force
    fig, axes = plt.subplots(2, 3, figsize=(12, 6), sharex=True)
    names = ("Fx N", "Fy N", "Fz N", "Mx N m", "My N m", "Mz N m")
    for j, ax in enumerate(axes.ravel()):
        ax.plot(sim.records[0].time, f_in[:, j], lw=2.5, color="0.75", label="hexalign simulate")
        ax.plot(co.time_s, co.internal_force[:, j], lw=1.0, color="C0", label="FMUs under fmpy")
        ax.set_title(f"F_in {names[j]}")
        ax.set_xlabel("t, s")
    axes[0, 0].legend()
    fig.suptitle(f"condition {args.condition}, seed {args.seed}: the exported controller and plant co-simulated")
    fig.tight_layout()
    part = Path(args.out).with_suffix(".part.png")
    fig.savefig(part, dpi=90)
    part.replace(args.out)
    spans = np.maximum(np.ptp(f_in, axis=0), 1e-12)
    worst = np.max(np.abs(co.internal_force - f_in), axis=0) / spans
    print("largest |F_in(FMUs) - F_in(simulate)| / range: " + ", ".join(f"{n.split()[0]} {w:.2e}" for n, w in zip(names, worst)))
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
