"""The CLI: ik and fk invert each other, JSON keys carry units, reproduce writes its files."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from hexalign import load_design
from hexalign.cli import main


def _json(capsys, argv):
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def test_ik_then_fk_round_trip(capsys):
    pose = [3.0, -2.0, 380.0, 1.5, -2.0, 0.7]
    ik = _json(capsys, ["ik", *map(str, pose), "--json"])
    assert len(ik["leg_lengths_mm"]) == 6 and ik["within_stroke"]
    for method in ("newton", "broyden"):
        fk = _json(capsys, ["fk", *map(str, ik["leg_lengths_mm"]), "--method", method, "--json"])
        got = [*fk["position_mm"].values(), *fk["orientation_deg"].values()]
        assert list(fk["orientation_deg"]) == ["phi", "theta", "psi"]
        np.testing.assert_allclose(got, pose, atol=1e-7)
        assert fk["converged"] and fk["residual_mm"] < 1e-9


def test_ik_home_is_spec_leg_length(capsys):
    ik = _json(capsys, ["ik", "0", "0", "315.4599", "0", "0", "0", "--json"])
    np.testing.assert_allclose(ik["leg_lengths_mm"], 337.909, atol=5e-4)
    np.testing.assert_allclose(ik["extension_mm"], 0, atol=1e-9)


def test_fk_failure_is_a_clear_error(capsys):
    assert main(["fk", "10", "10", "10", "10", "10", "10"]) == 2
    err = capsys.readouterr().err
    assert "fk: no pose found" in err and "Traceback" not in err


def test_bad_numbers_are_usage_errors(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["ik", "1", "2", "x", "4", "5", "6"])
    assert exc.value.code == 2
    with pytest.raises(SystemExit) as exc:
        main(["fk", "1", "2"])
    assert exc.value.code == 2


def test_check_json_reports_targets(capsys):
    data = _json(capsys, ["check", "--json"])
    assert data["valid"]
    assert data["targets"]["extensive"]["primary"]["max_extension_mm"] == pytest.approx(177.3, abs=0.05)


@pytest.fixture(scope="module")
def reproduced(tmp_path_factory):
    out = tmp_path_factory.mktemp("reproduce") / "out"
    # the delay study capped at 6 samples (each further delay costs a larger certificate; the margin
    # itself is tested in tests/synthesis against the stability boundary); in one process: the suite's
    # workers already fill the cores, and the pools' start-up cost about a tenth of the run's CPU, for the
    # same results.json (BENCHMARKS.md, the suite35 pass)
    assert main(["reproduce", "--out", str(out), "--seeds", "1", "--delay-limit", "6", "--processes", "1"]) == 0
    return out


def test_report_renders_in_headless_chromium(reproduced, tmp_path):
    """The HTML report in a real browser: every figure decoded, every table in the DOM."""
    import shutil

    browser = shutil.which("chromium") or shutil.which("chromium-browser")
    if browser is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is missing in CI: .ci/run installs it (apt-get install chromium)")
        pytest.skip("chromium not installed (apt-get install chromium)")
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={tmp_path / 'profile'}", "--virtual-time-budget=10000"]
    # its crash reports and dconf settings go to the test's folder, not the user's ~/.config and ~/.cache
    home = tmp_path / "home"
    env = {**os.environ, "HOME": str(home), "XDG_CONFIG_HOME": str(home / ".config"),
           "XDG_CACHE_HOME": str(home / ".cache")}
    url = (reproduced / "report.html").resolve().as_uri()
    dom = subprocess.run([browser, *flags, "--window-size=1280,800", "--dump-dom", url], capture_output=True,
                         text=True, timeout=120, env=env).stdout
    assert 'data-images-rendered="9"' in dom
    md = (reproduced / "report.md").read_text()
    assert dom.count("<table>") == sum(bool(re.match(r"\|:?-{3}", line)) for line in md.splitlines())
    # the verdict leads: the summary is the first section, laid out on the first screen (1280 x 800), before
    # the first detail section, and it says the verdict in its words
    laid = {k: v for k, v in re.findall(r'data-(summary-top|summary-bottom|after-summary-top|after-summary)="([^"]*)"',
                                        dom)}
    assert dom.index("<section id=") == dom.index('<section id="summary">') < dom.index('<section id="kinematics">')
    assert "<h2>" not in dom[:dom.index('<section id="summary">')]
    assert 0 <= int(laid["summary-top"]) < int(laid["summary-bottom"]) <= 800
    assert int(laid["summary-bottom"]) <= int(laid["after-summary-top"])
    summary = dom[dom.index('<section id="summary">'):dom.index("</section>")]
    assert "Verdict: ACCEPTED" in summary and "Table 1" in summary and "stability on the multibody plant: <strong>certified</strong>" in summary
    assert "does not cover" in summary and "were measured on this design" in summary
    shot = tmp_path / "shot.png"
    subprocess.run([browser, *flags, f"--screenshot={shot}", "--window-size=1280,800", url],
                   capture_output=True, timeout=120, env=env)
    assert shot.exists() and shot.stat().st_size > 20_000


def test_reproduce_writes_report(reproduced, capsys):
    out = reproduced
    results = json.loads((out / "results.json").read_text())
    assert "# hexalign report" in (out / "report.md").read_text()
    for entry in results["kinematics"]["targets"].values():
        for platform in ("primary", "secondary"):
            tracking = entry[platform]["tracking"]
            assert tracking["newton"]["failures"] == 0 and tracking["broyden"]["failures"] == 0
    assert not [p for p in os.listdir(out) if p.endswith(".tmp")]
    assert results["certificates"]["certified"] and results["certificates"]["fidelity"] == "multibody"
    assert results["certificates_rigid_drive"]["fidelity"] == "rigid-drive"
    # the map: 6 stiffnesses x 3 loads; the shipped screw (1e7 N/mm) certifies every load, 2e5 N/mm none
    points = results["stability_map"]["points"]
    assert len(points) == 18
    assert all(p["certified"] for p in points if p["servo_stiffness_N_per_mm"] == 1e7)
    assert not any(p["certified"] for p in points if p["servo_stiffness_N_per_mm"] == 2e5)
    assert results["schema"] == "hexalign.reproduce/1" and results["campaign"]["schema"] == "hexalign.campaign/1"
    rows = results["campaign"]["conditions"]
    assert [r["id"] for r in rows] == list(range(1, 10))
    # both nine-condition campaigns, each marked with its plant; the multibody one in spec with the
    # paper's gains on this seed (rigid drives and multibody agree on the reference runs within a point)
    assert results["campaign"]["fidelity"] == "rigid-drive"
    mb_camp = results["campaign_multibody"]
    assert mb_camp["fidelity"] == "multibody" and [r["id"] for r in mb_camp["conditions"]] == list(range(1, 10))
    assert min(min(c["suppression_percent"].values()) for c in mb_camp["conditions"]) >= 90.0
    assert (out / "workpiece_forces_multibody.png").stat().st_size > 1000
    report = (out / "report.md").read_text()
    assert "Table 7" in report and "Stability certificates" in report and "Beyond the paper" in report
    assert "Stability map over the servo-screw stiffness" in report and "On rigid drives" in report
    assert "What the load changes (multibody)" in report and "| | | | multibody |" in report
    ext = results["extensions"]
    assert max(ext["observer"]["tracking_error_band_percent"].values()) <= 5.0
    # condition 6 on the multibody plant (the observer's study runs it with the legs, the bushing and no
    # admittance): final pose within spec, mean internal forces within 10 % of the rigid-drive runs
    obs, spec = ext["observer"], load_design().acceptance
    mb = obs["multibody"]
    for run in ("legs", "bushing", "none"):
        err = mb["final_pose_error"][run]
        assert max(map(abs, err["position_mm"].values())) <= spec.position * 1e3, (run, err)
        assert max(map(abs, err["orientation_deg"].values())) <= np.rad2deg(spec.orientation), (run, err)
        ratio = np.array(list(mb["mean_internal"][run].values())) / np.array(list(obs["mean_internal"][run].values()))
        assert np.all(np.abs(ratio - 1) <= 0.10), (run, ratio)
    # the observer-driven loop on the multibody plant: certified, and within a point of the bushing-driven one
    assert obs["certificate_multibody"]["certified"] and "leg-force observer" in obs["certificate_multibody"]["covers"]
    legs, bush = (np.array(list(mb[f"suppression_{k}_percent"].values())) for k in ("legs", "bushing"))
    assert np.all(np.abs(legs - bush) <= 1.0), (legs, bush)
    assert ext["tuning"]["accepted"]
    assert min(min(c["suppression_percent"].values()) for c in ext["tuning"]["campaign"]["conditions"]) >= 95.0
    assert ext["delay"]["tuned"]["robust_samples"] >= 5 and ext["delay"]["design"]["robust_samples"] >= 0
    # the fixed-structure PID beside the full-order controller, and both routes on the sampled plant
    st = ext["structured_pid"]
    assert st["certificate_holds"] and st["lower_bound"] <= st["pid"]["gamma"] < 2.70024
    rate = results["position_controller"]["at_control_rate"]
    assert rate["discrete_gamma_opt"] == pytest.approx(3.341, abs=1e-3)
    assert rate["discrete_gamma_opt"] < rate["tustin_norm"]
    # both admittance modes side by side, each certified on the multibody linearisation with its delay margin;
    # with --delay-limit 6 both searches end at their limits, so the comparison is reported as not judged
    modes = ext["admittance_modes"]
    assert modes["available"] and modes["primary-secondary"]["certified"] and modes["shared"]["certified"]
    assert modes["primary-secondary"]["delay_margin"]["certified_samples"] == 6
    assert modes["shared"]["delay_margin"]["limit"] == 12 and modes["shared"]["delay_margin"]["certified_samples"] == 12
    assert modes["acceptance"]["met"] is None and "not judged" in report
    # the primary-secondary twin is the design itself: its campaign is the main one
    assert modes["primary-secondary"]["suppression_worst_min_percent"] == pytest.approx(
        min(min(c["suppression_percent_worst"].values()) for c in rows))
    assert "### Admittance modes: primary-secondary and shared impedance" in report
    # end stops: no run with admittance touches one; every touch is listed per condition
    assert all(r["end_stops"]["adm"]["runs_touching"] == 0 for r in rows)
    assert "### End stops" in report and "A per-leg PID by fixed-structure H-infinity" in report
    # the tuned design file written beside the report loads
    assert load_design(out / "ms17_657_tuned.toml").name == "ms17_657_tuned"
    # the HTML is self-contained: every figure embedded as PNG data, every table rendered
    from html.parser import HTMLParser

    class Collect(HTMLParser):
        def __init__(self):
            super().__init__()
            self.images, self.tables = [], 0

        def handle_starttag(self, tag, attrs):
            if tag == "img":
                self.images.append(dict(attrs)["src"])
            self.tables += tag == "table"

    page = Collect()
    page.feed((out / "report.html").read_text())
    assert len(page.images) == 9 and all(src.startswith("data:image/png;base64,") for src in page.images)
    assert page.tables == sum(bool(re.match(r"\|:?-{3}", line)) for line in report.splitlines()) >= 6
    import base64
    for src in page.images:
        assert base64.b64decode(src.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    assert (out / "loop_shapes.png").stat().st_size > 1000


def test_reproduce_unwritable_out(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["reproduce", "--out", str(blocker / "sub")]) == 2
    err = capsys.readouterr().err
    assert "cannot write there" in err and "Traceback" not in err


def test_console_script_exit_code(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[meta\n")
    proc = subprocess.run([sys.executable, "-m", "hexalign.cli", "check", str(bad)],
                          capture_output=True, text=True)
    assert proc.returncode == 2
    assert "TOML syntax error" in proc.stderr and "Traceback" not in proc.stderr


def test_synthesize_json(capsys):
    data = _json(capsys, ["synthesize", "--json"])
    assert abs(data["cross_check"]["gamma_gap"]) <= 1e-4
    assert data["step_recovery_s"] <= 0.025
    assert data["discrete"]["spectral_radius"] < 1


def test_synthesize_literal_w3_is_a_clear_error(tmp_path, capsys):
    from hexalign.design.spec import BASELINE

    text = BASELINE.read_text().replace(
        "numerator_coeffs = [1.1111111111111111e-3, 0.0]\ndenominator_coeffs = [4.1666666666666665e-4, 1.0]",
        "numerator_coeffs = [900.0]\ndenominator_coeffs = [4.1666666666666665e-4, 1.0, 0.0]")
    path = tmp_path / "literal_w3.toml"
    path.write_text(text)
    assert main(["synthesize", str(path)]) == 2
    err = capsys.readouterr().err
    assert "[weights.W3] has a pole on the imaginary axis (at s = 0)" in err and "docs/readings.md §8" in err
    assert "Traceback" not in err


@pytest.mark.parametrize("argv, needle", [
    (["tune", "--seeds", "0"], "--seeds must be >= 1"),
    (["tune", "--modulus-margin", "1.5"], "--modulus-margin must be in (0, 1)"),
    (["tune", "--out", "/nonexistent-dir/x.toml"], "does not exist"),
])
def test_tune_bad_arguments(argv, needle, capsys):
    assert main(argv) == 2
    assert needle in capsys.readouterr().err


@pytest.mark.parametrize("argv, needle", [
    (["campaign", "--faults", "random:0"], "--faults takes random:N with N >= 1"),
    (["campaign", "--faults", "all"], "--faults takes random:N"),
    (["campaign", "--seed", "3"], "--seed goes with --faults"),
    (["campaign", "--faults", "random:2", "--trace", "x.csv"], "drop --trace"),
    (["campaign", "--faults", "random:2", "--conditions", "1"], "drop --conditions"),
    (["campaign", "--faults", "random:2", "--seed", "-1"], "--seed must be >= 0"),
])
def test_fault_campaign_bad_arguments(argv, needle, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert needle in err and "Traceback" not in err


def test_fault_campaign_json_reports_the_survival_table(tmp_path, capsys):
    """One scenario of a 1 s run, as a user runs it: the JSON names its schema, the fault and its outcome."""
    from hexalign.design.spec import BASELINE  # noqa: PLC0415

    text = BASELINE.read_text().replace("duration_s = 4.0", "duration_s = 1.0").replace("motion_time_s = 3.0",
                                                                                       "motion_time_s = 0.9")
    text = text.replace("time_s = 2.0", "time_s = 0.5")          # the step disturbance, inside the run
    path = tmp_path / "short.toml"
    path.write_text(text)
    assert main(["campaign", str(path), "--faults", "random:1", "--seed", "1", "--processes", "1", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    (row,) = data["kinds"]
    (scenario,) = data["scenarios"]
    assert data["schema"] == "hexalign.fault_campaign/1" and data["fidelity"] == "rigid-drive" and data["seed"] == 1
    assert row["kind"] == scenario["fault"]["kind"] and row["runs"] == 1
    assert row["detected"] == int(scenario["detected"]) and scenario["fault"]["start_s"] > 0
