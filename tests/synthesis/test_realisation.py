"""The certificates do not depend on the position controller's state coordinates (issue 33, item 2).

The shipped controller under three seeded similarity transforms (condition numbers 1e2, 1e3, 1e4) and
another valid full-order controller (the LMI route's candidate in other coordinates, delivered norm
2.677 against 2.685) give the same verdicts, and the shipped controller's realisations the same decay
rates within 1e-6, at home (nominal and robust, as ``hexalign certify`` reports them); the other
controller also at 20 samples of wrench delay (the rigid-drive delay boundary), where its own
realisation was refused before the canonical realisation.
"""

from __future__ import annotations

import dataclasses

import control as ct
import numpy as np
import pytest

from hexalign.problem import position_problem
from hexalign.synthesis import hinf
from hexalign.synthesis.certificate import cell_loop_parts, certify, compensation_loop, spectral_radius
from hexalign.synthesis.plant import mixed_sensitivity_plant
from hexalign.synthesis.position_loop import discretize
from hexalign.synthesis.realisation import canonical_controller

SEED = 33
CONDITIONS = (1e2, 1e3, 1e4)


def _transformed(controller: ct.StateSpace, cond: float, rng: np.random.Generator) -> ct.StateSpace:
    """T^-1 A T, T^-1 B, C T, D with a random T of condition number ``cond`` (random orthogonal factors)."""
    n = controller.nstates
    u, _ = np.linalg.qr(rng.standard_normal((n, n)))
    v, _ = np.linalg.qr(rng.standard_normal((n, n)))
    t = u @ np.diag(np.logspace(0, np.log10(cond), n)) @ v.T
    ti = np.linalg.inv(t)
    return ct.ss(ti @ controller.A @ t, ti @ controller.B, controller.C @ t, controller.D, controller.dt)


@pytest.fixture(scope="module")
def realisations(controller):
    rng = np.random.default_rng(SEED)
    return [_transformed(controller, c, rng) for c in CONDITIONS]


@pytest.fixture(scope="module")
def other_controller(design, controller):
    """Another full-order controller of the design's problem that passes the independent check (poles,
    norm by ab13dd) at gamma_opt (1 + relaxation): the LMI route's candidates in their other coordinates,
    the first whose closed-loop norm differs from the delivered one's, discretised as synthesize does."""
    G, W1, W2, W3 = position_problem(design)
    P = mixed_sensitivity_plant(G, W1, W2, W3)
    gamma, _, candidates, *_ = hinf._lmi_route(P, G.noutputs, G.ninputs, 0.005, 1e-4)
    bound = gamma * 1.005 * (1 + 1e-4)
    shipped_norm = None
    for candidate in candidates:
        if isinstance(candidate, str):
            continue
        K, _, norm, _, failure = hinf._deliver(P, candidate[0], bound, 100.0)
        if failure or K.nstates < controller.nstates:
            continue
        if shipped_norm is None:
            shipped_norm = norm                       # the first candidate is the delivered one
            continue
        if abs(norm - shipped_norm) > 1e-3:
            return discretize(K, design.simulation.control_period, G).controller, norm, shipped_norm
    pytest.fail("the LMI route offered no second valid full-order controller")


def _response(k: ct.StateSpace, z: np.ndarray) -> np.ndarray:
    """C (zI - A)^-1 B + D at the points z, by linear solves (not python-control's evaluation)."""
    a, b, c, d = (np.asarray(m, dtype=float) for m in (k.A, k.B, k.C, k.D))
    return np.array([(c @ np.linalg.solve(zi * np.eye(a.shape[0]) - a, b) + d)[0, 0] for zi in z])


def test_the_canonical_realisation_is_one_realisation_of_the_same_controller(controller, realisations):
    z = np.exp(1j * np.logspace(-4, np.log10(np.pi), 25))            # the unit circle, 0.1 rad/s to Nyquist
    reference = canonical_controller(controller)
    assert reference.nstates == controller.nstates and reference.dt == controller.dt
    expected = _response(controller, z)
    assert np.abs(_response(reference, z) - expected).max() < 1e-9 * np.abs(expected).max()
    # balanced: equal diagonal Gramians (the Hankel singular values), by scipy's Stein solver
    import scipy.linalg as sla  # noqa: PLC0415

    a, b, c = (np.asarray(m) for m in (reference.A, reference.B, reference.C))
    wc, wo = sla.solve_discrete_lyapunov(a, b @ b.T), sla.solve_discrete_lyapunov(a.T, c.T @ c)
    hankel = np.sqrt(np.linalg.eigvals(wc @ wo).real)
    assert np.allclose(wc, wo, rtol=1e-6, atol=1e-9 * hankel.max())
    assert np.allclose(np.diag(wc), np.sort(hankel)[::-1], rtol=1e-6)
    for k in realisations:
        other = canonical_controller(k)
        for m, ref in zip((other.A, other.B, other.C, other.D), (reference.A, reference.B, reference.C, reference.D)):
            assert np.allclose(m, ref, rtol=0, atol=1e-8 * max(1.0, np.abs(ref).max()))


