"""``hexalign identify``: eq. (16) recovered from the step logs of a machine that is not the design's.

The machine's logs are made here, by scipy (its own ZOH discretisation of the machine's G(s)), from a
seed: cylinder coefficients 20-50 % off the design's, three steps per leg on six legs, 1 % noise. The
fit must give the machine's coefficients back (a0 is G's scale, which no log can show: the machine's
four coefficients are compared after scaling them to the design's a0) and its step response.
"""

from __future__ import annotations

import json
import tomllib

import numpy as np
import pytest
from scipy import signal

from hexalign.cli import main

PERIOD = 1e-4          # a drive's step-test log: 10 kHz, the cylinder's rise over ~30 samples


def _machine(design, seed: int) -> np.ndarray:
    """(a0, a1, a2, b0) of a machine whose a1, a2, b0 are each 20-50 % off the design's, up or down, and
    whose static gain stays within the design check's 0.6-1.6 (a0 the design's: G's scale)."""
    rng = np.random.default_rng(seed)
    a = design.actuator
    while True:
        f = 1 + rng.uniform(0.2, 0.5, 3) * rng.choice([-1.0, 1.0], 3)
        if 0.6 <= f[2] / f[1] <= 1.6:
            return np.array([a.a0, a.a1 * f[0], a.a2 * f[1], a.b0 * f[2]])


def _log_rows(coeffs: np.ndarray, legs: list[int], seed: int, noise: float = 0.01) -> list[str]:
    """CSV rows (no header) of three steps per leg, each leg from rest at its own start, by scipy's ZOH."""
    rng = np.random.default_rng(seed)
    a0, a1, a2, b0 = coeffs
    sysd = signal.cont2discrete((np.array([[0, 1], [-a2 / a0, -a1 / a0]]), np.array([[0], [b0 / a0]]),
                                 np.array([[1.0, 0.0]]), np.zeros((1, 1))), PERIOD, "zoh")
    t = np.arange(0.0, 0.09, PERIOD)
    rows = []
    for leg in legs:
        sizes = rng.uniform(1.0, 5.0, 3) * rng.choice([-1.0, 1.0], 3)           # mm
        command = np.full(t.size, 40.0)                                         # mm, held at rest
        for j in range(3):
            command[t >= 0.005 + 0.03 * j] = 40.0 + sizes[:j + 1].sum()
        _, y, _ = signal.dlsim(sysd[:4] + (PERIOD,), command - command[0], t=t)
        response = 12.5 + y[:, 0] + noise * np.sqrt(np.mean(sizes**2)) * rng.standard_normal(t.size)
        rows += [f"{ti!r},{leg},{ci!r},{ri!r}" for ti, ci, ri in zip(t.tolist(), command.tolist(), response.tolist())]
    return rows


def _write(path, rows: list[str]) -> None:
    path.write_text("t_s,leg,command_mm,response_mm\n" + "\n".join(rows) + "\n")


def _step_nrmse(fitted: np.ndarray, true: np.ndarray) -> float:
    t = np.linspace(0.0, 0.02, 2001)
    _, y_true = signal.step(signal.lti([true[3]], true[:3]), T=t)
    _, y_fit = signal.step(signal.lti([fitted[3]], fitted[:3]), T=t)
    return float(np.sqrt(np.mean((y_fit - y_true) ** 2)) / np.ptp(y_true))


