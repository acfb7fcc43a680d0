"""The multibody certificate against the nonlinear multibody loop, eigenvalues and its refusals."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import scipy.linalg as sla

from hexalign.certification import CertificationError, MultibodyCell
from hexalign.synthesis.certificate import spectral_radius
from hexalign.synthesis.compensation import AdmittanceBlock, ControllerBank
from hexalign.synthesis.multibody_certificate import certify_multibody, max_multibody_delay, multibody_loop
from hexalign.verify.loop import simulate
from hexalign.verify.model import RunSpec
from hexalign.verify.model import loop_model


def _with_screw(design, stiffness):
    return dataclasses.replace(design, actuator=dataclasses.replace(design.actuator, servo_stiffness=stiffness))


def _observed(design, order=2, corner=250.0, delay=1):
    """The design with the leg-force observer driving the admittance through a filtered, delayed channel."""
    from hexalign.design.spec import SensorsSpec
    from hexalign.models.sensors import SensorSpec

    return dataclasses.replace(design, admittance=dataclasses.replace(design.admittance, force_source="legs"),
                               sensors=SensorsSpec(legs=SensorSpec(order, corner, delay)))


def _probe(design, controller, load, stiffness, seconds, substeps, step=1e-6, at_rest=True):
    """Nonlinear multibody run at rest with a measurement step on secondary leg 3 (minus the run
    without it, when ``at_rest``), and the linearised loop's prediction of the same step. A probe of the
    loop's physics: the length monitor does not judge its legs' departure from G(z) (``length_watched``),
    which a growing mode's legs pass by design."""
    legs_source = design.admittance.force_source == "legs"
    mb = MultibodyCell(_with_screw(design, stiffness), controller, None)
    home = mb.cell.workpiece.home_pose
    parts, describe = mb.parts(load, home, "home")
    model = loop_model(dataclasses.replace(mb.cell, multibody_substeps=substeps), controller)
    n = int(round(seconds / mb.cell.period))
    path = np.tile(home, (n, 1))
    legs = np.zeros((n, 12))
    legs[5:, 8] = step
    source = "legs" if legs_source else "bushing"
    probe = {"force_source": source, "length_watched": False}
    runs = [RunSpec("step", path, np.zeros((n, 6)), True, mb.masses[load], leg_step=legs, **probe)]
    runs += [RunSpec("rest", path, np.zeros((n, 6)), True, mb.masses[load], **probe)] if at_rest else []
    records = simulate(model, runs, "multibody")
    signal = "compensation" if legs_source else "bushing_wrench"
    nonlinear = getattr(records[0], signal) - (getattr(records[1], signal) if at_rest else 0.0)
    # the step enters the measured extensions, i.e. the leg errors, like -C_l x
    a = multibody_loop(parts)
    ad, bd = parts.plant_discrete
    _, bk, _, dk = ControllerBank.of(parts.controller, 12).matrices      # in the loop matrix's coordinates
    b_step = np.zeros((a.shape[0], 12))
    npl, nkk = ad.shape[0], bk.shape[0]
    b_step[:npl], b_step[npl:npl + nkk] = -bd @ dk, -bk
    if legs_source:       # the observer sees the step in the extensions it reads
        adm = AdmittanceBlock.from_gains(parts.gains, parts.period)
        b_step[npl + nkk:npl + nkk + 12] = adm.b @ parts.bushing_map.T @ parts.observer.extension
    x, linear = np.zeros(a.shape[0]), []
    for k in range(n):
        # the observed loop: q_c, driven by the observer's estimate alone (the bushing's part of the
        # wrench is the position loop's)
        linear.append(x[npl + nkk:npl + nkk + 6] if legs_source else parts.plant.c_wrench @ x[:48])
        x = a @ x + b_step @ (legs[k])
    return nonlinear, np.array(linear), parts, describe


