"""The design loader: SI conversion against hand-computed values, and every validation class."""

from __future__ import annotations

import dataclasses
import json
import math
import re

import numpy as np
import pytest

from hexalign.cli import main
from hexalign.design.spec import BASELINE, DesignError, load_design

BASE_TEXT = BASELINE.read_text()


def test_baseline_loads_in_si(design):
    assert design.platform.moving_radius == pytest.approx(0.125)
    assert design.platform.moving_pair_separation == pytest.approx(math.radians(20))
    assert design.platform.home_height == pytest.approx(0.3154599)
    assert design.placement.secondary_base.tolist() == pytest.approx([1.3, 0, 0])
    assert design.loads["heavy"] == pytest.approx(1387.1412)
    # admittance (docs/readings.md §10: units N, mm, rad): 10 N s^2/mm = 1e4 kg; 1e5 N mm s^2/rad = 100 kg m^2
    assert design.admittance.mass.tolist() == pytest.approx([1e4] * 3 + [100.0] * 3)
    assert design.admittance.damping.tolist() == pytest.approx([2.5e6] * 3 + [1e4] * 3)
    assert design.admittance.stiffness.tolist() == pytest.approx([1e5] * 3 + [1e3] * 3)
    # bushing: 3.5e4 N/mm = 3.5e7 N/m; 8.73e6 N mm/deg ~ 5.0e8 N mm/rad = 5.0e5 N m/rad
    assert design.bushing.stiffness[:3].tolist() == pytest.approx([3.5e7] * 3)
    assert design.bushing.stiffness[3] == pytest.approx(5.0e5, rel=1e-3)
    assert design.bushing.damping[3] == pytest.approx(200.0, rel=1e-3)
    assert design.acceptance.suppression == pytest.approx(0.9)
    assert design.acceptance.orientation == pytest.approx(math.radians(0.05))
    cond6 = design.condition(6)
    assert (cond6.load, cond6.target.name) == ("medium", "extensive")
    assert cond6.target.pose.tolist() == pytest.approx([0.66, -0.01, 0.4654599] + [math.radians(5)] * 3)
    assert [c.id for c in design.conditions] == list(range(1, 10))


def test_design_is_frozen(design):
    with pytest.raises(dataclasses.FrozenInstanceError):
        design.platform.home_height = 1.0
    with pytest.raises(ValueError):
        design.admittance.mass[0] = 1.0


def _variant(tmp_path, old, new, count=1):
    assert BASE_TEXT.count(old) >= 1, old
    path = tmp_path / "variant.toml"
    path.write_text(BASE_TEXT.replace(old, new, count))
    return path


