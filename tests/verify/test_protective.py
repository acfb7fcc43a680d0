"""A jammed cylinder and the protective stop: the internal force bounded, both platforms at rest on
their paths where the clock's ramp says, the jammed drive still."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexalign import load_design
from hexalign.design.cell import build_cell
from hexalign.design.spec import BASELINE
from hexalign.plan import build_plan
from hexalign.models.kinematics import inverse_kinematics
from hexalign.verify.campaign import RunSummary, run_specs
from hexalign.verify.faults import LegJam, jammed_drives
from hexalign.verify.loop import simulate
from hexalign.verify.protective import PathClock, at_path_time
from hexalign.verify.model import loop_model

LIMIT = 8.0e4


def test_the_clock_ramps_to_rest_after_the_trip():
    clock = PathClock(2, 1e-3, LIMIT, 0.02, np.array([True, True]))
    for k in range(100):
        force = np.zeros((2, 6))
        force[0, 1] = LIMIT * 1.01 if k == 40 else 0.0      # run 0 trips at sample 40, run 1 never
        clock.judge(k, force, np.array([True, True]))
        clock.advance(k)
    n = 20                                                  # periods of the ramp
    # path time at rest: 40 samples, then the trip sample's full step, then rates 1 - j/n, j = 1..n
    assert clock.tau[0] == pytest.approx(40 + 1 + (n - 1) / 2)
    assert clock.tau[1] == 100 and not clock.stopping[1]
    stop = clock.stops[0]
    assert stop["tripped_at_s"] == pytest.approx(0.040) and stop["at_rest_at_s"] == pytest.approx(0.060)
    plan = np.arange(10.0).reshape(5, 1, 2).repeat(2, axis=1)          # (N, R, 2)
    np.testing.assert_allclose(at_path_time(plan, np.array([1.25, 9.0])), [[2.5, 3.5], [8.0, 9.0]])


def test_an_invalid_reading_or_an_unwatched_run_never_trips():
    clock = PathClock(2, 1e-3, LIMIT, 0.02, np.array([True, False]))
    force = np.full((2, 6), 2 * LIMIT)
    clock.judge(0, force, np.array([False, True]))
    assert not np.any(clock.stopping)


@pytest.fixture(scope="module")
def jam_runs(design, controller):
    """Condition 6 with admittance, cut to 2.0 s, secondary leg 3 jammed at 1.5 s: with the
    design's protective stop, and with the function off."""
    model = loop_model(build_cell(design), controller)
    assert model.internal_force_limit == LIMIT
    spec = run_specs(build_plan(design), [6], 1, admittance=(True,))[0]
    spec = dataclasses.replace(spec, workpiece_path=spec.workpiece_path[:2001], asynchrony=spec.asynchrony[:2001])
    jam = (LegJam(1.5, "secondary", 3),)
    stopped = simulate(dataclasses.replace(model, faults=jam), [spec])[0]
    unguarded = simulate(dataclasses.replace(model, faults=jam, internal_force_limit=None), [spec])[0]
    return model, spec, stopped, unguarded


def test_a_jammed_secondary_leg_trips_the_stop_and_the_force_stays_bounded(jam_runs):
    model, spec, stopped, unguarded = jam_runs
    stop = stopped.info["protective_stop"]
    assert stop is not None and "above the limit" in stop["reason"]
    assert 1.5 < stop["tripped_at_s"] < 1.6
    assert stop["at_rest_at_s"] == pytest.approx(stop["tripped_at_s"] + 0.020)
    peak = np.linalg.norm(stopped.internal_force[:, :3], axis=1).max()
    assert stopped.info["internal_force_peak_N"] == pytest.approx(peak)
    assert LIMIT < peak <= 1.5 * LIMIT
    # without the stop the same jam squeezes the part far harder
    assert unguarded.info["protective_stop"] is None
    assert np.linalg.norm(unguarded.internal_force[:, :3], axis=1).max() > 3 * LIMIT
    summary = RunSummary.of(stopped, True).to_dict()
    assert summary["protective_stop"] == stop and summary["internal_force_limit_N"] == LIMIT
    assert summary["faults_injected"] == [{"start_s": 1.5, "platform": "secondary", "leg": 3, "duration_s": None,
                                           "kind": "leg_jam"}]