def test_linearised_loop_predicts_the_nonlinear_multibody_loop(design, controller):
    """A 1 um measurement step: the bushing wrench of the trapezoidal multibody run (8 steps per
    period) against the linearised loop sampled exactly, over 0.1 s."""
    nonlinear, linear, _, _ = _probe(design, controller, "light", design.actuator.servo_stiffness, 0.1, 8)
    peak = np.abs(linear).max()
    assert peak > 1.0                                          # newtons: the step moved the cell
    assert np.abs(nonlinear - linear).max() <= 0.02 * peak


def test_linearised_observer_loop_predicts_the_nonlinear_multibody_loop(design, controller):
    """The same step with the leg-force observer driving the admittance through its filtered (2nd-order,
    250 Hz) and delayed (1 sample) channel: the compensation q_c (driven by the observer's estimate
    alone) of the nonlinear run (filter stepped at 8 substeps, observer nonlinear) against the loop
    with the continuous filter sampled exactly and the observer linearised."""
    observed = _observed(design)
    nonlinear, linear, parts, _ = _probe(observed, controller, "light", design.actuator.servo_stiffness, 0.1, 8)
    assert parts.observer is not None and parts.plant_discrete[0].shape[0] == 48 + 36 * 2
    peak = np.abs(linear).max(axis=0)
    assert peak.max() > 1e-9                                    # metres: the estimate moved q_c
    # within 1e-3 of the peak (8e-5 measured: the filter's first-order hold at the substeps and the
    # observer's central differences; dropping the observer's previous-rate term errs by 2e-2)
    assert np.all(np.abs(nonlinear - linear).max(axis=0) <= 1e-3 * peak.max())


def test_soft_screws_are_refused_and_the_refused_mode_grows_in_the_time_domain(design, controller):
    """2e5 N/mm, medium load: the certificate names a growing mode; the nonlinear run grows at its rate."""
    nonlinear, linear, parts, describe = _probe(design, controller, "medium", 2e8, 0.5, 4, step=1e-4, at_rest=False)
    cert = certify_multibody(parts, 0.0, describe=describe)
    assert not cert.certified and "unstable" in cert.reason and "Hz" in cert.reason
    assert "workpiece" in cert.reason and "leg" in cert.reason
    rho = spectral_radius(multibody_loop(parts))
    assert rho > 1

    def growth(w):                      # per-sample growth of the envelope, 0.3-0.4 s against 0.4-0.5 s
        early, late = np.abs(w[300:400]).max(), np.abs(w[400:500]).max()
        return np.log(late / early) / 100
    # the nonlinear run grows as the linearised loop does (the start's offset adds to the step there),
    # and both at the rate of the refused eigenvalue
    assert growth(nonlinear) > 0 and abs(growth(nonlinear) / growth(linear) - 1) <= 0.15
    assert abs(growth(linear) / np.log(rho) - 1) <= 0.25


def _second_proof(a, rho):
    """A second method proves decay at rho: scipy's Lyapunov solver (Bartels-Stewart on the bilinear
    transform, not Smith doubling) in coordinates of its own (LAPACK balancing, then each state scaled
    by the square root of a first solution's diagonal; both powers of two, so exact), and the decrease
    checked by Cholesky factorisations (not eigenvalues) of the diagonally scaled matrices, shifted by
    a bound of the rounding in forming them."""
    _, (scale, _) = sla.matrix_balance(a, permute=False, separate=True)
    a = a * scale[None, :] / scale[:, None]
    first = sla.solve_discrete_lyapunov((a / rho).T, np.eye(a.shape[0]))
    if not np.all(np.diag(first) > 0):
        return False
    d = 2.0 ** np.round(0.5 * np.log2(np.diag(first)))
    a = a * (1 / d)[None, :] * d[:, None]
    p = sla.solve_discrete_lyapunov((a / rho).T, np.eye(a.shape[0]))
    p = (p + p.T) / 2
    n, eps = a.shape[0], np.finfo(float).eps
    w = 1 / np.sqrt(np.diag(p))
    m = (a.T @ p @ a - rho**2 * p) * w[:, None] * w[None, :]
    rounding = 4 * n * eps * np.linalg.norm((np.abs(a).T @ np.abs(p) @ np.abs(a) + np.abs(p)) * w[:, None] * w[None, :])
    try:
        np.linalg.cholesky(p * w[:, None] * w[None, :] - rounding * np.eye(n))
        np.linalg.cholesky(-(m + m.T) / 2 - rounding * np.eye(n))
    except np.linalg.LinAlgError:
        return False
    return True


