"""Faults of the legs' channels and sensor noise (docs/readings.md §39): each kind injected into a short
run on rigid drives is caught by a monitor that is not told (dropouts within 10 ms), the run stays
finite and under the trip level; a noise-only run raises no alarm; the random campaign draws the same
scenarios from the same seed and judges them."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexalign.design.cell import build_cell
from hexalign.models.faults import CHANNEL_FAULT_KINDS, LegChannelFault
from hexalign.plan import build_plan
from hexalign.verify.campaign import run_specs
from hexalign.verify.fault_campaign import DETECTION_WINDOW, draw_scenarios, run_fault_campaign
from hexalign.verify.faults import FROZEN_SAMPLES
from hexalign.verify.leg_faults import ChannelNoise, residual_threshold
from hexalign.verify.loop import simulate
from hexalign.verify.model import loop_model

START, SAMPLES = 0.3, 420          # the fault's start (s, the legs moving) and the run's length


@pytest.fixture(scope="module")
def short(design, controller):
    """The loop model and a 0.42 s run of condition 6 with admittance (seed 0)."""
    model = loop_model(build_cell(design), controller)
    spec = run_specs(build_plan(design), [6], 1, admittance=(True,))[0]
    spec = dataclasses.replace(spec, workpiece_path=spec.workpiece_path[:SAMPLES], asynchrony=spec.asynchrony[:SAMPLES])
    return model, spec


def _noisy(model, length_m=1e-6, force_n=20.0):
    return dataclasses.replace(model, bushing_sensor=dataclasses.replace(model.bushing_sensor, noise=force_n,
                                                                         second_noise=2.0),
                               leg_sensor=dataclasses.replace(model.leg_sensor, noise=force_n, second_noise=length_m))


FAULTS = [LegChannelFault("leg_length_dropout", START, "secondary", 2, 0.05),
          LegChannelFault("leg_length_stuck", START, "primary", 4, 0.05),
          LegChannelFault("leg_length_drift", START, "secondary", 5, 0.05, 5e-3),
          LegChannelFault("leg_force_dropout", START, "secondary", 1, 0.05),
          LegChannelFault("leg_force_stuck", START, "primary", 6, 0.05)]


@pytest.mark.parametrize("noisy", [False, True], ids=["ideal", "noisy"])
def test_every_leg_channel_fault_is_caught_from_what_the_loop_reads(short, noisy):
    model, spec = short
    model = _noisy(model) if noisy else model
    specs = [dataclasses.replace(spec, label=f.kind, faults=(f,),
                                 force_source="legs" if f.channel == "force" else "bushing") for f in FAULTS]
    records = simulate(model, specs)
    limit = model.internal_force_limit
    for fault, rec in zip(FAULTS, records):
        (event,) = rec.info["faults_detected"]
        assert (event["channel"], event["platform"], event["leg"]) == (f"leg_{fault.channel}", fault.platform, fault.leg)
        latency = event["detected_at_s"] - fault.start
        # dropouts at once; a stuck reading within the frozen count; the drift (5 mm/s) once its bias
        # passes the monitor's threshold (5 um/sample against a few um)
        bound = {"dropout": 0.0, "stuck": (FROZEN_SAMPLES - 1) * model.period}.get(fault.mode)
        if fault.mode == "drift":
            bound = 2 * residual_threshold(model.leg_sensor.second_noise) / fault.rate + model.period
        assert 0 <= latency <= bound + 1e-9, (fault.kind, latency)
        assert latency <= DETECTION_WINDOW or fault.mode != "dropout"
        # cleared once the fault ended; a length reading refused for departing from the model (a drift, a
        # stuck one) is readmitted ANCHOR_SAMPLES = 100 ms later, after this run
        cleared = event["cleared_at_s"]
        if fault.kind in ("leg_length_drift", "leg_length_stuck"):
            assert cleared is None, fault.kind
        else:
            assert cleared == pytest.approx(fault.start + fault.duration), fault.kind
        assert all(np.all(np.isfinite(s)) for s in (rec.internal_force, rec.compensation, rec.leg_error))
        assert rec.info["internal_force_peak_N"] < limit and rec.info["protective_stop"] is None
        assert rec.info["faults_injected"][0]["kind"] == fault.kind


def test_the_controller_reads_the_cylinder_model_while_a_length_reading_is_refused(short):
    """On rigid drives the plant's legs are G(z) itself: a leg whose reading drops out is driven on the
    prediction, so the run is the fault-free run's (to rounding), while the same dropout fed to the
    controller as the last reading held would not be."""
    model, spec = short
    fault = LegChannelFault("leg_length_dropout", START, "secondary", 2, 0.1)
    clean, faulty = simulate(model, [spec, dataclasses.replace(spec, label="faulty", faults=(fault,))])
    np.testing.assert_allclose(faulty.leg_error, clean.leg_error, atol=1e-12)
    np.testing.assert_allclose(faulty.internal_force, clean.internal_force, rtol=0, atol=1e-6)


def test_noise_reaches_the_readings_and_raises_no_alarm(short):
    model, spec = short
    specs = [spec, dataclasses.replace(spec, label="legs", force_source="legs")]
    quiet = simulate(model, specs)
    noisy = simulate(_noisy(model, length_m=2e-6, force_n=50.0), specs)
    for q, n in zip(quiet, noisy):
        assert n.info["faults_detected"] == [] and n.info["protective_stop"] is None
        assert n.info["engine"] == "compiled"       # the noise is drawn outside the chain and fed to it
        # the noise is in what the loop read: the commanded compensation moved by it
        assert np.abs(n.compensation - q.compensation).max() > 0


def test_channel_noise_has_the_declared_std_and_depends_only_on_the_runs_seed():
    stds = np.array([50.0, 2e-6])
    a = ChannelNoise([1, 2], stds, 0)
    draws = np.array([a.add(np.zeros((2, 2))) for _ in range(4000)])
    np.testing.assert_allclose(draws.std(axis=0) / stds, 1.0, atol=0.05)     # 4000 samples: ~1 % standard error
    alone = ChannelNoise([2], stds, 0)
    np.testing.assert_array_equal(draws[:3, 1], [alone.add(np.zeros((1, 2)))[0] for _ in range(3)])
    assert not ChannelNoise([1], np.zeros(2), 0).on


def test_the_random_campaign_draws_from_its_seed_and_judges_every_scenario(design, controller):
    plan = build_plan(design)
    one, again, other = (draw_scenarios(plan, 40, s) for s in (5, 5, 6))
    assert one == again and one != other
    assert {s.fault.kind for s in one} == set(CHANNEL_FAULT_KINDS)
    assert all(0 < s.fault.start < plan.motion_time and s.condition in plan.condition_ids for s in one)
    # a short plan (0.5 s motion) keeps the runs cheap
    short = dataclasses.replace(plan, duration=0.45, motion_time=0.4)
    model = loop_model(build_cell(design), controller)
    result = run_fault_campaign(model, short, 3, seed=2)
    assert sum(r["runs"] for r in result.rows) == 3 == len(result.scenarios)
    assert all(o["detected"] and o["false_alarms"] == 0 and not o["non_finite"] for o in result.scenarios)
    data = result.to_dict()
    assert data["schema"] == "hexalign.fault_campaign/1" and data["survived"] is result.survived
    assert any(line.split()[0] == result.rows[0]["kind"] for line in result.lines()[2:])


def test_a_run_blind_to_its_force_for_more_than_the_limit_stops(short):
    """A bushing dropout of 300 ms: the compensation is held and the stop cannot see the force, so after
    BLIND_LIMIT the run trips the protective stop; one of BLIND_LIMIT exactly goes on (docs/readings.md §39)."""
    from hexalign.models.faults import SensorFault  # noqa: PLC0415
    from hexalign.verify.leg_faults import BLIND_LIMIT  # noqa: PLC0415

    model, spec = short
    start = 0.1
    long_, limit_ = (dataclasses.replace(spec, label=f"{d}", faults=(SensorFault("force_sensor_dropout", start, d),))
                     for d in (0.3, BLIND_LIMIT))
    stopped, going = simulate(model, [long_, limit_])
    stop = stopped.info["protective_stop"]
    # refused from sample 100 (0.1 s) on: the 101st refused sample, at 0.2 s, is more than BLIND_LIMIT
    assert stop["tripped_at_s"] == pytest.approx(start + BLIND_LIMIT) and "refused for 101 ms" in stop["reason"]
    assert stopped.info["internal_force_peak_N"] < model.internal_force_limit
    assert going.info["protective_stop"] is None


def test_a_drift_below_the_threshold_is_not_seeable_and_the_campaign_says_so(short):
    """A drift whose whole bias (rate x duration) stays below the length monitor's threshold never departs
    from the model by more than a healthy leg may: the loop does not see it (run here: no detection), and
    the campaign counts it as not seeable rather than missed. Twice the bias at the same rate is seen."""
    from hexalign.verify.fault_campaign import Scenario, below_threshold, judge  # noqa: PLC0415

    model, spec = _noisy(short[0]), short[1]
    threshold = residual_threshold(model.leg_sensor.second_noise)
    rate = 2e-3                                                  # m/s
    faint = LegChannelFault("leg_length_drift", START, "primary", 2, 0.5 * threshold / rate, rate)
    seen = LegChannelFault("leg_length_drift", START, "primary", 2, 4.0 * threshold / rate, rate)
    assert below_threshold(faint, threshold) and not below_threshold(seen, threshold)
    for fault, visible in ((faint, False), (seen, True)):
        record = simulate(model, [dataclasses.replace(spec, faults=(fault,))])[0]
        outcome = judge(Scenario(fault, 6, 0), record, threshold=threshold)
        assert outcome["detected"] is visible and outcome["below_threshold"] is not visible
