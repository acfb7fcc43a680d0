"""The primary-secondary loop (rigid-drive) and the campaign, against the paper and closed forms."""

from __future__ import annotations

import dataclasses

import control as ct
import numpy as np
import pytest

from hexalign.models.kinematics import forward_kinematics, inverse_kinematics
from hexalign import campaign
from hexalign.verify.campaign import CampaignError, run_specs, simulate_runs
from hexalign.verify.disturbance import asynchrony, drift_schedule
from hexalign.verify.loop import LoopError, simulate
from hexalign.verify.metrics import final_leg_error, final_pose_error, mean_abs_internal
from hexalign.design.cell import build_cell
from hexalign.plan import build_plan
from hexalign.verify.model import loop_model

TABLE4_WITHOUT = np.array([1.7568e4, 1.7599e5, 1.7488e5, 4.2555e3, 3.5933e3, 3.8073e3])


@pytest.fixture(scope="module")
def model(design, controller):
    return loop_model(build_cell(design), controller)


@pytest.fixture(scope="module")
def headline(design, model):
    """Condition 6, with and without admittance, over the design's 8 seeds."""
    specs = run_specs(build_plan(design), [6], design.simulation.seeds)
    return {r.label: r for r in simulate_runs(model, specs, workers=2)}


def test_asynchrony_is_seeded_and_sized(design):
    a = design.disturbances.asynchrony
    t = np.arange(4001) * 1e-3
    dq = asynchrony(a.mean_abs, a.knot_interval, a.noise_fraction, t, 5)
    np.testing.assert_array_equal(dq, asynchrony(a.mean_abs, a.knot_interval, a.noise_fraction, t, 5))
    assert not np.allclose(dq, asynchrony(a.mean_abs, a.knot_interval, a.noise_fraction, t, 6))
    np.testing.assert_allclose(np.mean(np.abs(dq), axis=0), a.mean_abs, rtol=0.02)
    np.testing.assert_array_equal(dq[0], 0.0)


def test_drift_schedule_one_jump_per_segment():
    sched = drift_schedule(4001, 10, 0.05, 3)
    edges = np.linspace(0, 4001, 11)
    assert np.all((sched.steps >= edges[:-1]) & (sched.steps < edges[1:]))
    assert np.all(np.abs(sched.factors - 1) <= 0.05)
    np.testing.assert_array_equal(sched.factors_at(int(sched.steps[0]) - 1), 1.0)
    np.testing.assert_array_equal(sched.factors_at(int(sched.steps[3])), sched.factors[3])


def test_headline_meets_specs(design, headline):
    spec = design.acceptance
    # no fault injected, none detected (the bushing monitor raises no false alarm in 16 runs)
    assert not any(r.info["faults_detected"] for r in headline.values())
    sup, without = [], []
    for s in range(design.simulation.seeds):
        w, wo = headline[f"c6/adm/s{s}"], headline[f"c6/none/s{s}"]
        err = final_pose_error(w)
        assert np.all(np.abs(err[:3]) <= spec.position) and np.all(np.abs(err[3:]) <= spec.orientation)
        legs = np.abs(final_leg_error(w))
        # the primary tracks its plan (Fig. 7a); the secondary still follows a moving Delta q at
        # 4 s (a tracking lag, reported by the campaign, not judged against the leg spec)
        assert np.all(legs[:6] <= spec.leg_length)
        sup.append(1 - mean_abs_internal(w) / mean_abs_internal(wo))
        without.append(mean_abs_internal(wo))
    assert np.all(np.mean(sup, axis=0) >= spec.suppression)
    # without admittance the internal forces are of the order of Table 4 (mean over the seeds)
    ratio = np.mean(without, axis=0) / TABLE4_WITHOUT
    assert np.all((ratio > 0.5) & (ratio < 2.0)), ratio
    # the paper's Table 3 z error (target - actual 0.0218 mm), with the design's clearance
    assert -final_pose_error(headline["c6/adm/s0"])[2] * 1e3 == pytest.approx(0.0218, abs=1e-3)


