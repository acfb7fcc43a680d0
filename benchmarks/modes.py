"""Shared impedance and the wrench prediction: delay margins, the time domain beside the certificate,
and the report's mode comparison (docs/readings.md §29).

Run: ``.venv/bin/python benchmarks/modes.py [--limit 40] [--reach 150]``. Records the section
"Admittance modes" of BENCHMARKS.md.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from record import machine, record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--limit", type=int, default=40, help="delay-margin search limit (samples)")
    parser.add_argument("--reach", type=int, default=150, help="how far the predicted loop's stable boundary is sought")
    parser.add_argument("--delay", type=int, default=35, help="bushing channel delay of the time-domain runs")
    parser.add_argument("--horizons", type=int, nargs="*", default=[10, 20, 40],
                        help="fixed prediction horizons whose certified delay range is sought")
    args = parser.parse_args()

    from hexalign import load_design
    from hexalign.certification import MultibodyCell, delay_margin
    from hexalign.design.cell import build_cell
    from hexalign.verify.model import loop_model  # noqa: PLC0415
    from hexalign.plan import build_plan
    from hexalign.models.sensors import SensorSpec
    from hexalign.modes import mode_study, mode_twin
    from hexalign.position import discrete_controller
    from hexalign.synthesis.certificate import spectral_radius
    from hexalign.synthesis.multibody_certificate import certify_multibody, multibody_loop
    from hexalign.verify.campaign import run_specs
    from hexalign.verify.loop import simulate
    from hexalign.verify.metrics import mean_abs_internal, suppression

    design = load_design()
    controller = discrete_controller(design)
    combos = [("primary-secondary", "none"), ("primary-secondary", "wrench-prediction"),
              ("shared", "none"), ("shared", "wrench-prediction")]
    rows = ["| mode | delay compensation | certified / stable (samples) | first failure | wall s |", "|---|---|---|---|---|"]
    for mode, comp in combos:
        dm = delay_margin(mode_twin(design, mode, comp), controller, args.limit, workers=2)
        bound = " (limit)" if dm.at_limit else ""
        rows.append(f"| {mode} | {comp} | {dm.certified_samples}{bound} / {dm.stable_samples} | "
                    f"{dm.first_failure[:90] or '-'} | {dm.wall_s:.1f} |")
        print(rows[-1], flush=True)

    # how far the predicted loops stay stable (spectral radius only, heavy load, every 5 samples)
    reach = []
    for mode in ("primary-secondary", "shared"):
        mb = MultibodyCell(mode_twin(design, mode, "wrench-prediction"), controller, None)
        parts, _ = mb.parts("heavy", mb.cell.workpiece.home_pose, "at home")
        last = None
        for d in range(0, args.reach + 1, 5):
            radius = spectral_radius(multibody_loop(dataclasses.replace(parts, delay=d)))
            if radius >= 1:
                break
            last = (d, radius)
        reach.append(f"{mode}: stable at every 5th delay up to {last[0]} samples (spectral radius {last[1]:.6f})"
                     + (f", unstable at {d}" if radius >= 1 else f" (searched to {args.reach})"))
        print(reach[-1], flush=True)

    # the time domain beside the certificate: condition 6, seed 0, rigid drives, a delayed bushing channel
    specs = run_specs(build_plan(design), [6], 1)
    timed = ["| mode | delay compensation | protective stop | suppression (%, Fx Fy Fz Mx My Mz) | wall s |",
             "|---|---|---|---|---|"]
    for mode, comp in combos:
        model = dataclasses.replace(loop_model(build_cell(mode_twin(design, mode, comp)), controller),
                                    bushing_sensor=SensorSpec(delay_samples=args.delay))
        start = time.perf_counter()
        adm, none = simulate(model, specs)
        wall = time.perf_counter() - start
        stop = adm.info["protective_stop"]
        sup = suppression(mean_abs_internal(adm), mean_abs_internal(none)) * 100
        timed.append(f"| {mode} | {comp} | {'tripped at %.3f s' % stop['tripped_at_s'] if stop else 'no'} | "
                     f"{' '.join(f'{v:.2f}' for v in sup) if not stop else '-'} | {wall:.1f} |")
        print(timed[-1], flush=True)

    # a fixed horizon H: the delays (unknown to the prediction) certified around it, heavy load, and what the
    # horizon costs at the paper's zero delay (conditions 1 and 6, seeds 0-1, numpy loop)
    ranged = ["| mode | horizon H (samples) | delays certified (every one in the range) | lowest suppression at zero "
              "delay (%, Fx Fy Fz Mx My Mz) |", "|---|---|---|---|"]
    cost_specs = run_specs(build_plan(design), [1, 6], 2)
    for mode in ("primary-secondary", "shared"):
        mb = MultibodyCell(mode_twin(design, mode, "wrench-prediction"), controller, None)
        parts, _ = mb.parts("heavy", mb.cell.workpiece.home_pose, "at home")
        for horizon in [0] + list(args.horizons):
            ends = []
            for sign in (-1, 1):
                reach_e = 0
                for e in range(1, 200):
                    d = horizon + sign * e
                    if d < 0 or not certify_multibody(dataclasses.replace(parts, delay=d, prediction_horizon=horizon),
                                                      0.0, grid=1, steps=0).certified:
                        break
                    reach_e = e
                ends.append(horizon + sign * reach_e)
            model = dataclasses.replace(loop_model(build_cell(mode_twin(design, mode, "wrench-prediction")), controller),
                                        prediction_horizon=horizon)
            by = {r.label: r for r in simulate(model, cost_specs, engine="numpy")}
            sups = [suppression(mean_abs_internal(by[f"c{c}/adm/s{s}"]), mean_abs_internal(by[f"c{c}/none/s{s}"]))
                    for c in (1, 6) for s in (0, 1)]
            ranged.append(f"| {mode} | {horizon} | {ends[0]} .. {ends[1]} | "
                          f"{' '.join(f'{v:.2f}' for v in np.min(sups, axis=0) * 100)} |")
            print(ranged[-1], flush=True)

    start = time.perf_counter()
    md = mode_study(design, controller, workers=2)
    study_wall = time.perf_counter() - start
    ps, sh, acc = md.primary_secondary, md.shared, md.acceptance
    study = ["| mode | delay compensation | certified | delay margin (samples) | lowest worst-seed suppression (%) | "
             "worst final position error (mm) |", "|---|---|---|---|---|---|"]
    for e in (ps, sh):
        study.append(f"| {e.mode} | {e.delay_compensation} | {e.certified} | "
                     f"{e.delay_margin.certified_samples} / {e.delay_margin.stable_samples} | "
                     f"{e.suppression_worst_min_percent:.2f} | {e.final_position_error_worst_mm:.4f} |")
    body = f"""## Admittance modes (benchmarks/modes.py)

