"""Sensor noise, the runs' own faults and the legs' channel faults on the compiled engine against the
numpy reference loop (verify.loop._simulate_reference, written separately: ChannelNoise, inject_legs,
LegLengthMonitor): condition 6 cut short, one run per fault kind, with and without noise; records and
``faults_detected`` equal (times exactly, values to round-off). And the rigid-drive map without the
length monitor (verify.unmonitored): when it is taken, the reference's own monitor seeing no departure
there (the argument of that module's docstring, measured), its frozen rule against the reference's,
and a watched run held on a stop run again with the monitor."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexalign.design.cell import build_cell
from hexalign.models.faults import LegChannelFault, SensorFault
from hexalign.plan import build_plan
from hexalign.verify import leg_faults, loop
from hexalign.verify.campaign import run_specs
from hexalign.verify.faults import LegJam
from hexalign.verify.leg_faults import _Frozen, moving_legs
from hexalign.verify.loop import simulate
from hexalign.verify.model import loop_model
from hexalign.verify.unmonitored import frozen_anywhere, monitor_idle, premises_hold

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
    reported event equal (times exactly; the end stops' overshoot to 1e-9)."""
    for a, b in zip(compiled, reference):
        assert a.label == b.label
        for name in ("workpiece_pose", "secondary_pose", "leg_error", "compensation"):
            np.testing.assert_allclose(getattr(a, name), getattr(b, name), rtol=0, atol=1e-12, err_msg=f"{a.label} {name}")
        for name in ("internal_force", "bushing_wrench"):
            x, y = getattr(a, name), getattr(b, name)
            np.testing.assert_allclose(x, y, rtol=0, atol=1e-9 * np.abs(y).max(), err_msg=f"{a.label} {name}")
        for key in ("force_source", "stroke_events", "faults_injected", "faults_detected", "protective_stop"):
            assert a.info[key] == b.info[key], (a.label, key)
        # how far a command went beyond the stop, mm: to round-off (times and counts exactly)
        assert a.info["end_stops"] == [{k: pytest.approx(v, rel=1e-9) if isinstance(v, float) and "beyond" in k else v
                                        for k, v in entry.items()} for entry in b.info["end_stops"]], a.label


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


def test_a_run_blind_longer_than_the_limit_trips_compiled_as_the_reference(model, short):
    """A bushing dropout of 0.15 s (> BLIND_LIMIT, over before the run ends) trips the protective stop
    (docs/readings.md §39): the chain runs it again with the stop's reaction (§48), and the record is the
    reference's. One of 0.05 s does not trip; nor does a dropout still on at the run's end (the readings
    the monitors keep end NaN, the loop's states finite)."""
    spec = dataclasses.replace(short, faults=(SensorFault("force_sensor_dropout", 0.2, 0.15),))
    (rec,) = simulate(model, [spec], engine="auto")
    (ref,) = simulate(model, [spec], engine="numpy")
    assert rec.info["engine"] == "compiled" and rec.info["protective_stop"] is not None
    assert ref.info["protective_stop"]["tripped_at_s"] == pytest.approx(0.2 + 0.1, abs=1.5e-3)   # BLIND_LIMIT 0.1 s on
    _same([rec], [ref])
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


def _cut(spec, n, **changes):
    return dataclasses.replace(spec, workpiece_path=spec.workpiece_path[:n], asynchrony=spec.asynchrony[:n], **changes)


def test_frozen_anywhere_is_the_reference_monitors_rule():
    """Random readings and commands with repeats of 3 to 5 samples planted, some while the command
    stands still: the vectorised rule says frozen exactly when the reference's counter (verify.leg_faults._Frozen,
    fed sample by sample as the numpy loop feeds it) flags a leg."""
    rng = np.random.default_rng(7)
    verdicts = []
    for _ in range(150):
        n = 40
        reading = np.cumsum(rng.normal(0, 1e-6, (n, 12)), axis=0)
        cmd = np.cumsum(rng.normal(0, 1e-6, (n, 12)) * (rng.random((n, 12)) < 0.8), axis=0)
        for _ in range(3):
            k, leg, length = rng.integers(1, n - 6), rng.integers(12), rng.integers(3, 6)
            reading[k:k + length, leg] = reading[k - 1, leg]
            if rng.random() < 0.3:
                cmd[k - 2:k + length, leg] = cmd[k - 3, leg]
        frozen, sent, flagged = _Frozen(1), [None, None], False
        for k in range(n):
            moving = moving_legs(*sent) if sent[1] is not None else np.zeros((1, 12), bool)
            flagged |= bool(frozen.update(reading[k][None], moving).any())
            sent = [cmd[k][None], sent[0]]
        verdicts.append(flagged)
        assert frozen_anywhere(reading, cmd) == flagged
    assert 20 < sum(verdicts) < 130                                # both verdicts exercised
    # a leg held on a stop once: the argument fails for a watched run (its rate is not G(z)'s after), not
    # for one judged on non-finite and frozen readings only
    held, still = np.zeros((n, 12)), np.cumsum(np.ones((n, 12)), axis=0) * 1e-6
    held[5, 2] = 1.0
    assert not premises_hold(held, still, still, True) and premises_hold(held, still, still, False)
    assert premises_hold(0 * held, still, still, True)
    stuck = still.copy()
    stuck[10:20, 0] = stuck[9, 0]                              # repeated while its command moves: frozen
    assert not premises_hold(0 * held, stuck, still, False)


