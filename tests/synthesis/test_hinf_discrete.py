"""H-infinity synthesis at the control rate: the bilinear maps, the sampled paper problem against
SLICOT on its bilinear equivalent and a dense frequency sweep, and the refusals."""

from __future__ import annotations

import warnings

import control as ct
import numpy as np
import pytest

from hexalign.problem import position_problem
from hexalign.synthesis.hinf import (bilinear_to_continuous, bilinear_to_discrete, closed_loop, hinf_norm,
                                     hinf_synthesis, mixed_sensitivity, optimal_gamma)
from hexalign.synthesis.plant import mixed_sensitivity_plant

PERIOD = 1e-3


def test_bilinear_maps_are_tustin_and_keep_the_norm():
    rng = np.random.default_rng(4)
    K = ct.rss(5, 2, 3, strictly_proper=False)
    K = ct.ss(np.asarray(K.A) - 0.1 * np.eye(5), K.B, K.C, K.D)        # stable
    Kd = bilinear_to_discrete(K, PERIOD)
    tustin = ct.c2d(K, PERIOD, method="bilinear")                       # python-control's own map
    for w in rng.uniform(1.0, np.pi / PERIOD * 0.99, 8):
        z = np.exp(1j * w * PERIOD)
        np.testing.assert_allclose(Kd(z), tustin(z), rtol=1e-9, atol=1e-12)
    back = bilinear_to_continuous(Kd)
    for s in (1j * 3.0, 1j * 300.0, 2.0 + 1j):
        np.testing.assert_allclose(back(s), K(s), rtol=1e-9)
    # SLICOT's discrete and continuous norm computations agree across the map
    assert hinf_norm(Kd) == pytest.approx(hinf_norm(K), rel=1e-6)


@pytest.fixture(scope="module")
def sampled(design):
    G, W1, W2, W3 = position_problem(design)
    P = ct.c2d(mixed_sensitivity_plant(G, W1, W2, W3), PERIOD, method="zoh")
    continuous = mixed_sensitivity(G, W1, W2, W3)
    return (G, W1, W2, W3), P, continuous, {m: mixed_sensitivity(G, W1, W2, W3, method=m, dt=PERIOD)
                                            for m in ("lmi", "riccati")}


def test_the_sampled_paper_problem_reaches_the_discrete_optimum(sampled):
    _, P, continuous, results = sampled
    # the reference: SLICOT's Riccati gamma (hinfsyn, sb10ad) on the bilinear-equivalent plant
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reference = float(ct.hinfsyn(bilinear_to_continuous(P), 1, 1)[2])
    assert reference == pytest.approx(3.341, abs=1e-3)                  # the figure the issue measured
    for method, res in results.items():
        assert res.gamma_opt == pytest.approx(reference, rel=1e-4), method
        assert res.controller.dt == PERIOD and res.stable
        cl = closed_loop(P, res.controller)
        assert np.abs(np.linalg.eigvals(np.asarray(cl.A))).max() < 1
        # the achieved norm on a dense sweep of the unit circle (independent of ab13dd)
        w = np.linspace(1e-3, np.pi / PERIOD, 20000)
        peak = max(np.linalg.svd(cl(np.exp(1j * wk * PERIOD)), compute_uv=False).max() for wk in w[::10])
        assert peak <= res.closed_loop_norm * (1 + 1e-6)
        assert res.closed_loop_norm <= res.gamma_opt * (1 + res.relaxation) * (1 + 1e-4)
    # designing at the control rate beats the paper's route (continuous design, then Tustin) on this plant
    tustin = ct.c2d(continuous.controller, PERIOD, method="bilinear")
    assert hinf_norm(closed_loop(P, tustin)) > 1.3 * results["lmi"].closed_loop_norm
    assert optimal_gamma(P, 1, 1) == pytest.approx(results["lmi"].gamma_opt, rel=1e-6)


def test_discrete_inputs_to_mixed_sensitivity_are_refused(sampled):
    (G, W1, W2, W3), P, _, _ = sampled
    with pytest.raises(ValueError, match=r"G is discrete \(dt = 0.001 s\)"):
        mixed_sensitivity(ct.c2d(ct.ss(G), PERIOD), W1, W2, W3)
    with pytest.raises(ValueError, match="dt must be > 0"):
        mixed_sensitivity(G, W1, W2, W3, dt=0.0)
    unspecified = ct.ss(P.A, P.B, P.C, P.D, True)
    with pytest.raises(ValueError, match="unspecified sampling period"):
        hinf_synthesis(unspecified, 1, 1)