def test_a_hidden_mode_is_kept_not_truncated(controller):
    """A controller with an unobservable unstable mode added (z = 1.2): its canonical realisation keeps
    the order and the mode (the certificates must still see it), and the transfer function."""
    n = controller.nstates
    a = np.block([[np.asarray(controller.A), np.zeros((n, 1))], [np.zeros((1, n)), np.array([[1.2]])]])
    b = np.vstack([np.asarray(controller.B), [[1.0]]])
    c = np.hstack([np.asarray(controller.C), [[0.0]]])
    padded = ct.ss(a, b, c, controller.D, controller.dt)
    other = canonical_controller(padded)
    assert other.nstates == n + 1
    poles = np.sort_complex(np.linalg.eigvals(np.asarray(other.A)))
    assert np.allclose(poles, np.sort_complex(np.linalg.eigvals(a)), rtol=0, atol=1e-9)
    z = np.exp(1j * np.logspace(-3, 0, 9))
    assert np.abs(_response(other, z) - _response(controller, z)).max() < 1e-9 * np.abs(_response(controller, z)).max()


def _verdicts(cell, k):
    parts = cell_loop_parts(cell, k)
    return {"nominal": certify(parts, 0.0, steps=10), "robust": certify(parts, 0.05, steps=10)}


@pytest.fixture(scope="module")
def shipped(cell, controller):
    return _verdicts(cell, controller)


@pytest.mark.parametrize("which", range(len(CONDITIONS)), ids=[f"cond 1e{int(np.log10(c))}" for c in CONDITIONS])
def test_a_similarity_transform_changes_neither_verdict_nor_rate(cell, shipped, realisations, which):
    moved = _verdicts(cell, realisations[which])
    for key, cert in shipped.items():
        assert cert.verdict == "certified" and moved[key].verdict == cert.verdict, (key, moved[key].reason)
        if cert.decay_rate is not None:
            assert abs(moved[key].decay_rate - cert.decay_rate) < 1e-6, key


def test_another_valid_controller_gets_the_same_verdicts(cell, controller, shipped, other_controller):
    """The other controller is another transfer function (its loop's spectral radius differs from the
    shipped one's by about 1e-5, eigenvalues say), so its rates differ by as much; what must not differ is
    the verdict, and how far each rate is proven above its own eigenvalue bound."""
    k, norm, shipped_norm = other_controller
    assert norm < shipped_norm - 1e-3 and k.nstates == controller.nstates
    other = _verdicts(cell, k)
    parts = {name: cell_loop_parts(cell, c) for name, c in (("shipped", controller), ("other", k))}
    for key in ("nominal", "robust"):
        assert other[key].verdict == shipped[key].verdict == "certified", (key, other[key].reason)
    # 20 samples of wrench delay: the shipped loop's delay boundary (pinned by test_delay_boundary.py);
    # in its own coordinates the other controller's certificate stopped at 17
    delayed = dataclasses.replace(parts["other"], delay=parts["other"].delay + 20)
    assert spectral_radius(compensation_loop(delayed)) < 1
    assert certify(delayed, 0.0, grid=1).verdict == "certified"
    for key in ("nominal", "robust"):
        gaps = []
        for name, certs in (("shipped", shipped), ("other", other)):
            radius = max(spectral_radius(compensation_loop(parts[name], parts[name].gains.scaled(*f)))
                         for f in ([(1.0, 1.0, 1.0)] if key == "nominal" else
                                   [(a, b, c) for a in (0.95, 1.05) for b in (0.95, 1.05) for c in (0.95, 1.05)]))
            assert certs[key].decay_rate > radius
            gaps.append(certs[key].decay_rate - radius)
        assert abs(gaps[0] - gaps[1]) < 1e-6, (key, gaps)
