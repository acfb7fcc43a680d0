"""The path of `hexalign simulate` and `campaign` with a cached controller: it imports neither
scipy.signal nor python-control nor matplotlib (about 2 s of a warm command's start), nor, on the
design's rigid drives, Pinocchio (0.1-0.2 s), and what it
computes instead of python-control is python-control's: the controller's re-check on numpy matrices
(hexalign.controller_cache.lookup) and the ZOH samplings of the cylinder and the admittance."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from hexalign import controller_cache
from hexalign.problem import position_coefficients, position_problem

HEAVY = ("scipy.signal", "control", "matplotlib", "pinocchio")


def test_simulate_and_campaign_with_a_cached_controller_import_no_lti_or_plotting_stack(design, controller):
    """The commands as a user types them, in a fresh interpreter that shares the suite's cache (the
    session's controller is in it): after both, none of the heavy stacks is in ``sys.modules``."""
    probe = ("import contextlib, io, sys; from hexalign.cli import main\n"
             "with contextlib.redirect_stdout(io.StringIO()):\n"
             "    codes = [main(['simulate', '--condition', '6', '--json']),\n"
             "             main(['campaign', '--conditions', '6', '--seeds', '1', '--json'])]\n"
             f"print(codes, sorted(m for m in {HEAVY!r} if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip().splitlines()[-1] == "[0, 0] []"


def _sampled_norm(design, K):
    return controller_cache.sampled_norm(*position_problem(design), K)


@pytest.mark.parametrize("gain", [1.0, 1.3, 0.7])
def test_the_numpy_recheck_is_python_controls_sampled_loop(design, controller, gain):
    """The re-check's closed loop (canonical realisations, ZOH, lower LFT on numpy matrices) against
    python-control's (augw, c2d, lft): the same H-infinity norm to 1e-8 (both are within 5e-10 of the
    peak), for the delivered controller and for two of other gains; its spectral radius is that of
    python-control's closed loop's state matrix."""
    import control as ct  # noqa: PLC0415

    from hexalign.synthesis.hinf import closed_loop  # noqa: PLC0415
    from hexalign.synthesis.plant import mixed_sensitivity_plant  # noqa: PLC0415
    from hexalign.synthesis.sampled_problem import sampled_closed_loop  # noqa: PLC0415

    K = controller * gain
    rho, norm = sampled_closed_loop(position_coefficients(design), [np.asarray(getattr(K, m)) for m in "ABCD"],
                                    K.dt)
    reference = _sampled_norm(design, K)
    assert np.isfinite(reference)
    assert abs(norm - reference) <= 1e-8 * reference
    G, W1, W2, W3 = position_problem(design)
    loop = closed_loop(ct.c2d(mixed_sensitivity_plant(G, W1, W2, W3), K.dt, method="zoh"), K)
    assert rho == pytest.approx(np.max(np.abs(np.linalg.eigvals(np.asarray(loop.A)))), rel=1e-9)


def test_the_numpy_recheck_finds_an_unstable_loop(design, controller):
    """300x the controller's gain makes the sampled loop unstable (python-control's closed loop has an
    eigenvalue outside the unit circle): the numpy route says so (spectral radius >= 1, norm inf)."""
    from hexalign.synthesis.sampled_problem import sampled_closed_loop  # noqa: PLC0415

    K = controller * 300.0
    assert not np.isfinite(_sampled_norm(design, K))
    rho, norm = sampled_closed_loop(position_coefficients(design), [np.asarray(getattr(K, m)) for m in "ABCD"],
                                    K.dt)
    assert rho >= 1.0 and norm == float("inf")


def test_lookup_serves_the_controller_python_control_stored(design, controller):
    """``lookup`` (no python-control) and ``load`` with python-control's transfer functions find the
    same file, which the session's synthesis wrote, and return its matrices."""
    found = controller_cache.lookup(design)
    assert found is not None and found.dt == controller.dt
    for name in "ABCD":
        np.testing.assert_array_equal(getattr(found, name), np.asarray(getattr(controller, name)))


def test_realisation_is_the_transfer_function(design):
    """Each canonical realisation's frequency response is the ratio of its polynomials (closed form) at
    a few frequencies, for the cylinder and the weights."""
    from hexalign.synthesis.sampled_problem import realisation  # noqa: PLC0415

    for pair in position_coefficients(design):
        if pair is None:
            continue
        a, b, c, d = realisation(pair)
        for w in (0.3, 40.0, 2e3, 1e5):
            s = 1j * w
            value = (c @ np.linalg.solve(s * np.eye(a.shape[0]) - a, b) + d)[0, 0]
            assert value == pytest.approx(np.polyval(pair[0], s) / np.polyval(pair[1], s), rel=1e-10)


def test_zoh_samplings_are_python_controls(design, cell):
    """The cylinder's and the admittance's ZOH matrices (models.zoh) are ``control.c2d``'s: the same
    matrix exponential of the same matrix, so equal to round-off (a wrong sampling differs by far more)."""
    import control as ct  # noqa: PLC0415

    from hexalign.models.actuator import cylinder_physical_zoh  # noqa: PLC0415
    from hexalign.synthesis.admittance import admittance_axes_ss, admittance_axes_zoh  # noqa: PLC0415

    act, period = design.actuator, design.simulation.control_period
    a = np.array([[0.0, 1.0], [-act.a2 / act.a0, -act.a1 / act.a0]])
    b = np.array([[0.0], [act.b0 / act.a0]])
    reference = ct.c2d(ct.ss(a, b, np.eye(2), np.zeros((2, 1))), period / 4, method="zoh")
    for got, want in zip(cylinder_physical_zoh(act, period / 4), (reference.A, reference.B)):
        np.testing.assert_allclose(got, np.asarray(want), rtol=0, atol=1e-14 * np.abs(want).max())
    mass, damping, stiffness = cell.gains.mass, cell.gains.damping, cell.gains.stiffness
    reference = ct.c2d(admittance_axes_ss(mass, damping, stiffness), period, method="zoh")
    for got, want in zip(admittance_axes_zoh(mass, damping, stiffness, period), (reference.A, reference.B)):
        np.testing.assert_allclose(got, np.asarray(want), rtol=0, atol=1e-14 * np.abs(want).max())