CASES = {
    "unknown key": ("home_height_mm = 315.4599", "home_height_mm = 315.4599\nhome_heigth_mm = 1.0",
                    r"\[platform\] home_heigth_mm is not a known key; did you mean 'home_height_mm'"),
    "missing key": ("fixed_radius_mm = 200.0", "",
                    r"\[platform\] fixed_radius_mm is missing"),
    "missing table": ("[actuator]", "[actuator_x]", r"actuator_x is not a known key"),
    "wrong type": ("moving_radius_mm = 125.0", 'moving_radius_mm = "125"',
                   r"\[platform\] moving_radius_mm must be a number, got a string"),
    "wrong vector length": ("size_mm = [2000.0, 450.0, 100.0]", "size_mm = [2000.0, 450.0]",
                            r"\[workpiece\] size_mm must have 3 entries"),
    "unit-less key": ("moving_radius_mm = 125.0", "moving_radius = 125.0",
                      r"\[platform\] moving_radius has no unit: write it as 'moving_radius_mm'"),
    "wrong unit": ("moving_radius_mm = 125.0", "moving_radius_m = 0.125",
                   r"moving_radius_m is in the wrong unit: write it as 'moving_radius_mm'"),
    "negative mass": ("platform_mass_kg = 25.0", "platform_mass_kg = -25.0",
                      r"\[platform\] platform_mass_kg must be > 0, got -25.0"),
    "zero load mass": ("mass_kg = 346.7853", "mass_kg = 0.0",
                       r"\[loads.light\] mass_kg must be > 0, got 0.0"),
    "zero length": ("home_height_mm = 315.4599", "home_height_mm = 0",
                    r"home_height_mm must be > 0, got 0"),
    "negative stiffness": ("stiffness_translation_N_per_mm = [3.5e4, 3.5e4, 3.5e4]",
                           "stiffness_translation_N_per_mm = [3.5e4, -3.5e4, 3.5e4]",
                           r"\[bushing\] stiffness_translation_N_per_mm must be > 0"),
    "alpha out of range": ("moving_pair_separation_deg = 20.0", "moving_pair_separation_deg = 120.0",
                           r"moving_pair_separation_deg must lie strictly between 0 and 120"),
    "beta out of range": ("fixed_pair_separation_deg = 30.0", "fixed_pair_separation_deg = 0.0",
                          r"fixed_pair_separation_deg must lie strictly between 0 and 120"),
    "target out of stroke": ("position_mm = [660.0, -10.0, 465.4599]",
                             "position_mm = [660.0, -10.0, 475.4599]",
                             r"\[targets.extensive\] primary platform at the target: leg \d needs an "
                             r"extension of 18\d.\d+ mm, outside the stroke window"),
    "undefined load": ('load = "heavy"', 'load = "huge"', r"load 'huge' is not defined"),
    "duplicate condition id": ("id = 2", "id = 1", r"id 1 is used twice"),
    "bad choice": ('fidelity = "rigid-drive"', 'fidelity = "adams"',
                   r"\[simulation\] fidelity must be one of 'rigid-drive', 'multibody'"),
    "toml syntax": ("[platform]", "[platform", r"TOML syntax error"),
    "filter without corner": ("filter_corner_Hz = 250.0\ndelay_samples = 1", "delay_samples = 1",
                              r"\[sensors.legs\] a filter of order 2 needs its corner frequency > 0 Hz \(filter_corner_Hz\)"),
    "negative sensor delay": ("delay_samples = 1 ", "delay_samples = -1 ",
                              r"\[sensors.legs\] delay_samples must be >= 0, got -1"),
    "filter order too high": ("filter_order = 2 ", "filter_order = 9 ",
                              r"\[sensors.legs\] filter_order must be 0 .. 8, got 9"),
    "bad admittance mode": ('mode = "primary-secondary"', 'mode = "bilateral"',
                            r"\[admittance\] mode must be one of 'primary-secondary', 'shared'"),
    "softer primary": ("stiffness_translation_N_per_mm = [1.0e5, 1.0e5, 1.0e5]",
                       "stiffness_translation_N_per_mm = [1.0e5, 50.0, 1.0e5]",
                       r"\[admittance.shared\] stiffness_translation_N_per_mm: the primary's stiffness on axis y is "
                       r"below the secondary's"),
    "horizon without prediction": ('delay_compensation = "none"', 'delay_compensation = "none"\nprediction_horizon_samples = 5',
                                   r"prediction_horizon_samples is given but delay_compensation = \"none\""),
    "window wider than stroke": ("stroke_max_extension_mm = 179.0", "stroke_max_extension_mm = 189.0",
                                 r"stroke window is 190 mm wide, more than stroke_mm = 180"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_validation_through_cli(tmp_path, capsys, case):
    old, new, pattern = CASES[case]
    path = _variant(tmp_path, old, new)
    with pytest.raises(DesignError, match=pattern):
        load_design(path)
    assert main(["check", str(path)]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert str(path) in captured.err and re.search(pattern, captured.err)
    assert "Traceback" not in captured.err


def test_unreadable_files(tmp_path, capsys):
    missing = tmp_path / "nope.toml"
    assert main(["check", str(missing)]) == 2
    assert f"{missing}: no such design file" in capsys.readouterr().err
    assert main(["check", str(tmp_path)]) == 2  # a folder
    assert "cannot read the design file" in capsys.readouterr().err
    binary = tmp_path / "bin.toml"
    binary.write_bytes(b"\xff\xfe\x00")
    assert main(["check", str(binary)]) == 2
    assert "not a text file" in capsys.readouterr().err


def test_design_text_is_never_executed(tmp_path):
    path = _variant(tmp_path, 'name = "ms17_657"', 'name = "__import__(\'os\').system(\'false\')"')
    assert load_design(path).name == "__import__('os').system('false')"


def test_a_filtered_bushing_channel_is_refused_by_the_rigid_drive_certificate(tmp_path, capsys):
    path = _variant(tmp_path, "filter_order = 0 ", "filter_corner_Hz = 250.0\nfilter_order = 2 ")
    assert load_design(path).sensors.bushing.filter_order == 2
    assert main(["certify", str(path), "--fidelity", "rigid-drive"]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "not in the rigid-drive loop model" in err and "Traceback" not in err


def test_optional_weights_may_be_left_out(tmp_path):
    text = BASE_TEXT
    start = text.index("[weights.W3]")
    end = text.index("[admittance]")
    path = tmp_path / "no_w3.toml"
    path.write_text(text[:start] + text[end:])
    assert load_design(path).weights.W3 is None


def test_faults_are_read_and_a_bad_kind_is_refused(tmp_path, capsys):
    path = tmp_path / "faulty.toml"
    path.write_text(BASE_TEXT + '\n[[faults]]\nkind = "force_sensor_dropout"\nstart_s = 1.5\nduration_s = 0.1\n')
    (fault,) = load_design(path).faults
    assert (fault.kind, fault.start, fault.duration) == ("force_sensor_dropout", 1.5, 0.1)
    path.write_text(BASE_TEXT + '\n[[faults]]\nkind = "sensor_on_fire"\nstart_s = 1.5\nduration_s = 0.1\n')
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and "kind must be one of" in err and "force_sensor_stuck" in err


@pytest.mark.parametrize("body, message", [
    ('kind = "leg_jam"\nstart_s = 1.5\nplatform = "secondary"\n', "leg is missing"),
    ('kind = "leg_jam"\nstart_s = 1.5\nplatform = "secondary"\nleg = 7\n', "leg must be 1-6"),
    ('kind = "leg_jam"\nstart_s = 1.5\nplatform = "left"\nleg = 2\n', "platform must be one of"),
    ('kind = "force_sensor_stuck"\nstart_s = 1.5\n', "duration_s is missing"),
    ('kind = "force_sensor_stuck"\nstart_s = 1.5\nduration_s = 0.1\nleg = 2\n', "leg does not apply"),
    ('kind = "leg_length_drift"\nstart_s = 1.5\nplatform = "primary"\nleg = 2\n', "rate_mm_per_s is missing"),
    ('kind = "leg_length_drift"\nstart_s = 1.5\nplatform = "primary"\nleg = 2\nrate_mm_per_s = 0.0\n',
     "rate_mm_per_s must be != 0"),
    ('kind = "leg_length_stuck"\nstart_s = 1.5\nplatform = "primary"\nleg = 2\nrate_mm_per_s = 1.0\n',
     "rate_mm_per_s does not apply"),
    ('kind = "leg_force_dropout"\nstart_s = 1.5\nleg = 2\n', "platform is missing"),
    ('kind = "leg_length_dropout"\nstart_s = 1.5\nplatform = "secondary"\nleg = 0\n', "leg must be > 0"),
    ('kind = "leg_length_dropout"\nstart_s = 1.5\nplatform = "secondary"\nleg = 9\n', "leg must be 1-6"),
    ('kind = "leg_length_drift"\nstart_s = 1.5\nplatform = "primary"\nleg = 2\nrate_mm_s = 1.0\n',
     "rate_mm_s is not a known key"),
])
def test_a_fault_table_needs_the_keys_of_its_kind(tmp_path, capsys, body, message):
    path = tmp_path / "faulty.toml"
    path.write_text(BASE_TEXT + "\n[[faults]]\n" + body)
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and message in err and "Traceback" not in err, err


@pytest.mark.parametrize("section, line, message", [
    ("sensors.bushing", "noise_N = -1.0", "[sensors.bushing] noise_N must be >= 0"),
    ("sensors.legs", "noise_mm = -0.001", "[sensors.legs] noise_mm must be >= 0"),
    ("sensors.legs", 'noise_N = "loud"', "[sensors.legs] noise_N must be a number"),
    ("sensors.bushing", "noise_mm = 0.001", "[sensors.bushing] noise_mm is in the wrong unit"),
    ("sensors.legs", "noise = 0.001", "[sensors.legs] noise has no unit"),
])
def test_a_bad_sensor_noise_is_refused_naming_the_key(tmp_path, capsys, section, line, message):
    path = tmp_path / "noisy.toml"
    path.write_text(BASE_TEXT.replace(f"\n[{section}]", f"\n[{section}]\n{line}", 1))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err
    assert str(path) in err and message in err and "Traceback" not in err, err


def test_leg_channel_faults_and_noise_are_read_in_si(tmp_path):
    path = tmp_path / "legs.toml"
    text = BASE_TEXT.replace("\n[sensors.legs]", "\n[sensors.legs]\nnoise_N = 20.0\nnoise_mm = 0.002", 1)
    text = text.replace("\n[sensors.bushing]", "\n[sensors.bushing]\nnoise_N = 50.0\nnoise_N_mm = 3000.0", 1)
    path.write_text(text + '\n[[faults]]\nkind = "leg_length_drift"\nstart_s = 1.5\nplatform = "primary"\n'
                    'leg = 4\nrate_mm_per_s = -2.0\n\n[[faults]]\nkind = "leg_force_stuck"\nstart_s = 1.0\n'
                    'duration_s = 0.2\nplatform = "secondary"\nleg = 1\n')
    design = load_design(path)
    drift, stuck = design.faults
    assert (drift.kind, drift.platform, drift.leg, drift.drive, drift.rate, drift.duration) == (
        "leg_length_drift", "primary", 4, 3, pytest.approx(-2e-3), float("inf"))
    assert (stuck.channel, stuck.mode, stuck.drive, stuck.duration) == ("force", "stuck", 6, 0.2)
    assert (design.sensors.legs.noise, design.sensors.legs.second_noise) == (20.0, pytest.approx(2e-6))
    assert (design.sensors.bushing.noise, design.sensors.bushing.second_noise) == (50.0, pytest.approx(3.0))


def test_a_leg_jam_is_read(tmp_path):
    path = tmp_path / "jam.toml"
    path.write_text(BASE_TEXT + '\n[[faults]]\nkind = "leg_jam"\nstart_s = 1.5\nplatform = "secondary"\nleg = 3\n')
    (jam,) = load_design(path).faults
    assert (jam.kind, jam.start, jam.platform, jam.leg, jam.drive, jam.duration) == (
        "leg_jam", 1.5, "secondary", 3, 8, float("inf"))


def test_shared_mode_needs_the_primary_gains_is_certified_on_rigid_drives_and_refused_by_tune(tmp_path, capsys):
    text = BASE_TEXT.replace('mode = "primary-secondary"', 'mode = "shared"')
    cut = text[text.index("[admittance.shared]"):text.index("[bushing]")]
    bare = tmp_path / "bare.toml"
    bare.write_text(text.replace(cut, ""))
    with pytest.raises(DesignError, match=r'mode = "shared" needs the primary\'s gains: add an \[admittance.shared\]'):
        load_design(bare)
    shared = tmp_path / "shared.toml"
    shared.write_text(text)
    assert load_design(shared).admittance.shared
    # the rigid-drive certificate of both platforms, wired by the period map (the paper's LMIs model the
    # secondary's loop alone)
    assert main(["certify", str(shared), "--fidelity", "rigid-drive", "--along", "1", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["fidelity"] == "rigid-drive" and result["verdict"] == "certified"
    assert "period map" in result["covers"] and "shared impedance" in result["covers"]
    assert main(["tune", str(shared), "--out", str(tmp_path / "tuned.toml")]) == 2
    err = capsys.readouterr().err
    ad = load_design(shared).admittance
    share = 100 * np.asarray(ad.stiffness) / (np.asarray(ad.primary[2]) + np.asarray(ad.stiffness))   # springs in series
    assert f"takes {share.min():.0f}-{share.max():.0f} % of a held mismatch" in err
    assert "tune the primary-secondary twin" in err and not (tmp_path / "tuned.toml").exists()
    out = tmp_path / "out"
    assert main(["reproduce", str(shared), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "reproduce its primary-secondary twin" in err and "Traceback" not in err and not out.exists()