def test_the_decay_rate_is_the_tightest_the_lyapunov_function_proves(design, controller):
    mb = MultibodyCell(design, controller, None)
    parts, _ = mb.parts("heavy", mb.cell.workpiece.home_pose, "home")
    rho = spectral_radius(multibody_loop(parts))          # eigenvalues: the bound no certificate can beat
    cert = certify_multibody(parts, 0.0)
    assert cert.certified and rho < cert.decay_rate <= rho + 1e-3 * (1 - rho)
    assert _second_proof(multibody_loop(parts), cert.decay_rate)
    robust = certify_multibody(parts, 0.05)
    vertex = max(spectral_radius(multibody_loop(parts, parts.gains.scaled(*f)))
                 for f in [(0.95, 0.95, 0.95), (1.05, 1.05, 1.05), (1.05, 0.95, 0.95), (0.95, 1.05, 1.05),
                           (0.95, 0.95, 1.05), (1.05, 1.05, 0.95), (0.95, 1.05, 0.95), (1.05, 0.95, 1.05)])
    assert robust.certified and vertex < robust.decay_rate <= vertex + 1e-3 * (1 - vertex)


def test_no_certified_point_of_the_map_has_an_unstable_pose(design, controller):
    """Certificates against eigenvalues at 2e5, 6e5 and 2e6 N/mm (the issue's three), every load, home
    and the target poses: certified implies every pose's spectral radius below 1."""
    from hexalign.stability import stability_map

    smap = stability_map(design, (2e8, 6e8, 2e9), controller)
    assert len(smap.points) == 9
    for p in smap.points:
        mb = MultibodyCell(_with_screw(design, p.stiffness), controller, None)
        wp = mb.cell.workpiece
        poses = [wp.home_pose] + [t.pose for t in design.targets.values()]
        worst = max(spectral_radius(multibody_loop(mb.parts(p.load, pose, "")[0])) for pose in poses)
        assert p.certified == (worst < 1), (p, worst)
    # 2e6 N/mm: the light load certified, the heavy one refused on its rocking mode
    verdicts = {(p.stiffness, p.load): p.certified for p in smap.points}
    assert verdicts[(2e9, "light")] and not verdicts[(2e9, "heavy")]


def test_delay_margin_is_certified_up_to_the_stability_boundary(design, controller):
    mb = MultibodyCell(design, controller, None)
    parts, _ = mb.parts("medium", mb.cell.workpiece.home_pose, "home")
    certified, stable, failing = max_multibody_delay(parts, 0.0, limit=25)
    boundary = next(d for d in range(30) if spectral_radius(multibody_loop(dataclasses.replace(parts, delay=d))) >= 1)
    assert stable == boundary - 1
    # the certificate reaches the boundary the eigenvalues give (the Stein solutions in rescaled
    # coordinates and the scale-aware re-check; the earlier relative tolerance stopped at 9 of 20)
    assert certified == stable and failing is not None
    # every certified delay is proven by the second method too (at the rate halfway to the unit circle)
    for d in range(certified + 1):
        a = multibody_loop(dataclasses.replace(parts, delay=d))
        assert _second_proof(a, 0.5 * (1 + spectral_radius(a))), d


def test_a_pose_that_cannot_be_linearised_is_a_clear_error(design, controller):
    mb = MultibodyCell(design, controller, None)
    flat = mb.cell.workpiece.home_pose.copy()
    flat[2] -= mb.cell.workpiece.platform_poses(flat)[1][2]    # the secondary's platform in its base plane
    with pytest.raises(CertificationError, match=r"cannot be linearised at the test pose \(load 'light'"):
        mb.parts("light", flat, "at the test pose")


