"""A filtered bushing channel on the compiled engine: the sensor's analog filter inside the plant
blocks (verify.blocks.plants.SensorFilter, fed at the plant's substep boundaries) against the numpy
loop, whose filter is models.sensors.SensorChannels fed by the loop itself."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexalign.design.cell import build_cell
from hexalign.plan import build_plan
from hexalign.verify.campaign import run_specs
from hexalign.verify.loop import simulate
from hexalign.verify.model import loop_model


@pytest.mark.parametrize("fidelity, delay", [("rigid-drive", 0), ("multibody", 2)])
def test_a_filtered_channel_runs_compiled_as_the_reference(design, controller, fidelity, delay):
    """A 2nd-order Butterworth at 250 Hz (a real F/T sensor's), condition 6 over 0.8 s, with and without
    a delay: the compiled records are the numpy loop's to round-off, and the filter matters (the
    unfiltered records differ by far more)."""
    model = loop_model(build_cell(design), controller)
    filtered = dataclasses.replace(model, bushing_sensor=dataclasses.replace(
        model.bushing_sensor, filter_order=2, corner=250.0, delay_samples=delay))
    specs = [dataclasses.replace(s, workpiece_path=s.workpiece_path[:800], asynchrony=s.asynchrony[:800])
             for s in run_specs(build_plan(design), [6], 1)]
    compiled = simulate(filtered, specs, fidelity)
    reference = simulate(filtered, specs, fidelity, engine="numpy")
    assert [r.info["engine"] for r in compiled] == ["compiled", "compiled"]
    for a, b in zip(compiled, reference):
        np.testing.assert_allclose(a.compensation, b.compensation, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.secondary_pose, b.secondary_pose, rtol=0, atol=1e-12)
        scale = np.abs(b.internal_force).max()
        np.testing.assert_allclose(a.internal_force, b.internal_force, rtol=0, atol=1e-9 * scale)
        np.testing.assert_allclose(a.bushing_wrench, b.bushing_wrench, rtol=0, atol=1e-9 * scale)
    plain = simulate(model, specs[:1], fidelity)[0]
    assert np.abs(plain.compensation - reference[0].compensation).max() > 1e-7
