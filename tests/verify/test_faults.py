"""Faults of the bushing channel: injected into the headline run, caught by the loop's monitor
(which is not told), the compensation held, the run judged against the specs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexalign.design.cell import build_cell
from hexalign.plan import build_plan
from hexalign.verify.campaign import RunSummary, run_specs
from hexalign.verify.faults import FROZEN_SAMPLES, MOTION_RESOLUTION, ChannelMonitor, SensorFault
from hexalign.verify.loop import simulate
from hexalign.verify.metrics import final_pose_error, mean_abs_internal, suppression
from hexalign.verify.model import loop_model


@pytest.mark.parametrize("kind", ["force_sensor_dropout", "force_sensor_stuck"])
def test_a_100_ms_fault_at_1_5_s_is_caught_and_the_cell_stays_in_spec(design, controller, kind):
    model = loop_model(build_cell(design), controller)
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
    """Equal readings of a cell at rest are valid; while it moves, 5 equal readings are not."""
    monitor = ChannelMonitor(1, 1e-3)
    rest, still, moving = np.zeros((1, 6)), np.array([False]), np.array([True])
    assert all(monitor.update(k, rest, moving=still)[0] for k in range(20))
    live = [rest + k for k in range(3)] + [rest + 2] * (FROZEN_SAMPLES + 2) + [rest + 9]
    valid = [monitor.update(20 + k, r, moving=moving)[0] for k, r in enumerate(live)]
    # the repeated value first appears at index 2; its FROZEN_SAMPLES-th copy (index 6) is refused
    assert valid == [True] * (1 + FROZEN_SAMPLES) + [False] * 4 + [True]
    assert monitor.events[0][0]["detected"].startswith("frozen") and monitor.events[0][0]["cleared_at_s"] is not None


def test_a_reading_stuck_from_the_start_is_caught_once_the_cell_moves(design, controller):
    model = dataclasses.replace(loop_model(build_cell(design), controller),
                                faults=(SensorFault("force_sensor_stuck", 0.0, 0.1),))
    spec = run_specs(build_plan(design), [6], 1, admittance=(True,))[0]
    spec = dataclasses.replace(spec, workpiece_path=spec.workpiece_path[:400], asynchrony=spec.asynchrony[:400])
    (run,) = simulate(model, [spec])
    (event,) = run.info["faults_detected"]
    # the plan moves from the first sample on; the stuck value is seen FROZEN_SAMPLES times by sample 4
    assert event["detected_at_s"] == pytest.approx((FROZEN_SAMPLES - 1) * model.period)
    assert event["cleared_at_s"] == pytest.approx(0.1)         # within BLIND_LIMIT: no stop


def _settled_run(design, controller, engine, faults=()):
    """Condition 1 without asynchrony or drift, with admittance: the cell comes to rest before 3.5 s."""
    model = dataclasses.replace(loop_model(build_cell(design), controller), faults=faults)
    spec = run_specs(build_plan(design), [1], 1, admittance=(True,))[0]
    spec = dataclasses.replace(spec, asynchrony=0 * spec.asynchrony, drift=None)
    (run,) = simulate(model, [spec], engine=engine)
    tail = slice(int(round(3.5 / model.period)), None)
    # the premise, with a tolerance: the legs and the compensation have settled to far below a nanometre
    # per sample over the last half second
    for series in (run.leg_error[tail], run.compensation[tail]):
        assert np.abs(np.diff(series, axis=0)).max() < MOTION_RESOLUTION
    return run


def test_a_settled_cell_with_a_constant_reading_raises_no_alarm(design, controller):
    """After the motion the cell is at rest; a bushing reading that then repeats exactly is rest, not a
    fault. The repeat is built, not hoped for: the reading is held from 3.5 s on (a stuck channel), so it
    repeats bit for bit on every machine, whether the settled loop's own rounding stays put or dithers
    in the last bit. The same hold while the cell moves is caught (the tests above)."""
    run = _settled_run(design, controller, "numpy", (SensorFault("force_sensor_stuck", 3.5, 1.0),))
    assert run.info["faults_detected"] == []


def test_a_run_driven_by_the_leg_observer_does_not_read_the_faulty_bushing(design, controller):
    model = dataclasses.replace(loop_model(build_cell(design), controller),
                                faults=(SensorFault("force_sensor_dropout", 0.1, 0.05),))
    n = 300
    spec = dataclasses.replace(run_specs(build_plan(design), [6], 1)[0], drift=None)
    spec = dataclasses.replace(spec, workpiece_path=spec.workpiece_path[:n], asynchrony=spec.asynchrony[:n])
    legs = dataclasses.replace(spec, label="legs", force_source="legs")
    by_legs, by_bushing = simulate(model, [legs, spec])
    assert by_legs.info["faults_detected"] == [] and np.all(np.isfinite(by_legs.compensation))
    assert [e["detected_at_s"] for e in by_bushing.info["faults_detected"]] == [pytest.approx(0.1)]


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_a_delayed_channel_filling_its_line_is_not_called_frozen(design, controller, engine):
    """With a delay of 6 samples the channel's first 7 readings are the first sample repeated (the line
    fills); the monitor used to call that frozen and hold the admittance in every run. A reading stuck
    from the start is still caught, as soon as the line has filled and the stuck value repeats."""
    from hexalign.models.sensors import SensorSpec

    delay = 6
    model = dataclasses.replace(loop_model(build_cell(design), controller), bushing_sensor=SensorSpec(0, float("inf"), delay))
    spec = run_specs(build_plan(design), [6], 1, admittance=(True,))[0]
    spec = dataclasses.replace(spec, workpiece_path=spec.workpiece_path[:400], asynchrony=spec.asynchrony[:400])
    (run,) = simulate(model, [spec], engine=engine)
    assert run.info["faults_detected"] == []
    assert run.info["engine"] == engine               # the compiled chain did not hand the run back
    stuck = dataclasses.replace(model, faults=(SensorFault("force_sensor_stuck", 0.0, 0.2),))
    (run,) = simulate(stuck, [spec], engine="numpy")
    (event,) = run.info["faults_detected"]
    assert event["detected_at_s"] == pytest.approx((delay + FROZEN_SAMPLES - 1) * model.period)
