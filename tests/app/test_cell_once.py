"""A command builds the design's cell once and hands it down (the steps it calls take the cell)."""

from __future__ import annotations

import sys

import pytest

import hexalign
import hexalign.design.cell as cell_module
from hexalign.cli import main
from hexalign.modes import mode_twin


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


def test_a_cell_of_another_design_is_refused(design):
    """A cell handed down must be the design's: the shared twin's certificate is not run on the paper
    mode's cell (it would be labelled shared and cover the primary-secondary loop)."""
    shared = mode_twin(design, "shared", "wrench-prediction")
    with pytest.raises(ValueError, match="primary_gains, wrench_prediction differ"):
        hexalign.certify(shared, cell=cell_module.build_cell(design))


def test_a_cell_of_the_same_file_with_other_physics_is_refused(design):
    """The same design file with another bushing or another sensor channel (a variant built in a script):
    every field of the handed-down cell is compared, not only the file, the gains and the mode."""
    import dataclasses

    from hexalign.design.spec import SensorsSpec
    from hexalign.models.sensors import SensorSpec

    stiffer = dataclasses.replace(design, bushing=dataclasses.replace(
        design.bushing, stiffness=2.0 * design.bushing.stiffness))
    filtered = dataclasses.replace(design, sensors=SensorsSpec(bushing=SensorSpec(2, 300.0, 1)))
    for variant, field in ((stiffer, "bushing_stiffness"), (filtered, "sensors")):
        with pytest.raises(ValueError, match=field):
            cell_module.cell_of(variant, cell_module.build_cell(design))
    assert cell_module.cell_of(design, cell_module.build_cell(design)) is not None
