"""Shared impedance and the wrench prediction (docs/readings.md §29), against closed forms, finite
differences and the multibody certificate."""

from __future__ import annotations

import dataclasses
import itertools

import numpy as np
import pytest

from hexalign.certification import MultibodyCell
from hexalign.design.cell import build_cell
from hexalign.models.sensors import SensorSpec
from hexalign.modes import mode_twin
from hexalign.synthesis.admittance import AdmittanceGains
from hexalign.synthesis.certificate import spectral_radius
from hexalign.synthesis.compensation import ControllerBank, bushing_map, primary_bushing_map
from hexalign.synthesis.multibody_certificate import certify_multibody, multibody_loop
from hexalign.verify.campaign import run_specs
from hexalign.verify.loop import RunSpec, simulate
from hexalign.verify.metrics import mean_abs_internal, suppression
from hexalign.verify.plants import relative_pose
from hexalign.verify.model import loop_model


def test_the_primary_bushing_map_is_the_derivative_of_the_bushing_pose(workpiece):
    # second method: central differences of the nonlinear relative pose of the bushing frames, at a pose
    # away from home (the secondary's map checked the same way)
    pose = workpiece.home_pose + np.array([0.01, -0.02, 0.05, 0.05, -0.04, 0.06])
    p1, p2 = workpiece.platform_poses(pose)

    def rel(q1, q2):
        return relative_pose(workpiece.platform_poses(workpiece.workpiece_pose_from_primary(q1))[1], q2)

    h = 1e-6
    t1 = np.column_stack([(rel(p1 + h * e, p2) - rel(p1 - h * e, p2)) / (2 * h) for e in np.eye(6)])
    t2 = np.column_stack([(rel(p1, p2 + h * e) - rel(p1, p2 - h * e)) / (2 * h) for e in np.eye(6)])
    np.testing.assert_allclose(primary_bushing_map(p1, workpiece.bushing_attachment), t1, atol=1e-8)
    np.testing.assert_allclose(bushing_map(p2), t2, atol=1e-8)


def _fast_gains(scale: float = 1.0) -> AdmittanceGains:
    """Gains that settle within a second (K / D = 20 /s on every axis), times ``scale``."""
    mass = np.array([1e4, 1e4, 1e4, 1e2, 1e2, 1e2])
    damping = np.array([2.5e6, 2.5e6, 2.5e6, 1e4, 1e4, 1e4])
    return AdmittanceGains(scale * mass, scale * damping, scale * 20.0 * damping)


def test_the_primary_yields_its_stiffness_share_of_a_held_mismatch(cell, controller, workpiece):
    # closed form at rest: the bushing wrench F loads the secondary's spring (K2 q2 = F) and, as the
    # reaction, the primary's (K1 w = -F), so the primary yields w = -(K2 / K1) q2 and F = K2 q2
    ratio = 4.0
    shared = dataclasses.replace(cell, gains=_fast_gains(), primary_gains=_fast_gains(ratio))
    n = 2501
    path = np.tile(workpiece.home_pose, (n, 1))
    mismatch = np.tile([0.0, 1e-3, 0.0, 0.0, 0.0, 0.0], (n, 1))
    rec, = simulate(loop_model(shared, controller), [RunSpec("held", path, mismatch, load_mass=693.5706)])
    q2 = rec.compensation[-1, 1]
    w = rec.workpiece_pose[-1, 1] - path[-1, 1]       # at home the primary's yield moves the workpiece 1:1
    assert abs(q2) > 1e-4                               # the secondary took its part of the 1 mm (against it)
    np.testing.assert_allclose(w / q2, -1 / ratio, rtol=2e-3)
    np.testing.assert_allclose(rec.internal_force[-1, 1], _fast_gains().stiffness[1] * q2, rtol=2e-3)


@pytest.fixture(scope="module")
def shared_design(design):
    return mode_twin(design, "shared", "wrench-prediction")


DELAY = 35     # samples: beyond the uncompensated shared loop's stable delay (18), within the predicted one's


