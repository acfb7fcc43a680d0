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


def test_a_kill_is_any_failing_pytest_exit_and_the_options_are_the_suites():
    assert mutation.killed(1, "1 failed, 2 passed in 3.0s")
    assert mutation.killed(2, "!!!!!!!!!!!!!!!!!!!! xdist.dsession.Interrupted: stopping after 1 failures !!\n1 failed in 9s")
    assert not mutation.killed(2, "Interrupted: 1 error during collection")      # a broken import is not a catch
    assert not mutation.killed(0, "5 passed") and not mutation.killed(5, "no tests ran")
    makefile = (ROOT / "Makefile").read_text()
    assert f"$(BIN)/python -m pytest {' '.join(mutation.suite_options())}" in makefile