def test_cli_certifies_the_multibody_cell_by_default(capsys):
    import json

    from hexalign.cli import main

    assert main(["certify", "--along", "1", "--delay-limit", "3", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["schema"] == "hexalign.certificate/2" and data["fidelity"] == "multibody"
    assert data["covers"].startswith("multibody") and "end stops" in data["covers"]
    assert [v["load"] for v in data["loads"]] == ["light", "medium", "heavy"] and data["certified"]
    assert 0 <= data["max_delay_samples"] <= data["stable_delay_samples"]
    # the reported rate is the worst load's, recomputed from the per-load verdicts: the slowest decay
    # (largest rho) is the only rate proven for every load; so are the nominal and robust certificates shown
    rates = [v["robust"]["decay_rate"] for v in data["loads"]]
    assert max(rates) > min(rates)                    # the loads differ, so the best is not the worst
    worst = data["loads"][int(np.argmax(rates))]
    # a selection, not a recomputation: the very number, so compared exactly
    assert data["decay_rate"] == max(rates) == data["robust"]["decay_rate"]
    assert data["robust"] == worst["robust"] and data["nominal"] == worst["nominal"]
    # the switching of the drifting gains, per load and at every pose along the motions: its kind and its rate
    # against the design's drift schedule (one jump per 400-sample segment, 10 segments over the 4001 samples)
    for v in data["loads"]:
        sw = v["robust"]["extra"]["switching"]
        assert sw["certified"] and sw["kind"] in ("common quadratic", "average dwell time")
        assert sw["dwell_samples"] == 400 and sw["largest_step"] == pytest.approx(0.1, rel=1e-12) and v["robust"]["decay_rate"] < sw["decay_rate"] < 1
    assert all(a["switching"]["certified"] for a in data["along_motion"])


def test_scaled_recheck_accepts_wide_lyapunov_functions_and_refuses_rounding():
    from hexalign.synthesis.certificate import scaled_lyapunov_check

    a = np.array([[0.5, 1e-3], [0.0, 0.5]])
    # a P spanning twelve decades whose decrease is 30 % of every entry: valid, though relative to
    # ||P|| the decrease of the first state is 1e-13 (below the old relative tolerance)
    p = sla.solve_discrete_lyapunov((a / 0.6).T, np.diag([1.0, 1e12]))
    pmin, worst = scaled_lyapunov_check([a], p, 0.6)
    assert pmin > 0 and worst < 0
    # below the spectral radius no P can prove the rate
    assert scaled_lyapunov_check([a], p, 0.45)[1] > 0
    # a decrease of 1e-17 is below what forming A^T P A - rho^2 P can resolve: refused
    pmin, worst = scaled_lyapunov_check([np.array([[0.5]])], np.array([[1.0]]), 0.5 + 1e-17)
    assert worst > 0


@pytest.mark.filterwarnings("ignore::scipy.linalg.LinAlgWarning")   # the second proof's solve is ill-conditioned
def test_the_rate_search_keeps_only_what_the_recheck_proves():                  # by design; its answer is checked
    """A defective (Jordan) loop: a Stein solution exists for every rate above 0.9, but near 0.9 its
    decrease is below what floating point resolves. The search stops where the re-check still passes,
    and that rate is proven by the second method; a search that believed the solver would go on to
    0.90000x, which neither re-check can prove."""
    from hexalign.synthesis.multibody_certificate import _coordinates, _tightest_rate

    a = np.array([[0.9, 1e4, 0.0], [0.0, 0.9, 1e4], [0.0, 0.0, 0.9]])
    scale = _coordinates(a, 0.9)
    found = _tightest_rate(a * scale[None, :] / scale[:, None], 0.9)
    assert found is not None and 0.9 + 1e-5 < found[0] < 0.95
    assert _second_proof(a, found[0])
