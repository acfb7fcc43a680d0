"""End stops: the stroke window as a physical limit on both plants, and the log of every touch."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexalign.design.cell import build_cell
from hexalign.plan import build_plan
from hexalign.models.kinematics import forward_kinematics, inverse_kinematics
from hexalign.verify.campaign import run_specs
from hexalign.verify.endstops import EndStopLog, hold_at_stops
from hexalign.verify.loop import simulate
from hexalign.verify.model import loop_model


def test_hold_at_stops_clips_and_removes_the_outward_rate():
    state = np.array([[[-2e-3, -0.1], [-2e-3, 0.3], [0.5e-3, -0.2], [0.2, 0.4], [0.2, -0.4]]])
    held_state, held = hold_at_stops(state, -1e-3, 0.179)
    np.testing.assert_array_equal(held, [[True, True, False, True, True]])
    np.testing.assert_array_equal(held_state[0, :, 0], [-1e-3, -1e-3, 0.5e-3, 0.179, 0.179])
    # outward rates stop; a drive already moving back inwards keeps its rate
    np.testing.assert_array_equal(held_state[0, :, 1], [0.0, 0.3, -0.2, 0.0, -0.4])


def test_log_aggregates_per_leg_and_side():
    log = EndStopLog(1, -1e-3, 0.179)
    cmd = np.zeros((1, 12))
    for k, depth in enumerate([0.0, 0.5e-3, 2e-3, 1e-3, 0.0]):
        cmd[0, 8] = -1e-3 - depth
        limited = log.limit(k * 1e-3, cmd)
        assert limited[0, 8] == (-1e-3 if depth > 0 else cmd[0, 8])
        log.held(k * 1e-3, np.eye(12, dtype=bool)[[8]] & (depth > 0), limited)   # the same period
    (entry,) = log.entries(0)
    assert entry == {"platform": "secondary", "leg": 3, "side": "retracted", "first_s": 0.001, "last_s": 0.003,
                     "periods": 3, "command_beyond_mm": pytest.approx(2.0)}
    assert log.periods(0) == 3


def _planned_secondary_extension(model, spec):
    """The secondary's planned leg extensions (N, 6) of a run without admittance, computed here
    from its plan: IK of the asynchronous pose, FK back (Fig. 4), IK again."""
    g, wp = model.geometry, model.workpiece
    _, p2 = wp.platform_poses(spec.workpiece_path)
    p2_async = p2 + spec.asynchrony
    fk = forward_kinematics(g, inverse_kinematics(g, p2_async), guess=p2_async)
    return inverse_kinematics(g, fk.pose) - g.home_lengths


@pytest.fixture(scope="module")
def overrunning(design, controller):
    """Condition 1 without admittance, seed 0, the asynchrony tripled, cut to 1.2 s: the
    secondary's command goes well below the retracted end."""
    model = dataclasses.replace(loop_model(build_cell(design), controller), stroke_overrun="end-stop")
    spec = run_specs(build_plan(design), [1], 1, admittance=(False,))[0]
    spec = dataclasses.replace(spec, workpiece_path=spec.workpiece_path[:1201], asynchrony=3 * spec.asynchrony[:1201])
    return model, spec


@pytest.mark.parametrize("engine", ["compiled", "numpy"])
@pytest.mark.parametrize("fidelity", ["rigid-drive", "multibody"])
def test_runs_touch_the_stop_and_report_it(overrunning, fidelity, engine):
    model, spec = overrunning
    if fidelity == "multibody":
        spec = dataclasses.replace(spec, workpiece_path=spec.workpiece_path[:401], asynchrony=spec.asynchrony[:401])
    record = simulate(model, [spec], fidelity, engine=engine)[0]
    planned = _planned_secondary_extension(model, spec)
    beyond = model.geometry.stroke_min - planned                   # (N, 6) > 0: asked below the stop
    assert beyond.max() > 1e-3                                     # the case is a real overrun
    entries = record.info["end_stops"]
    touched = {(e["platform"], e["leg"], e["side"]) for e in entries}
    expected = {("secondary", leg + 1, "retracted") for leg in np.flatnonzero(beyond.max(axis=0) > 0)}
    assert expected <= touched
    for e in entries:
        if (e["platform"], e["side"]) == ("secondary", "retracted"):
            leg = e["leg"] - 1
            np.testing.assert_allclose(e["command_beyond_mm"], beyond[:, leg].max() * 1e3, rtol=1e-6)
            assert e["first_s"] == pytest.approx(np.flatnonzero(beyond[:, leg] > 0)[0] * model.period)
    # the legs stay in the window: on rigid-drive exactly, on multibody within the screw's compression
    # the command was limited: the controllers never saw the overrun as an error to wind up on
    k, leg = np.unravel_index(np.argmax(beyond), beyond.shape)
    assert abs(record.leg_error[k, 6 + leg]) < 0.1 * beyond[k, leg]
    # (the record keeps commanded - actual extension; the command is the plan limited to the window)
    actual_secondary = np.clip(planned, model.geometry.stroke_min, model.geometry.stroke_max) - record.leg_error[:, 6:]
    slack = 0.0 if fidelity == "rigid-drive" else 2e-6
    assert actual_secondary.min() >= model.geometry.stroke_min - slack - 1e-15
    assert record.info["stroke_events"] >= sum(e["periods"] for e in entries if e["side"] == "retracted") > 0
    assert np.all(np.isfinite(record.internal_force))


@pytest.mark.parametrize("engine", ["compiled", "numpy"])
@pytest.mark.parametrize("fidelity", ["rigid-drive", "multibody"])
def test_the_hard_stop_holds_a_drive_its_controller_pushes_out(overrunning, fidelity, engine):
    """A +4 mm offset on secondary leg 3's extension reading at home: its controller retracts the leg
    by 4 mm, three below the retracted end, while its command stays inside the window. The drive
    is held on the stop (rigid-drive exactly; multibody: the drive side is stopped, the leg arriving
    at ~0.3 m/s compresses the screw by about v sqrt(m / k), tens of um, and comes to rest on it)."""
    model, spec = overrunning
    n = 301
    step = np.zeros((n, 12))
    step[50:, 8] = 4e-3
    spec = dataclasses.replace(spec, workpiece_path=np.repeat(spec.workpiece_path[:1], n, axis=0),
                               asynchrony=0 * spec.asynchrony[:n], leg_step=step)
    record = simulate(model, [spec], fidelity, engine=engine)[0]
    commanded = np.zeros(n)             # the plan holds home, no asynchrony: every command is 0
    actual = commanded - record.leg_error[:, 8] - step[:, 8]
    impact, rest = (0.0, 0.0) if fidelity == "rigid-drive" else (60e-6, 10e-6)
    assert actual.min() >= model.geometry.stroke_min - impact - 1e-15
    assert actual[-1] == pytest.approx(model.geometry.stroke_min, abs=rest + 1e-12)   # resting on it
    (entry,) = record.info["end_stops"]
    assert (entry["platform"], entry["leg"], entry["side"], entry["command_beyond_mm"]) == (
        "secondary", 3, "retracted", 0.0)
    assert 0.05 < entry["first_s"] < 0.08 and entry["last_s"] == pytest.approx((n - 1) * model.period)
