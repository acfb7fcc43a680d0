"""Shared fixtures: the paper's design and its platform geometry."""

from __future__ import annotations

import pytest

from hexalign import load_design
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
def cell(design):
    return build_cell(design)


@pytest.fixture(scope="session")
def plan(design):
    from hexalign.design.cell import build_plan  # noqa: PLC0415

    return build_plan(design)
