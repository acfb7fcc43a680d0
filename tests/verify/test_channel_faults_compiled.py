"""Sensor noise, the runs' own faults and the legs' channel faults on the compiled engine against the
numpy reference loop (verify.loop._simulate_reference, written separately: ChannelNoise, inject_legs,
LegLengthMonitor): condition 6 cut short, one run per fault kind, with and without noise; records and
``faults_detected`` equal (times exactly, values to round-off)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexalign.design.cell import build_cell
from hexalign.models.faults import LegChannelFault, SensorFault
from hexalign.plan import build_plan
from hexalign.verify.campaign import run_specs
from hexalign.verify.loop import simulate
from hexalign.verify.model import loop_model

START, SAMPLES = 0.3, 420          # the fault's start (s, the legs moving) and the run's length

FAULTS = [LegChannelFault("leg_length_dropout", START, "secondary", 2, 0.05),
          LegChannelFault("leg_length_stuck", START, "primary", 4, 0.05),
          LegChannelFault("leg_length_drift", START, "secondary", 5, 0.05, 5e-3),
          LegChannelFault("leg_force_dropout", START, "secondary", 1, 0.05),
          LegChannelFault("leg_force_stuck", START, "primary", 6, 0.05),
          SensorFault("force_sensor_stuck", START, 0.05),
          # a slow drift (10 um/s from 0.05 s: 1 um over the monitor's anchoring span of 0.1 s), whose
          # detection depends on when the prediction is anchored
          LegChannelFault("leg_length_drift", 0.05, "secondary", 3, 0.37, 1e-5)]


@pytest.fixture(scope="module")
def model(design, controller):
    return loop_model(build_cell(design), controller)


@pytest.fixture(scope="module")
def short(design):
    """A 0.42 s run of condition 6 with admittance (seed 0)."""
    spec = run_specs(build_plan(design), [6], 1, admittance=(True,))[0]
    return dataclasses.replace(spec, workpiece_path=spec.workpiece_path[:SAMPLES], asynchrony=spec.asynchrony[:SAMPLES])


def _noisy(model, length_m=1e-6, force_n=20.0):
    return dataclasses.replace(model, bushing_sensor=dataclasses.replace(model.bushing_sensor, noise=force_n,
                                                                         second_noise=2.0),
                               leg_sensor=dataclasses.replace(model.leg_sensor, noise=force_n, second_noise=length_m))


def _specs(spec):
    """A fault-free run, and one run per fault of :data:`FAULTS` as its own (force faults: observer-driven)."""
    faulty = [dataclasses.replace(spec, label=f"{f.kind} {i}", faults=(f,), force_source="legs"
                                  if isinstance(f, LegChannelFault) and f.channel == "force" else "bushing")
              for i, f in enumerate(FAULTS)]
    return [dataclasses.replace(spec, label="clean")] + faulty


def _same(compiled, reference):
    """Poses, lengths and compensation to 1e-12 (m, rad), wrenches to 1e-9 of the run's peak; every
    reported event equal (times exactly)."""
    for a, b in zip(compiled, reference):
        assert a.label == b.label
        for name in ("workpiece_pose", "secondary_pose", "leg_error", "compensation"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-12, err_msg=f"{a.label} {name}")
        for name in ("internal_force", "bushing_wrench"):
            x, y = getattr(a, name), getattr(b, name)
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-9 * np.abs(y).max(), err_msg=f"{a.label} {name}")
        for key in ("force_source", "stroke_events", "end_stops", "faults_injected", "faults_detected",
                    "protective_stop"):
            assert a.info[key] == b.info[key], (a.label, key)


@pytest.mark.parametrize("noisy", [False, True], ids=["ideal", "noisy"])
def test_the_legs_channel_faults_run_compiled_as_the_reference(model, short, noisy):
    model = _noisy(model) if noisy else model
    specs = _specs(short)
    compiled = simulate(model, specs, engine="auto")
    reference = simulate(model, specs, engine="numpy")
    # the observer-driven runs whose force reading the monitor refuses (a dropout at once, a stuck one
    # while its leg moves) go back to the reference (the admittance then reads the bushing); every other
    # run is the chain's
    engines = {r.label: r.info["engine"] for r in compiled}
    assert (engines.pop("leg_force_dropout 3"), engines.pop("leg_force_stuck 4")) == ("numpy", "numpy")
    assert set(engines.values()) == {"compiled"}, engines
    _same(compiled, reference)
    detected = [[(e.get("channel"), e.get("leg")) for e in r.info["faults_detected"]] for r in compiled]
    assert detected[0] == []                                 # the clean run
    assert detected[1:4] == [[("leg_length", 2)], [("leg_length", 4)], [("leg_length", 5)]]
    # the slow drift's bias, 3.7 um by the end, passes the threshold without noise (2 um), not with (11.9 um)
    assert detected[-1] == ([] if noisy else [("leg_length", 3)])


def test_noise_is_the_reference_draw_in_the_chain(model, short):
    """The noise is in what the chain read (the compensation moved by it), drawn as the reference draws it."""
    noisy = _noisy(model, length_m=2e-6, force_n=50.0)
    specs = [short, dataclasses.replace(short, label="legs", force_source="legs")]
    quiet = simulate(model, specs, engine="compiled")
    compiled = simulate(noisy, specs, engine="compiled")
    reference = simulate(noisy, specs, engine="numpy")
    _same(compiled, reference)
    for q, n in zip(quiet, compiled):
        assert n.info["engine"] == "compiled" and n.info["faults_detected"] == []
        assert np.abs(n.compensation - q.compensation).max() > 0


def test_a_run_blind_longer_than_the_limit_goes_to_the_reference(model, short):
    """A bushing dropout of 0.15 s (> BLIND_LIMIT, over before the run ends) trips the protective stop: the
    run is the reference's. One of 0.05 s does not; nor does a dropout still on at the run's end (the
    readings the monitors keep end NaN, the loop's states finite)."""
    spec = dataclasses.replace(short, faults=(SensorFault("force_sensor_dropout", 0.2, 0.15),))
    (rec,) = simulate(model, [spec], engine="auto")
    assert rec.info["engine"] == "numpy" and rec.info["protective_stop"] is not None
    assert rec.info["protective_stop"]["tripped_at_s"] == pytest.approx(0.2 + 0.1, abs=1.5e-3)   # BLIND_LIMIT 0.1 s on
    ends = [SensorFault("force_sensor_dropout", START, 0.05), SensorFault("force_sensor_dropout", 0.39, 0.05),
            LegChannelFault("leg_length_dropout", 0.39, "secondary", 2, 0.05)]
    specs = [dataclasses.replace(spec, label=str(f), faults=(f,)) for f in ends]
    compiled = simulate(model, specs, engine="auto")
    assert [r.info["engine"] for r in compiled] == ["compiled"] * 3
    assert all(r.info["protective_stop"] is None for r in compiled)
    _same(compiled, simulate(model, specs, engine="numpy"))


def test_an_unwatched_run_is_not_judged_on_its_departure_in_either_engine(model, short):
    """``length_watched=False`` (a physics probe): a 50 um step of secondary leg 2's reading from 0.2 s
    (25x the rigid plant's 2 um threshold) is refused as a departure from G(z) in the watched run, at
    its first sample, and not in the unwatched one, whose controller reads it; a dropout of primary leg
    4 is refused in both. Each engine as the other."""
    step = np.zeros((SAMPLES, 12))
    step[200:, 7] = 5e-5
    drop = LegChannelFault("leg_length_dropout", START, "primary", 4, 0.05)
    specs = [dataclasses.replace(short, label=f"watched {w}", leg_step=step, faults=(drop,), length_watched=w)
             for w in (True, False)]
    compiled = simulate(model, specs, engine="compiled")
    _same(compiled, simulate(model, specs, engine="numpy"))
    found = [[(e["leg"], e["platform"], e["detected"].split(": ")[1], e["detected_at_s"]) for e in r.info["faults_detected"]]
             for r in compiled]
    dropout = (4, "primary", "non-finite (dropout)", pytest.approx(START))
    assert found[0] == [(2, "secondary", "departs from the cylinder model's prediction", pytest.approx(0.2)), dropout]
    assert found[1] == [dropout]
    assert np.abs(compiled[0].leg_error[:, 7] - compiled[1].leg_error[:, 7]).max() > 1e-5
