"""The leg-force observer on the compiled engine against the numpy reference loop (verify.loop
._simulate_reference, written separately), on both plants: the design's legs' channel (2nd-order
250 Hz filter, one sample of delay), the runs' multiplicative force noise, condition 6 cut short."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexalign.design.cell import build_cell
from hexalign.plan import build_plan
from hexalign.verify.campaign import run_specs
from hexalign.verify.loop import simulate
from hexalign.verify.model import loop_model

SAMPLES = 300


@pytest.fixture(scope="module")
def model(design, controller):
    return loop_model(build_cell(design), controller)


@pytest.fixture(scope="module")
def runs(design):
    """An observer-driven run (with the design's 1 % force noise), the same driven by the bushing, and
    the run without admittance, as ``observer_study`` simulates them."""
    cut = [dataclasses.replace(s, workpiece_path=s.workpiece_path[:SAMPLES], asynchrony=s.asynchrony[:SAMPLES])
           for s in run_specs(build_plan(design), [6], 1)]
    ad = design.admittance
    legs = dataclasses.replace(cut[0], label="legs", force_source="legs", sensor_noise=ad.leg_force_noise_fraction,
                               sensor_seed=ad.leg_force_noise_seed)
    return [legs, cut[0], cut[1]]


def _same(compiled, reference, wrench_rtol):
    """Poses and lengths to 1e-12 (m, rad); wrenches, the estimate and its resultant to ``wrench_rtol`` of
    the run's peak; the legs' forces to 1e-9 of theirs (+1e-8 N, the servo screws' round-off); every
    reported event equal."""
    for a, b in zip(compiled, reference):
        assert a.label == b.label
        for name in ("workpiece_pose", "secondary_pose", "leg_error", "compensation"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-12, err_msg=name)
        for name in ("internal_force", "bushing_wrench", "internal_force_estimate", "resultant_estimate"):
            x, y = getattr(a, name), getattr(b, name)
            assert (x is None) == (y is None), name
            if y is not None:
                np.testing.assert_allclose(x, y, rtol=0, atol=wrench_rtol * np.abs(y).max(), err_msg=name)
        np.testing.assert_allclose(a.leg_force, b.leg_force, rtol=0, atol=1e-8 + 1e-9 * np.abs(b.leg_force).max())
        for key in ("force_source", "stroke_events", "end_stops", "faults_detected", "protective_stop"):
            assert a.info[key] == b.info[key], key


@pytest.mark.parametrize("fidelity", ["rigid-drive", "multibody"])
def test_the_observer_runs_compiled_as_the_reference(model, runs, fidelity):
    compiled = simulate(model, runs, fidelity, engine="compiled")
    reference = simulate(model, runs, fidelity, engine="numpy")
    assert [r.info["engine"] for r in compiled] == ["compiled"] * 3
    assert [r.info["force_source"] for r in compiled] == ["legs", "bushing", "bushing"]
    # multibody: the legs' forces the observer reads are the servo forces, k (motor - leg) with k = 1e10 N/m,
    # whose 1e-16 m round-off of a leg is 1e-6 N; through the observer that is 3e-10 of the estimate's peak
    _same(compiled, reference, 1e-10 if fidelity == "rigid-drive" else 1e-9)
    # the observer drives the run: its compensation is not the bushing-driven run's
    assert np.abs(compiled[0].compensation - compiled[1].compensation).max() > 1e-7
    assert np.abs(compiled[0].internal_force - compiled[1].internal_force).max() > 1.0


def test_the_force_noise_is_the_reference_draw(model, runs):
    """The noise is in the compiled run (drawn from the run's seed as the reference draws it): another
    seed moves the estimate by about the noise's size, and the run with it still agrees with the reference."""
    other = dataclasses.replace(runs[0], sensor_seed=runs[0].sensor_seed + 1)
    compiled = simulate(model, [runs[0], other], engine="compiled")
    moved = np.abs(compiled[0].internal_force_estimate - compiled[1].internal_force_estimate).max()
    assert moved > 1.0
    _same(compiled[1:], simulate(model, [other], engine="numpy"), 1e-10)


def test_a_trip_of_an_observer_driven_run_runs_compiled_as_the_reference(model, runs):
    """A protective-stop limit the observer-driven run's estimate passes (judged over the legs' channel's
    delay): the chain runs it again from the trip along the path clock, the secondary following the
    primary (docs/readings.md §48); the record is the reference's and the compiled engine's."""
    low = dataclasses.replace(model, internal_force_limit=4.0e3)
    auto = simulate(low, runs[:1])
    assert auto[0].info["engine"] == "compiled" and auto[0].info["protective_stop"] is not None
    _same(auto, simulate(low, runs[:1], engine="numpy"), 1e-10)


def test_a_force_reading_the_monitor_refuses_goes_to_the_reference(model, runs):
    """A legs' channel of 6 samples of delay repeats its first reading while its line fills, and the legs'
    force monitor of the reference refuses it as frozen once the commands move (the admittance then reads
    the bushing): the chain flags the same samples and hands the run back."""
    delayed = dataclasses.replace(model, leg_sensor=dataclasses.replace(model.leg_sensor, delay_samples=6))
    noiseless = [dataclasses.replace(runs[0], workpiece_path=runs[0].workpiece_path[:200],
                                     asynchrony=runs[0].asynchrony[:200], sensor_noise=0.0)]
    reference = simulate(delayed, noiseless, engine="numpy")
    assert reference[0].info["faults_detected"][0]["detected_at_s"] == pytest.approx(0.005)
    auto = simulate(delayed, noiseless)
    assert auto[0].info["engine"] == "numpy" and "observer's monitor refuses" in auto[0].info["engine_reason"]
    _same(auto, reference, 1e-10)
