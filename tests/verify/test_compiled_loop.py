"""The compiled loop against the numpy reference loop (verify.loop._simulate_reference), on both plants:
the same records to round-off, and the reference taking over where an event needs it."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexalign.design.cell import build_cell
from hexalign.plan import build_plan
from hexalign.verify import plants
from hexalign.verify.campaign import RunSummary, run_specs
from hexalign.verify.faults import LegJam, SensorFault
from hexalign.verify.loop import LoopError, simulate
from hexalign.verify.model import loop_model


@pytest.fixture(scope="module")
def model(design, controller):
    return loop_model(build_cell(design), controller)


def _same(compiled, reference, pose_atol=1e-12, force_rtol=1e-10, length_atol=1e-12, leg_force_rtol=1e-9):
    for a, b in zip(compiled, reference):
        assert a.label == b.label
        np.testing.assert_allclose(a.workpiece_pose, b.workpiece_pose, rtol=0, atol=pose_atol)
        np.testing.assert_allclose(a.secondary_pose, b.secondary_pose, rtol=0, atol=pose_atol)
        np.testing.assert_allclose(a.leg_error, b.leg_error, rtol=0, atol=length_atol)
        np.testing.assert_allclose(a.compensation, b.compensation, rtol=0, atol=length_atol)
        scale = np.abs(b.internal_force).max()
        np.testing.assert_allclose(a.internal_force, b.internal_force, rtol=0, atol=force_rtol * scale)
        np.testing.assert_allclose(a.bushing_wrench, b.bushing_wrench, rtol=0, atol=force_rtol * scale)
        # the servo forces are k (motor - leg) with k = 1e10 N/m: a 1e-16 m round-off of the leg is 1e-6 N
        np.testing.assert_allclose(a.leg_force, b.leg_force, rtol=0,
                                   atol=1e-8 + leg_force_rtol * np.abs(b.leg_force).max())
        for key in ("stroke_events", "end_stops", "faults_detected", "protective_stop"):
            assert a.info[key] == b.info[key], key
        assert a.info["internal_force_peak_N"] == pytest.approx(b.info["internal_force_peak_N"], rel=force_rtol)


@pytest.mark.parametrize("fidelity", ["rigid-drive", "multibody"])
def test_condition_1_with_end_stops_and_drift(model, design, fidelity, monkeypatch):
    """Condition 1 over 4 s on both plants: the run with admittance under its drift schedule, the run
    without on the secondary's retracted stops (hundreds of leg-periods). On rigid drives the
    reference observes in numpy (observe_reference), so that it shares no code with the chain's
    observation."""
    specs = run_specs(build_plan(design), [1], 1)
    assert specs[0].drift is not None
    compiled = simulate(model, specs, fidelity, engine="compiled")
    monkeypatch.setattr(plants.RigidDrivePlant, "observe", plants.RigidDrivePlant.observe_reference)
    reference = simulate(model, specs, fidelity, engine="numpy")
    assert [r.info["fidelity"] for r in compiled] == [fidelity] * 2
    assert [r.info["engine"] for r in compiled] == ["compiled", "compiled"]     # no event sent it back
    assert compiled[1].info["stroke_events"] > 100            # the stops are exercised
    _same(compiled, reference)


def test_a_delayed_bushing_channel(model, design):
    specs = [dataclasses.replace(s, workpiece_path=s.workpiece_path[:800], asynchrony=s.asynchrony[:800])
             for s in run_specs(build_plan(design), [6], 1)]
    delayed = dataclasses.replace(model, bushing_sensor=dataclasses.replace(model.bushing_sensor, delay_samples=2))
    compiled = simulate(delayed, specs, engine="compiled")
    assert [r.info["engine"] for r in compiled] == ["compiled", "compiled"]     # no event sent it back
    _same(compiled, simulate(delayed, specs, engine="numpy"))
    # the delay matters: without it the records differ
    plain = simulate(model, specs, engine="compiled")
    assert np.abs(plain[0].compensation - simulate(delayed, specs, engine="compiled")[0].compensation).max() > 1e-7


def _cut(design, samples):
    return [dataclasses.replace(s, workpiece_path=s.workpiece_path[:samples], asynchrony=s.asynchrony[:samples])
            for s in run_specs(build_plan(design), [6], 1)]


@pytest.mark.parametrize("delay", [0, 2])
def test_a_protective_stop_runs_compiled_as_the_reference(model, design, delay):
    """A limit the run with admittance passes (judged, with a delayed channel, on the reading predicted
    over the delay): the chain runs it again from the trip along the path clock's ramp, the secondary
    following the primary (docs/readings.md §48); the record is the reference's, every channel, and says
    the compiled engine made it. The trip's sample, its reason and the clock's rest are the reference's."""
    specs = _cut(design, 900)
    low_limit = dataclasses.replace(model, internal_force_limit=1.2e4,
                                    bushing_sensor=dataclasses.replace(model.bushing_sensor, delay_samples=delay))
    auto = simulate(low_limit, specs)
    reference = simulate(low_limit, specs, engine="numpy")
    assert [r.info["engine"] for r in auto] == ["compiled", "compiled"]
    assert reference[0].info["protective_stop"] is not None and auto[1].info["protective_stop"] is None
    assert RunSummary.of(auto[0], True)._payload()["engine"] == "compiled"        # what a run's JSON says
    _same(auto, reference, pose_atol=1e-11)
    # the stop matters: the run's compensation and the secondary's poses after the trip are not the free run's
    free = simulate(model, specs[:1])[0]
    after = int(round(reference[0].info["protective_stop"]["tripped_at_s"] / model.period)) + 1
    assert np.abs(auto[0].compensation[after:]).max() == 0.0 < np.abs(free.compensation[after:]).max()


