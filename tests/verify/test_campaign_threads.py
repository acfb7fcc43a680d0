"""A compiled campaign in pieces on threads (verify.campaign.simulate_runs) against one call of the loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexalign.design.cell import build_cell
from hexalign.plan import build_plan
from hexalign.verify.campaign import MIN_PIECE, PIECES_PER_THREAD, _pieces, run_specs, simulate_runs
from hexalign.verify.loop import compiled_covers, simulate
from hexalign.verify.model import loop_model


@pytest.fixture(scope="module")
def short_specs(design):
    """Four seeds of three conditions, with and without admittance: 24 runs of 0.2 s (on two workers: a
    first piece of two runs, then two of eleven)."""
    return [dataclasses.replace(s, workpiece_path=s.workpiece_path[:200], asynchrony=s.asynchrony[:200])
            for s in run_specs(build_plan(design), [2, 6, 9], 4)]


@pytest.mark.parametrize("count, workers, expected", [(1, 2, 1), (2, 2, 1), (17, 2, 1), (18, 2, 3), (40, 2, 5),
                                                     (144, 2, 9), (13, 1, 2), (144, 3, 13)])
def test_pieces_cover_the_runs_in_order(count, workers, expected):
    specs = list(range(count))
    pieces = _pieces(specs, workers)
    assert [s for p in pieces for s in p] == specs                    # each run once, in order
    assert len(pieces) == expected
    if expected > 1:
        rest = pieces[1:]
        assert len(pieces[0]) == workers and len(rest) <= workers * PIECES_PER_THREAD
        assert min(map(len, rest)) >= MIN_PIECE and max(map(len, rest)) - min(map(len, rest)) <= 1


def test_threaded_pieces_are_the_one_call(design, controller, short_specs):
    model = loop_model(build_cell(design), controller)
    assert compiled_covers(model, short_specs, "rigid-drive")        # the path under test
    messages: list[str] = []
    pieced = simulate_runs(model, short_specs, workers=2, progress=messages.append)
    whole = simulate(model, short_specs, threads=1)
    assert [r.label for r in pieced] == [s.label for s in short_specs]
    assert len(set(map(id, pieced))) == len(short_specs)
    for a, b in zip(pieced, whole, strict=True):
        assert a.label == b.label and a.info["engine"] == "compiled"
        for name in ("workpiece_pose", "leg_error", "internal_force", "compensation", "leg_force"):
            x, y = getattr(a, name), getattr(b, name)
            np.testing.assert_allclose(x, y, rtol=1e-9, atol=1e-12 * np.abs(y).max(), err_msg=f"{a.label} {name}")
    assert messages[-1] == f"{len(short_specs)}/{len(short_specs)} runs"
    assert len(messages) == len(_pieces(short_specs, 2)) == 3