def test_final_error_is_the_static_loop_gain(design, workpiece, geometry, model, controller):
    """After the motion each leg settles at (1 - S(0)) of its commanded extension; FK of those
    legs predicts the final workpiece pose (an independent, static computation). The clearance
    is switched off here: it moves the workpiece by a few um over the 650 mm arm."""
    G = ct.c2d(ct.ss(ct.tf([design.actuator.b0], [design.actuator.a0, design.actuator.a1, design.actuator.a2])),
               design.simulation.control_period, "zoh")
    K = controller
    s0 = float(np.real(np.squeeze(ct.feedback(ct.ss([], [], [], [[1.0]], K.dt), G * K)(1.0))))
    target = design.condition(6).target.pose
    primary, _ = workpiece.platform_poses(target)
    ext = inverse_kinematics(geometry, primary) - geometry.home_lengths
    settled = forward_kinematics(geometry, geometry.home_lengths + (1 - s0) * ext, guess=primary)
    predicted = workpiece.workpiece_pose_from_primary(settled.pose) - target
    run = simulate(dataclasses.replace(model, clearance=0.0), run_specs(build_plan(design), [6], 1, admittance=(True,)))[0]
    np.testing.assert_allclose(final_pose_error(run), predicted, atol=2e-7)
    # docs/readings.md §16: the final errors are -S(0) dq to within a few 1e-4 mm (z: dq = 100 mm)
    assert predicted[2] == pytest.approx(-s0 * (target[2] - workpiece.home_pose[2]), abs=6e-7)


def test_same_seed_same_numbers_other_seed_other_draw(design, model, headline):
    again = {r.label: r for r in simulate(model, run_specs(build_plan(design), [6], 1))}
    # the same draw to round-off: a batch of another size may take BLAS through other kernels
    same = headline["c6/adm/s0"].internal_force
    np.testing.assert_allclose(again["c6/adm/s0"].internal_force, same, rtol=1e-9, atol=1e-9 * np.abs(same).max())
    assert not np.allclose(headline["c6/adm/s1"].internal_force, headline["c6/adm/s0"].internal_force)


def test_admittance_compensates_and_primary_is_untouched(headline):
    w, wo = headline["c6/adm/s0"], headline["c6/none/s0"]
    assert np.abs(wo.compensation).max() == 0 and np.abs(w.compensation).max() > 1e-4
    # the primary does not see the secondary in the primary-secondary scheme
    np.testing.assert_allclose(w.workpiece_pose, wo.workpiece_pose, atol=1e-15)


def test_stroke_overrun_stops_with_time_and_leg(design, controller):
    model = loop_model(build_cell(design), controller)
    model = dataclasses.replace(model, stroke_overrun="stop")
    specs = run_specs(build_plan(design), [1], 1, admittance=(False,))
    big = dataclasses.replace(specs[0], asynchrony=specs[0].asynchrony * 20)
    with pytest.raises(LoopError, match=r"run 'c1/none/s0' at t = \d+\.\d{3} s: .* leg \d .*stroke window"):
        simulate(model, [big])


def test_campaign_rows_and_errors(design, controller):
    out = campaign(design, [3], seeds=1, workers=1, controller=controller)
    row = out.to_dict()["conditions"][0]
    assert row["id"] == 3 and set(row["suppression_percent"]) == {"Fx", "Fy", "Fz", "Mx", "My", "Mz"}
    assert set(row["final_orientation_error_deg"]) == {"phi", "theta", "psi"}
    assert row["duration_s"] == pytest.approx(4.0) and out.condition(3).suppression.shape == (6,)
    with pytest.raises(CampaignError, match="no condition"):
        campaign(design, [12], seeds=1, controller=controller)
    with pytest.raises(CampaignError, match="fidelity must be"):
        campaign(design, [3], seeds=1, fidelity="adams", controller=controller)


