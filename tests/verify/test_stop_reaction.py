"""The protective stop's reaction (docs/readings.md §38): after the trip the secondary follows the primary's
measured pose, and the trip judges the reading predicted over the channel's delay. The bound is the design
file's own trip level (``[acceptance] internal_force_limit_N``, read from the file, not from the model)."""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest

from hexalign.design.cell import build_cell
from hexalign.design.spec import BASELINE
from hexalign.plan import build_plan
from hexalign.verify.campaign import run_specs
from hexalign.verify.faults import LegJam
from hexalign.verify.loop import simulate
from hexalign.verify.model import loop_model

TRIP_N = tomllib.loads(BASELINE.read_text())["acceptance"]["internal_force_limit_N"]


def _magnitude(record) -> np.ndarray:
    return np.linalg.norm(record.internal_force[:, :3], axis=1)


@pytest.fixture(scope="module")
def setting(design, controller):
    model = loop_model(build_cell(design), controller)
    spec = run_specs(build_plan(design), [6], 1, admittance=(True,))[0]
    return model, spec


def _cut(spec, samples: int):
    return dataclasses.replace(spec, workpiece_path=spec.workpiece_path[:samples], asynchrony=spec.asynchrony[:samples])


@pytest.fixture(scope="module")
def primary_jam(setting):
    """Condition 6, rigid drives, primary leg 3 jammed at 1.5 s, cut at 1.7 s."""
    model, spec = setting
    return model, simulate(dataclasses.replace(model, faults=(LegJam(1.5, "primary", 3),)), [_cut(spec, 1700)])[0]


def test_a_jammed_primary_leg_is_relieved_after_the_trip(primary_jam):
    """The secondary used to follow its plan while the welded part tilted with the primary: 4.4e5 N (5.5x),
    held at rest. Following the primary's measured pose, the force falls from the trip on: below 1.5x within
    the stop's ramp (20 ms) and below 0.25x at rest."""
    model, record = primary_jam
    stop = record.info["protective_stop"]
    assert stop is not None and 1.5 < stop["tripped_at_s"] <= 1.502
    force = _magnitude(record)
    k_trip = round(stop["tripped_at_s"] / model.period)
    ramp = round(model.protective_stop_time / model.period)
    assert force[k_trip + ramp:].max() <= 1.5 * TRIP_N
    assert force[k_trip:].max() < 3 * TRIP_N                    # never the 5.5x of the secondary on its plan
    # the jammed leg's departure is followed at once (not low-passed, as the legs' small departures are):
    # from the trip on the force never exceeds what the jam itself put there (low-passed, it grew to 2.9x)
    assert force[k_trip + 1:].max() <= 1.01 * force[k_trip]
    assert force[-50:].max() < 0.25 * TRIP_N                   # at rest the secondary sits where the part is


@pytest.mark.xfail(strict=True, reason="not reached: the first samples after a rigid-drive jam (the bushing's "
                   "damping against the frozen leg's instantly stopped rate) are ~2x the trip level before the "
                   "secondary's legs can follow (docs/readings.md §38)")
def test_a_jammed_primary_leg_stays_within_one_and_a_half_trip_levels(primary_jam):
    _, record = primary_jam
    assert _magnitude(record).max() <= 1.5 * TRIP_N


def test_a_loop_unstable_by_itself_is_stopped_before_its_force_grows(setting):
    """30 samples of bushing delay, no prediction: the loop oscillates through its admittance. The stop read
    the 30 ms old force and tripped at 2.153 s with 3.4e5 N (4.3x) already reached; judged on the reading
    predicted over the delay, it trips before, and the whole run stays within 1.5x."""
    model, spec = setting
    delayed = dataclasses.replace(model, bushing_sensor=dataclasses.replace(model.bushing_sensor, delay_samples=30),
                                  wrench_prediction=False)
    record = simulate(delayed, [_cut(spec, 2300)])[0]
    assert record.info["protective_stop"] is not None
    assert _magnitude(record).max() <= 1.5 * TRIP_N
    assert np.all(np.isfinite(record.internal_force))


def test_a_healthy_run_does_not_trip(setting):
    model, spec = setting
    for healthy in (model, dataclasses.replace(model, bushing_sensor=dataclasses.replace(
            model.bushing_sensor, delay_samples=3), wrench_prediction=True)):
        record = simulate(healthy, [spec])[0]
        assert record.info["protective_stop"] is None
        assert _magnitude(record).max() < TRIP_N


def test_a_trip_in_a_healthy_loop_is_safe(setting):
    """A limit below the healthy run's own force (2e4 N; its peak is ~3.4e4 N) trips a loop with nothing wrong
    (near 2 s; the run is cut at 2.3 s): the reaction itself must not squeeze the part, and the platforms come
    to rest."""
    model, spec = setting
    limit = 2.0e4
    record = simulate(dataclasses.replace(model, internal_force_limit=limit), [_cut(spec, 2300)])[0]
    stop = record.info["protective_stop"]
    assert stop is not None and stop["at_rest_at_s"] is not None
    assert _magnitude(record).max() <= 1.5 * limit
    assert np.abs(np.diff(record.workpiece_pose[-100:], axis=0)).max() < 1e-9


def test_the_multibody_follower_comes_to_rest(setting, design):
    """Condition 8 on the multibody plant, the bushing reading lost at 0.974 s for 312 ms: the stop trips
    after 100 ms blind. Following every micrometre of the primary's compliant legs closed a loop through
    them that rang at 77 Hz: 0.86-0.97x the trip level in every 0.5 s window after the trip, and the length
    monitor refused primary legs 5 and 6 again and again. At rest the part carries its planned load only:
    from 0.5 s after the trip the internal force stays below 5 % of the trip level (a resting part's is
    about 0.2 %), and no length reading is refused."""
    from hexalign.verify.faults import SensorFault  # noqa: PLC0415

    model, _ = setting
    spec = _cut(run_specs(build_plan(design), [8], 1, admittance=(True,))[0], 2100)
    blind = dataclasses.replace(model, faults=(SensorFault("force_sensor_dropout", 0.974, 0.312),))
    record = simulate(blind, [spec], "multibody")[0]
    stop = record.info["protective_stop"]
    assert stop is not None and 1.07 < stop["tripped_at_s"] < 1.08
    k_trip = round(stop["tripped_at_s"] / model.period)
    assert _magnitude(record)[k_trip + 500:].max() < 0.05 * TRIP_N
    assert not [d for d in record.info["faults_detected"] if d.get("channel") == "leg_length"]
