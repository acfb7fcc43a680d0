"""Random fault campaigns and the nominal study with sensor noise (docs/readings.md §39): the survival
table of ``hexalign campaign --faults random:N`` on each plant, and the false alarms of the 144 nominal
runs with noise on every channel.

Run: ``.venv/bin/python benchmarks/fault_campaign.py [--rigid 500] [--multibody 100] [--processes 2]``
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time
import warnings

from record import machine, record

# the noise of the study: an F/T sensor's and the legs' force channels at 20 N (2 N m on the moments),
# the extension encoders at 1 um (std); SI
NOISE = {"bushing": (20.0, 2.0), "legs": (20.0, 1e-6)}


def _noisy(model):
    return dataclasses.replace(
        model, bushing_sensor=dataclasses.replace(model.bushing_sensor, noise=NOISE["bushing"][0],
                                                  second_noise=NOISE["bushing"][1]),
        leg_sensor=dataclasses.replace(model.leg_sensor, noise=NOISE["legs"][0], second_noise=NOISE["legs"][1]))


def _table(result) -> list[str]:
    rows = ["| kind | runs | detected | not seeable (drift below the threshold) | dropouts within 10 ms | "
            "detection latency max (ms) | peak abs(F_in) / trip, max | false alarms | non-finite | ended by an error |",
            "|---|---|---|---|---|---|---|---|---|---|"]
    for r in result.rows:
        lat = "-" if r["detection_latency_max_s"] is None else f"{r['detection_latency_max_s'] * 1e3:.0f}"
        ratio = "-" if r["peak_over_limit_max"] is None else f"{r['peak_over_limit_max']:.2f}"
        within = "-" if r["detected_within_10_ms"] is None else f"{r['detected_within_10_ms']}/{r['runs']}"
        rows.append(f"| {r['kind']} | {r['runs']} | {r['detected']} | {r['below_threshold']} | {within} | {lat} | {ratio} "
                    f"| {r['false_alarms']} "
                    f"| {r['non_finite']} | {r['ended']} |")
    return rows


def _misses(result) -> list[str]:
    """The scenarios not detected, or with a false alarm or a peak above 1.5x the trip level, one a line."""
    out = []
    for o in result.scenarios:
        f = o["fault"]
        if o["detected"] and not o["false_alarms"] and (o["peak_over_limit"] or 0.0) <= 1.5:
            continue
        rate = f" at {f['rate_m_per_s'] * 1e3:+.3g} mm/s" if f.get("rate_m_per_s") else ""
        out.append(f"- {f['kind']}{rate} from {f['start_s']:.3f} s for {f['duration_s']:.3f} s, condition "
                   f"{o['condition']}, draw {o['seed']}: detected {o['detected']}, false alarms {o['false_alarms']}, "
                   f"peak {o['peak_over_limit']:.2f}x the trip level"
                   + (" (its whole bias below the monitor's threshold: not seeable)" if o["below_threshold"] else ""))
    return out or ["Every scenario detected, no false alarm, no peak above 1.5x the trip level."]


def _nominal_noisy(design, model, processes: int) -> tuple[list[str], float]:
    from hexalign.plan import build_plan  # noqa: PLC0415
    from hexalign.verify.campaign import run_campaign  # noqa: PLC0415

    kept = []
    started = time.perf_counter()
    run_campaign(_noisy(model), build_plan(design), None, design.simulation.seeds, processes,
                 records_to=lambda records, specs: kept.extend(records))
    wall = time.perf_counter() - started
    alarms = sum(len(r.info["faults_detected"]) for r in kept)
    trips = sum(r.info["protective_stop"] is not None for r in kept if r.label.split("/")[1] == "adm")
    peak = max(r.info["internal_force_peak_N"] for r in kept if r.label.split("/")[1] == "adm")
    row = (f"| {len(kept)} nominal runs (9 conditions x with/without admittance x {design.simulation.seeds} seeds), "
           f"rigid-drive, noise on every channel | {alarms} | {trips} | {peak / model.internal_force_limit:.2f} | "
           f"{wall:.0f} s |")
    return [row], wall


def _threshold(noise: float, fidelity: str) -> float:
    from hexalign.verify.leg_faults import residual_threshold  # noqa: PLC0415

    return residual_threshold(noise, fidelity)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--rigid", type=int, default=500, help="scenarios on rigid drives (default 500)")
    parser.add_argument("--multibody", type=int, default=100, help="scenarios on the multibody plant (default 100)")
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--seed", type=int, default=None, help="the scenarios' seed (default: the design's)")
    parser.add_argument("--no-nominal", action="store_true", help="skip the 144 nominal runs with noise")
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    import hexalign  # noqa: PLC0415
    from hexalign.design.cell import build_cell  # noqa: PLC0415
    from hexalign.plan import build_plan  # noqa: PLC0415
    from hexalign.verify.fault_campaign import run_fault_campaign  # noqa: PLC0415
    from hexalign.verify.model import loop_model  # noqa: PLC0415

    design = hexalign.load_design()
    model = _noisy(loop_model(build_cell(design), hexalign.synthesize(design).discrete))
    plan = build_plan(design)
    seed = plan.asynchrony.seed if args.seed is None else args.seed
    sections = []
    for fidelity, count in (("rigid-drive", args.rigid), ("multibody", args.multibody)):
        if count < 1:
            continue
        result = run_fault_campaign(model, plan, count, seed, fidelity, args.processes,
                                    lambda m, f=fidelity: print(f"  {f}: {m}", file=sys.stderr, flush=True))
        sections += [f"### random:{count}, {fidelity} ({result.wall:.0f} s, {args.processes} processes): "
                     f"{'survived' if result.survived else 'NOT survived'}", "", *_table(result), "",
                     *_misses(result), ""]
        print("\n".join(sections[-len(result.rows) - 4:]), flush=True)
    nominal = []
    if not args.no_nominal:
        nominal, _ = _nominal_noisy(design, loop_model(build_cell(design), hexalign.synthesize(design).discrete),
                                    args.processes)
    body = "\n".join([
        "## Every channel's faults and noise: random fault campaigns (benchmarks/fault_campaign.py)", "",
        f"`.venv/bin/python benchmarks/fault_campaign.py --rigid {args.rigid} --multibody {args.multibody} "
        f"--processes {args.processes}` on {machine()}; scenarios from seed {seed} (the design's asynchrony seed), "
        "drawn as docs/readings.md §39 says, each run with admittance; noise on every channel: bushing "
        f"{NOISE['bushing'][0]:g} N and {NOISE['bushing'][1]:g} N m, legs {NOISE['legs'][0]:g} N and "
        f"{NOISE['legs'][1] * 1e6:g} um (std). The length monitor's threshold with that noise: "
        f"{_threshold(NOISE['legs'][1], 'rigid-drive') * 1e6:.1f} um on rigid drives, "
        f"{_threshold(NOISE['legs'][1], 'multibody') * 1e6:.1f} um on the multibody plant. Peak abs(F_in) is "
        f"over the whole run, against the trip level {model.internal_force_limit:.3g} N.", "",
        *sections,
        *(["### The nominal study with noise on", "",
           "| runs | detections (false alarms) | protective stops (with admittance) | peak abs(F_in) / trip, max "
           "(with admittance) | wall |",
           "|---|---|---|---|---|", *nominal] if nominal else []),
    ])
    print(body)
    if not args.no_record:
        record("fault_campaign", body)


if __name__ == "__main__":
    main()
