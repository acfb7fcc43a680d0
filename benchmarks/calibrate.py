"""Kinematic calibration as a user runs it: plan 50 poses (``hexalign calibrate --suggest``), measure a
seeded machine whose 42 parameters are ~0.5 mm off the drawing (tracker noise 10 um / 0.001 deg),
calibrate (``hexalign calibrate --measurements``), and check the calibrated design on 300 fresh poses.
Records the identifiability report and the times of both CLI commands.

Run: ``.venv/bin/python benchmarks/calibrate.py [--seed 1] [--no-record]``
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from hexalign import load_design
from hexalign.calibration import predicted_readings, write_poses
from hexalign.design.spec import stewart_geometry
from hexalign.models.calibration import LegParameters, predict_readings
from record import cli_json as _cli, machine, record


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1, help="seed of the machine and of the noise")
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()
    geometry = stewart_geometry(load_design())
    rng = np.random.default_rng(args.seed)
    nominal = LegParameters.nominal(geometry)
    real = LegParameters(nominal.fixed_points + rng.normal(0, 0.5e-3, (6, 3)),
                         nominal.moving_points + rng.normal(0, 0.5e-3, (6, 3)), rng.normal(0, 0.5e-3, 6))
    with tempfile.TemporaryDirectory() as tmp:
        plan_file, measured_file, out = Path(tmp, "plan.csv"), Path(tmp, "measured.csv"), Path(tmp, "cal.toml")
        t_plan, planned = _cli("calibrate", "--platform", "primary", "--suggest", "50", "--poses-out", str(plan_file),
                               "--seed", str(args.seed))
        plan = np.loadtxt(plan_file, delimiter=",", skiprows=1)
        poses = np.concatenate([plan[:, :3] * 1e-3, np.deg2rad(plan[:, 3:])], axis=1)
        noise = np.concatenate([rng.normal(0, 10e-6, (50, 3)), rng.normal(0, np.deg2rad(0.001), (50, 3))], axis=1)
        write_poses(measured_file, poses + noise, predict_readings(real, poses))
        t_cal, report = _cli("calibrate", "--platform", "primary", "--measurements", str(measured_file), "--out",
                             str(out))
        fresh = geometry.home_pose + rng.uniform(-1, 1, (300, 6)) * np.array([0.025] * 3 + [np.deg2rad(3.0)] * 3)
        truth = predict_readings(real, fresh)
        calibrated = np.abs(predicted_readings(load_design(out), "primary", fresh) - truth).max()
        drawing = np.abs(predict_readings(nominal, fresh) - truth).max()
    ident = report["identifiability"]
    rows = [f"| {i + 1} | {s[0]:.3g} | {s[-1]:.3g} | {c:.0f} | {o:.4f} | {r:.4f} |" for i, (s, c, o, r) in
            enumerate(zip(ident["singular_values"], ident["condition"], ident["observability_index"],
                          report["residual_rms_mm"]))]
    hidden = "; ".join(f"leg {h['leg']}: {h['combination']}" for h in ident["cannot_tell_apart"]) or "none"
    body = f"""## Kinematic calibration (benchmarks/calibrate.py)

`.venv/bin/python benchmarks/calibrate.py --seed {args.seed}` ({machine()}). A seeded machine with all 42
parameters ~0.5 mm off the drawing, a tracker with 10 um / 0.001 deg noise, the 50 poses
`hexalign calibrate --suggest 50` plans (observability index {planned['observability_index_suggested']:.4f}).

| quantity | value |
|---|---|
| `hexalign calibrate --suggest 50` (CLI, whole command) | {t_plan:.2f} s |
| `hexalign calibrate --measurements` (CLI, whole command) | {t_cal:.2f} s |
| largest reading error on 300 fresh poses, calibrated design | {calibrated * 1e3:.4f} mm (acceptance 0.03 mm) |
| the same with the drawing's symmetric layout | {drawing * 1e3:.4f} mm |
| parameters the poses cannot tell apart | {hidden} |

Identifiability per leg (singular values of the 50 x 7 identification Jacobian, m/m; condition; O1; fit rms):

| leg | largest sigma | smallest sigma | condition | O1 | fit rms (mm) |
|---|---|---|---|---|---|
{chr(10).join(rows)}
"""
    print(body)
    if not args.no_record:
        record("calibrate", body)


if __name__ == "__main__":
    main()
