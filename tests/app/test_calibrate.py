"""Kinematic calibration (hexalign calibrate): a machine of its own, seeded, with tracker noise; the
calibrated design predicts the machine's leg readings at poses it has never seen."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hexalign import load_design
from hexalign.calibration import COLUMNS, predicted_readings, write_poses
from hexalign.cli import main
from hexalign.design.spec import stewart_geometry
from hexalign.models.calibration import LegParameters, calibrate, predict_readings, suggest_poses


def _machine(geometry, seed: int, spread: float = 0.5e-3) -> LegParameters:
    """A real machine: all 42 parameters off the drawing by ~``spread`` m."""
    rng = np.random.default_rng(seed)
    nominal = LegParameters.nominal(geometry)
    return LegParameters(nominal.fixed_points + rng.normal(0, spread, (6, 3)),
                         nominal.moving_points + rng.normal(0, spread, (6, 3)), rng.normal(0, spread, 6))


def _measure(machine, poses, seed: int):
    """What the tracker (10 um, 0.001 deg) and the legs (exact) report at the poses."""
    rng = np.random.default_rng(seed)
    noise = np.concatenate([rng.normal(0, 10e-6, (len(poses), 3)), rng.normal(0, np.deg2rad(0.001), (len(poses), 3))],
                           axis=1)
    return poses + noise, predict_readings(machine, poses)


def _fresh(geometry, count: int, seed: int):
    rng = np.random.default_rng(seed)
    return geometry.home_pose + rng.uniform(-1, 1, (count, 6)) * np.array([0.025] * 3 + [np.deg2rad(3.0)] * 3)


@pytest.fixture(scope="module")
def geometry():
    return stewart_geometry(load_design())


def test_identification_recovers_the_machine(geometry):
    machine = _machine(geometry, seed=11)
    poses, readings = _measure(machine, suggest_poses(geometry, 50, seed=3), seed=12)
    result = calibrate(LegParameters.nominal(geometry), poses, readings)
    fresh = _fresh(geometry, 300, seed=13)
    truth = predict_readings(machine, fresh)
    nominal_error = np.abs(predict_readings(LegParameters.nominal(geometry), fresh) - truth).max()
    calibrated_error = np.abs(predict_readings(result.params, fresh) - truth).max()
    assert nominal_error > 0.5e-3                     # the drawing is ~1 mm off this machine
    assert calibrated_error < 0.03e-3                 # the acceptance: within 0.03 mm
    assert result.unidentifiable == [] and np.all(result.observability > 0)
    # the fit's residual is the tracker noise, not a model error
    assert np.all(result.residual_rms < 20e-6)


def test_poses_that_do_not_turn_cannot_tell_the_points_apart(geometry):
    """Translations only: a leg's base point and platform point move its reading alike, so the
    identification Jacobian is rank-deficient and the report names the combination."""
    machine = _machine(geometry, seed=21)
    rng = np.random.default_rng(5)
    poses = geometry.home_pose + np.concatenate([rng.uniform(-0.02, 0.02, (40, 3)), np.zeros((40, 3))], axis=1)
    result = calibrate(LegParameters.nominal(geometry), poses, predict_readings(machine, poses))
    assert len(result.unidentifiable) >= 6
    leg, combination = result.unidentifiable[0]
    assert "ax" in combination or "bx" in combination or "offset" in combination


def test_the_planned_poses_beat_random_ones(geometry):
    from hexalign.calibration import observability

    nominal = LegParameters.nominal(geometry)
    planned = observability(nominal, suggest_poses(geometry, 30, seed=0))
    rng = np.random.default_rng(0)
    random = observability(nominal, geometry.home_pose + rng.uniform(-1, 1, (30, 6))
                           * np.array([0.03] * 3 + [np.deg2rad(4.0)] * 3))
    assert planned > 1.2 * random


def test_calibrate_cli_writes_a_design_that_ik_uses(geometry, tmp_path, capsys):
    machine = _machine(geometry, seed=31)
    assert main(["calibrate", "--platform", "primary", "--suggest", "50", "--poses-out", str(tmp_path / "plan.csv"),
                 "--seed", "2"]) == 0
    capsys.readouterr()
    plan = np.loadtxt(tmp_path / "plan.csv", delimiter=",", skiprows=1)
    poses = np.concatenate([plan[:, :3] * 1e-3, np.deg2rad(plan[:, 3:])], axis=1)
    measured, readings = _measure(machine, poses, seed=32)
    write_poses(tmp_path / "measured.csv", measured, readings)
    out = tmp_path / "calibrated.toml"
    assert main(["calibrate", "--platform", "primary", "--measurements", str(tmp_path / "measured.csv"),
                 "--out", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert report["schema"] == "hexalign.calibrate/1" and report["measurements"] == 50
    assert len(report["identifiability"]["singular_values"]) == 6
    calibrated = load_design(out)
    assert set(calibrated.calibration) == {"primary"}
    fresh = _fresh(geometry, 200, seed=33)
    error = np.abs(predicted_readings(calibrated, "primary", fresh) - predict_readings(machine, fresh)).max()
    assert error < 0.03e-3
    # ik of the calibrated platform gives the machine's readings; the secondary keeps the layout
    pose = fresh[0]
    shown = [*(pose[:3] * 1e3), *np.rad2deg(pose[3:])]
    assert main(["ik", *map(str, shown), "--design", str(out), "--platform", "primary", "--json"]) == 0
    ik = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(np.array(ik["length_readings_mm"]) * 1e-3, predict_readings(machine, pose)[0],
                               atol=0.03e-3)
    assert main(["fk", *map(str, ik["length_readings_mm"]), "--design", str(out), "--platform", "primary",
                 "--json"]) == 0
    fk = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(list(fk["position_mm"].values()), pose[:3] * 1e3, atol=1e-6)
    # every command models the calibrated platform with its legs (tests/verify/test_per_platform_geometry.py):
    # none warns of the symmetric layout any more
    assert main(["simulate", str(out), "--condition", "1", "--no-admittance", "--json"]) == 0
    assert "warning" not in capsys.readouterr().err
    # the same platform twice is refused
    assert main(["calibrate", str(out), "--platform", "primary", "--measurements", str(tmp_path / "measured.csv"),
                 "--out", str(tmp_path / "again.toml")]) == 2
    assert "already has [calibration.primary]" in capsys.readouterr().err


@pytest.mark.parametrize("platform", ["primary", "secondary"])
def test_every_suggested_pose_is_inside_the_stroke_window(tmp_path, capsys, platform):
    """The round trip a user makes: `calibrate --suggest 50` writes a plan, and `ik` of every planned
    pose (from the CSV, as the tracker would be driven) keeps all six legs inside the stroke window,
    with the planner's 2 mm margin (suggest_poses), to the CSV's rounding."""
    plan_file = tmp_path / "plan.csv"
    assert main(["calibrate", "--platform", platform, "--suggest", "50", "--poses-out", str(plan_file)]) == 0
    capsys.readouterr()
    plan = np.loadtxt(plan_file, delimiter=",", skiprows=1)
    assert plan.shape == (50, 6)
    margins = []
    for row in plan:
        assert main(["ik", *(f"{v:.9f}" for v in row), "--platform", platform, "--json"]) == 0
        ik = json.loads(capsys.readouterr().out)
        assert ik["within_stroke"], (row, ik["extension_mm"])
        margins.append(ik["min_stroke_margin_mm"])
    assert min(margins) >= 2.0 - 1e-6


@pytest.mark.parametrize("mutate, message", [
    (lambda rows: [r[:-1] for r in rows], "missing column(s) psi_deg"),
    (lambda rows: [rows[0], *rows[1:3], rows[3][:2] + ["nan"] + rows[3][3:], *rows[4:]], "row 4, column L3_mm"),
    (lambda rows: [rows[0], *rows[1:3], rows[3][:7] + ["x"] + rows[3][8:], *rows[4:]], "row 4, column y_mm"),
    (lambda rows: rows[:6], "5 measurement rows; calibration needs at least 10"),
    (lambda rows: [rows[0], rows[1], [""], rows[2][:2] + ["nan"] + rows[2][3:], *rows[3:]], "row 4, column L3_mm"),
    (lambda rows: [rows[0], rows[1][:8] + ["900.0"] + rows[1][9:], *rows[2:]], "row 2: the pose puts leg"),
])
def test_bad_measurement_files_are_clear_errors(geometry, tmp_path, capsys, mutate, message):
    machine = _machine(geometry, seed=41)
    poses = suggest_poses(geometry, 20, seed=4)
    good = tmp_path / "good.csv"
    write_poses(good, poses, predict_readings(machine, poses))
    rows = [line.split(",") for line in good.read_text().splitlines()]
    assert rows[0] == list(COLUMNS)
    bad = tmp_path / "bad.csv"
    bad.write_text("\ufeff" + "\n".join(",".join(r) for r in mutate(rows)) + "\n")   # with a spreadsheet's BOM
    out = tmp_path / "cal.toml"
    assert main(["calibrate", "--platform", "secondary", "--measurements", str(bad), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert message in err and str(bad) in err and "Traceback" not in err
    assert not out.exists()