def test_identify_recovers_a_machine_20_to_50_percent_off_the_design(tmp_path, capsys, design):
    true = _machine(design, seed=31)
    assert np.all(np.abs(true[1:] / np.array([design.actuator.a1, design.actuator.a2, design.actuator.b0]) - 1) >= 0.2)
    log, out = tmp_path / "steps.csv", tmp_path / "identified.toml"
    _write(log, _log_rows(true, list(range(1, 7)), seed=32))
    assert main(["identify", "--measurements", str(log), "--out", str(out), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    written = tomllib.loads(out.read_text())["actuator"]
    fitted = np.array([written["a0"], written["a1_per_s"], written["a2_per_s2"], written["b0_per_s2"]])
    np.testing.assert_allclose(fitted, true, rtol=0.02)
    assert fitted[0] == design.actuator.a0
    assert _step_nrmse(fitted, true) < 0.01
    fit = report["fit"]
    assert fit["legs"] == [1, 2, 3, 4, 5, 6] and len(report["per_leg"]) == 6
    # the intervals cover the truth (95 %: all three, at this seed) and are tight (under 2 %)
    for key, value in zip(("a1_per_s", "a2_per_s2", "b0_per_s2"), true[1:]):
        assert abs(fit[key] - value) <= fit["interval95"][key] <= 0.02 * value
    # white noise: NRMSE near the 1 % noise over the response's range, residuals uncorrelated
    assert all(v < 1.0 for v in fit["nrmse_percent"].values())
    assert all(abs(v) < 0.1 for v in fit["residual_autocorrelation_lag1"].values())
    assert report["warnings"] == []            # six alike cylinders


def test_legs_that_differ_are_warned_about_and_one_leg_can_be_written(tmp_path, capsys, design):
    true = _machine(design, seed=5)
    other = true * np.array([1.0, 1.3, 1.0, 1.0])          # leg 2's damping 30 % higher
    log = tmp_path / "two_legs.csv"
    _write(log, _log_rows(true, [1], seed=6) + _log_rows(other, [2], seed=7))
    out = tmp_path / "leg2.toml"
    assert main(["identify", "--measurements", str(log), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert any("a1" in w and "differ" in w for w in report["warnings"]) and report["written"] is None
    assert main(["identify", "--measurements", str(log), "--leg", "2", "--out", str(out), "--json"]) == 0
    written = tomllib.loads(out.read_text())["actuator"]
    assert written["a1_per_s"] == pytest.approx(other[1], rel=0.03)


def _good_rows() -> list[str]:
    t = np.arange(0.0, 0.01, PERIOD)
    return [f"{ti!r},1,{(2.0 if ti >= 0.002 else 0.0)!r},{(1.9 if ti >= 0.003 else 0.0)!r}" for ti in t.tolist()]


def _edit(rows: list[str], index: int, column: int, value: str) -> list[str]:
    out = list(rows)
    cells = out[index].split(",")
    cells[column] = value
    out[index] = ",".join(cells)
    return out


# (rows, the file's line named, the column named, words of the reason); row i of the list is line i + 2
REFUSALS = {
    "nan": (lambda r: _edit(r, 10, 3, "nan"), "row 12", "response_mm", "not a finite number"),
    "text": (lambda r: _edit(r, 20, 2, "two"), "row 22", "command_mm", "not a number"),
    "time goes back": (lambda r: _edit(r, 30, 0, repr(28 * PERIOD)), "row 32", "t_s", "goes back"),
    "irregular time": (lambda r: r[:40] + r[41:], "row 42", "t_s", "regular sampling"),
    "too few samples": (lambda r: r[:30], "leg 1 (rows 2-31)", "t_s", "at least 50"),
    "no excitation": (lambda r: [",".join(x.split(",")[:2] + ["2.0", "1.9"]) for x in r], "leg 1 (rows 2-101)",
                      "command_mm", "no excitation"),
    "bad leg": (lambda r: _edit(r, 5, 1, "7"), "row 7", "leg", "not a leg"),
}


@pytest.mark.parametrize("case", sorted(REFUSALS))
def test_identify_refuses_what_cannot_identify_naming_row_and_column(tmp_path, capsys, case):
    make, row, column, reason = REFUSALS[case]
    log, out = tmp_path / "log.csv", tmp_path / "out.toml"
    _write(log, make(_good_rows()))
    assert main(["identify", "--measurements", str(log), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert f"{row}, column {column}" in err and reason in err and "nothing written" in err
    assert not out.exists() and [p.name for p in tmp_path.iterdir()] == ["log.csv"]


def test_a_log_without_the_columns_is_refused(tmp_path, capsys):
    log = tmp_path / "log.csv"
    log.write_text("time,leg,command,response\n0,1,0,0\n")
    assert main(["identify", "--measurements", str(log), "--out", str(tmp_path / "o.toml")]) == 2
    assert "missing column(s) t_s, command_mm, response_mm" in capsys.readouterr().err
