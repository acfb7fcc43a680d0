"""Admittance and its certificates: exact discretisation, an independent loop build, no false
certificates, the paper's design certified, the destabilised design refused."""

from __future__ import annotations

import json

import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import hexalign
from hexalign.synthesis.admittance import AdmittanceError, AdmittanceGains, admittance_discrete
from hexalign.design.cell import build_cell
from hexalign.synthesis.certificate import (certify, certify_passivity, compensation_loop,
                                   secondary_poses_along, spectral_radius)
from hexalign.synthesis.certificate import cell_loop_parts


@pytest.fixture(scope="module")
def home_parts(design, workpiece, controller):
    _, home = workpiece.platform_poses(workpiece.home_pose)
    return cell_loop_parts(build_cell(design), controller, home)


def test_discrete_admittance_matches_continuous_step(design):
    gains = build_cell(design).gains
    period = design.simulation.control_period
    sysd = admittance_discrete(gains, period)
    steps = 400
    x = np.zeros(12)
    force = np.array([1e3, -2e3, 5e2, 10.0, -20.0, 5.0])
    out = []
    for _ in range(steps):
        x = np.asarray(sysd.A) @ x + np.asarray(sysd.B) @ force
        out.append(x[:6].copy())

    def rhs(_, y):  # M q'' + D q' + K q = F, independently of the state-space code
        q, v = y[:6], y[6:]
        return np.concatenate([v, (force - gains.damping * v - gains.stiffness * q) / gains.mass])

    t = period * np.arange(1, steps + 1)
    ref = solve_ivp(rhs, (0, t[-1]), np.zeros(12), t_eval=t, rtol=1e-12, atol=1e-18, method="DOP853").y[:6].T
    scale = np.abs(ref).max(axis=0)
    np.testing.assert_array_less(np.abs(np.array(out) - ref).max(axis=0) / scale, 1e-6)


def test_admittance_rejects_bad_gains():
    ones = np.ones(6)
    with pytest.raises(AdmittanceError, match="mass must be > 0"):
        AdmittanceGains(np.r_[ones[:5], 0.0], ones, ones)
    with pytest.raises(AdmittanceError, match="damping must be >= 0"):
        AdmittanceGains(ones, -ones, ones)
    with pytest.raises(AdmittanceError, match="6 diagonal entries"):
        AdmittanceGains(np.ones(5), ones, ones)


def _pc_loop(parts, gains, delay=0, cell=None):
    """The same loop interconnected with python-control blocks (independent of compensation_loop);
    ``delay`` samples of z^-d on the wrench path; ``cell``: :func:`_pc_cell` of ``parts`` when already
    built (it does not depend on the gains)."""
    adm = admittance_discrete(gains, parts.period)
    adm_q = ct.ss(adm.A, adm.B, np.asarray(adm.C)[:6], np.zeros((6, 6)), parts.period)
    back = ct.ss([], [], [], np.eye(6), parts.period)
    if delay:
        back = ct.append(*([ct.ss(ct.tf([1.0], [1.0] + [0.0] * delay, parts.period))] * 6))
    cell = _pc_cell(parts) if cell is None else cell
    closed = ct.feedback(cell * adm_q, back, sign=+1)
    return np.asarray(closed.A)


def _pc_cell(parts):
    """The gain-free part of :func:`_pc_loop`: the admittance's pose offset -> legs -> bushing wrench."""
    leg_open = ct.ss(parts.cylinder) * ct.ss(parts.controller)  # e -> [l, l']
    leg = ct.feedback(leg_open, ct.ss([], [], [], [[1.0, 0.0]], parts.period))  # l_c -> [l, l']
    legs = ct.append(*([leg] * 6))  # inputs l_c (6), outputs [l1, l1', l2, l2', ...]
    jq = parts.leg_jacobian
    sel_l = np.kron(np.eye(6), [[1.0, 0.0]])
    sel_v = np.kron(np.eye(6), [[0.0, 1.0]])
    t = parts.bushing_map
    wrench = -(t.T @ np.diag(parts.bushing_stiffness) @ t @ np.linalg.inv(jq) @ sel_l
               + t.T @ np.diag(parts.bushing_damping) @ t @ np.linalg.inv(jq) @ sel_v)
    return ct.ss([], [], [], wrench, parts.period) * legs * ct.ss([], [], [], jq, parts.period)


@pytest.mark.parametrize("factors", [(1, 1, 1), (1, 1e-3, 1), (2.0, 0.5, 3.0)])
def test_loop_matrix_matches_python_control_interconnection(home_parts, design, workpiece, controller, factors):
    _, pose = workpiece.platform_poses(design.targets["extensive"].pose)
    for parts in (home_parts, cell_loop_parts(build_cell(design), controller, pose)):
        gains = parts.gains.scaled(*factors)
        mine = np.sort(np.abs(np.linalg.eigvals(compensation_loop(parts, gains))))
        theirs = np.sort(np.abs(np.linalg.eigvals(_pc_loop(parts, gains))))
        np.testing.assert_allclose(mine, theirs, atol=1e-7)