def test_a_trip_with_drives_held_on_a_stop_counts_their_periods_as_the_reference(model, design):
    """A stroke window [0, 0.1] m that binds at the trip (a 0.4 mm leg step holds drives on the retracted stop,
    their commands before the follower below the window, the followed ones inside it): the compiled run's
    end-stop log counts each such period once, as the reference's (which notes a held drive once a period):
    the same stroke events, and each touch's periods, first and last time (a review found one more period per
    held leg: 901 periods in a 900-sample run)."""
    specs = [dataclasses.replace(s, leg_step=np.full((900, 12), 4e-4)) for s in _cut(design, 900)][:1]
    tight = dataclasses.replace(
        model, internal_force_limit=1.2e4,
        geometry=dataclasses.replace(model.geometry, stroke_min=0.0, stroke_max=0.1),
        secondary_geometry=dataclasses.replace(model.secondary_geometry, stroke_min=0.0, stroke_max=0.1))
    auto, = simulate(tight, specs)
    reference, = simulate(tight, specs, engine="numpy")
    assert auto.info["engine"] == "compiled" and reference.info["protective_stop"] is not None
    assert auto.info["stroke_events"] == reference.info["stroke_events"] > 0
    assert len(auto.info["end_stops"]) == len(reference.info["end_stops"])
    for a, b in zip(auto.info["end_stops"], reference.info["end_stops"]):
        assert {k: v for k, v in a.items() if k != "command_beyond_mm"} == \
            {k: v for k, v in b.items() if k != "command_beyond_mm"}
        assert a["command_beyond_mm"] == pytest.approx(b["command_beyond_mm"], rel=1e-9, abs=1e-9)


def test_a_shared_impedance_trip_runs_compiled_as_the_reference(design, controller):
    """Shared impedance: after the trip the secondary's compensation is dropped but the primary keeps its
    yield, both admittances held from the trip's sample on; in the chain as in the reference."""
    shared = dataclasses.replace(design, admittance=dataclasses.replace(design.admittance, mode="shared"))
    model = dataclasses.replace(loop_model(build_cell(shared), controller), internal_force_limit=1.0e4)
    specs = [dataclasses.replace(s, workpiece_path=s.workpiece_path[:900], asynchrony=s.asynchrony[:900])
             for s in run_specs(build_plan(shared), [6], 1)]
    auto = simulate(model, specs)
    reference = simulate(model, specs, engine="numpy")
    assert [r.info["engine"] for r in auto] == ["compiled", "compiled"]
    assert reference[0].info["protective_stop"] is not None
    _same(auto, reference)


