"""The position controller's synthesis route: at the control period by default, the paper's continuous
route when a design asks for it; both on the sampled plant in the result."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest

from hexalign import load_design, synthesize
from hexalign.problem import position_problem
from hexalign.design.schema import DesignError
from hexalign.design.spec import BASELINE
from hexalign.synthesis.hinf import closed_loop, hinf_norm
from hexalign.synthesis.plant import mixed_sensitivity_plant

ROUTE_LINE = 'position_route = "continuous-tustin"'


def _variant(tmp_path, replacement: str):
    text = BASELINE.read_text()
    assert ROUTE_LINE in text
    path = tmp_path / "variant.toml"
    path.write_text(text.replace(ROUTE_LINE, replacement))
    return path


@pytest.fixture(scope="module")
def default_route(tmp_path_factory):
    """The paper's design without its [synthesis] choice: the default route."""
    path = tmp_path_factory.mktemp("route") / "default_route.toml"
    text = BASELINE.read_text()
    assert "[synthesis]\n" + ROUTE_LINE in text
    path.write_text(text.replace("[synthesis]\n" + ROUTE_LINE, ""))
    design = load_design(path)
    return design, synthesize(design)


def test_default_is_synthesised_at_the_control_period(default_route):
    design, result = default_route
    period = design.simulation.control_period
    assert design.position_route == "at-control-rate"
    assert result.controller.dt == period and result.discrete.dt == period
    # the figure for the sampled paper problem (SLICOT on its bilinear equivalent: 3.341)
    assert result.gamma_opt == pytest.approx(3.341, rel=1e-3)
    # the delivered controller on the ZOH-sampled generalized plant, computed here from scratch
    G, W1, W2, W3 = position_problem(design)
    sampled = ct.c2d(mixed_sensitivity_plant(G, W1, W2, W3), period, method="zoh")
    cl = closed_loop(sampled, result.discrete)
    assert np.abs(np.linalg.eigvals(np.asarray(cl.A))).max() < 1
    assert hinf_norm(cl) <= result.gamma_opt * (1 + result.hinf.relaxation) * (1 + 1e-4)
    rate = result.at_control_rate
    assert rate["route"] == "at-control-rate"
    assert rate["discrete_norm"] == pytest.approx(hinf_norm(cl), rel=1e-9)
    # the paper's route on the same sampled plant is worse (the issue measured 4.52 to 4.56)
    assert rate["tustin_norm"] > 1.3 * rate["discrete_norm"]
    assert np.isnan(result.sampled.prewarp_frequency)


def test_the_paper_design_keeps_the_paper_route(design):
    result = synthesize(design)
    assert design.position_route == "continuous-tustin"
    assert not result.controller.isdtime(strict=True)
    assert result.discrete.dt == design.simulation.control_period
    rate = result.at_control_rate
    assert rate["route"] == "continuous-tustin"
    assert rate["discrete_gamma_opt"] == pytest.approx(3.341, rel=1e-3)
    assert rate["tustin_norm"] == pytest.approx(hinf_norm(closed_loop(
        ct.c2d(mixed_sensitivity_plant(*position_problem(design)), design.simulation.control_period, method="zoh"),
        result.discrete)), rel=1e-9)


def test_an_unknown_route_is_refused(tmp_path):
    path = _variant(tmp_path, 'position_route = "bilinear"')
    with pytest.raises(DesignError, match=r"\[synthesis\] position_route must be one of 'at-control-rate', "
                                          r"'continuous-tustin', got 'bilinear'"):
        load_design(path)


def test_a_controller_at_another_period_is_refused(design):
    from hexalign.synthesis.hinf import HinfError
    from hexalign.synthesis.position_loop import discretize

    K = ct.ss([[0.5]], [[1.0]], [[1.0]], [[0.0]], 2e-3)
    with pytest.raises(HinfError, match="discrete at 0.002 s, not at the control period 0.001 s"):
        discretize(K, 1e-3, position_problem(design)[0])