def test_the_prediction_holds_a_delay_the_bare_loop_cannot(shared_design, controller, plan):
    # the time domain (rigid-drive, numpy) and the multibody certificate agree: at 35 samples of bushing
    # channel delay the shared loop diverges without the prediction and is stable with it
    specs = run_specs(plan, [6], 1)
    delayed = SensorSpec(delay_samples=DELAY)
    records = {}
    for predicted in (True, False):
        model = dataclasses.replace(loop_model(build_cell(shared_design), controller), bushing_sensor=delayed,
                                    wrench_prediction=predicted)
        records[predicted] = simulate(model, specs)
    with_, none = records[True]
    assert with_.info["engine"] == "compiled" and with_.info["protective_stop"] is None
    assert np.all(suppression(mean_abs_internal(with_), mean_abs_internal(none)) > 0.8)
    bare = records[False][0]
    assert bare.info["protective_stop"] is not None        # the internal force ran away and tripped it

    mb = MultibodyCell(shared_design, controller, None)
    parts, _ = mb.parts("medium", mb.cell.workpiece.home_pose, "at home")
    assert certify_multibody(dataclasses.replace(parts, delay=DELAY), 0.0, grid=1, steps=0).certified
    assert spectral_radius(multibody_loop(dataclasses.replace(parts, delay=DELAY, prediction=None))) > 1


def test_a_fixed_horizon_holds_a_delay_it_does_not_know(shared_design, controller, plan):
    # the prediction spans 20 samples, the channel delays 50: the certificate and the time domain agree
    # that the loop holds (the bare loop is unstable beyond 18)
    delay, horizon = 50, 20
    mb = MultibodyCell(shared_design, controller, None)
    parts, _ = mb.parts("medium", mb.cell.workpiece.home_pose, "at home")
    parts = dataclasses.replace(parts, delay=delay, prediction_horizon=horizon)
    assert certify_multibody(parts, 0.0, grid=1, steps=0).certified
    model = dataclasses.replace(loop_model(build_cell(shared_design), controller), prediction_horizon=horizon,
                                bushing_sensor=SensorSpec(delay_samples=delay))
    adm, none = simulate(model, run_specs(plan, [6], 1))
    assert adm.info["protective_stop"] is None
    assert np.all(suppression(mean_abs_internal(adm), mean_abs_internal(none)) > 0.8)


def test_sharing_alone_adds_the_primary_compliance_to_the_loop(shared_design, design, controller):
    # the primary's compliance adds to the secondary's, so the uncompensated shared loop's stable delay
    # is below the primary-secondary one (certificate of the linearised multibody loop)
    def stable_delay(d):
        mb = MultibodyCell(d, controller, None)
        parts, _ = mb.parts("medium", mb.cell.workpiece.home_pose, "at home")
        parts = dataclasses.replace(parts, prediction=None)
        return next(k for k in range(60) if spectral_radius(multibody_loop(dataclasses.replace(parts, delay=k))) >= 1)

    assert stable_delay(shared_design) < stable_delay(design)


def test_the_linearised_shared_loop_predicts_the_nonlinear_multibody_loop(shared_design, controller):
    # a 1 um measurement step on secondary leg 3 with 3 samples of bushing-channel delay, the prediction on:
    # the secondary's compensation q_c of the nonlinear multibody run (minus the run at rest) against the
    # loop matrix the certificate proves, stepped from the same input (a z line one sample off, the primary
    # driven by +F, or +w in z each err by 3 % or more of the peak)
    from hexalign.design.spec import SensorsSpec

    delayed = dataclasses.replace(shared_design, sensors=SensorsSpec(bushing=SensorSpec(delay_samples=3)))
    mb = MultibodyCell(delayed, controller, None)
    home = mb.cell.workpiece.home_pose
    parts, _ = mb.parts("light", home, "at home")
    n = 100
    path, legs = np.tile(home, (n, 1)), np.zeros((n, 12))
    legs[5:, 8] = 1e-6
    mass = mb.masses["light"]
    model = loop_model(dataclasses.replace(mb.cell, multibody_substeps=8), controller)
    step, rest = simulate(model, [RunSpec("step", path, np.zeros((n, 6)), True, mass, leg_step=legs),
                                  RunSpec("rest", path, np.zeros((n, 6)), True, mass)], "multibody")
    assert step.info["engine"] == "compiled"            # the period map the certificate linearises, run
    nonlinear = step.compensation - rest.compensation
    a = parts.matrix()
    ad, bd = parts.plant_discrete
    _, bk, _, dk = ControllerBank.of(parts.controller, 12).matrices   # the loop matrix's coordinates
    npl, nkk = ad.shape[0], bk.shape[0]
    b_step = np.zeros((a.shape[0], 12))
    b_step[:npl], b_step[npl:npl + nkk] = -bd @ dk, -bk      # the step enters the measured extensions
    x, linear = np.zeros(a.shape[0]), []
    for k in range(n):
        linear.append(x[npl + nkk:npl + nkk + 6])
        x = a @ x + b_step @ legs[k]
    linear = np.array(linear)
    peak = np.abs(linear).max()
    assert peak > 1e-9
    assert np.abs(nonlinear - linear).max() <= 5e-3 * peak


