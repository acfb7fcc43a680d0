"""A verdict says what it is: certified (the proof holds, re-checked), not stable (an eigenvalue says
so), not proven (a solver failed). A solver failure is never reported as instability, and a single
loop's certificate does not hang on a solver at all (its Lyapunov function is a Stein equation's)."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

import hexalign.synthesis.certificate as certificate
from hexalign.cli import main
from hexalign.synthesis.certificate import certify, compensation_loop, max_certified_delay, max_stable_delay
from hexalign.synthesis.certificate import cell_loop_parts


@pytest.fixture(scope="module")
def parts(cell, controller):
    return cell_loop_parts(cell, controller)


def _failing_solver(mats, rho):
    return "optimal_inaccurate", None


def test_a_solver_failure_is_not_proven_never_not_stable(parts, monkeypatch):
    monkeypatch.setattr(certificate, "_lyapunov_lmi", _failing_solver)
    robust = certify(parts, 0.05, grid=1)                 # 8 vertex loops: only the LMI can serve
    assert not robust.certified and robust.verdict == "not proven"
    assert "solver status 'optimal_inaccurate'" in robust.reason and max(robust.vertex_spectral_radii) < 1


def test_one_loop_is_certified_without_the_solver(parts, monkeypatch):
    """The nominal loop's certificate with the LMI solver failing at every rate: the Stein equation gives
    P, re-checked by numpy as the LMI's would be; the rate is the same rung of the ladder."""
    honest = certify(parts, 0.0)
    monkeypatch.setattr(certificate, "_lyapunov_lmi", _failing_solver)
    stein = certify(parts, 0.0)
    assert stein.certified and stein.verdict == "certified"
    assert stein.decay_rate == pytest.approx(honest.decay_rate, abs=1e-12)
    assert max(stein.lmi_margins) < 0


def test_an_unstable_loop_is_not_stable_with_its_eigenvalue(parts):
    """A wrench delay long enough for the admittance loop to lose stability (found here from the loop's
    own eigenvalues, numpy): the verdict says not stable and names the eigenvalue."""
    delayed = next(p for p in (dataclasses.replace(parts, delay=d) for d in range(5, 200, 5))
                   if np.max(np.abs(np.linalg.eigvals(compensation_loop(p)))) > 1)
    cert = certify(delayed, 0.0)
    assert cert.verdict == "not stable" and "eigenvalue" in cert.reason


def test_the_delay_margin_stops_short_of_the_stable_limit_only_by_proof(parts):
    """The certified margin never exceeds the eigenvalue-stable limit, and at the first delay the
    certificate refuses, the loop is either unstable (not stable) or the refusal is a failed proof."""
    certified, first = max_certified_delay(parts, 0.0, limit=12)
    stable = max_stable_delay(parts, 0.0, limit=12)
    assert 0 <= certified <= stable
    if first is not None:
        assert first.verdict == ("not stable" if certified == stable else "not proven")


@pytest.mark.parametrize("drift, code, word", [("0.05", 0, "certified"), ("0.9", 1, "not stable")])
def test_certify_exit_codes(capsys, drift, code, word):
    """0 when certified, 1 when not (CI gates on it); at +-90 % drift a vertex with a tenth of the gains
    is unstable."""
    argv = ["certify", "--fidelity", "rigid-drive", "--along", "1", "--delay-limit", "0", "--drift", drift, "--json"]
    assert main(argv) == code
    out = json.loads(capsys.readouterr().out)
    assert out["verdict"] == word and out["certified"] == (code == 0)


def test_a_user_cell_has_one_delay_margin(tmp_path, capsys):
    """A user-like cell (a heavier part, a slower cylinder, 3 samples of bushing delay): the delay margin
    that certify --json prints, the one the report's mode comparison computes
    (:func:`hexalign.certification.delay_margin`) and the one tune reports (its certification of the tuned
    gains is this same call) are one number, with the eigenvalue-stable limit beside it and never above it."""
    from hexalign import load_design  # noqa: PLC0415
    from hexalign.certification import delay_margin  # noqa: PLC0415
    from hexalign.design.spec import BASELINE  # noqa: PLC0415

    text = (BASELINE.read_text().replace("mass_kg = 1387.1412", "mass_kg = 1900.0")
            .replace("a1_per_s = 1925.0", "a1_per_s = 1500.0")
            .replace("delay_samples = 0                        # a real F/T",
                     "delay_samples = 3                        # a real F/T"))
    path = tmp_path / "user_cell.toml"
    path.write_text(text)
    user = load_design(path)
    assert user.sensors.bushing.delay_samples == 3 and user.actuator.a1 == 1500.0
    limit = 20
    code = main(["certify", str(path), "--along", "1", "--delay-limit", str(limit), "--json"])
    printed = json.loads(capsys.readouterr().out)
    assert code == (0 if printed["certified"] else 1)
    margin = delay_margin(user, limit=limit)
    assert printed["max_delay_samples"] == margin.certified_samples
    assert printed["stable_delay_samples"] == margin.stable_samples >= margin.certified_samples
