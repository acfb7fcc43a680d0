"""The loop written once (docs/readings.md §33): its cost where a user waits.

- the multibody certificate's loop matrix as the period map's Jacobian against the matrix written out by
  hand (``multibody_loop``, the oracle), per call, at a drift vertex, for both admittance modes;
- the three engines on condition 6 over 4 s (both runs), shared impedance with the wrench prediction on a
  3-sample bushing channel delay: the compiled map, the same map in CasADi's VM, the numpy loop (the
  compiled map's first call compiles; its second is timed).

Run: ``.venv/bin/python benchmarks/period_map.py [--repeats 50]`` (writes its section of BENCHMARKS.md).
"""

from __future__ import annotations

import argparse
import dataclasses
import time

from record import machine, median_time, record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=50, help="calls per loop-matrix timing")
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()

    import numpy as np  # noqa: PLC0415

    from hexalign import load_design, synthesize  # noqa: PLC0415
    from hexalign.certification import MultibodyCell  # noqa: PLC0415
    from hexalign.design.cell import build_cell  # noqa: PLC0415
    from hexalign.models.sensors import SensorSpec  # noqa: PLC0415
    from hexalign.modes import mode_twin  # noqa: PLC0415
    from hexalign.plan import build_plan  # noqa: PLC0415
    from hexalign.synthesis.multibody_certificate import multibody_loop  # noqa: PLC0415
    from hexalign.verify.campaign import run_specs  # noqa: PLC0415
    from hexalign.verify.loop import simulate  # noqa: PLC0415
    from hexalign.verify.model import loop_model  # noqa: PLC0415

    design = load_design()
    controller = synthesize(design).discrete
    rows = ["| loop matrix (heavy load, at home, a drift vertex) | states | wired ms | hand-written ms | "
            "wired / hand | max abs difference / max abs entry |", "|---|---|---|---|---|---|"]
    for name, variant in (("primary-secondary", design), ("shared, predicted", mode_twin(design, "shared",
                                                                                          "wrench-prediction"))):
        mb = MultibodyCell(variant, controller, None)
        parts, _ = mb.parts("heavy", mb.cell.workpiece.home_pose, "at home")
        gains = parts.gains.scaled(1.05, 0.95, 1.05)
        parts.matrix(gains)                                   # builds the blocks' Jacobians once
        wired, a = median_time(lambda: [parts.matrix(gains) for _ in range(args.repeats)][-1], 3)
        hand, b = median_time(lambda: [multibody_loop(parts, gains) for _ in range(args.repeats)][-1], 3)
        gap = float(np.abs(a - b).max() / np.abs(b).max())
        rows.append(f"| {name} | {a.shape[0]} | {1e3 * wired / args.repeats:.2f} | {1e3 * hand / args.repeats:.2f} | "
                    f"{wired / hand:.2f} | {gap:.1e} |")
        print(rows[-1], flush=True)

    shared = mode_twin(design, "shared", "wrench-prediction")
    model = dataclasses.replace(loop_model(build_cell(shared), controller), bushing_sensor=SensorSpec(delay_samples=3))
    specs = run_specs(build_plan(shared), [6], 1)
    engines = ["| engine (condition 6, 4 s, 2 runs, shared + prediction) | rigid-drive s | multibody s |", "|---|---|---|"]
    for engine in ("compiled", "casadi", "numpy"):
        cells = []
        for fidelity in ("rigid-drive", "multibody"):
            if engine != "numpy":
                simulate(model, specs, fidelity, engine=engine)           # the first call builds (and compiles)
            start = time.perf_counter()
            simulate(model, specs, fidelity, engine=engine)
            cells.append(f"{time.perf_counter() - start:.2f}")
        engines.append(f"| {engine} | {' | '.join(cells)} |")
        print(engines[-1], flush=True)
    body = "\n".join(["## The loop written once (benchmarks/period_map.py)", "",
                      f"`.venv/bin/python benchmarks/period_map.py --repeats {args.repeats}`; {machine()}. Medians of "
                      "3 timings; the engines' second call (the first builds the map, and compiles it for `compiled`).",
                      "", *rows, "", *engines])
    if not args.no_record:
        record("period-map", body)


if __name__ == "__main__":
    main()
