"""What the cell survives: the headline condition (6, seed 0, rigid-drive) with a 100 ms fault of the
bushing channel at 1.5 s, against the same run without a fault.

Run: ``.venv/bin/python benchmarks/faults.py``
"""

from __future__ import annotations

import argparse
import dataclasses
import warnings

from record import machine, record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    import numpy as np  # noqa: PLC0415

    import hexalign  # noqa: PLC0415
    from hexalign.design.cell import build_cell, build_plan  # noqa: PLC0415
    from hexalign.verify.campaign import run_specs  # noqa: PLC0415
    from hexalign.verify.faults import SensorFault  # noqa: PLC0415
    from hexalign.verify.loop import simulate  # noqa: PLC0415
    from hexalign.verify.metrics import final_pose_error, mean_abs_internal, suppression  # noqa: PLC0415

    design = hexalign.load_design()
    model = build_cell(design).loop_model(hexalign.synthesize(design).discrete)
    specs = run_specs(build_plan(design), [6], 1)
    rows = ["| fault | detected | cleared at | lowest suppression (%) | final pose error max (mm / deg) | "
            "peak Fy, Fz (N) | non-finite values |", "|---|---|---|---|---|---|---|"]
    for kind in (None, "force_sensor_dropout", "force_sensor_stuck"):
        faults = () if kind is None else (SensorFault(kind, 1.5, 0.1),)
        with_adm, without = simulate(dataclasses.replace(model, faults=faults), specs)
        events = with_adm.info["faults_detected"]
        sup = suppression(mean_abs_internal(with_adm), mean_abs_internal(without)) * 100
        err = final_pose_error(with_adm)
        finite = all(np.all(np.isfinite(s)) for s in (with_adm.compensation, with_adm.internal_force))
        peak = np.abs(with_adm.internal_force).max(axis=0)
        detected = ", ".join(f"{e['detected']} at {e['detected_at_s']:.3f} s" for e in events) or "-"
        cleared = ", ".join(f"{e['cleared_at_s']:.3f} s" for e in events) or "-"
        rows.append(f"| {kind or 'none'} | {detected} | {cleared} | {sup.min():.2f} | "
                    f"{np.abs(err[:3]).max() * 1e3:.4f} / {np.rad2deg(np.abs(err[3:]).max()):.4f} | "
                    f"{peak[1]:.0f}, {peak[2]:.0f} | {'none' if finite else 'YES'} |")
    body = "\n".join([
        "## Faults of the bushing channel (benchmarks/faults.py)", "",
        f"`.venv/bin/python benchmarks/faults.py` on {machine()}.", "",
        "Condition 6, seed 0, rigid-drive, with admittance; a 100 ms fault of the bushing reading at 1.5 s "
        "(`[[faults]]`). The loop is not told: its monitor refuses a non-finite reading, or one repeated bit "
        "for bit for 5 samples after the channel has varied, and holds the compensation while it lasts. "
        "Specs (Table 1): suppression >= 90 %, position 0.05 mm, orientation 0.05 deg.", "",
        *rows, "",
        "Not modelled yet (issue #16): a jammed leg and the protective stop, end stops, faults of the legs' "
        "channels.",
    ])
    print(body)
    if not args.no_record:
        record("faults", body)


if __name__ == "__main__":
    main()
