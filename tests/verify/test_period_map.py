"""The period map written once (verify.blocks, verify.wire, verify.period): the certificate's loop matrix
is its Jacobian and equals the loop matrix written out by hand (synthesis.multibody_certificate.multibody_loop,
the oracle); the composition of the blocks' Jacobians equals CasADi's Jacobian of the whole map; the
compiled engine running the map gives the numpy reference loop's records for every admittance mode,
with the wrench prediction and a delayed channel, on both plants; wiring mistakes are refused."""

from __future__ import annotations

import dataclasses

import casadi as ca
import numpy as np
import pytest

from hexalign.certification import MultibodyCell
from hexalign.design.cell import build_cell
from hexalign.plan import build_plan
from hexalign.design.spec import SensorsSpec
from hexalign.models.sensors import SensorSpec
from hexalign.modes import mode_twin
from hexalign.synthesis.multibody_certificate import multibody_loop
from hexalign.verify.blocks import Admittance, ForceChannel, GeneralisedForce, SyncedWrench
from hexalign.verify.campaign import run_specs
from hexalign.verify.loop import simulate
from hexalign.verify.period import MultibodyLoopMatrix
from hexalign.verify.wire import WiringError, wire
from hexalign.verify.model import loop_model
from hexalign.synthesis.certificate import cell_loop_parts

OFF_HOME = np.array([0.01, -0.02, 0.03, 0.02, -0.01, 0.03])      # m, rad: a pose away from home


def _variants(design):
    observed = dataclasses.replace(design, admittance=dataclasses.replace(design.admittance, force_source="legs"),
                                   sensors=SensorsSpec(legs=SensorSpec(2, 250.0, 1)))
    return {"primary-secondary": design,
            "shared": mode_twin(design, "shared", "none"),
            "shared, predicted": mode_twin(design, "shared", "wrench-prediction"),
            "predicted, filtered bushing": dataclasses.replace(
                mode_twin(design, "primary-secondary", "wrench-prediction"),
                sensors=SensorsSpec(bushing=SensorSpec(2, 300.0, 2))),
            "observer, filtered legs": observed}


@pytest.fixture(scope="module")
def parts_by_variant(design, controller):
    out = {}
    for name, variant in _variants(design).items():
        mb = MultibodyCell(variant, controller, None)
        out[name] = mb.parts("medium", mb.cell.workpiece.home_pose + OFF_HOME, "off home")[0]
    return out


@pytest.mark.parametrize("name", ["primary-secondary", "shared", "shared, predicted", "predicted, filtered bushing",
                          "observer, filtered legs"])
@pytest.mark.parametrize("delay, horizon", [(0, None), (3, None), (3, 1)])
def test_the_certificates_loop_matrix_is_the_hand_written_loop(parts_by_variant, name, delay, horizon):
    parts = dataclasses.replace(parts_by_variant[name], delay=delay, prediction_horizon=horizon)
    assert isinstance(parts.loop_matrix, MultibodyLoopMatrix)          # the certificate takes the map's Jacobian
    drifted = parts.gains.scaled(1.05, 0.95, 1.05)                      # a drift vertex: both gain sets move
    for gains in (None, drifted):
        wired, oracle = parts.matrix(gains), multibody_loop(parts, gains)
        assert wired.shape == oracle.shape
        np.testing.assert_allclose(wired, oracle, rtol=0, atol=1e-14 * np.abs(oracle).max())
    # the drift reaches the admittance's rows (so the equality above is not of two loops that ignore it)
    rows = parts.loop_matrix.period_map(parts).block_slice("admittance")
    nominal = parts.matrix()[rows]
    assert np.abs(parts.matrix(drifted)[rows] - nominal).max() > 1e-3 * np.abs(nominal).max()


def test_the_blocks_jacobians_compose_to_the_jacobian_of_the_whole_map(parts_by_variant):
    # second method: CasADi differentiates the whole map, the wire composes each block's Jacobian
    parts = dataclasses.replace(parts_by_variant["shared, predicted"], delay=2)
    matrix = parts.loop_matrix
    period_map = matrix.period_map(parts)
    state, inputs = ca.SX.sym("x", period_map.state_size), ca.SX.sym("u", period_map.input_size)
    step = period_map.function("whole", [], symbols=ca.SX)
    jac = ca.Function("whole_jacobian", [state, inputs], [ca.jacobian(step(state, inputs)[0], state)])
    operating = matrix.operating_inputs(parts, None, period_map)
    whole = np.asarray(jac(np.zeros(period_map.state_size), operating).full())
    composed = period_map.linearise(np.zeros(period_map.state_size), operating)
    np.testing.assert_allclose(composed, whole, rtol=0, atol=1e-13 * np.abs(whole).max())


