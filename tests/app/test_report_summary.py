"""The report leads with the verdict: the summary's words, Table 1 per plant, and where the reference
numbers were measured (the design fingerprint of design/fingerprint.py)."""

from __future__ import annotations

import dataclasses
import tomllib
from pathlib import Path

import numpy as np
import hexalign
from hexalign.certification import CertificationResult, LoadVerdict, PoseVerdict
from hexalign.cli import main
from hexalign.design.fingerprint import design_sha256
from hexalign.report.markdown import _campaign, report_markdown
from hexalign.report.summary import failed_cells, reference_provenance, summary_lines, verdict_word
from hexalign.report.tables import align_tables
from hexalign.results import ReproduceResult
from hexalign.studies import DelayStudy
from hexalign.synthesis.certificate import Certificate

SPECS = Path(hexalign.load_design().source).parent
BASE_TEXT = (SPECS / "ms17_657.toml").read_text()


def _cert(certified: bool = True, radius: float = 0.98, status: str = "lyapunov", reason: str = "",
          kind: str = "nominal") -> Certificate:
    return Certificate(kind, certified, "the claim", reason, 0.0, 0.99 if certified else None, [radius], [], None,
                       0, None, status, 0.0, {})


def _result(nominal: Certificate, along: tuple[PoseVerdict, ...] = (), fidelity: str = "multibody",
            reason: str = "") -> CertificationResult:
    ok = nominal.certified and all(a.certified for a in along)
    return CertificationResult(ok, nominal.decay_rate, reason or ("" if ok else "nominal: " + nominal.reason), 0.05,
                               None, None, nominal, _cert(kind="robust"), _cert(kind="passivity"), along,
                               "multibody: the whole cell; not in it: stroke end stops", fidelity,
                               (LoadVerdict("light", 346.8, nominal, _cert(kind="robust")),))


def test_verdict_word_has_three_values():
    assert verdict_word(_result(_cert())) == "certified"
    # an eigenvalue on or outside the unit circle: the loop is not stable
    unstable = _cert(False, 1.0004, "unstable", "gain set (1, 1, 1) is unstable: mode at 150 Hz")
    assert verdict_word(_result(unstable)) == "not stable"
    # the spectral radius below 1 but no Lyapunov function passed the re-check: not proven
    failed = _cert(False, 0.9999, "recheck_failed", "no Lyapunov function passes the numpy re-check")
    assert verdict_word(_result(failed)) == "not proven"
    # along the motion: each pose's verdict counts
    pose = PoseVerdict("extensive", 3, np.zeros(6), False, None, "gain set (1, 1, 1) is unstable: eigenvalue 1.01",
                       verdict="not stable")
    assert verdict_word(_result(_cert(), (pose,))) == "not stable"
    pose = dataclasses.replace(pose, reason="solver status infeasible", verdict="not proven")
    assert verdict_word(_result(_cert(), (pose,))) == "not proven"


def test_shipped_designs_record_the_paper_design_as_their_reference():
    paper = hexalign.load_design(SPECS / "ms17_657.toml")
    tuned = hexalign.load_design(SPECS / "ms17_657_tuned.toml")
    assert paper.reference.design_sha256 == paper.design_sha256 == design_sha256(tomllib.loads(BASE_TEXT))
    assert tuned.reference.design_sha256 == paper.design_sha256 != tuned.design_sha256
    assert "were measured on this design" in reference_provenance(paper)
    assert "were measured on another design" in reference_provenance(tuned)


def test_fingerprint_ignores_comments_labels_and_reference_but_not_a_value(tmp_path):
    same = tmp_path / "same.toml"
    same.write_text("# a comment\n" + BASE_TEXT.replace('name = "ms17_657"', 'name = "renamed"')
                    .replace("step_recovery_s = 0.02", "step_recovery_s = 0.03"))
    assert hexalign.load_design(same).design_sha256 == hexalign.load_design().design_sha256
    stiffer = tmp_path / "stiffer.toml"
    stiffer.write_text(BASE_TEXT.replace("stiffness_translation_N_per_mm = [3.5e4, 3.5e4, 3.5e4]",
                                         "stiffness_translation_N_per_mm = [4.0e4, 3.5e4, 3.5e4]"))
    changed = hexalign.load_design(stiffer)
    assert changed.reference.design_sha256 == hexalign.load_design().design_sha256 != changed.design_sha256
    said = reference_provenance(changed)
    assert f"another design (design_sha256 `{changed.reference.design_sha256}`)" in said
    assert f"this design's differ (design_sha256 `{changed.design_sha256}`)" in said


def test_report_says_the_reference_was_measured_on_another_design(design, tmp_path, campaign_condition6):
    stiffer = tmp_path / "stiffer.toml"
    stiffer.write_text(BASE_TEXT.replace("stiffness_translation_N_per_mm = [3.5e4, 3.5e4, 3.5e4]",
                                         "stiffness_translation_N_per_mm = [4.0e4, 3.5e4, 3.5e4]"))
    changed = hexalign.load_design(stiffer)
    camp = campaign_condition6
    near = "\n".join(_campaign(changed, camp))
    # beside the reference numbers, before them
    assert near.index("measured on another design") < near.index("Reference (Yu et al.")
    assert "measured on this design" in "\n".join(_campaign(design, camp))
    result = ReproduceResult({}, {}, {}, {}, None, _result(_cert()), camp, {}, None, DelayStudy(6, 1e-3), {}, 0.0,
                             rigid_certification=_result(_cert(), fidelity="rigid-drive"))
    summary = "\n".join(summary_lines(changed, result))
    assert summary.startswith("## Summary") and "measured on another design" in summary
    assert "**certified**" in summary and "does not cover" in summary and "stroke end stops" in summary


def test_summary_lists_table1_per_condition_and_plant(design, campaign_condition6):
    camp = campaign_condition6
    failing = dataclasses.replace(camp.conditions[0], acceptance=dataclasses.replace(
        camp.conditions[0].acceptance, suppression=np.array([True, False, True, True, True, True]),
        orientation=np.array([True, True, False])))
    multibody = dataclasses.replace(camp, conditions=(failing,), fidelity="multibody")
    assert failed_cells(failing) == ["ψ", "Fy"]
    unstable = _cert(False, 1.01, "unstable", "gain set (1, 1, 1) is unstable")
    result = ReproduceResult({}, {}, {}, {}, None, _result(unstable), camp, {}, None, DelayStudy(6, 1e-3), {}, 0.0,
                             multibody_campaign=multibody)
    summary = "\n".join(summary_lines(design, result))
    assert "**Verdict: NOT ACCEPTED.**" in summary and "**not stable**" in summary
    assert "| rigid-drive | pass | pass |" in summary and "| multibody | FAIL | FAIL |" in summary
    assert "6 on multibody (ψ, Fy)" in summary


def test_tables_align_text_left_and_numbers_right():
    md = "| id | load | x (mm) |\n|---|---|---|\n| 1 | light | +0.0012 ✗ |\n| 2 | heavy | — |"
    assert align_tables(md).splitlines()[1] == "|---:|:---|---:|"
    kept = "| a | b |\n|:---|---:|\n| x | 1 |"
    assert align_tables(kept) == kept


def test_bad_reference_sha_names_file_and_key(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text(BASE_TEXT.replace('design_sha256 = "', 'design_sha256 = "zz', 1))
    assert main(["check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "[reference] design_sha256 must be a sha256" in err
