"""The rigid-drive plant's compiled observation against its numpy reference (the same loop run with
``observe_reference``: FK to convergence, relative pose and twists in numpy)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexalign.design.cell import build_cell
from hexalign.plan import build_plan
from hexalign.verify import plants
from hexalign.verify.campaign import run_specs
from hexalign.verify.loop import LoopError, simulate
from hexalign.verify.model import loop_model


@pytest.fixture(scope="module")
def short_runs(design):
    """Condition 6 through its acceleration phase, with and without admittance (0.6 s)."""
    n = 600
    return [dataclasses.replace(s, workpiece_path=s.workpiece_path[:n], asynchrony=s.asynchrony[:n], drift=None)
            for s in run_specs(build_plan(design), [6], 1)]


def test_compiled_observation_matches_the_numpy_reference(design, controller, short_runs, monkeypatch):
    model = dataclasses.replace(loop_model(build_cell(design), controller), clearance=0.05e-3)  # clearance on
    # both on the numpy loop, whose plant observes by the compiled function or by numpy
    compiled = simulate(model, short_runs, engine="numpy")
    monkeypatch.setattr(plants.RigidDrivePlant, "observe", plants.RigidDrivePlant.observe_reference)
    reference = simulate(model, short_runs, engine="numpy")
    for a, b in zip(compiled, reference):
        np.testing.assert_allclose(a.workpiece_pose, b.workpiece_pose, rtol=0, atol=1e-10)
        np.testing.assert_allclose(a.secondary_pose, b.secondary_pose, rtol=0, atol=1e-10)
        scale = np.abs(b.bushing_wrench).max()
        assert scale > 1e3                              # the bushing is loaded: the comparison means something
        np.testing.assert_allclose(a.bushing_wrench, b.bushing_wrench, rtol=0, atol=1e-8 * scale)
        np.testing.assert_allclose(a.leg_force, b.leg_force, rtol=0, atol=1e-6)


def test_an_fk_failure_falls_back_and_names_the_run(design, controller, short_runs):
    """A leg length no pose can reach: the compiled Newton misses the tolerance, the numpy reference
    redoes the period and the loop stops with its reason."""
    model = loop_model(build_cell(design), controller)
    step = np.zeros((short_runs[0].workpiece_path.shape[0], 12))
    step[100:, 2] = 2.0                                 # +2 m on primary leg 3: no pose has that
    bad = dataclasses.replace(short_runs[1], leg_step=step)
    with pytest.raises(LoopError, match=r"run 'c6/none/s0' at t = 0\.100 s: FK of the primary platform failed"):
        simulate(dataclasses.replace(model, stroke_overrun="record"), [bad], engine="numpy")
