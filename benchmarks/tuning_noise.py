"""How far the admittance tuning search moves when its evaluations carry rounding-like noise.

Every objective and margin evaluation of ``synthesis.tuning.tune_gains`` (the shipped defaults, the
search ``hexalign tune`` and ``reproduce`` run) is multiplied by ``1 + eps * N(0, 1)``; the script
prints the largest relative change of the 18 gains against the shipped tuned design, the predicted
worst-seed suppression per axis (%), and the theta axis's gains. ``eps = 0`` is the search as it runs
on this machine (and, with ``OPENBLAS_CORETYPE`` set in the command, under another BLAS kernel).

    .venv/bin/python benchmarks/tuning_noise.py EPS [NOISE_SEED ...]
"""

from __future__ import annotations

import sys

import numpy as np

import hexalign.synthesis.tuning as tuning
from hexalign import load_design, synthesize
from hexalign.design.cell import build_cell
from hexalign.plan import build_plan
from hexalign.design.spec import BASELINE
from hexalign.models.actuator import cylinder_physical_discrete
from hexalign.verify.campaign import disturbance_draw

TUNED = BASELINE.parent / "ms17_657_tuned.toml"


def run(eps: float, seed: int) -> None:
    rng = np.random.default_rng(seed)
    margins, suppression = tuning.axis_margins, tuning.surrogate_suppression
    if eps > 0:
        tuning.axis_margins = lambda *a, **k: tuple(v * (1 + eps * rng.standard_normal()) for v in margins(*a, **k))
        tuning.surrogate_suppression = lambda *a, **k: suppression(*a, **k) * (1 + eps * rng.standard_normal())
    try:
        design = load_design()
        period = design.simulation.control_period
        loops = tuning.axis_loops(synthesize(design).discrete, cylinder_physical_discrete(design.actuator, period),
                                  design.bushing.stiffness, design.bushing.damping, period)
        t = np.arange(int(round(design.simulation.duration / period)) + 1) * period
        draws = np.stack([disturbance_draw(build_plan(design), t, s)[0] for s in range(design.simulation.seeds)],
                         axis=1)
        res = tuning.tune_gains(loops, build_cell(design).gains, draws, design.disturbances.drift.fraction,
                                modulus_margin=0.5, max_evaluations=150, min_delay=5)
    finally:
        tuning.axis_margins, tuning.surrogate_suppression = margins, suppression
    shipped = load_design(TUNED).admittance
    rel = np.concatenate([getattr(res.gains, a) / getattr(shipped, a) - 1 for a in ("mass", "damping", "stiffness")])
    theta = [float(getattr(res.gains, a)[4]) for a in ("mass", "damping", "stiffness")]
    print(f"eps {eps:g} seed {seed}: largest relative gain change {np.abs(rel).max():.3e}; predicted worst % "
          f"{np.round(res.predicted_worst * 100, 4).tolist()}; theta gains (SI) {theta}")


if __name__ == "__main__":
    eps = float(sys.argv[1]) if len(sys.argv) > 1 else 0.0
    for s in (sys.argv[2:] or ["1"]):
        run(eps, int(s))