@pytest.mark.parametrize("ps, ps_limit, shared, shared_limit, shift, certified, met", [
    (20, 30, 40, 40, 0.0, True, True),          # exactly twice, equal suppression
    (20, 30, 39, 40, 0.0, True, False),         # short of twice
    (20, 30, 40, 40, -0.01, True, False),       # the shared mode's lowest suppression below
    (20, 30, 40, 40, 0.5, False, False),        # a twin not certified
    (0, 30, 10, 1, 0.0, True, None),            # no primary-secondary margin: no ratio to judge
    (30, 30, 60, 60, 0.0, True, None),          # the primary-secondary search ended at its limit: unmeasured
])
def test_the_comparison_verdict(ps, ps_limit, shared, shared_limit, shift, certified, met):
    from hexalign.modes import comparison_verdict

    ps_sup = np.full((9, 6), 90.0)
    ps_sup[3, 2] = 88.0
    shared_sup = ps_sup + 0.2
    shared_sup[3, 2] = 88.0 + shift
    verdict = comparison_verdict(ps, ps_limit, shared, shared_limit, ps_sup, shared_sup, certified)
    assert verdict.met is met
    assert verdict.margin_ratio == (None if ps == 0 else shared / ps)
    assert verdict.cells_below_primary_secondary == (1 if shift < 0 else 0)


def test_the_primary_admittance_follows_the_drift_schedule(shared_design, controller, plan):
    # second method: a schedule that jumps to (M, D, K) factors at sample 0 is the same run as both gain sets
    # scaled by those factors from the start (the primary's blocks switch with the secondary's)
    from hexalign.verify.disturbance import DriftSchedule

    factors = np.array([0.9, 1.1, 0.95])
    spec = run_specs(plan, [6], 1)[0]
    cell = build_cell(shared_design)
    drifted = dataclasses.replace(spec, drift=DriftSchedule(np.array([0]), factors[None]))
    scaled_cell = dataclasses.replace(cell, gains=cell.gains.scaled(*factors),
                                      primary_gains=cell.primary_gains.scaled(*factors))
    a, = simulate(loop_model(cell, controller), [drifted])
    b, = simulate(loop_model(scaled_cell, controller), [dataclasses.replace(spec, drift=None)])
    np.testing.assert_allclose(a.workpiece_pose, b.workpiece_pose, rtol=0, atol=1e-12)
    np.testing.assert_allclose(a.internal_force, b.internal_force, rtol=1e-9, atol=1e-6)
    # and the primary's drift matters: without it (the secondary's blocks alone scaled) the workpiece differs
    half = dataclasses.replace(cell, gains=cell.gains.scaled(*factors))
    c, = simulate(loop_model(half, controller), [dataclasses.replace(spec, drift=None)])
    assert np.abs(c.workpiece_pose - a.workpiece_pose).max() > 1e-7


def test_the_certificates_drift_vertices_scale_both_gain_sets(shared_design, controller):
    """Second method for the robust multibody certificate in shared mode: at each of the 8 drift
    vertices the loop it proves (the secondary's M, D, K scaled by the vertex factors, the primary's
    following) is the nominal loop of a design whose ``[admittance]`` and ``[admittance.shared]``
    gains are both scaled by those factors by hand; the certificate's vertex spectral radii are
    those loops' (a primary drifted the other way moves them at the 4th decimal)."""
    drift = shared_design.disturbances.drift.fraction
    mb = MultibodyCell(shared_design, controller, None)
    home = mb.cell.workpiece.home_pose
    parts, _ = mb.parts("medium", home, "at home")
    cert = certify_multibody(parts, drift, grid=1, steps=0)
    ad = shared_design.admittance
    by_hand = []
    for f in itertools.product((1 - drift, 1 + drift), repeat=3):
        scaled = dataclasses.replace(shared_design, admittance=dataclasses.replace(
            ad, mass=ad.mass * f[0], damping=ad.damping * f[1], stiffness=ad.stiffness * f[2],
            primary=tuple(g * x for g, x in zip(ad.primary, f))))
        cell = MultibodyCell(scaled, controller, None)
        assert cell.cell.primary_gains.stiffness[0] == pytest.approx(mb.cell.primary_gains.stiffness[0] * f[2])
        hand = multibody_loop(cell.parts("medium", home, "at home")[0])
        proved = multibody_loop(parts, parts.gains.scaled(*f))
        np.testing.assert_allclose(proved, hand, rtol=0, atol=1e-12 * np.abs(hand).max())
        by_hand.append(spectral_radius(hand))
    np.testing.assert_allclose(sorted(cert.vertex_spectral_radii), sorted(by_hand), rtol=1e-9)
    assert max(by_hand) - min(by_hand) > 1e-4          # the vertices differ: the comparison can tell
