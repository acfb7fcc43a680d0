"""Certified admittance tuning: the surrogate against the nonlinear loop, the search against the
LMI certificate, and the shipped tuned design against Table 7's cells."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hexalign import load_design
from hexalign.tuning import tuned_design_text, with_gains
from hexalign.models.actuator import cylinder_physical_discrete
from hexalign.synthesis.admittance import AdmittanceGains
from hexalign.synthesis.certificate import certify
from hexalign.synthesis.tuning import (TUNED_GAIN_RTOL, TUNED_SUPPRESSION_ATOL, TuningError, axis_loops, axis_margins,
                                       surrogate_suppression, tune_gains)
from hexalign import campaign
from hexalign.verify.campaign import disturbance_draw, run_specs, simulate_runs
from hexalign.verify.metrics import mean_abs_internal, suppression
from hexalign.design.cell import build_cell
from hexalign.plan import build_plan
from hexalign.verify.model import loop_model
from hexalign.synthesis.certificate import cell_loop_parts

TUNED = Path(__file__).resolve().parents[2] / "design" / "specs" / "ms17_657_tuned.toml"


@pytest.fixture(scope="module")
def loops(design, controller):
    period = design.simulation.control_period
    return axis_loops(controller, cylinder_physical_discrete(design.actuator, period), design.bushing.stiffness,
                      design.bushing.damping, period)


def _draws(design, seeds):
    sim = design.simulation
    t = np.arange(int(round(sim.duration / sim.control_period)) + 1) * sim.control_period
    return np.stack([disturbance_draw(build_plan(design), t, s)[0] for s in range(seeds)], axis=1)


@pytest.mark.parametrize("which", ["paper", "tuned"])
def test_surrogate_matches_the_nonlinear_loop_seed_by_seed(design, controller, loops, which):
    chosen = design if which == "paper" else load_design(TUNED)
    gains = build_cell(chosen).gains
    seeds = 2
    dq = _draws(design, seeds)
    predicted = np.array([surrogate_suppression(loops[j], (gains.mass[j], gains.damping[j], gains.stiffness[j]),
                                                dq[:, :, j]) for j in range(6)]).T          # (seeds, 6)
    records = {r.label: r for r in simulate_runs(loop_model(build_cell(chosen), controller),
                                                 run_specs(build_plan(chosen), [1], seeds), workers=2)}
    simulated = np.array([suppression(mean_abs_internal(records[f"c1/adm/s{s}"]),
                                      mean_abs_internal(records[f"c1/none/s{s}"])) for s in range(seeds)])
    # the surrogate leaves out the drift schedule and the off-home coupling: 1.5 points at most
    np.testing.assert_allclose(predicted, simulated, atol=0.015)


def test_search_improves_every_axis_within_the_margin_and_is_certified(design, controller, loops, workpiece):
    start = build_cell(design).gains
    res = tune_gains(loops, start, _draws(design, 2), drift=0.05, modulus_margin=0.5, max_evaluations=40)
    assert np.all(res.predicted_worst > res.predicted_worst_start + 0.004) and res.predicted_worst.min() > 0.98
    freqs = np.logspace(-2, np.log10(np.pi / 1e-3) - 1e-3, 300)
    for j, loop in enumerate(loops):
        radius, peak = axis_margins(loop, (res.gains.mass[j], res.gains.damping[j], res.gains.stiffness[j]),
                                    0.05, freqs)
        assert radius < 1 and peak <= 2.0 + 1e-9
    _, home = workpiece.platform_poses(workpiece.home_pose)
    assert certify(cell_loop_parts(build_cell(design), controller, home, gains=res.gains), 0.05).certified


def test_search_reproduces_the_shipped_tuned_design_by_its_properties(design, loops):
    """What ``hexalign tune`` searches (its defaults) gives, on any machine, gains with the shipped
    file's properties: the drift-robust margins the search promises, the same predicted worst-seed
    suppression, and gains within the re-tune tolerance of the shipped ones (docs/readings.md §32).
    Not the same digits: the simplex stops at its evaluation budget, and its path over a surrogate
    whose last bits depend on the CPU lands elsewhere on another machine (4e-4 apart on the theta axis
    between the machine that wrote the file and an AMD EPYC)."""
    res = tune_gains(loops, build_cell(design).gains, _draws(design, design.simulation.seeds),
                     design.disturbances.drift.fraction, modulus_margin=0.5, max_evaluations=150, min_delay=5)
    shipped = load_design(TUNED).admittance
    for attr in ("mass", "damping", "stiffness"):
        np.testing.assert_allclose(getattr(res.gains, attr), getattr(shipped, attr), rtol=TUNED_GAIN_RTOL)
    header = TUNED.read_text(encoding="utf-8").split("\n", 2)[1]
    stated = np.array([float(v) for v in header.split("[", 1)[1].split("]", 1)[0].split(",")])
    # the header rounds to 0.01 points; the objective is flat where the search stops
    np.testing.assert_allclose(res.predicted_worst * 100, stated, atol=TUNED_SUPPRESSION_ATOL * 100 + 0.005)
    freqs = np.logspace(-2, np.log10(np.pi / 1e-3) - 1e-3, 300)
    for j, loop in enumerate(loops):
        radius, peak = axis_margins(loop, (res.gains.mass[j], res.gains.damping[j], res.gains.stiffness[j]),
                                    0.05, freqs, delays=range(6))
        assert radius < 1 and peak <= 2.0 + 1e-9


def test_the_shipped_tuned_file_is_what_tune_writes_from_its_gains(design):
    """The shipped file below its header is the paper's design with the tuned gains written in, nothing else."""
    gains = load_design(TUNED).admittance
    body = tuned_design_text(Path(design.source).read_text(encoding="utf-8"),
                             AdmittanceGains(gains.mass, gains.damping, gains.stiffness), "x").split("\n", 1)[1]
    assert TUNED.read_text(encoding="utf-8").endswith(body)


