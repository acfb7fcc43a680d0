"""Design regression against the stored baseline of the paper's design."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hexalign.cli import main
from hexalign.regress import Moved, compare
from hexalign.design.spec import BASELINE

STORED = Path(__file__).resolve().parent.parent / "baselines" / "ms17_657.json"


def test_paper_design_matches_its_baseline(capsys):
    assert main(["regress", "--baseline", str(STORED)]) == 0, capsys.readouterr().out
    assert "all within tolerance" in capsys.readouterr().out


def test_a_changed_design_is_reported(tmp_path, capsys):
    # half the translational admittance damping changes the suppression cells, not the position loop;
    # the gains are inputs of the compiled loop, not its code, so the runs reuse the paper design's
    # libraries (a changed bushing would compile two more)
    old = "damping_translation_N_s_per_mm = [2.5e3, 2.5e3, 2.5e3]"
    assert BASELINE.read_text().count(old) == 1
    text = BASELINE.read_text().replace(old, "damping_translation_N_s_per_mm = [1.25e3, 1.25e3, 1.25e3]")
    design = tmp_path / "soft.toml"
    design.write_text(text)
    assert main(["regress", str(design), "--baseline", str(STORED), "--json"]) == 1
    moved = json.loads(capsys.readouterr().out)["moved"]
    assert any(m["name"].startswith("suppression_percent/") for m in moved)
    assert not any(m["name"].startswith("gamma/") for m in moved)  # the position loop did not change


def test_update_writes_and_missing_baseline_is_a_clear_error(tmp_path, capsys):
    missing = tmp_path / "none.json"
    assert main(["regress", "--baseline", str(missing)]) == 2
    assert "no such file; create it with --update" in capsys.readouterr().err
    assert main(["regress", "--baseline", str(missing), "--update", "--conditions", "6"]) == 0
    assert "baseline updated" in capsys.readouterr().out
    assert json.loads(missing.read_text())["conditions"] == [6]


def test_compare_tolerances():
    base = {"gamma/lmi": 2.6714, "suppression_percent/c6/Fx": 97.0, "final_error_mm/c6/z": -0.0217}
    assert compare(base, dict(base)) == []
    moved = compare(base, {**base, "gamma/lmi": 2.6714 * (1 + 2e-4), "suppression_percent/c6/Fx": 97.4})
    assert [m.name for m in moved] == ["gamma/lmi"] and isinstance(moved[0], Moved)
    assert [m.name for m in compare(base, {k: v for k, v in base.items() if k != "final_error_mm/c6/z"})] \
        == ["final_error_mm/c6/z"]


def test_tuned_design_matches_its_baseline(capsys):
    tuned = BASELINE.parent / "ms17_657_tuned.toml"
    stored = STORED.parent / "ms17_657_tuned.json"
    assert main(["regress", str(tuned), "--baseline", str(stored), "--json"]) == 0
    fresh = json.loads(capsys.readouterr().out)
    assert fresh["schema"] == "hexalign.regress/1" and fresh["moved"] == []
    cells = [v for k, v in fresh["values"].items() if k.startswith("suppression_percent/")]
    assert len(cells) >= 54 and min(cells) >= 95.0   # the fresh run meets the shipped design's promise


def test_a_re_tune_is_judged_by_the_tuning_tolerance():
    """A tuned design written again on another CPU moves its gains a little (4.3e-4 on the theta axis
    between two machines): within the re-tune tolerance it is not a regression; gains moved further
    are, and so is a gain whose key number disappeared."""
    from hexalign.synthesis.tuning import TUNED_GAIN_RTOL  # noqa: PLC0415

    base = {"admittance_gain/stiffness/theta": 2.79297e6, "admittance_gain/mass/theta": 24090.8}
    re_tuned = {"admittance_gain/stiffness/theta": 2.79177e6, "admittance_gain/mass/theta": 24098.0}
    assert compare(base, re_tuned) == []
    moved = compare(base, {**re_tuned, "admittance_gain/mass/theta": 24090.8 * (1 + 2 * TUNED_GAIN_RTOL)})
    assert [m.name for m in moved] == ["admittance_gain/mass/theta"]
    assert moved[0].tolerance == pytest.approx(TUNED_GAIN_RTOL * 24090.8, rel=1e-12)


def test_a_sign_flip_is_a_move():
    """A signed key number whose sign flips (a final error -0.0217 -> +0.0217 mm) moved by twice its
    size: every stored number larger than half its tolerance, negated, is reported as moved, by
    fresh - baseline; the smaller ones and the unflipped ones are not (expected set from the
    baseline's own values and the tolerances, not from compare)."""
    from hexalign.regress import TOLERANCES

    base = json.loads(STORED.read_text())["values"]
    assert any(v < 0 for v in base.values())
    flipped = {k: -v for k, v in base.items()}
    rel = {"gamma", "admittance_gain"}

    def tol(name, value):
        family = name.split("/")[0]
        return TOLERANCES[family] * abs(value) if family in rel else TOLERANCES[family]

    expected = sorted(k for k, v in base.items() if 2 * abs(v) > tol(k, v))
    assert "final_error_mm/c6/z" in expected and len(expected) > 100
    moved = compare(base, flipped)
    assert [m.name for m in moved] == expected
    for m in moved:
        assert m.fresh - m.baseline == pytest.approx(-2 * base[m.name], rel=1e-12)
    # one flip alone, of the headline's z error (Table 3): moved, and nothing else
    one = {**base, "final_error_mm/c6/z": -base["final_error_mm/c6/z"]}
    assert [m.name for m in compare(base, one)] == ["final_error_mm/c6/z"]