`.venv/bin/python benchmarks/modes.py --limit {args.limit} --reach {args.reach} --delay {args.delay}` on {machine()}.
Docs: readings §29.

Multibody delay margin at home, nominal gains, every load (the least of them). Extra samples of 1 ms,
certified at every delay up to the figure. The loads are searched on 2 processes.

{chr(10).join(rows)}

How far the predicted loops stay stable: {'; '.join(reach)}.

The time domain beside the certificate (condition 6, seed 0, rigid drives, numpy loop, {args.delay}
samples of bushing-channel delay). Without the prediction the internal force runs away and trips the
protective stop, as the certificate's stable boundary (below {args.delay}) says:

{chr(10).join(timed)}

A fixed horizon H (`[admittance] prediction_horizon_samples`): every delay in the range is certified
although the prediction does not know it, and what the horizon costs at zero delay. H = 0 is the bare
loop: the prediction does nothing.

{chr(10).join(ranged)}

The report's comparison (`hexalign.modes.mode_study`, 8 seeds, both twins run; {study_wall:.0f} s):

{chr(10).join(study)}

Margin ratio {'at least ' if acc.shared_at_limit else ''}{acc.margin_ratio:.2f}, {acc.cells_below_primary_secondary} of 54
cells with lower worst-seed suppression in shared; acceptance met: {acc.met}. Shared without the
prediction: {md.shared_without_prediction.certified_samples} samples.
"""
    record("modes", body)
    print(body)


if __name__ == "__main__":
    main()