def test_a_jammed_primary_leg_is_followed_compiled_as_the_reference(model, design):
    """A primary leg jammed at 0.5 s: the trip, then the secondary follows the primary whose jammed leg
    departs from G(z) by millimetres (passed at once, beyond FAST_DEPARTURE), in the chain as in the
    reference. The follower's FK (here and there) stops within its 1e-12 m leg-length tolerance from
    different iterates: poses to 1e-12 m, and through the bushing's stiffness the forces to 1e-9."""
    specs = _cut(design, 700)
    jammed = dataclasses.replace(model, faults=(LegJam(0.5, "primary", 3),))
    auto = simulate(jammed, specs)
    reference = simulate(jammed, specs, engine="numpy")
    assert [r.info["engine"] for r in auto] == ["compiled", "compiled"]
    assert reference[0].info["protective_stop"] is not None
    _same(auto, reference, pose_atol=1e-12, force_rtol=1e-9, length_atol=1e-11)


def test_what_the_chain_does_not_cover_is_refused_or_referred(model, design):
    specs = run_specs(build_plan(design), [6], 1)
    overlapping = (SensorFault("force_sensor_dropout", 1.0, 0.1), SensorFault("force_sensor_stuck", 1.05, 0.1))
    faulty = dataclasses.replace(model, faults=overlapping)
    with pytest.raises(LoopError, match="engine 'compiled' does not cover these runs: sensor faults whose windows overlap"):
        simulate(faulty, specs, engine="compiled")
    with pytest.raises(LoopError, match="multibody-pinocchio plant has no compiled step"):   # no chain there
        simulate(model, specs, "multibody-pinocchio", engine="compiled")
    # auto: the numpy loop runs them, and each record says why
    assert simulate(faulty, specs)[0].info["engine_reason"].startswith("sensor faults whose windows overlap")
    with pytest.raises(LoopError, match="engine must be one of"):
        simulate(model, specs, engine="jit")


@pytest.mark.parametrize("fidelity", ["rigid-drive", "multibody"])
def test_faults_the_monitor_and_a_jam_run_compiled_as_the_reference(model, design, fidelity):
    """The channel's dropout and stuck reading (the monitor holds the compensation, its detections
    reported) in the compiled map, against the numpy loop. A jammed drive reads like a stuck length
    reading, which the legs' length monitor refuses (docs/readings.md §39), in the map too; the jam trips
    the stop of the run with admittance, which the chain runs again with the stop's reaction (§48)."""
    specs = [dataclasses.replace(s, workpiece_path=s.workpiece_path[:1200], asynchrony=s.asynchrony[:1200])
             for s in run_specs(build_plan(design), [6], 1)]
    # (each within verify.leg_faults.BLIND_LIMIT: a longer one stops the run, in the numpy loop)
    faults = (SensorFault("force_sensor_dropout", 0.3, 0.05), SensorFault("force_sensor_stuck", 0.45, 0.1),
              LegJam(0.7, "secondary", 3, 0.2))
    faulty = dataclasses.replace(model, faults=faults)
    compiled = simulate(faulty, specs, fidelity)
    reference = simulate(faulty, specs, fidelity, engine="numpy")
    assert [r.info["engine"] for r in compiled] == ["compiled", "compiled"]
    assert compiled[0].info["protective_stop"] is not None                   # the jam trips the run with admittance
    # the jam drives FK far from its warm start: both FKs stop within their 1e-12 m leg-length tolerance,
    # which a pose resolves to ~1e-11 (cond(J) ~ 10)
    _same(compiled, reference, pose_atol=1e-11)
    # without the jam both run compiled; the detections are the reference's, and the faults matter
    sensor_only = dataclasses.replace(model, faults=faults[:2])
    compiled = simulate(sensor_only, specs, fidelity)
    reference = simulate(sensor_only, specs, fidelity, engine="numpy")
    assert [r.info["engine"] for r in compiled] == ["compiled", "compiled"]
    # multibody: the bushing's damping reads the twist, which the stiff servo screws (1e10 N/m) leave with
    # round-off of ~1e-11 m/s between two programs: 1e-9 of the force peak (8.6e-10 measured), as test_period_map
    _same(compiled, reference, force_rtol=1e-9 if fidelity == "multibody" else 1e-10)
    assert [e["detected"] for e in compiled[0].info["faults_detected"]] == [
        "non-finite reading (dropout)", "frozen reading (5 equal samples)"]
    assert compiled[0].info["faults_injected"] == reference[0].info["faults_injected"] != []
    clean = simulate(model, specs[:1], fidelity)[0]
    assert np.abs(clean.compensation - compiled[0].compensation).max() > 1e-7
