"""The scripts of examples/ run as a user runs them, from a folder of their own."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

import hexalign

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, *args], capture_output=True, text=True, cwd=cwd, timeout=900)


def test_synthesis_for_another_actuator(tmp_path):
    out = _run([str(EXAMPLES / "synthesis_other_actuator.py"), "--wn", "700", "--zeta", "0.8",
                "--out", "cell.toml"], tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr[-2000:]
    # the design it wrote holds the cylinder asked for: poles of G at wn, damping zeta
    from hexalign.models.actuator import cylinder_transfer_function

    poles = np.roots(cylinder_transfer_function(hexalign.load_design(tmp_path / "cell.toml").actuator).den[0][0])
    np.testing.assert_allclose(np.abs(poles), 700.0, rtol=1e-5)
    np.testing.assert_allclose(-poles.real / np.abs(poles), 0.8, rtol=1e-5)
    assert "OK" in out.stdout


def test_certificate_report_for_changed_gains(tmp_path):
    out = _run([str(EXAMPLES / "certificate_report.py"), "--damping", "0.5", "--along", "1",
                "--out", "cert.md"], tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr[-2000:]
    text = (tmp_path / "cert.md").read_text()
    assert text.startswith("# Certificates of ms17_657 with M x1, D x0.5, K x1") and "**Certified**" in text
    assert "Plant covered: multibody" in text and not list(tmp_path.glob("*.tmp"))


def test_design_regression_test_passes_in_a_users_repository(tmp_path):
    target = tmp_path / "test_my_cell.py"
    target.write_text((EXAMPLES / "test_design_regression.py").read_text())
    out = _run(["-m", "pytest", "-q", "-p", "no:cacheprovider", str(target)], tmp_path)
    assert out.returncode == 0, out.stdout[-3000:]
    assert "3 passed" in out.stdout


def test_a_custom_admittance_law_runs_on_both_engines_and_is_certified_on_both_plants(tmp_path):
    out = _run([str(EXAMPLES / "custom_admittance_law.py"), "--samples", "300", "--drift", "0"], tmp_path)
    assert out.returncode == 0, out.stdout + out.stderr[-2000:]
    lines = out.stdout.splitlines()
    for fidelity in ("rigid-drive", "multibody"):
        run = next(line for line in lines if line.startswith(f"{fidelity}: engines"))
        assert "engines compiled and casadi" in run and "(agree)" in run
        assert next(line for line in lines if line.startswith(f"certificate on {fidelity}: certified"))
    # the filter is in the loop that ran: the suppression differs from the loop without it
    run = next(line for line in lines if line.startswith("rigid-drive: engines"))
    with_filter, without = run.split("filter ")[1].split(" %, without ")
    assert with_filter != without.rstrip(" %")
    assert lines[-1] == "OK"