def test_search_refuses_an_impossible_margin(design, loops):
    with pytest.raises(TuningError, match="axis x: no gains within"):
        tune_gains(loops, build_cell(design).gains, _draws(design, 1), modulus_margin=0.999,
                   max_evaluations=10)


@pytest.mark.parametrize("delay", [0, 3])
def test_axis_loops_are_the_certificate_loop_at_home(design, controller, loops, workpiece, delay):
    """At home the 54-state compensation loop splits into the six axis loops: same eigenvalues."""
    from hexalign.synthesis.certificate import compensation_loop  # noqa: PLC0415
    from hexalign.synthesis.tuning import _closed_loop  # noqa: PLC0415

    _, home = workpiece.platform_poses(workpiece.home_pose)
    g = build_cell(load_design(TUNED)).gains
    parts = cell_loop_parts(build_cell(design), controller, home, gains=g, delay=delay)
    full = np.sort_complex(np.linalg.eigvals(compensation_loop(parts)))
    axes = np.sort_complex(np.concatenate([np.linalg.eigvals(_closed_loop(
        loops[j], (g.mass[j], g.damping[j], g.stiffness[j]), delay)[0]) for j in range(6)]))
    assert full.size == axes.size
    np.testing.assert_allclose(np.sort(np.abs(full)), np.sort(np.abs(axes)), atol=1e-9)


def test_shipped_tuned_design_tolerates_its_delay(design, controller, workpiece):
    from hexalign.synthesis.certificate import max_certified_delay  # noqa: PLC0415

    tuned = load_design(TUNED)
    _, home = workpiece.platform_poses(workpiece.home_pose)
    found, _ = max_certified_delay(cell_loop_parts(build_cell(tuned), controller, home), 0.05, limit=5)
    assert found == 5


def test_shipped_tuned_design_meets_every_cell(design, controller):
    tuned = load_design(TUNED)
    camp = campaign(tuned, workers=2, controller=controller)
    cells = camp.suppression_cells() * 100
    assert cells.shape == (9, 6) and cells.min() >= 95.0, cells.min()
    # Table 1 judged on the worst seed: every cell of the worst seed within spec too
    assert camp.suppression_cells(worst=True).min() * 100 >= 90.0 and camp.accepted
    # the paper's gains miss the spec in the same campaign reading (Table 7 has 77.1 % and 72.1 %)
    assert tuned.admittance.damping[0] < design.admittance.damping[0]


def test_tuned_text_round_trips_and_touches_only_the_gains(design, tmp_path):
    g = AdmittanceGains(design.admittance.mass * 0.5, design.admittance.damping * 0.25,
                        design.admittance.stiffness * 2)
    text = tuned_design_text(Path(design.source).read_text(), g, "test note\nsecond line")
    path = tmp_path / "t.toml"
    path.write_text(text)
    back = load_design(path)
    for attr in ("mass", "damping", "stiffness"):
        np.testing.assert_allclose(getattr(back.admittance, attr), getattr(g, attr), rtol=1e-5)
    np.testing.assert_array_equal(back.bushing.stiffness, design.bushing.stiffness)   # same key names there
    assert back.name == design.name + "_tuned" and text.startswith("# test note\n# second line\n")
    assert with_gains(design, g).admittance.damping[0] == g.damping[0]
