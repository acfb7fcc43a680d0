"""The stroke policies other than end-stop (``stop``: the run ends with the first leg out of the
window; ``record``: every leg-sample out of it counted) on the compiled engine, against the numpy loop."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexalign.design.cell import build_cell
from hexalign.plan import build_plan
from hexalign.verify.campaign import run_specs
from hexalign.verify.loop import LoopError, simulate
from hexalign.verify.model import loop_model


def _wide(design, n=None, times=10.0):
    """Condition 6's runs with ``times`` the design's asynchrony (the run without admittance leaves
    the stroke window), cut to ``n`` samples."""
    specs = run_specs(build_plan(design), [6], 1)
    return [dataclasses.replace(s, asynchrony=times * s.asynchrony[:n], workpiece_path=s.workpiece_path[:n])
            for s in specs]


@pytest.mark.parametrize("fidelity", ["rigid-drive", "multibody"])
def test_recorded_overruns_run_compiled_as_the_reference(design, controller, fidelity):
    model = dataclasses.replace(loop_model(build_cell(design), controller), stroke_overrun="record")
    specs = _wide(design, 1200)[1:]                           # the run without admittance
    compiled = simulate(model, specs, fidelity, engine="compiled")
    reference = simulate(model, specs, fidelity, engine="numpy")
    a, b = compiled[0], reference[0]
    assert b.info["stroke_events"] > 10 and a.info["stroke_events"] == b.info["stroke_events"]
    assert a.info["first_stroke_event"] == b.info["first_stroke_event"] != ""
    assert a.info["end_stops"] == b.info["end_stops"] == []
    np.testing.assert_allclose(a.secondary_pose, b.secondary_pose, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.internal_force, b.internal_force, rtol=0, atol=1e-9 * np.abs(b.internal_force).max())
    # not held: the legs go beyond the window where the end-stop policy would hold them
    held = simulate(dataclasses.replace(model, stroke_overrun="end-stop"), specs, fidelity, engine="compiled")[0]
    assert np.abs(held.secondary_pose - b.secondary_pose).max() > 1e-6


def test_a_stop_on_overrun_is_the_references_error(design, controller):
    """``stop``: the compiled engine hands the run that leaves the window to the reference, whose error
    names the same time, run, leg and value as the reference's own; a run that stays inside runs compiled."""
    model = dataclasses.replace(loop_model(build_cell(design), controller), stroke_overrun="stop")
    specs = _wide(design, 1200)
    messages = []
    for engine in ("auto", "numpy"):
        with pytest.raises(LoopError) as caught:
            simulate(model, specs, engine=engine)
        messages.append(str(caught.value))
    assert messages[0] == messages[1] and "outside the stroke window" in messages[0]
    inside = simulate(model, _wide(design, 1200, times=1.0), engine="auto")
    assert [r.info["engine"] for r in inside] == ["compiled", "compiled"]


def test_a_trip_beside_does_not_count_a_runs_overruns_twice(design, controller):
    """A run's record does not depend on the runs simulated with it: the stroke events of the run without
    admittance are the same alone and beside a run whose protective stop trips."""
    model = dataclasses.replace(loop_model(build_cell(design), controller), stroke_overrun="record",
                                internal_force_limit=8.0e4)      # trips at 0.252 s, the other run out of the window
    specs = _wide(design, 1200)
    both = simulate(model, specs, engine="numpy")
    alone = simulate(model, specs[1:], engine="numpy")[0]
    assert both[0].info["protective_stop"] is not None            # the run beside trips
    assert both[1].info["stroke_events"] == alone.info["stroke_events"] > 0
