"""Electric cylinder: G(s) of eq. (16), its ZOH discretisation, identification from a step."""

from __future__ import annotations

import control as ct
import numpy as np
import pytest
from scipy.integrate import solve_ivp

from hexalign.models.actuator import (IdentificationError, cylinder_discrete, cylinder_transfer_function,
                             identify_actuator, natural_frequency_damping, step_response)


def test_eq16_numbers(design):
    wn, zeta = natural_frequency_damping(design.actuator)
    assert wn == pytest.approx(1097.7, abs=0.1) and zeta == pytest.approx(0.877, abs=1e-3)  # docs/readings.md §6
    assert np.squeeze(cylinder_transfer_function(design.actuator)(0)) == pytest.approx(1.0)


def test_step_response_matches_ode(design):
    a = design.actuator
    t = np.linspace(0, 0.02, 201)
    ref = solve_ivp(lambda _, x: [x[1], a.b0 * 0.01 - a.a1 * x[1] - a.a2 * x[0]], (0, 0.02), [0, 0],
                    t_eval=t, rtol=1e-12, atol=1e-15).y[0]
    np.testing.assert_allclose(step_response(a, t, 0.01), ref, atol=1e-11)
    # the ZOH discretisation is exact for a held step
    yd = np.squeeze(ct.step_response(cylinder_discrete(a, 1e-4), T=t).outputs) * 0.01
    np.testing.assert_allclose(yd, ref, atol=1e-11)


def _record(design, noise=0.0, seed=0, t_end=0.02, n=401):
    t = np.linspace(0, t_end, n)
    y = step_response(design.actuator, t, 0.01)
    y = y + np.random.default_rng(seed).normal(size=t.size) * noise * 0.01
    return t, np.full(t.size, 0.01), y


def _relative_errors(design, fit):
    a = design.actuator
    return np.array([fit["a1"] / a.a1 - 1, fit["a2"] / a.a2 - 1, fit["b0"] / a.b0 - 1])


def test_identification_noise_free(design):
    # the fit reaches ~5e-13 on exact data (the solver's tolerance); 1e-10 leaves a margin of 200
    assert np.all(np.abs(_relative_errors(design, identify_actuator(*_record(design)))) <= 1e-10)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_identification_with_noise(design, seed):
    fit = identify_actuator(*_record(design, noise=0.01, seed=seed))
    assert np.all(np.abs(_relative_errors(design, fit)) <= 0.02)


def test_identification_overdamped_plant():
    class Over:
        a0, a1, a2, b0 = 1.0, 300.0, 1e4, 2e4  # zeta = 1.5, gain 2
    t = np.linspace(0, 0.5, 501)
    fit = identify_actuator(t, np.full(t.size, 1.0), step_response(Over, t))
    assert fit["a1"] == pytest.approx(300.0, rel=1e-3) and fit["b0"] == pytest.approx(2e4, rel=1e-3)


def test_identification_refuses_bad_data(design):
    t, u, y = _record(design)
    with pytest.raises(IdentificationError, match="flat"):
        identify_actuator(t, u, np.zeros_like(y))
    with pytest.raises(IdentificationError, match="NaN"):
        identify_actuator(t, u, np.where(t > 0.01, np.nan, y))
    with pytest.raises(IdentificationError, match="too short"):
        identify_actuator(*_record(design, t_end=0.003, n=60))
    with pytest.raises(IdentificationError, match="at least 20"):
        identify_actuator(t[:10], u[:10], y[:10])
