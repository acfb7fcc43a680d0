"""A design-regression test a user keeps in their own repository (run with pytest).

It pins what the cell must keep doing, not numbers copied from a run: the H-infinity routes agree,
the admittance loop is certified (the plant it covers is named), and the headline working condition
meets the Table 1 specs in every cell. Point HEXALIGN_DESIGN at your own design file.
"""

from __future__ import annotations

import os

import pytest

import hexalign


@pytest.fixture(scope="module")
def design():
    return hexalign.load_design(os.environ.get("HEXALIGN_DESIGN"))


@pytest.fixture(scope="module")
def synthesis(design):
    return hexalign.synthesize(design)


def test_both_hinf_routes_agree(synthesis):
    assert synthesis.cross_check is not None, synthesis.cross_check_error
    assert synthesis.gamma_opt == pytest.approx(synthesis.cross_check.gamma_opt, rel=1e-3)
    assert synthesis.sampled.spectral_radius < 1


def test_admittance_loop_is_certified(design, synthesis):
    cert = hexalign.certify(design, synthesis.discrete, along=2, max_drift=False)
    assert cert.certified, cert.reason
    assert cert.covers  # the verdict names the plant it covers


def test_headline_condition_meets_table_1(design, synthesis):
    run = hexalign.simulate(design, condition=6, controller=synthesis.discrete)
    assert run.condition.accepted, run.condition.acceptance.to_dict()
    assert run.condition.suppression.min() >= design.acceptance.suppression
