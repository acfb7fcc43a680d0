"""What the force sensors' dynamics cost: multibody certificates and runs against the channel.

For the paper's design: the bushing-driven loop with an ideal bushing channel and with 2nd-order
Butterworth filters at 500, 250 and 100 Hz (1 sample of delay), and the leg-force-observer-driven
loop with an ideal leg channel and the shipped one (2nd order, 250 Hz, 1 sample). Each gets the
default ``hexalign.certify`` (multibody, every load, nominal and robust, along the motions) with
its delay margin (certified, and the eigenvalue boundary), timed; the observer-driven ones also
get the headline condition on the multibody plant (4 s, seed 0) with its tracking error and
suppression.

Run: ``.venv/bin/python benchmarks/sensors.py [--delay-limit 30]``
"""

from __future__ import annotations

import argparse
import dataclasses
import time
import warnings

from record import machine, record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--delay-limit", type=int, default=30)
    parser.add_argument("--no-record", action="store_true")
    parser.add_argument("--only", choices=("bushing", "legs"), help="one force source's rows only (not recorded)")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    import hexalign  # noqa: PLC0415
    from hexalign.design.spec import SensorsSpec  # noqa: PLC0415
    from hexalign.extensions import _observer_entries  # noqa: PLC0415
    from hexalign.design.cell import build_cell  # noqa: PLC0415
    from hexalign.verify.model import loop_model  # noqa: PLC0415
    from hexalign.plan import build_plan  # noqa: PLC0415
    from hexalign.models.sensors import SensorSpec  # noqa: PLC0415
    from hexalign.verify.campaign import run_specs  # noqa: PLC0415
    from hexalign.verify.loop import simulate  # noqa: PLC0415

    design = hexalign.load_design()
    controller = hexalign.synthesize(design).discrete
    shipped_legs = design.sensors.legs
    variants = [("bushing", SensorSpec()), *[("bushing", SensorSpec(2, f, 1)) for f in (500.0, 250.0, 100.0)],
                ("legs", SensorSpec()), ("legs", shipped_legs)]
    rows = ["| force source | channel | certified | decay rate (robust) | delay margin certified / stable (samples) | "
            "certify wall s | multibody run: tracking below 10 Hz (%, Fy Fz) | suppression legs (%, Fy Fz Mx) |",
            "|---|---|---|---|---|---|---|---|"]
    for source, sensor in variants:
        if args.only and source != args.only:
            continue
        sensors = SensorsSpec(bushing=sensor) if source == "bushing" else SensorsSpec(legs=sensor)
        variant = dataclasses.replace(design, sensors=sensors,
                                      admittance=dataclasses.replace(design.admittance, force_source=source))
        start = time.perf_counter()
        cert = hexalign.certify(variant, controller, delay=True, delay_limit=args.delay_limit)
        wall = time.perf_counter() - start
        run = ""
        if source == "legs":
            specs = run_specs(build_plan(variant), [6], 1)
            ad = variant.admittance
            legs = dataclasses.replace(specs[0], label="legs", force_source="legs",
                                       sensor_noise=ad.leg_force_noise_fraction, sensor_seed=ad.leg_force_noise_seed)
            bushing = dataclasses.replace(specs[0], force_source="bushing")
            recs = simulate(loop_model(build_cell(variant), controller), [legs, bushing, specs[1]], "multibody")
            entry = _observer_entries(*recs, variant.simulation.control_period)
            band, sup = entry["tracking_error_band_percent"], entry["suppression_legs_percent"]
            ref = entry["suppression_bushing_percent"]
            run = (f"{band['Fy']:.2f}, {band['Fz']:.2f} | {sup['Fy']:.2f}, {sup['Fz']:.2f}, {sup['Mx']:.2f} "
                   f"(bushing-driven {ref['Fy']:.2f}, {ref['Fz']:.2f}, {ref['Mx']:.2f})")
        else:
            run = "| "
        rows.append(f"| {source} | {sensor.describe()} | {cert.certified} | {cert.decay_rate:.6f} | "
                    f"{cert.max_delay_samples} / {cert.stable_delay_samples} | {wall:.1f} | {run} |")
        print(rows[-1], flush=True)
    body = "\n".join([
        "## Force sensors: what an anti-aliasing filter and a sample of delay cost",
        "",
        f"`.venv/bin/python benchmarks/sensors.py --delay-limit {args.delay_limit}` on {machine()}.",
        "",
        "Default `hexalign.certify` on the multibody linearisation (three loads, nominal and robust, along the "
        "motions) with its delay margin; the legs rows also run the headline condition 6 on the multibody plant "
        "(4 s, seed 0, 1 % force noise): the observer's tracking error against the true internal force and "
        "its suppression against the run without admittance, beside the bushing-driven run's (ideal bushing "
        "channel). The delay margin counts samples beyond the channel's own.",
        "",
        *rows,
    ])
    print(body)
    if not (args.no_record or args.only):
        record("sensors", body)


if __name__ == "__main__":
    main()
