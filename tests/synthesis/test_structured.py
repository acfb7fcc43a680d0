"""Fixed-structure H-infinity (hinfstruct): the PID's closed form, the paper's problem against the
full-order optimum and a plain Nelder-Mead's figure, a dense frequency sweep, and the certificate
failing below the achieved norm."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from hexalign.problem import position_problem
from hexalign.synthesis.hinf import closed_loop
from hexalign.synthesis.plant import mixed_sensitivity_plant
from hexalign.synthesis.structured import StructuredError, bounded_real_certificate, hinfstruct, pid_controller

NELDER_MEAD_PID = 2.70024      # a plain Nelder-Mead over PI/PID gains on this problem (issue 15)


def test_the_pid_is_its_formula_and_its_tustin_transform():
    kp, ki, kd, tau = 0.3, 200.0, 1e-4, 1e-3
    K = pid_controller(kp, ki, kd, tau)
    for w in (0.5, 30.0, 2000.0):
        s = 1j * w
        assert complex(np.squeeze(K(s))) == pytest.approx(kp + ki / s + kd * s / (tau * s + 1), rel=1e-12)
    Kd = pid_controller(kp, ki, kd, tau, dt=1e-3)
    tustin = ct.c2d(K, 1e-3, method="bilinear")
    z = np.exp(1j * 100.0 * 1e-3)
    assert complex(np.squeeze(Kd(z))) == pytest.approx(complex(np.squeeze(tustin(z))), rel=1e-9)


@pytest.fixture(scope="module")
def problem(design):
    G, W1, W2, W3 = position_problem(design)
    return mixed_sensitivity_plant(G, W1, W2, W3)


@pytest.fixture(scope="module")
def pid(problem):
    return hinfstruct(problem, 1, 1, "pid")


def test_a_pid_on_the_paper_problem_is_certified_and_beats_nelder_mead(problem, pid):
    assert pid.lower_bound <= pid.gamma < NELDER_MEAD_PID
    assert pid.gamma - pid.lower_bound < 0.01 * pid.lower_bound       # a PID is nearly full-order here
    cl = closed_loop(problem, pid.controller)
    assert np.all(np.linalg.eigvals(np.asarray(cl.A)).real < 0)
    # the achieved norm by an independent dense sweep around the peak region
    w = np.logspace(-2, 5, 30000)
    peak = max(np.linalg.svd(np.atleast_2d(cl(1j * wk)), compute_uv=False).max() for wk in w)
    assert peak == pytest.approx(pid.gamma, rel=1e-4)
    assert pid.certificate.holds and pid.certificate.gamma == pytest.approx(pid.gamma * (1 + 1e-4))
    with pytest.raises(StructuredError, match="bounded-real LMI"):
        bounded_real_certificate(cl, pid.gamma * (1 - 1e-3))          # below the norm it cannot hold


def _same_response(rebuilt, delivered, points):
    """The largest relative difference of two SISO controllers' responses at the points (s or z)."""
    return max(abs(complex(np.squeeze(rebuilt(p))) - complex(np.squeeze(delivered(p))))
               / abs(complex(np.squeeze(delivered(p)))) for p in points)


def test_the_reported_pid_parameters_rebuild_the_delivered_controller(pid):
    """The round trip: pid_controller of the reported kp, ki, kd, tau is the controller hinfstruct
    delivers, at frequencies across the band (a parameter missing the search's scaling to the plant's
    band, ki reported as ki / w0, is off by orders of magnitude)."""
    rebuilt = pid_controller(**pid.parameters)
    assert set(pid.parameters) == {"kp", "ki", "kd", "tau"}
    assert _same_response(rebuilt, pid.controller, 1j * np.logspace(-2, 5, 40)) < 1e-9


def test_a_discrete_pid_at_the_control_rate(problem):
    sampled = ct.c2d(problem, 1e-3, method="zoh")
    res = hinfstruct(sampled, 1, 1, "pid")
    assert res.controller.dt == 1e-3 and res.certificate.holds
    # its parameters rebuild it (Tustin at the period), up to the Nyquist frequency
    rebuilt = pid_controller(**res.parameters, dt=1e-3)
    assert _same_response(rebuilt, res.controller, np.exp(1j * np.logspace(-2, np.log10(np.pi / 1e-3), 40)
                                                          * 1e-3)) < 1e-9
    assert res.lower_bound == pytest.approx(3.341, abs=1e-3) and res.lower_bound <= res.gamma < 1.02 * res.lower_bound
    cl = closed_loop(sampled, res.controller)
    assert np.abs(np.linalg.eigvals(np.asarray(cl.A))).max() < 1


def test_a_free_second_order_controller_is_no_worse_than_the_pid(problem, pid):
    res = hinfstruct(problem, 1, 1, "order", order=2)
    assert res.controller.nstates == 2 and res.certificate.holds
    assert res.lower_bound <= res.gamma <= pid.gamma * (1 + 1e-9)
    # its parameters are the realization, A, B, C, D row by row: they rebuild the controller
    theta = np.array([res.parameters[f"theta_{i}"] for i in range(len(res.parameters))])
    assert theta.size == 4 + 2 + 2 + 1
    rebuilt = ct.ss(theta[:4].reshape(2, 2), theta[4:6].reshape(2, 1), theta[6:8].reshape(1, 2), theta[8:].reshape(1, 1))
    assert _same_response(rebuilt, res.controller, 1j * np.logspace(-2, 5, 40)) < 1e-9


def test_bad_arguments(problem):
    with pytest.raises(ValueError, match="structure must be"):
        hinfstruct(problem, 1, 1, "lqr")
    with pytest.raises(ValueError, match="needs order"):
        hinfstruct(problem, 1, 1, "order")