def test_multibody_plant_short_run(design, model):
    """The same loop on the Pinocchio assembly, the plan held at home without disturbance: the
    load feedforward holds the assembly still and the bushing stays unloaded."""
    specs = run_specs(build_plan(design), [6], 1, admittance=(False,))
    short = [dataclasses.replace(s, workpiece_path=s.workpiece_path[:150], asynchrony=s.asynchrony[:150] * 0)
             for s in specs]
    rest = simulate(model, short, "multibody")[0]
    assert np.abs(rest.internal_force[:, :3]).max() < 50.0      # N, against ~1e5 N of a 5 mm mismatch
    assert np.abs(rest.workpiece_pose[-1] - rest.workpiece_target[-1]).max() < 5e-6


def _legs_runs(design, seconds: float, noise: float):
    """Condition 6 cut to ``seconds``: admittance from the bushing, from the legs, and none."""
    n = int(round(seconds / design.simulation.control_period)) + 1
    specs = [dataclasses.replace(s, workpiece_path=s.workpiece_path[:n], asynchrony=s.asynchrony[:n],
                                 drift=None) for s in run_specs(build_plan(design), [6], 1)]
    legs = dataclasses.replace(specs[0], label="legs", force_source="legs", sensor_noise=noise, sensor_seed=3)
    return [legs, specs[0], specs[1]]


def test_leg_observer_noise_free_equals_the_bushing_reading(design, model):
    from hexalign.models.sensors import SensorSpec

    # ideal leg channels (the shipped filter and delay make the estimate lag the bushing reading)
    legs, bushing, _ = simulate(dataclasses.replace(model, leg_sensor=SensorSpec()), _legs_runs(design, 0.6, 0.0))
    # truth forces by closed-chain inverse dynamics of each loaded platform; the observer inverts them
    # through FK of the measured legs, so only the unmeasured U-joint clearance separates the two
    gap = np.abs(legs.internal_force_estimate - legs.internal_force).max(axis=0)
    assert np.all(gap <= 2e-4 * np.abs(legs.internal_force).max(axis=0)), gap
    np.testing.assert_allclose(legs.compensation, bushing.compensation, rtol=0, atol=1e-8)
    assert bushing.internal_force_estimate is None and legs.info["force_source"] == "legs"


def test_leg_observer_with_noise_tracks_and_suppresses(design, model):
    from hexalign.verify.metrics import suppression, tracking_error  # noqa: PLC0415

    legs, bushing, none = simulate(model, _legs_runs(design, 1.5, design.admittance.leg_force_noise_fraction))
    band = tracking_error(legs.internal_force_estimate, legs.internal_force, model.period, band=10.0)
    assert np.all(band <= 0.05), band
    assert not np.allclose(legs.compensation, bushing.compensation, atol=1e-9)   # the estimate drives it
    s_legs = suppression(mean_abs_internal(legs), mean_abs_internal(none))
    s_bush = suppression(mean_abs_internal(bushing), mean_abs_internal(none))
    np.testing.assert_allclose(s_legs, s_bush, atol=0.005)


@pytest.mark.parametrize("engine", ["numpy", "compiled"])
def test_the_bushing_sensors_delay_is_in_the_loop(design, model, engine):
    """A bushing channel 3 samples late: the loop's q_c is the admittance stepped by hand on the
    internal force of 3 samples before (the plan is consistent, so F_sync = 0); on both engines (the
    compiled chain has its own delay line)."""
    from hexalign.models.sensors import SensorSpec

    spec = dataclasses.replace(run_specs(build_plan(design), [6], 1, admittance=(True,))[0], drift=None)
    rec = simulate(dataclasses.replace(model, bushing_sensor=SensorSpec(0, float("inf"), 3)), [spec],
                   engine=engine)[0]
    assert rec.info["engine"] == engine
    late = _hand_stepped_compensation(rec, model.gains, model.period, None, delay=3)
    now = _hand_stepped_compensation(rec, model.gains, model.period, None)
    scale = np.abs(rec.compensation).max()
    np.testing.assert_allclose(rec.compensation, late, atol=1e-9 * scale, rtol=1e-7)
    assert np.abs(now - rec.compensation).max() > 1e-4 * scale


