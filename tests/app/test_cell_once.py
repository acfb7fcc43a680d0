"""A command builds the design's cell once and hands it down (the steps it calls take the cell)."""

from __future__ import annotations

import sys

import pytest

import hexalign.design.cell as cell_module
from hexalign.cli import main


@pytest.fixture
def builds(monkeypatch):
    """Every call of ``build_cell`` from now on, wherever it was imported (list of the designs' sources)."""
    original = cell_module.build_cell
    calls: list[str] = []

    def counted(design, *args, **kwargs):
        calls.append(str(design.source))
        return original(design, *args, **kwargs)

    # the module itself (later imports and cell_of read it there) and every module that imported the name
    for name, module in list(sys.modules.items()):
        if name.startswith("hexalign") and getattr(module, "build_cell", None) is original:
            monkeypatch.setattr(module, "build_cell", counted)
    return calls


def test_check_builds_the_cell_once(builds, capsys):
    assert main(["check"]) == 0
    assert "valid design" in capsys.readouterr().out
    assert len(builds) == 1, builds


def test_simulate_builds_the_cell_once(builds, capsys):
    assert main(["simulate", "--condition", "3", "--fidelity", "rigid-drive", "--no-admittance"]) == 0
    assert "condition 3" in capsys.readouterr().out
    assert len(builds) == 1, builds
