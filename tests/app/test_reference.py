"""Published numbers are data: the report compares against a reference only when the design declares one."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import hexalign
from hexalign.cli import main
from hexalign.report.markdown import _campaign

BASE_TEXT = Path(hexalign.load_design().source).read_text()
START = BASE_TEXT.index("[reference]")


def _without_reference(tmp_path: Path) -> Path:
    path = tmp_path / "own.toml"
    path.write_text(BASE_TEXT[:START])
    return path


def test_reference_section_is_read_in_si(design):
    ref = design.reference
    cid, err = ref.final_error
    assert cid == 6 and err[2] == pytest.approx(-0.0218e-3) and err[5] == pytest.approx(np.deg2rad(-0.0016))
    assert sorted(ref.suppression) == list(range(1, 10)) and ref.suppression[3][0] == pytest.approx(0.771049)
    # the paper's Table 7 misses the 90 % spec in four cells (docs/readings.md §18.4)
    assert sum(int((row < design.acceptance.suppression).sum()) for row in ref.suppression.values()) == 4


def test_report_shows_a_reference_only_when_declared(design, tmp_path, campaign_condition6):
    own = hexalign.load_design(_without_reference(tmp_path))
    assert own.reference is None
    camp = campaign_condition6
    with_ref, without = "\n".join(_campaign(design, camp)), "\n".join(_campaign(own, camp))
    assert "Reference (Yu et al." in with_ref and "| 3 | 77.1 ✗ |" in with_ref
    assert "Reference" not in without and "Yu et al" not in without


def test_reference_to_an_unknown_condition_is_refused(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(BASE_TEXT.replace("[reference.final_error]                  # Table 3 (condition 6), as actual - target "
                                     "(the paper prints target - actual)\ncondition = 6",
                                     "[reference.final_error]\ncondition = 12"))
    assert "condition = 12" in bad.read_text()
    assert main(["check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "[reference] final_error.condition = 12 is not a condition of the design" in err
