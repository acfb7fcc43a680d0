"""The report's opening section: the verdict before any detail.

Table 1 pass/fail per condition on each plant, the certificates of each plant in one word each with
what they model and what they leave out, the delay margins, where the reference numbers were measured,
and the overall verdict. Every sentence is derived from the typed results; nothing is judged here that
the campaign or the certificates did not judge.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

from ..certification import CertificationResult
from ..design.spec import Design
from ..results import ReproduceResult
from ..synthesis.certificate import VERDICTS
from ..verify.campaign import CampaignSummary, ConditionSummary
from ..verify.files import POSE_AXES, WRENCH_AXES

__all__ = ["verdict_word", "reference_provenance", "summary_lines", "failed_cells", "covered_and_not",
           "VERDICT_WORDS", "GREEK"]

VERDICT_WORDS = VERDICTS
GREEK = {"phi": "φ", "theta": "θ", "psi": "ψ"}   # the ZYX Euler angles


def verdict_word(cert: CertificationResult) -> str:
    """One of :data:`VERDICT_WORDS` for a certification result: its ``verdict`` (certified, not stable
    when an eigenvalue shows a loop unstable, otherwise not proven; docs/readings.md §32).

    Parameters
    ----------
    cert : CertificationResult

    Returns
    -------
    str
    """
    return cert.verdict


def reference_provenance(design: Design) -> str | None:
    """Where the design's ``[reference]`` numbers were measured, against this design's fingerprint
    (:func:`design.fingerprint.design_sha256`); None when the design declares no reference."""
    ref = design.reference
    if ref is None:
        return None
    mine = design.design_sha256
    if ref.design_sha256 is None:
        return (f"The reference numbers ({ref.source}) do not record the design they were measured on "
                f"(no `design_sha256` in [reference]); this design's is `{mine}`.")
    if ref.design_sha256 == mine:
        return f"The reference numbers ({ref.source}) were measured on this design (design_sha256 `{mine}`)."
    return (f"The reference numbers ({ref.source}) were measured on another design (design_sha256 "
            f"`{ref.design_sha256}`); this design's differ (design_sha256 `{mine}`): compare with care.")


def failed_cells(c: ConditionSummary) -> list[str]:
    """The Table 1 cells a condition fails in its worst seed (``x``, ``ψ``, ``legs``, ``Fz`` ...)."""
    a = c.acceptance
    names = [*POSE_AXES[:3], *(GREEK[n] for n in POSE_AXES[3:])]
    out = [n for n, ok in zip(names, [*a.position, *a.orientation]) if not ok]
    out += ["legs"] if not np.all(a.leg_length) else []
    return out + [n for n, ok in zip(WRENCH_AXES, a.suppression) if not ok]


def _table1(plants: list[CampaignSummary]) -> list[str]:
    ids = [c.id for c in plants[0].conditions]
    lines = ["| Table 1 | " + " | ".join(str(i) for i in ids) + " | all |",
             "|:---|" + "---:|" * len(ids) + ":---|"]
    for p in plants:
        cells = ["pass" if c.accepted else "FAIL" for c in p.conditions]
        lines.append(f"| {p.fidelity} | " + " | ".join(cells) + f" | {'pass' if p.accepted else 'FAIL'} |")
    fails = [f"{c.id} on {p.fidelity} ({', '.join(failed_cells(c))})" for p in plants for c in p.conditions
             if not c.accepted]
    note = ("Failing, worst seed: " + "; ".join(fails) + "." if fails else
            "Every condition within Table 1 in its worst seed on every plant.")
    return lines + ["", note]


def covered_and_not(covers: str) -> tuple[str, str]:
    """Split a certificate's ``covers`` text into what it models and what it leaves out: its clauses
    (``; `` outside parentheses) that say "not" are the second."""
    clauses, depth, start = [], 0, 0
    for i, ch in enumerate(covers):
        depth += (ch == "(") - (ch == ")")
        if depth == 0 and covers.startswith("; ", i):
            clauses.append(covers[start:i])
            start = i + 2
    clauses.append(covers[start:])
    left_out = [c for c in clauses if re.search(r"\bnot\b", c)]
    return "; ".join(c for c in clauses if c not in left_out), "; ".join(left_out) or "—"


def _holds(cert: CertificationResult) -> str:
    """Which certificates hold, in a few words."""
    certs = [("nominal", cert.nominal), ("robust", cert.robust)]
    if cert.loads:
        certs = [(f"{k} {v.load}", getattr(v, k)) for k in ("nominal", "robust") for v in cert.loads]
    parts = [f"{name} {'✓' if c.certified else '✗'}" for name, c in certs + [("passivity", cert.passivity)]]
    along = sum(a.certified for a in cert.along_motion)
    return ", ".join(parts) + f", along the motions {along}/{len(cert.along_motion)}"


def _cert_row(cert: CertificationResult, delay: str) -> str:
    word = verdict_word(cert)
    shown = f"**{word}**" + (f": {cert.reason}" if word == "not proven" and cert.reason else "")
    covered, left_out = covered_and_not(cert.covers)
    return (f"| {cert.fidelity} | {shown} | {_holds(cert)}; drift ±{cert.drift:g} | {delay} | "
            f"{covered.split(': ', 1)[-1]} | {left_out} |")


def _delays(r: ReproduceResult) -> dict[str, str]:
    """The delay margins per plant (extra samples of wrench delay), from the studies that ran."""
    out = {}
    if r.modes is not None and r.modes.available:
        dm = r.modes.primary_secondary.delay_margin
        limit = " (search limit)" if dm.at_limit else ""
        out["multibody"] = f"{dm.certified_samples}{limit} certified, {dm.stable_samples} stable (nominal)"
    elif r.certification.max_delay_samples is not None:
        out["multibody"] = f"{r.certification.max_delay_samples} certified (nominal)"
    if r.delay.design is not None:
        d = r.delay.design.robust_samples
        limit = " (search limit)" if d >= r.delay.limit else ""
        out["rigid-drive"] = f"{d}{limit} certified (robust to drift), {r.delay.design.stable_samples} stable"
    return out


def _overall(r: ReproduceResult, plants: list[CampaignSummary]) -> str:
    word = verdict_word(r.certification)
    table1 = all(p.accepted for p in plants)
    head = "ACCEPTED" if r.accepted else "NOT ACCEPTED"
    on = " and ".join(p.fidelity for p in plants)
    return (f"**Verdict: {head}.** Table 1: {'pass' if table1 else 'FAIL'} on {on} (worst seed of every "
            f"condition); stability on the {r.certification.fidelity} plant: **{word}**"
            + ("" if r.rigid_certification is None else
               f"; on rigid drives: **{verdict_word(r.rigid_certification)}**") + ".")


def summary_lines(design: Design, r: ReproduceResult) -> list[str]:
    """The report's ``## Summary`` section (Markdown lines)."""
    plants = [r.campaign] + ([r.multibody_campaign] if r.multibody_campaign is not None else [])
    delays = _delays(r)
    lines = ["## Summary", "", _overall(r, plants), ""]
    lines += _table1(plants) + [""]
    lines += ["| plant | stability | which hold | delay margin (samples) | covers | does not cover |",
              "|:---|:---|:---|:---|:---|:---|"]
    for cert in [r.certification] + ([r.rigid_certification] if r.rigid_certification is not None else []):
        lines.append(_cert_row(cert, delays.get(cert.fidelity, "not searched")))
    provenance = reference_provenance(design)
    return lines + ([""] + [provenance] if provenance else []) + [""]
