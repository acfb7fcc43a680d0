"""Shared fixtures: the paper's design and its platform geometry."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

# the compiled-code cache of the suite: .cache/hexalign at the repository's root (gitignored), or the
# folder $HEXALIGN_TEST_CACHE_DIR names (a temporary one, to run the suite from a cold cache); never
# ~/.cache/hexalign. Set when this file is imported, before any test compiles: every pytest-xdist
# worker imports it and computes the same folder (and inherits it from the controller), and the
# repository's folder survives between runs, so the suite does not recompile its libraries every time.
REPO_CACHE = Path(__file__).resolve().parents[1] / ".cache"
TEST_CACHE_DIR = Path(os.environ.get("HEXALIGN_TEST_CACHE_DIR") or REPO_CACHE / "hexalign")
os.environ["HEXALIGN_CACHE_DIR"] = str(TEST_CACHE_DIR)
# the suite's generated C is built at -O1 unless $HEXALIGN_OPT names a level (HEXALIGN_OPT=-O2 make test
# builds what a user's run builds): a fresh clone compiles about 45 libraries, and -O1 compiles them in
# about 2/3 of -O2's time while the chains run as fast and give the same bits on x86-64 (no -ffast-math;
# the baseline ISA has no FMA to contract into): BENCHMARKS.md, "The suite and the main job from a fresh clone"
os.environ.setdefault("HEXALIGN_OPT", "-O1")
# matplotlib's configuration and font cache (the report's figures) stay in the repository too, not in
# ~/.config/matplotlib and ~/.cache/matplotlib
os.environ.setdefault("MPLCONFIGDIR", str(REPO_CACHE / "matplotlib"))
from hypothesis import settings

from hexalign import load_design

# property tests draw the same examples on every run and keep no database between runs:
# a failure in CI is a failure here
settings.register_profile("hexalign", derandomize=True, database=None, deadline=None)
settings.load_profile("hexalign")
from hexalign.design.cell import build_cell


@pytest.fixture(scope="session")
def design():
    return load_design()


@pytest.fixture(scope="session")
def geometry(design):
    return build_cell(design).geometry


@pytest.fixture(scope="session")
def workpiece(design):
    return build_cell(design).workpiece


@pytest.fixture(scope="session")
def controller(design):
    """The design's discrete per-leg controller, synthesized once for the whole session."""
    from hexalign import synthesize  # noqa: PLC0415

    return synthesize(design).discrete


@pytest.fixture(scope="session")
def cell(design):
    return build_cell(design)


@pytest.fixture(scope="session")
def plan(design):
    from hexalign.plan import build_plan  # noqa: PLC0415

    return build_plan(design)


@pytest.fixture(scope="session")
def campaign_condition6(design, controller):
    """The paper's design's condition 6, one seed, in one process, with the session's controller: the
    campaign the report's tests read (computed once per worker; a result is frozen, tests replace, never
    mutate)."""
    import hexalign  # noqa: PLC0415

    return hexalign.campaign(design, conditions=[6], seeds=1, workers=1, controller=controller)