def test_the_platforms_rest_on_their_paths_and_the_jammed_drive_is_still(jam_runs, geometry, workpiece):
    model, spec, stopped, _ = jam_runs
    stop = stopped.info["protective_stop"]
    k_trip = round(stop["tripped_at_s"] / model.period)
    tau_rest = k_trip + 1 + (round(model.protective_stop_time / model.period) - 1) / 2
    planned = at_path_time(spec.workpiece_path[:, None, :], np.array([tau_rest]))[0]
    # the primary settles at its plan frozen at the rest path time (to the loop's static error,
    # ~2 um here); one sample of path time is ~60 um at this speed
    speed = np.abs(np.diff(spec.workpiece_path[:, :3], axis=0))[k_trip].max()
    final = stopped.workpiece_pose[-1]
    assert np.abs(final[:3] - planned[:3]).max() < 0.25 * speed
    assert np.abs(stopped.workpiece_pose[-200:] - final).max() < 1e-6        # at rest
    # the jammed drive: its leg length (IK of the secondary's pose) is the same from 1.5 s on
    k_jam = round(1.5 / model.period)
    legs = inverse_kinematics(geometry, stopped.secondary_pose[k_jam + 1:])[:, 2]
    assert np.ptp(legs) < 1e-6
    assert jammed_drives((LegJam(1.5, "secondary", 3),), 1.4) is None


def test_the_designs_stop_time_is_the_time_to_rest(controller, tmp_path):
    """A design file with a non-default ``[simulation] protective_stop_time_s`` (0.05 s; the shipped
    designs keep the default 0.02 s) and the jam as a ``[[faults]]`` table (a 1.2 s run, the motion in
    1 s, secondary leg 3 jammed at 0.5 s): the run comes to rest 50 ms after its trip, at the path
    time the clock's 50-period ramp reaches (from the file's number, not the model's), with a larger
    force peak than the default's faster stop gives."""
    text = BASELINE.read_text()
    short = {"protective_stop_time_s = 0.02": "protective_stop_time_s = STOP", "duration_s = 4.0": "duration_s = 1.2",
             "motion_time_s = 3.0": "motion_time_s = 1.0", "time_s = 2.0": "time_s = 1.0"}
    for old, new in short.items():
        assert text.count(old) == 1, old
        text = text.replace(old, new)
    jam = '\n[[faults]]\nkind = "leg_jam"\nstart_s = 0.5\nplatform = "secondary"\nleg = 3\n'
    peaks, stops = {}, {}
    for stop_time in (0.02, 0.05):
        path = tmp_path / f"stop_{stop_time}.toml"
        path.write_text(text.replace("= STOP", f"= {stop_time}") + jam)
        design = load_design(path)
        spec = run_specs(build_plan(design), [6], 1, admittance=(True,))[0]
        record = simulate(loop_model(build_cell(design), controller), [spec])[0]
        stops[stop_time], peaks[stop_time] = record.info["protective_stop"], record.info["internal_force_peak_N"]
    stop = stops[0.05]
    assert stop is not None and 0.5 < stop["tripped_at_s"] < 0.6
    assert stop["tripped_at_s"] == pytest.approx(stops[0.02]["tripped_at_s"])    # the same trip
    assert stop["at_rest_at_s"] - stop["tripped_at_s"] == pytest.approx(0.05)
    assert stops[0.02]["at_rest_at_s"] - stops[0.02]["tripped_at_s"] == pytest.approx(0.02)
    # the platforms rest on their paths where the 50-period ramp leaves the path clock
    period = 1e-3
    k_trip = round(stop["tripped_at_s"] / period)
    tau_rest = k_trip + 1 + (round(0.05 / period) - 1) / 2
    planned = at_path_time(spec.workpiece_path[:, None, :], np.array([tau_rest]))[0]
    speed = np.abs(np.diff(spec.workpiece_path[:, :3], axis=0))[k_trip].max()
    assert np.abs(record.workpiece_pose[-1, :3] - planned[:3]).max() < 0.25 * speed
    # the slower stop lets the jam squeeze the part longer
    assert peaks[0.05] > peaks[0.02]