def test_paper_design_is_certified(home_parts):
    nominal = certify(home_parts, 0.0)
    robust = certify(home_parts, 0.05)
    assert nominal.certified and robust.certified, (nominal.reason, robust.reason)
    assert nominal.decay_rate < 1 and robust.decay_rate < 1
    assert max(robust.vertex_spectral_radii) < robust.decay_rate
    assert max(robust.lmi_margins) < -1e-9 and robust.grid_max_margin < 0
    assert json.loads(robust.to_json())["certified"] is True
    assert "CERTIFIED" in robust.summary()


def test_damping_cut_1000x_is_not_certified(home_parts):
    bad = certify(home_parts.__class__(**{**home_parts.__dict__,
                                          "gains": home_parts.gains.scaled(1.0, 1e-3, 1.0)}), 0.0)
    assert not bad.certified
    assert "unstable: eigenvalue" in bad.reason and "|lambda| = 1.0" in bad.reason


def test_no_false_certificates(home_parts):
    rng = np.random.default_rng(20261215)
    base = home_parts.gains
    cell = _pc_cell(home_parts)                         # the draws change the gains only
    stable = unstable = 0
    for _ in range(200):
        # spread chosen so that about half the draws are unstable (low damping, high mass)
        gains = AdmittanceGains(base.mass * 10 ** rng.uniform(-0.3, 0.3, 6),
                                base.damping * 10 ** rng.uniform(-1.0, 1.0, 6),
                                base.stiffness * 10 ** rng.uniform(-1, 1, 6))
        parts = home_parts.__class__(**{**home_parts.__dict__, "gains": gains})
        cert = certify(parts, 0.05, grid=1)
        if cert.certified:
            # every vertex loop, built independently with python-control, is stable
            vertices = [gains.scaled(*f) for f in np.array(np.meshgrid([0.95, 1.05], [0.95, 1.05],
                                                                       [0.95, 1.05])).T.reshape(-1, 3)]
            assert max(spectral_radius(_pc_loop(parts, g, cell=cell)) for g in vertices) < 1
            stable += 1
        else:
            unstable += max(cert.vertex_spectral_radii) >= 1
    assert stable > 40 and unstable > 40  # the sample spans both sides


def test_measurement_delay_line(home_parts):
    # d extra samples of delay in the wrench: the loop has 6 d more states and a larger radius
    delayed = home_parts.__class__(**{**home_parts.__dict__, "delay": 3})
    a0, a3 = compensation_loop(home_parts), compensation_loop(delayed)
    assert a3.shape[0] == a0.shape[0] + 18
    assert spectral_radius(a3) != pytest.approx(spectral_radius(a0))


def test_passivity(design):
    cert = certify_passivity(build_cell(design).gains, 0.05)
    assert cert.certified and max(cert.lmi_margins) <= 1e-9


def test_along_motion_poses_reach_target(design, workpiece):
    poses = secondary_poses_along(build_cell(design).workpiece, design.targets["medium"].pose, 4)
    np.testing.assert_allclose(poses[-1], workpiece.platform_poses(design.targets["medium"].pose)[1])


def test_certify_design_summary(design, controller):
    out = hexalign.certify(design, controller, along=2, max_drift=False, fidelity="rigid-drive")
    assert out.certified, out.reason
    assert len(out.along_motion) == 2 * len(design.targets)
    data = json.loads(out.to_json())
    assert data["schema"] == "hexalign.certificate/2" and data["certified"] and "rigid-drive" in data["covers"]
    assert data["fidelity"] == "rigid-drive" and data["loads"] == []


def test_delay_margin_is_certified_near_the_stability_boundary(home_parts):
    """The certified delay (nominal gains) against the true margin: the largest delay at which the
    loop built with python-control's z^-d is still stable (its eigenvalues, not the LMI)."""
    import dataclasses

    from hexalign.synthesis.certificate import max_certified_delay

    cell = _pc_cell(home_parts)

    def radius(d):
        return np.abs(np.linalg.eigvals(_pc_loop(home_parts, home_parts.gains, delay=d, cell=cell))).max()

    boundary = next(d for d in range(40) if radius(d + 1) >= 1)
    assert boundary == 20 and radius(20) < 1 <= radius(21)       # stable up to 20 samples, not at 21

    def at(d):
        return certify(dataclasses.replace(home_parts, delay=d), 0.0, grid=1)

    # certified up to the boundary (the LMI's solver gives up at 20; one loop's Lyapunov function is then
    # the Stein equation's, re-checked the same way), and never beyond it: that would certify an
    # unstable loop, which the verdict calls not stable
    assert at(19).certified and at(20).certified and not at(21).certified
    assert at(21).verdict == "not stable"
    # the certified matrix at 19 is the python-control loop: same eigenvalues
    delayed = dataclasses.replace(home_parts, delay=19)
    mine = np.sort(np.abs(np.linalg.eigvals(compensation_loop(delayed))))
    theirs = np.sort(np.abs(np.linalg.eigvals(_pc_loop(delayed, delayed.gains, delay=19, cell=cell))))
    np.testing.assert_allclose(mine, theirs, atol=1e-7)
    # the search's contract (every delay up to the answer) on a short range
    assert max_certified_delay(home_parts, 0.0, limit=3) == (3, None)