def test_both_plants_are_plants():
    """RigidDrivePlant and MultibodyPlant have the Plant protocol's methods, with its parameters, and
    its attribute."""
    import inspect  # noqa: PLC0415

    from hexalign.verify.plants import MultibodyPlant, Plant, RigidDrivePlant  # noqa: PLC0415

    for cls in (RigidDrivePlant, MultibodyPlant):
        for name in ("legs", "observe", "advance", "finite", "interior", "axial_forces"):
            assert (list(inspect.signature(getattr(cls, name)).parameters)
                    == list(inspect.signature(getattr(Plant, name)).parameters)), (cls.__name__, name)
    assert RigidDrivePlant.sensor_substeps == 1 and "sensor_substeps" in Plant.__annotations__


def _hand_stepped_compensation(record, gains, period, schedule, delay=0):
    """q_c (N, 6) of M q'' + D q' + K q = T(p2)^T F_in stepped by hand: each axis's ZOH by scipy's expm
    of the augmented matrix, the gains switched at the schedule's jumps (None: never), F_in read
    ``delay`` samples late (the first sample's before the start)."""
    from scipy.linalg import expm

    from hexalign.models.geometry import euler_rate_matrix, rotation_zyx

    n = record.time.size
    x = np.zeros((6, 2))
    out = np.empty((n, 6))
    cache = {}
    for k in range(n):
        out[k] = x[:, 0]
        f = tuple(np.ones(3) if schedule is None else schedule.factors_at(k))
        if f not in cache:
            m, d, kk = gains.mass * f[0], gains.damping * f[1], gains.stiffness * f[2]
            mats = []
            for j in range(6):
                aug = np.array([[0.0, 1.0, 0.0], [-kk[j] / m[j], -d[j] / m[j], 1.0 / m[j]], [0.0, 0.0, 0.0]])
                phi = expm(aug * period)
                mats.append((phi[:2, :2], phi[:2, 2]))
            cache[f] = mats
        pose = record.secondary_pose[k]
        rot_t = rotation_zyx(pose[3:]).T
        wrench = record.internal_force[max(k - delay, 0)]
        gen = np.concatenate([rot_t.T @ wrench[:3], (rot_t @ euler_rate_matrix(pose[3:])).T @ wrench[3:]])
        x = np.array([a @ x[j] + b * gen[j] for j, (a, b) in enumerate(cache[f])])
    return out


def test_the_drift_schedule_switches_the_loops_admittance(design, model):
    spec = run_specs(build_plan(design), [6], 1, admittance=(True,))[0]
    assert spec.drift is not None and 0 < spec.drift.steps.min() < spec.workpiece_path.shape[0]
    rec = simulate(model, [spec])[0]
    with_drift = _hand_stepped_compensation(rec, model.gains, model.period, spec.drift)
    without = _hand_stepped_compensation(rec, model.gains, model.period, None)
    scale = np.abs(rec.compensation).max(axis=0)
    np.testing.assert_allclose(rec.compensation, with_drift, atol=1e-9 * scale.max(), rtol=1e-7)
    # and the schedule matters at this tolerance: ignoring it would be caught
    assert np.max(np.abs(without - rec.compensation) / scale) > 1e-4


def test_pools_spawn_and_run_after_a_clarabel_solve(design, model):
    """Worker pools start by spawn: a child forked after Clarabel's threads ran can deadlock. A campaign
    chunked on two workers right after a Clarabel solve in this process equals the serial one."""
    from hexalign.synthesis.sdp import lyapunov_lmi
    from hexalign.verify.pools import process_pool

    assert lyapunov_lmi([np.diag([0.5, 0.2])], 0.9)[0] == "optimal"        # Clarabel ran here
    with process_pool(1) as pool:
        assert pool._mp_context.get_start_method() == "spawn"
    specs = [dataclasses.replace(s, workpiece_path=s.workpiece_path[:200], asynchrony=s.asynchrony[:200])
             for s in run_specs(build_plan(design), [3], 1)]
    pooled, serial = simulate_runs(model, specs, workers=2), simulate(model, specs)
    for a, b in zip(pooled, serial):
        # to round-off: the chunks are batches of other sizes
        np.testing.assert_allclose(a.internal_force, b.internal_force, rtol=1e-9,
                                   atol=1e-9 * np.abs(b.internal_force).max())
