"""The compensation loop's blocks and builder against independent builds: python-control's
interconnection of the discrete blocks (1 axis), the six axis loops at home (6 axes), and
python-control's own simulation of the blocks the nonlinear loop steps."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from hexalign.design.spec import load_design
from hexalign.models.actuator import cylinder_physical_discrete
from hexalign.synthesis.certificate import compensation_blocks, compensation_loop
from hexalign.design.cell import build_cell
from hexalign.synthesis.compensation import (AdmittanceBank, AdmittanceBlock, BushingBlock, ControllerBank, CylinderBank,
                                             WrenchDelay, sampled_loop)
from hexalign.synthesis.certificate import cell_loop_parts

TUNED = "ms17_657_tuned.toml"


@pytest.fixture(scope="module")
def cylinder(design):
    return cylinder_physical_discrete(design.actuator, design.simulation.control_period)


def _axis(controller, cylinder, k, d, gains=None, delay=0, period=1e-3):
    adm = None if gains is None else AdmittanceBlock.discretise(*gains, period)
    return sampled_loop(ControllerBank.of(controller, 1), CylinderBank.of(cylinder, 1), BushingBlock.axis(k, d),
                        adm, WrenchDelay(delay, 1))


def _pc_axis(controller, cylinder, k, d, gains, delay, period):
    """The axis loop from python-control blocks: the admittance as a state-space realization of
    1 / (m s^2 + d s + k) sampled by c2d (as a state space: sampling the transfer function would
    round its tiny numerator), the leg loop by ``feedback``, the wrench -[k, d] [l, l'], z^-delay on
    the wrench path. Returns the closed loop Delta q -> F and q_c / F."""
    m, da, ka = gains
    adm = ct.c2d(ct.tf2ss(ct.tf([1.0], [m, da, ka])), period, "zoh")
    leg = ct.feedback(ct.ss(cylinder) * ct.ss(controller), ct.ss([], [], [], [[1.0, 0.0]], period))
    wrench = ct.ss([], [], [], [[-k, -d]], period) * leg                     # l_c -> F
    back = ct.ss(ct.tf([1.0], [1.0] + [0.0] * delay, period)) * ct.ss(adm)   # F -> q_c
    return ct.feedback(wrench, back, sign=+1), back


def _matched(a: np.ndarray, b: np.ndarray) -> float:
    """Largest distance between the eigenvalue sets a and b, paired one to one."""
    dist = np.abs(a[:, None] - b[None, :])
    rows, cols = linear_sum_assignment(dist)
    return float(dist[rows, cols].max())


@pytest.mark.parametrize("delay", [0, 2])
@pytest.mark.parametrize("axis", [0, 4])
@pytest.mark.parametrize("which", ["paper", "tuned"])
def test_axis_loop_is_the_python_control_interconnection(design, controller, cylinder, delay, axis, which):
    chosen = design if which == "paper" else load_design(design.source.parent / TUNED)
    g = build_cell(chosen).gains
    gains = (g.mass[axis], g.damping[axis], g.stiffness[axis])
    k, d = design.bushing.stiffness[axis], design.bushing.damping[axis]
    period = design.simulation.control_period
    loop = _axis(controller, cylinder, k, d, gains, delay, period)
    closed, back = _pc_axis(controller, cylinder, k, d, gains, delay, period)
    mine, theirs = np.linalg.eigvals(loop.a), np.linalg.eigvals(np.asarray(closed.A))
    assert mine.size == theirs.size
    assert _matched(mine, theirs) < 1e-9
    # the input and outputs: Delta q -> F and Delta q -> q_c, on the unit circle
    z = np.exp(1j * np.logspace(-1, np.log10(np.pi / period) - 0.01, 40) * period)
    resolvent = np.linalg.solve(z[:, None, None] * np.eye(loop.a.shape[0]) - loop.a,
                                np.broadcast_to(loop.b, (z.size,) + loop.b.shape))
    force = (loop.c_force @ resolvent)[:, 0, 0]
    qc = (loop.c_error @ resolvent)[:, 0, 0]
    ref_force = closed(z)
    np.testing.assert_allclose(force, ref_force, rtol=1e-7, atol=1e-9 * np.abs(ref_force).max())
    np.testing.assert_allclose(qc, back(z) * ref_force, rtol=1e-7, atol=1e-9 * np.abs(qc).max())


def test_axis_loop_without_admittance_is_the_leg_loop(design, controller, cylinder):
    k, d = design.bushing.stiffness[0], design.bushing.damping[0]
    period = design.simulation.control_period
    loop = _axis(controller, cylinder, k, d, period=period)
    leg = ct.feedback(ct.ss(cylinder) * ct.ss(controller), ct.ss([], [], [], [[1.0, 0.0]], period))
    assert _matched(np.linalg.eigvals(loop.a), np.linalg.eigvals(np.asarray(leg.A))) < 1e-9
    assert not np.any(loop.c_error)


def test_a_wrong_bushing_damping_sign_is_seen(design, controller, cylinder):
    """The interconnection test discriminates: the damping's sign moves the eigenvalues."""
    g = build_cell(design).gains
    gains = (g.mass[0], g.damping[0], g.stiffness[0])
    k, d = design.bushing.stiffness[0], design.bushing.damping[0]
    closed, _ = _pc_axis(controller, cylinder, k, d, gains, 0, 1e-3)
    wrong = _axis(controller, cylinder, k, -d, gains)
    assert _matched(np.linalg.eigvals(wrong.a), np.linalg.eigvals(np.asarray(closed.A))) > 1e-6


@pytest.mark.parametrize("delay", [0, 3])
def test_six_axis_loop_at_home_is_six_axis_loops(design, controller, cylinder, workpiece, delay):
    """At home the six coupled axes decouple: the 6-axis loop's eigenvalues are the union of the six
    1-axis loops' (axis j with its own admittance gains and bushing stiffness and damping)."""
    _, home = workpiece.platform_poses(workpiece.home_pose)
    g = build_cell(load_design(design.source.parent / TUNED)).gains
    parts = cell_loop_parts(build_cell(design), controller, home, gains=g, delay=delay)
    full = np.linalg.eigvals(sampled_loop(**compensation_blocks(parts)).a)
    axes = np.concatenate([np.linalg.eigvals(_axis(controller, cylinder, design.bushing.stiffness[j],
                                                   design.bushing.damping[j],
                                                   (g.mass[j], g.damping[j], g.stiffness[j]), delay).a)
                           for j in range(6)])
    assert full.size == axes.size
    assert _matched(full, axes) < 1e-9
    np.testing.assert_array_equal(compensation_loop(parts), sampled_loop(**compensation_blocks(parts)).a)


def test_blocks_step_as_python_control_simulates_them(design, controller):
    """The steps the nonlinear loop takes (the runs' admittance bank, the controller bank) against
    ct.forced_response, two runs with different gains, one of them switched midway."""
    period = design.simulation.control_period
    rng = np.random.default_rng(4)
    n = 50
    gains = build_cell(design).gains
    nominal, drifted = (AdmittanceBlock.from_gains(g, period) for g in (gains, gains.scaled(0.9, 1.1, 0.95)))
    bank_a = AdmittanceBank(nominal, 2)
    force = rng.normal(size=(n, 2, 6)) * 1e3
    x = np.zeros((2, 12))
    states = []
    for k, f in enumerate(force):
        if k == n // 2:
            bank_a.set(1, drifted)
        states.append(x)
        x = bank_a.step(x, f)
    states = np.array(states)
    ref0 = ct.forced_response(nominal.system, U=force[:, 0].T, X0=np.zeros(12)).states.T[:n]
    np.testing.assert_allclose(states[:, 0], ref0, rtol=1e-12, atol=1e-12 * np.abs(ref0).max())
    half = ct.forced_response(nominal.system, U=force[:n // 2, 1].T, X0=np.zeros(12), return_x=True)
    x_mid = nominal.a @ half.states[:, -1] + nominal.b @ force[n // 2 - 1, 1]
    ref1 = np.vstack([half.states.T,
                      ct.forced_response(drifted.system, U=force[n // 2:, 1].T, X0=x_mid).states.T[:n - n // 2]])
    np.testing.assert_allclose(states[:, 1], ref1, rtol=1e-12, atol=1e-12 * np.abs(ref1).max())
    bank = ControllerBank.of(controller, 12)
    err = rng.normal(size=(n, 2, 12)) * 1e-4                # two runs, twelve legs
    state, outs = bank.rest((2,)), []
    for e in err:
        u, state = bank.step(state, e)
        outs.append(u)
    outs = np.array(outs)
    for r, leg in ((0, 0), (1, 11)):
        ref_u = ct.forced_response(ct.ss(controller), U=err[:, r, leg]).outputs
        np.testing.assert_allclose(outs[:, r, leg], ref_u, rtol=1e-10, atol=1e-12 * np.abs(ref_u).max())


def test_blocks_must_agree_on_the_axes(controller, cylinder):
    with pytest.raises(ValueError, match="same number of axes"):
        sampled_loop(ControllerBank.of(controller, 6), CylinderBank.of(cylinder, 6), BushingBlock.axis(1.0, 1.0))
