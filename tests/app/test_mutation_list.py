"""The mutation check's list (benchmarks/mutation.py) still applies to the code: every planted bug's
original text occurs exactly once in its file, so the check plants what it says it plants."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "benchmarks"))
import mutation  # noqa: E402  (benchmarks/ is not a package)


@pytest.mark.parametrize("mutant", mutation.MUTANTS, ids=lambda m: m.name)
def test_every_mutant_applies_once(mutant):
    text = (ROOT / mutant.path).read_text()
    assert text.count(mutant.old) == 1, f"{mutant.name}: its original text occurs {text.count(mutant.old)} times"
    assert all((ROOT / t).exists() for t in mutant.tests if t.startswith("tests/"))
