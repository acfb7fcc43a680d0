"""Table 1's verdicts keep their signs where the spec has one: an error is judged by its magnitude on
either side, a suppression rate is signed (an admittance that makes the internal force worse has a
negative rate and never passes). The cases are multiples of the design's own spec values."""

from __future__ import annotations

import numpy as np

from hexalign.plan import build_plan
from hexalign.verify.metrics import acceptance, suppression


def test_errors_are_judged_by_magnitude_and_suppression_by_sign(design):
    spec = build_plan(design).acceptance                        # m, rad, fraction
    scale = np.array([spec.position] * 3 + [spec.orientation] * 3)
    pose = np.array([-1.2, 1.2, -0.8, 0.8, -1.2, 0.0]) * scale
    legs = np.array([-1.2, 1.2, -0.8, 0.8, 0.0, -1.0]) * spec.leg_length
    rates = np.array([-0.95, 0.95, spec.suppression, spec.suppression - 1e-6, 1.0, -spec.suppression])
    verdict = acceptance(spec, pose, legs, rates)
    assert verdict.position.tolist() == [False, False, True]
    assert verdict.orientation.tolist() == [True, False, True]
    assert verdict.leg_length.tolist() == [False, False, True, True, True, True]
    assert verdict.suppression.tolist() == [False, True, True, False, True, False]
    assert not verdict.all
    signs = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
    inside = acceptance(spec, 0.5 * signs * scale, 0.5 * signs * spec.leg_length, np.full(6, 0.95))
    assert inside.all


def test_a_worse_force_is_a_negative_suppression():
    """1 - with / without: twice the force with admittance is -100 %, never a pass."""
    rate = suppression(np.array([2.0, 0.5, 1.0]), np.array([1.0, 1.0, 1.0]))
    np.testing.assert_allclose(rate, [-1.0, 0.5, 0.0])
