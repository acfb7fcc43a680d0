"""One schema per kind of result: simulate and campaign describe a condition alike; the campaign's
mean and worst seed are those of the seeds' own runs."""

from __future__ import annotations

import json

import numpy as np
import pytest

import hexalign
from hexalign.cli import main


@pytest.fixture(scope="module")
def runs(design, controller):
    """Condition 3 at seeds 0 and 1, each simulated on its own."""
    return [hexalign.simulate(design, 3, seed=s, controller=controller) for s in (0, 1)]


def test_campaign_mean_and_worst_are_those_of_the_seeds(design, controller, runs):
    camp = hexalign.campaign(design, conditions=[3], seeds=2, workers=1, controller=controller)
    per_seed = np.array([r.condition.suppression for r in runs])
    assert not np.allclose(per_seed[0], per_seed[1])          # the draws differ, so min != max
    c = camp.condition(3)
    np.testing.assert_allclose(c.suppression, per_seed.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(c.suppression_worst, per_seed.min(axis=0), rtol=1e-12)
    errors = np.array([r.condition.final_error for r in runs])
    np.testing.assert_allclose(c.final_error, errors.mean(axis=0), rtol=1e-12, atol=1e-15)
    worst = errors[np.argmax(np.abs(errors), axis=0), np.arange(6)]
    np.testing.assert_allclose(c.final_error_worst, worst, rtol=1e-12)
    # Table 1 on the worst seed: a cell judged below the spec when the worst seed is below it
    assert list(c.acceptance.suppression) == list(c.suppression_worst >= design.acceptance.suppression)


def test_simulate_and_campaign_json_describe_a_condition_alike(capsys):
    assert main(["simulate", "--condition", "3", "--json"]) == 0
    sim = json.loads(capsys.readouterr().out)
    assert main(["campaign", "--conditions", "3", "--seeds", "1", "--processes", "1", "--json"]) == 0
    camp = json.loads(capsys.readouterr().out)
    assert sim["schema"] == "hexalign.simulation/1" and camp["schema"] == "hexalign.campaign/1"
    a, b = sim["condition"], camp["conditions"][0]
    assert a["schema"] == b["schema"] == "hexalign.condition/1"
    assert set(a) == set(b)
    for key in a:
        if key != "sim_wall_s":
            assert a[key] == b[key], key
    assert set(a["suppression_percent"]) == {"Fx", "Fy", "Fz", "Mx", "My", "Mz"}
    assert set(a["final_position_error_mm"]) == {"x", "y", "z"}
    assert set(a["final_orientation_error_deg"]) == {"phi", "theta", "psi"}
    assert [r["admittance"] for r in sim["runs"]] == [True, False]


def test_without_admittance_the_condition_has_no_suppression(design, controller):
    run = hexalign.simulate(design, 3, admittance=False, controller=controller)
    data = run.to_dict()["condition"]
    assert data["suppression_percent"] is None and data["acceptance"]["suppression"] == {}
    assert len(run.runs) == 1 and not run.runs[0].admittance


@pytest.mark.parametrize("command", [["synthesize"], ["ik", "0", "0", "315.4599", "0", "0", "0"],
                                     ["fk", *["337.909"] * 6], ["check"]])
def test_every_json_names_its_schema(command, capsys):
    assert main([*command, "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["schema"].startswith("hexalign.") and data["schema"].endswith("/1")
