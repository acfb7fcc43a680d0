"""H-infinity synthesis on problems the project did not choose: a textbook example with a published
gamma, and seeded random SISO plants over six decades of frequency and seven of gain; each against
python-control's mixsyn (its controller's closed loop, computed here) and the verified Riccati route."""

from __future__ import annotations

import warnings

import control as ct
import numpy as np
import pytest

from hexalign.synthesis.hinf import HinfError, closed_loop, hinf_norm, mixed_sensitivity
from hexalign.synthesis.plant import mixed_sensitivity_plant
from hexalign.synthesis.problems import PUBLISHED_GAMMA, random_problems, sampled_problems, textbook_problems

TEXTBOOK = textbook_problems()
RANDOM = random_problems(1, 14)
SAMPLED = sampled_problems()


def _mixsyn_norm(G, W1, W2, W3) -> float:
    """The closed-loop norm python-control's mixsyn controller achieves (inf: its loop is unstable)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        K = ct.mixsyn(G, W1, W2, W3)[0]
    return hinf_norm(closed_loop(mixed_sensitivity_plant(G, W1, W2, W3), K))


def _peak_on_grid(P, K, dt: float | None = None) -> float:
    """Largest singular value of lft(P, K) on a dense grid (continuous: 1e-4 .. 1e7 rad/s; discrete: up
    to Nyquist), independent of SLICOT's norm computation."""
    cl = closed_loop(P, K)
    w = np.logspace(-4, np.log10(np.pi / dt) if dt else 7, 4000)
    points = np.exp(1j * w * dt) if dt else 1j * w
    return max(np.linalg.svd(np.atleast_2d(cl(x)), compute_uv=False).max() for x in points)


def _check_delivered(res, P, dt: float | None = None):
    assert res.stable
    bound = res.gamma_opt * (1 + res.relaxation) * (1 + 1e-4)
    assert res.closed_loop_norm <= bound
    # a grid can only miss the peak, so it stays below the reported norm
    assert _peak_on_grid(P, res.controller, dt) <= res.closed_loop_norm * (1 + 1e-6)


def test_textbook_gamma_is_the_published_one():
    """Skogestad & Postlethwaite's Example 2.11 reports gamma = 1.37 for the first weight."""
    G, W1, W2, W3 = TEXTBOOK["sp_2_11_first_weight"]
    res = mixed_sensitivity(G, W1, W2, W3)
    assert res.gamma_opt == pytest.approx(PUBLISHED_GAMMA["sp_2_11_first_weight"], abs=5e-3)
    assert res.gamma_opt <= _mixsyn_norm(G, W1, W2, W3) * (1 + 1e-5)
    _check_delivered(res, mixed_sensitivity_plant(G, W1, W2, W3))


def test_where_mixsyn_can_lose_stability_hexalign_does_not():
    """With the squared weight of the same example, mixsyn's controller leaves the loop unstable under
    OpenBLAS's Haswell kernel (under its Sandybridge kernel it stabilises, norm 2.184: the case is on the
    edge of SLICOT's numerics, which is why it is here); the LMI route returns a stabilising controller,
    checked on its own, at the Riccati route's gamma or below, whatever mixsyn does on this machine."""
    G, W1, W2, W3 = TEXTBOOK["sp_2_11_second_weight"]
    res = mixed_sensitivity(G, W1, W2, W3)
    riccati = mixed_sensitivity(G, W1, W2, W3, method="riccati")
    assert res.gamma_opt <= riccati.gamma_opt * (1 + 1e-5)
    _check_delivered(res, mixed_sensitivity_plant(G, W1, W2, W3))


@pytest.mark.parametrize("name", sorted(RANDOM))
def test_random_problems_reach_the_best_reference(name):
    """No failure, and gamma within 1e-5 of the best of mixsyn's closed loop and the verified Riccati
    gamma (below them is allowed: either can stop above the optimum)."""
    G, W1, W2, W3 = RANDOM[name]
    res = mixed_sensitivity(G, W1, W2, W3)
    reference = min(_mixsyn_norm(G, W1, W2, W3), mixed_sensitivity(G, W1, W2, W3, method="riccati").gamma_opt)
    assert res.gamma_opt <= reference * (1 + 1e-5)
    _check_delivered(res, mixed_sensitivity_plant(G, W1, W2, W3))


@pytest.mark.parametrize("name", sorted(SAMPLED))
def test_sampled_problems_reach_slicot_discrete(name):
    """At a sampling period: the discrete controller has that period, its sampled loop is stable and
    achieves its gamma (dense unit-circle sweep), and gamma is within 1e-5 of the least of the Riccati
    route's and SLICOT's discrete routine's (sb10dd, on the sampled plant itself)."""
    G, W1, W2, W3, dt = SAMPLED[name]
    res = mixed_sensitivity(G, W1, W2, W3, dt=dt)
    riccati = mixed_sensitivity(G, W1, W2, W3, method="riccati", dt=dt)
    assert res.controller.dt == dt
    reference = min(riccati.gamma_opt, riccati.scaling.get("gamma_sb10dd", np.inf))
    assert res.gamma_opt <= reference * (1 + 1e-5)
    _check_delivered(res, ct.c2d(mixed_sensitivity_plant(G, W1, W2, W3), dt, method="zoh"), dt)


SINGULAR = {name: (G, W1, W2, W3) for name, (G, W1, W2, W3) in random_problems(3, 12).items() if W3 is not None}


@pytest.mark.parametrize("name", sorted(SINGULAR))
def test_singular_random_problems_get_a_verified_controller(name):
    """Without W2 (D12 rank-deficient: the Riccati route refuses) the LMI route still delivers a stabilising
    controller whose closed loop is checked on a dense grid, and its gamma is not far above the limit the
    regular problems approach (W2 scaled down, by the Riccati route). How close it comes is in
    BENCHMARKS.md: up to 34 % above on some of these, which is not good enough yet."""
    G, W1, W2, W3 = SINGULAR[name]
    res = mixed_sensitivity(G, W1, None, W3)
    assert res.singular
    _check_delivered(res, mixed_sensitivity_plant(G, W1, None, W3))
    limits = []
    for factor in (1e-3, 1e-4):
        try:
            limits.append(mixed_sensitivity(G, W1, W2 * factor, W3, method="riccati").gamma_opt)
        except HinfError:
            pass                        # the Riccati route on a nearly singular problem can refuse
    assert limits and res.gamma_opt <= 1.5 * min(limits)
