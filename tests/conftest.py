"""Shared fixtures: the paper's design and its platform geometry."""

from __future__ import annotations

import pytest

from hexalign import load_design
from hexalign.models.geometry import StewartGeometry, WorkpieceGeometry


@pytest.fixture(scope="session")
def design():
    return load_design()


@pytest.fixture(scope="session")
def geometry(design):
    return StewartGeometry.from_design(design)


@pytest.fixture(scope="session")
def workpiece(design):
    return WorkpieceGeometry.from_design(design)