def test_which_runs_may_leave_the_monitor_out(model, design):
    spec = _cut(run_specs(build_plan(design), [6], 1, admittance=(True,))[0], 50)
    step = np.zeros((50, 12))
    step[10:, 3] = 1e-6
    assert monitor_idle(model, [spec], "rigid-drive", False)
    assert monitor_idle(model, [dataclasses.replace(spec, faults=(SensorFault("force_sensor_dropout", 0.01, 0.01),))],
                        "rigid-drive", False)                       # the bushing's channel: not the monitor's
    assert monitor_idle(model, [dataclasses.replace(spec, leg_step=step, length_watched=False)], "rigid-drive", False)
    assert not monitor_idle(model, [spec], "multibody", False)
    assert not monitor_idle(model, [spec], "rigid-drive", True)
    assert not monitor_idle(model, [spec, dataclasses.replace(spec, leg_step=step)], "rigid-drive", False)
    assert not monitor_idle(model, [dataclasses.replace(spec, faults=(
        LegChannelFault("leg_length_drift", 0.01, "primary", 1, 0.01, 1e-3),))], "rigid-drive", False)
    assert not monitor_idle(dataclasses.replace(model, faults=(LegJam(0.01, "primary", 1, 0.01),)), [spec],
                            "rigid-drive", False)
    noisy = dataclasses.replace(model, leg_sensor=dataclasses.replace(model.leg_sensor, second_noise=1e-7))
    assert not monitor_idle(noisy, [spec], "rigid-drive", False)


def test_the_references_monitor_sees_no_departure_where_the_map_leaves_it_out(model, design, monkeypatch):
    """Condition 6 over 0.6 s, with and without admittance: the reference's length monitor (the real
    one, its instance kept) finds the readings' largest departure from G(z) below 1e-12 m (its threshold:
    2e-6 m) and refuses nothing; the compiled chain, without the monitor, makes the reference's records."""
    specs = [_cut(s, 600) for s in run_specs(build_plan(design), [6], 1)]
    assert monitor_idle(model, specs, "rigid-drive", False)
    seen = []

    class Kept(leg_faults.LegLengthMonitor):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            seen.append(self)

    monkeypatch.setattr(loop, "LegLengthMonitor", Kept)
    reference = simulate(model, specs, engine="numpy")
    (monitor,) = seen
    assert np.all(monitor.largest_departure <= 1e-12) and monitor.events == [[], []]
    compiled = simulate(model, specs, engine="compiled")
    assert [r.info["engine"] for r in compiled] == ["compiled"] * 2
    _same(compiled, reference)


def test_a_watched_run_held_on_a_stop_is_run_again_with_the_monitor(model, design):
    """The retracted end raised to +1 mm: condition 1's run with admittance rests on it, and after
    leaving it the reference's monitor refuses readings for departing (the plant's rate was not G(z)'s);
    the run without admittance touches it too. In CasADi's virtual machine (no compiler), the records are
    the reference's, departures and all."""
    raise_end = lambda g: None if g is None else dataclasses.replace(g, stroke_min=1e-3)
    narrow = dataclasses.replace(model, geometry=raise_end(model.geometry),
                                 secondary_geometry=raise_end(model.secondary_geometry))
    specs = [_cut(s, 1000, drift=None) for s in run_specs(build_plan(design), [1], 1)]
    reference = simulate(narrow, specs, engine="numpy")
    departed = [e for e in reference[0].info["faults_detected"] if "departs" in e["detected"]]
    assert departed and all(r.info["stroke_events"] > 100 for r in reference)
    machine = simulate(narrow, specs, engine="casadi")
    assert [r.info["engine"] for r in machine] == ["casadi"] * 2
    _same(machine, reference)