def _short(specs, n=800):
    return [dataclasses.replace(s, workpiece_path=s.workpiece_path[:n], asynchrony=s.asynchrony[:n]) for s in specs]


@pytest.mark.parametrize("fidelity", ["rigid-drive", "multibody"])
def test_the_compiled_map_runs_shared_impedance_with_the_prediction_as_the_reference(design, controller, fidelity):
    shared = mode_twin(design, "shared", "wrench-prediction")
    model = dataclasses.replace(loop_model(build_cell(shared), controller), bushing_sensor=SensorSpec(delay_samples=3))
    specs = _short(run_specs(build_plan(shared), [6], 1))
    compiled = simulate(model, specs, fidelity, engine="compiled")
    reference = simulate(model, specs, fidelity, engine="numpy")
    assert [r.info["engine"] for r in compiled] == ["compiled", "compiled"]
    assert reference[0].info["engine_reason"] == "engine 'numpy' was asked for"
    length, force_rtol = 1e-12, 1e-9
    for a, b in zip(compiled, reference):
        np.testing.assert_allclose(a.compensation, b.compensation, rtol=0, atol=length)
        np.testing.assert_allclose(a.workpiece_pose, b.workpiece_pose, rtol=0, atol=length)   # the primary's yield
        scale = np.abs(b.internal_force).max()
        np.testing.assert_allclose(a.internal_force, b.internal_force, rtol=0, atol=force_rtol * scale)
    # the features matter here: without the prediction (or the primary's yield) the records differ
    plain = dataclasses.replace(model, wrench_prediction=False)
    assert np.abs(simulate(plain, specs[:1], fidelity, engine="numpy")[0].compensation
                  - reference[0].compensation).max() > 1e-7
    assert np.abs(reference[0].workpiece_pose - reference[1].workpiece_pose).max() > 1e-7


def test_wiring_mistakes_are_refused():
    channel, synced = ForceChannel(2), SyncedWrench()
    with pytest.raises(WiringError, match="inputs left open"):
        wire([channel, synced], {"channel.signal": "in.f", "channel.first": "in.first"})
    with pytest.raises(WiringError, match=r"sizes differ \(admittance.coefficients takes 36, synced.drive gives 6\)"):
        wire([Admittance(), synced], {"admittance.force": "synced.f_in", "admittance.coefficients": "synced.drive",
                                      "admittance.on": "in.on", "synced.f_mea": "in.f", "synced.reading": "in.f",
                                      "synced.sync": "in.s"})
    with pytest.raises(WiringError, match="no such block output"):
        wire([channel], {"channel.signal": "synced.nothing", "channel.first": "in.first"})
    force = GeneralisedForce()
    with pytest.raises(WiringError, match="algebraic loop"):
        wire([force, synced], {"force.p2": "in.p2", "force.wrench": "synced.drive", "synced.f_mea": "force.force",
                               "synced.reading": "force.force", "synced.sync": "in.s"})


@pytest.mark.parametrize("delay", [0, 3])
def test_the_rigid_drive_map_is_the_secondary_loop_beside_the_primary_leg_loops(cell, controller, delay):
    # the rigid-drive plant wired by the period map (both platforms) against the paper's secondary loop written
    # out by hand (synthesis.compensation.sampled_loop): in primary-secondary mode the primary's legs only
    # feed the bushing, so the spectrum is the secondary loop's and six copies of one leg's position loop
    from hexalign.synthesis.certificate import compensation_loop
    from hexalign.synthesis.compensation import BushingBlock, ControllerBank, CylinderBank, sampled_loop
    from hexalign.synthesis.multibody_certificate import SampledLoopFamily
    from hexalign.verify.period import RigidLoopMatrix

    model = loop_model(cell, controller)
    p1, p2 = cell.home_poses
    family = SampledLoopFamily(cell.gains, cell.period, RigidLoopMatrix(cell, tuple(model.controller), model.cylinder,
                                                                        p1, p2), delay=delay)
    wired = np.linalg.eigvals(family.matrix())
    leg = sampled_loop(ControllerBank.of(controller, 1), CylinderBank.of(model.cylinder, 1), BushingBlock.axis(0, 0)).a
    expected = np.concatenate([np.linalg.eigvals(compensation_loop(cell_loop_parts(cell, controller, delay=delay))),
                               np.tile(np.linalg.eigvals(leg), 6)])
    assert wired.size == expected.size
    gap = np.abs(wired[:, None] - expected[None, :])
    assert gap.min(axis=1).max() < 1e-12 and gap.min(axis=0).max() < 1e-12
