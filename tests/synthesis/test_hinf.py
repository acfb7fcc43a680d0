"""H-infinity synthesis: LMI against Riccati, independent norms, the paper's numbers, clear errors."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from hexalign.models.actuator import cylinder_discrete, cylinder_transfer_function
from hexalign.synthesis.hinf import HinfError, hinf_norm, hinf_synthesis, mixed_sensitivity, optimal_gamma
from hexalign.synthesis.plant import check_assumptions, mixed_sensitivity_plant, partition
from hexalign.synthesis.position_loop import discretize, frequency_data, output_step_recovery, per_leg_controller
from hexalign.synthesis.problems import problem_set
from hexalign.synthesis.weights import WeightError, make_weight
from hexalign.problem import weights as weights_from_design

PROBLEMS = problem_set()


@pytest.fixture(scope="module")
def paper(design):
    G = cylinder_transfer_function(design.actuator)
    W1, W2, W3 = weights_from_design(design)
    return G, W1, W2, W3


@pytest.fixture(scope="module")
def paper_results(paper):
    G, W1, W2, W3 = paper
    return {m: mixed_sensitivity(G, W1, W2, W3, method=m) for m in ("lmi", "riccati")}


def test_paper_gamma_lmi_reaches_riccati(paper_results):
    lmi, ric = paper_results["lmi"], paper_results["riccati"]
    assert ric.gamma_opt == pytest.approx(2.6714, abs=5e-4)  # docs/readings.md §9
    assert abs(lmi.gamma_opt / ric.gamma_opt - 1) <= 1e-4
    assert lmi.status == "optimal"


@pytest.mark.parametrize("method", ["lmi", "riccati"])
def test_paper_closed_loop_checked_independently(paper, paper_results, method):
    G, W1, W2, W3 = paper
    res = paper_results[method]
    assert res.relaxation <= 0.01
    # recompute the weighted closed loop from scratch, with python-control's own pieces, on a dense
    # frequency grid: its peak is what the controller achieves, independently of the synthesis' own
    # norm computation, and it must meet the level the controller was designed for
    S = ct.feedback(ct.tf([1], [1]), G * res.controller)
    stack = [W1 * S, W2 * res.controller * S, W3 * G * res.controller * S]
    omega = np.logspace(-3, 6, 3000)
    peak = np.max(np.sqrt(sum(np.abs(np.squeeze(blk(1j * omega))) ** 2 for blk in stack)))
    assert peak <= res.gamma_opt * (1 + res.relaxation) * (1 + 1e-6)
    # and the reported norm is that peak (a grid can only miss a peak: 1e-3 below at most here)
    assert res.closed_loop_norm * (1 - 1e-3) <= peak <= res.closed_loop_norm * (1 + 1e-9)
    assert res.stable
    # the DC sensitivity of docs/readings.md §9, and no far pole left for the 1 kHz discretisation
    assert abs(np.squeeze(S(0))) == pytest.approx(2.2e-4, rel=0.05)
    assert np.max(np.abs(np.linalg.eigvals(np.asarray(res.controller.A)))) < 1e6


def test_paper_without_w3(paper):
    G, W1, W2, _ = paper
    P = mixed_sensitivity_plant(G, W1, W2)
    g_lmi = optimal_gamma(P, 1, 1, "lmi")
    g_ric = optimal_gamma(P, 1, 1, "riccati")
    assert g_ric == pytest.approx(2.6653, abs=5e-4)  # docs/readings.md §9
    assert abs(g_lmi / g_ric - 1) <= 1e-4


@pytest.mark.parametrize("method", ["lmi", "riccati"])
def test_step_recovery_at_1khz(design, paper, paper_results, method):
    """Fig. 7b/d: a 10 mm output step is back within 0.05 mm in <= 0.025 s at 1 kHz."""
    G = paper[0]
    period = design.simulation.control_period
    dc = discretize(paper_results[method], period, G)
    assert dc.spectral_radius < 1 and dc.phase_margin_deg > 30 and dc.gain_margin > 2
    # simulate the sampled loop directly (ZOH plant of the design, discrete controller)
    Gd = cylinder_discrete(design.actuator, period)
    S = ct.feedback(ct.ss([], [], [], [[1.0]], period), ct.ss(Gd) * dc.controller)
    t = np.arange(0, 0.3, period)
    y = np.squeeze(ct.forced_response(S, t, np.full(t.size, 0.010)).outputs)
    outside = np.flatnonzero(np.abs(y) > 0.05e-3)
    assert t[outside.max() + 1] <= 0.025
    assert abs(y[-1]) < 0.003e-3  # S(0) * 10 mm
    recovery, final = output_step_recovery(dc, G, 0.010, 0.05e-3, horizon=0.3)
    assert recovery == pytest.approx(t[outside.max() + 1]) and final == pytest.approx(abs(y[-1]))


@pytest.mark.parametrize("name", sorted(PROBLEMS))
def test_problem_set_gamma_agrees(name):
    G, W1, W2, W3 = PROBLEMS[name]
    P = mixed_sensitivity_plant(G, W1, W2, W3)
    ny, nu = ct.ss(G).noutputs, ct.ss(G).ninputs
    g_lmi, g_ric = optimal_gamma(P, ny, nu, "lmi"), optimal_gamma(P, ny, nu, "riccati")
    assert g_lmi <= g_ric * (1 + 1e-5)
    # the LMIs on their own (not helped by SLICOT's central controller) verify a gamma within 1e-5 of the
    # Riccati route's; below it by more only as far as a delivered controller is shown to reach
    alone = mixed_sensitivity(G, W1, W2, W3, relaxation=1e-5)
    assert alone.scaling["gamma_lmi"] is not None and alone.scaling["gamma_lmi"] <= g_ric * (1 + 1e-5)
    if alone.scaling["gamma_lmi"] < g_ric * (1 - 1e-5):
        assert alone.closed_loop_norm < g_ric


@pytest.mark.parametrize("name", sorted(PROBLEMS))
def test_problem_set_controllers(name):
    G, W1, W2, W3 = PROBLEMS[name]
    for method in ("lmi", "riccati"):
        res = mixed_sensitivity(G, W1, W2, W3, method=method)
        assert res.stable
        assert res.closed_loop_norm <= res.gamma_opt * (1 + res.relaxation) * (1 + 1e-4)


def test_six_decades_gets_an_lmi_controller_at_the_lmi_gamma():
    """On the six-decade problem Scherer's controller LMI once solved in no coordinates (an xfail, then
    SLICOT's controller); re-balanced on its own LMI solutions three times, the LMIs verify gamma and
    deliver the controller themselves."""
    G, W1, W2, W3 = PROBLEMS["six_decades"]
    res = mixed_sensitivity(G, W1, W2, W3, method="lmi")
    riccati = mixed_sensitivity(G, W1, W2, W3, method="riccati")
    assert res.stable and res.gamma_opt <= riccati.gamma_opt * (1 + 1e-5)
    # the LMIs verify the optimum to within the same 1e-5 (which verifier's gamma is the lower one, the
    # LMIs' or SLICOT's central controller's, is a matter of 1e-6 and of the BLAS kernel: under
    # OpenBLAS's Sandybridge kernel SLICOT's is 1e-6 lower, under Haswell the LMIs' by 6e-10)
    assert res.scaling["gamma_lmi"] is not None and res.scaling["gamma_lmi"] <= res.gamma_opt * (1 + 1e-5)
    assert not res.scaling["controller_in"].startswith("SLICOT")
    assert res.closed_loop_norm <= res.gamma_opt * (1 + res.relaxation) * (1 + 1e-4)


def _singular_plant():
    G = ct.tf([2.0], [1.0, 1.0])
    W1 = make_weight([0.5, 1.0], [1.0, 1e-3])
    return mixed_sensitivity_plant(G, W1, None, make_weight([0.1, 0.01], [0.001, 1.0]))


def test_singular_problem_lmi_solves_riccati_refuses():
    P = _singular_plant()
    with pytest.raises(HinfError, match="D12 does not have full column rank"):
        hinf_synthesis(P, 1, 1, method="riccati")
    res = hinf_synthesis(P, 1, 1, method="lmi")
    assert res.singular and any("D12" in n for n in res.notes)
    assert res.stable and res.closed_loop_norm <= res.gamma_opt * (1 + res.relaxation) * (1 + 1e-4)
    # the infimum is approached: a tiny control weight gives a regular problem with a gamma just above
    G = ct.tf([2.0], [1.0, 1.0])
    W1 = make_weight([0.5, 1.0], [1.0, 1e-3])
    W3 = make_weight([0.1, 0.01], [0.001, 1.0])
    regular = optimal_gamma(mixed_sensitivity_plant(G, W1, make_weight([1e-4], [1.0]), W3), 1, 1, "riccati")
    assert res.gamma_opt <= regular * (1 + 1e-3)


def test_d11_nonzero_both_routes_agree():
    G = ct.tf([2.0], [1.0, 1.0])
    P = mixed_sensitivity_plant(G, make_weight([0.5, 1.0], [1.0, 1e-2]), make_weight([0.1], [1.0]))
    assert np.any(np.asarray(P.D)[:1, :1])
    assert abs(optimal_gamma(P, 1, 1, "lmi") / optimal_gamma(P, 1, 1, "riccati") - 1) <= 1e-4


def test_literal_w3_is_a_clear_error(design):
    with pytest.raises(WeightError, match="pole on the imaginary axis \\(at s = 0\\).*readings.md §8"):
        make_weight([900.0], [1 / 2400, 1.0, 0.0], "W3")


def test_improper_and_unstable_weights():
    with pytest.raises(WeightError, match="improper"):
        make_weight([1.0, 0.0, 0.0], [1.0, 1.0], "W2")
    with pytest.raises(WeightError, match="unstable"):
        make_weight([1.0], [1.0, -1.0], "W1")


def test_infeasible_specification():
    G, W1, W2, W3 = PROBLEMS["first_order"]
    with pytest.raises(HinfError, match="specification is infeasible"):
        mixed_sensitivity(G, W1, W2, W3, gamma_max=0.1)


def test_unstabilisable_plant_is_named():
    # an unstable mode the control cannot reach
    P = ct.ss([[1.0, 0], [0, -1.0]], [[1.0, 0.0], [0.0, 1.0]], [[1.0, 0], [0, 1.0], [1.0, 1.0]],
              [[0, 0], [0, 1.0], [1.0, 0]])
    assert "(A, B2) is not stabilizable" in check_assumptions(partition(P, 1, 1)).violations
    with pytest.raises(HinfError, match="not stabilizable"):
        hinf_synthesis(P, 1, 1, method="lmi")


def test_hinf_norm_matches_closed_form():
    # |1/(s+a)| peaks at DC: 1/a
    assert hinf_norm(ct.ss(ct.tf([1.0], [1.0, 4.0]))) == pytest.approx(0.25, rel=1e-9)


def test_per_leg_and_frequency_data(paper, paper_results):
    G, W1, W2, W3 = paper
    res = paper_results["lmi"]
    K6 = per_leg_controller(res.controller)
    assert (K6.ninputs, K6.noutputs) == (6, 6)
    fd = frequency_data(G, res.controller, res.gamma_opt, W1, W2, W3)
    # the weighted closed loop bounds each sensitivity: |S| <= gamma/|W1| (to the relaxation)
    assert np.all(fd["S"] <= fd["bound_S"] * (1 + res.relaxation) * (1 + 1e-6))
    assert np.all(fd["KS"] <= fd["bound_KS"] * (1 + res.relaxation) * (1 + 1e-6))
    assert np.all(fd["T"] <= fd["bound_T"] * (1 + res.relaxation) * (1 + 1e-6))


def test_channel_counts_that_leave_no_performance_channel_are_refused(paper):
    G, W1, W2, W3 = paper
    P = mixed_sensitivity_plant(G, W1, W2, W3)
    with pytest.raises(ValueError, match="nmeas and ncon"):
        hinf_synthesis(P, P.noutputs, 1)


def test_singular_plant_with_feedthrough_regularised_certificate_agrees():
    """A singular problem (no W2) whose plant has D22 != 0: the regularised problems' central controllers,
    checked on the singular plant, certify a gamma within 1 % of the one the LMIs verify (the controller
    was once loop-shifted for D22 twice, which put that certificate at 333 against 0.1)."""
    G = ct.tf([0.5, 2.0], [1.0, 1.0])
    P = mixed_sensitivity_plant(G, make_weight([1.0], [1.0, 1e-3]), None, make_weight([0.1], [1.0, 1.0]))
    assert np.asarray(P.D)[-1, -1] == pytest.approx(-0.5)
    res = hinf_synthesis(P, 1, 1, method="lmi")
    assert res.singular and res.stable
    assert res.gamma_opt <= res.scaling["gamma_central_controller"] <= res.gamma_opt * 1.01


def test_an_estimate_above_the_optimum_is_descended_from(paper, monkeypatch):
    """The LMI route alone (SLICOT not consulted, as on a problem it cannot take: no outside estimate,
    no central controller's norm capping the search) when every gamma minimisation returns 1 % above
    its optimum: the ladder's first step is then already verified, and the steps below the estimate
    find the optimum again, within 1e-5 of the Riccati route's gamma (a route that stopped at the
    estimate would report 1 % more)."""
    from hexalign.synthesis import hinf

    G, W1, W2, W3 = paper
    g_ric = optimal_gamma(mixed_sensitivity_plant(G, W1, W2, W3), 1, 1, "riccati")
    estimate = hinf._ga_estimate

    def high(p):
        g, r, s = estimate(p)
        return (None if g is None else 1.01 * g), r, s

    monkeypatch.setattr(hinf, "_ga_estimate", high)
    monkeypatch.setattr(hinf, "_riccati_estimate", lambda *args: None)
    alone = mixed_sensitivity(G, W1, W2, W3, relaxation=1e-5)
    assert alone.scaling["gamma_estimate"] > 1.005 * g_ric              # the estimate was above, as set up
    assert alone.scaling["gamma_central_controller"] is None             # nothing capped the search
    assert alone.scaling["gamma_lmi"] == pytest.approx(g_ric, rel=1e-5)
