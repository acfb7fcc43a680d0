"""Faults of the bushing channel: injected into the headline run, caught by the loop's monitor
(which is not told), the compensation held, the run judged against the specs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexalign.design.cell import build_cell, build_plan
from hexalign.verify.campaign import RunSummary, run_specs
from hexalign.verify.faults import FROZEN_SAMPLES, ChannelMonitor, SensorFault
from hexalign.verify.loop import simulate
from hexalign.verify.metrics import final_pose_error, mean_abs_internal, suppression


@pytest.mark.parametrize("kind", ["force_sensor_dropout", "force_sensor_stuck"])
def test_a_100_ms_fault_at_1_5_s_is_caught_and_the_cell_stays_in_spec(design, controller, kind):
    model = build_cell(design).loop_model(controller)
    faulty = dataclasses.replace(model, faults=(SensorFault(kind, 1.5, 0.1),))
    with_adm, without = simulate(faulty, run_specs(build_plan(design), [6], 1))
    events = with_adm.info["faults_detected"]
    assert len(events) == 1 and events[0]["reaction"] == "admittance compensation held"
    lag = 0 if kind == "force_sensor_dropout" else FROZEN_SAMPLES - 1       # samples to recognise it
    assert events[0]["detected_at_s"] == pytest.approx(1.5 + lag * model.period)
    assert events[0]["cleared_at_s"] == pytest.approx(1.6)
    k0, k1 = round(events[0]["detected_at_s"] / model.period), round(1.6 / model.period)
    # held: the compensation does not move while the reading is invalid
    np.testing.assert_array_equal(with_adm.compensation[k0 + 1:k1 + 1], np.tile(with_adm.compensation[k0 + 1], (k1 - k0, 1)))
    for record in (with_adm, without):
        for series in (record.compensation, record.internal_force, record.workpiece_pose, record.leg_error):
            assert np.all(np.isfinite(series))
    spec = design.acceptance
    assert np.all(suppression(mean_abs_internal(with_adm), mean_abs_internal(without)) >= spec.suppression)
    err = final_pose_error(with_adm)
    assert np.all(np.abs(err[:3]) <= spec.position) and np.all(np.abs(err[3:]) <= spec.orientation)
    assert RunSummary.of(with_adm, True).to_dict()["faults_detected"] == events


def test_the_monitor_does_not_call_a_cell_at_rest_frozen():
    """Equal readings before the channel has ever varied (a cell at rest) are valid; after it has, 5 are not."""
    monitor = ChannelMonitor(1, 1e-3)
    rest = np.zeros((1, 6))
    assert all(monitor.update(k, rest)[0] for k in range(20))
    live = [rest + k for k in range(3)] + [rest + 2] * (FROZEN_SAMPLES + 2) + [rest + 9]
    valid = [monitor.update(20 + k, r)[0] for k, r in enumerate(live)]
    # the repeated value first appears at index 2; its FROZEN_SAMPLES-th copy (index 6) is refused
    assert valid == [True] * (1 + FROZEN_SAMPLES) + [False] * 4 + [True]
    assert monitor.events[0][0]["detected"].startswith("frozen") and monitor.events[0][0]["cleared_at_s"] is not None


def test_a_run_driven_by_the_leg_observer_does_not_read_the_faulty_bushing(design, controller):
    model = dataclasses.replace(build_cell(design).loop_model(controller),
                                faults=(SensorFault("force_sensor_dropout", 0.1, 0.05),))
    n = 300
    spec = dataclasses.replace(run_specs(build_plan(design), [6], 1)[0], drift=None)
    spec = dataclasses.replace(spec, workpiece_path=spec.workpiece_path[:n], asynchrony=spec.asynchrony[:n])
    legs = dataclasses.replace(spec, label="legs", force_source="legs")
    by_legs, by_bushing = simulate(model, [legs, spec])
    assert by_legs.info["faults_detected"] == [] and np.all(np.isfinite(by_legs.compensation))
    assert [e["detected_at_s"] for e in by_bushing.info["faults_detected"]] == [pytest.approx(0.1)]
