"""One registry of plant fidelities (models.fidelities): every list of fidelities in the code is taken
from it or held to it here."""

from __future__ import annotations

from hexalign.certification import COVERS
from hexalign.cli import _parser as build_parser
from hexalign.models.fidelities import CERTIFIED, DESIGN_DEFAULTS, FIDELITIES, SIMULATED
from hexalign.verify import compiled_loop
from hexalign.verify.fidelities import PLANTS


def _choices(parser, command):
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    return tuple(next(a for a in sub._actions if a.dest == "fidelity").choices)


def test_every_list_of_fidelities_is_the_registrys():
    assert set(PLANTS) == set(SIMULATED) == set(FIDELITIES)          # a numpy-loop plant for each
    assert set(compiled_loop._PLANT_BLOCKS) == set(compiled_loop.FIDELITIES) <= set(SIMULATED)
    assert set(COVERS) == set(CERTIFIED) and set(DESIGN_DEFAULTS) <= set(SIMULATED)
    parser = build_parser()
    assert _choices(parser, "simulate") == _choices(parser, "campaign") == SIMULATED
    assert _choices(parser, "certify") == CERTIFIED
