"""Batched forward-kinematics throughput: CasADi Newton and inverse Broyden vs a scipy loop.

Tracking solves: each pose of a batch is solved from the previous 1 kHz sample of the
extensive-range trajectory (primary platform), to 1e-12 m. The scipy peer solves the same
problems one by one with ``scipy.optimize.root`` (hybr, analytic Jacobian from eq. 3 and the
Euler-rate map) in the same run. Medians over repeats; one core (BLAS threads pinned to 1).

Run: ``.venv/bin/python benchmarks/fk.py [--repeats 7] [--batch 200000]``
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse

import numpy as np
from scipy.optimize import root


from hexalign import load_design
from hexalign.models.kinematics import _fk_functions, forward_kinematics, inverse_kinematics, pose_jacobian
from record import machine, median_time, record
from hexalign.verify.trajectory import rest_to_rest
from hexalign.design.cell import build_cell


def tracking_problems(batch: int):
    design = load_design()
    geometry = build_cell(design).geometry
    workpiece = build_cell(design).workpiece
    sim = design.simulation
    traj = rest_to_rest(workpiece.home_pose, design.targets["extensive"].pose, sim.motion_time,
                        sim.motion_time, sim.control_period)
    poses, _ = workpiece.platform_poses(traj.position)
    reps = int(np.ceil((batch + 1) / poses.shape[0]))
    poses = np.tile(poses, (reps, 1))[: batch + 1]
    guesses, targets = poses[:-1], poses[1:]
    keep = np.any(targets != guesses, axis=1)  # drop the seams where the tiles meet at rest
    return geometry, guesses[keep], targets[keep]


def scipy_loop(geometry, guesses, lengths):
    poses = np.empty_like(guesses)
    iters = []
    for i in range(guesses.shape[0]):
        def fun(q, i=i):
            return inverse_kinematics(geometry, q) - lengths[i]

        def jac(q):
            return pose_jacobian(geometry, q)

        sol = root(fun, guesses[i], jac=jac, method="hybr", options={"xtol": 1e-14})
        poses[i] = sol.x
        iters.append(sol.nfev)
    return poses, float(np.mean(iters))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--batch", type=int, default=200_000)
    parser.add_argument("--scipy-batch", type=int, default=2_000)
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()

    geometry, guesses, targets = tracking_problems(args.batch)
    lengths = inverse_kinematics(geometry, targets)
    n = guesses.shape[0]
    rows = []
    results = {}
    for backend in ("auto", "vm"):
        fns = _fk_functions(geometry, backend)
        label = fns.newton.backend
        for method in ("newton", "broyden"):
            # warm-up (and compile) outside the timing
            forward_kinematics(geometry, lengths[:10], guess=guesses[:10], method=method,
                               backend=backend)
            size = n if label == "compiled" else min(n, 50_000)
            t, fk = median_time(lambda: forward_kinematics(geometry, lengths[:size], guess=guesses[:size],
                                                           method=method, backend=backend), args.repeats)
            assert fk.all_converged and fk.residual.max() <= 1e-12
            err = float(np.abs(fk.pose - targets[:size]).max())
            results[(label, method)] = size / t
            rows.append(f"| {method} | CasADi {label} | {size} | {size / t:,.0f} | "
                        f"{fk.iterations.mean():.2f} | {fk.residual.max():.1e} | {err:.1e} |")
    m = min(args.scipy_batch, n)
    t_scipy, (poses_scipy, nfev) = median_time(lambda: scipy_loop(geometry, guesses[:m], lengths[:m]),
                                               max(1, args.repeats // 2))
    scipy_rate = m / t_scipy
    err = float(np.abs(poses_scipy - targets[:m]).max())
    rows.append(f"| hybr | scipy.optimize.root loop | {m} | {scipy_rate:,.0f} | {nfev:.2f} (nfev) | "
                f"– | {err:.1e} |")
    best = results.get(("compiled", "newton"), results[("vm", "newton")])
    body = f"""## Forward kinematics (benchmarks/fk.py)

Command: `.venv/bin/python benchmarks/fk.py --repeats {args.repeats} --batch {args.batch}`
({machine()}; one core, BLAS threads 1; median of {args.repeats} runs).
Tracking solves: every pose from the previous 1 kHz sample of the extensive-range trajectory,
tolerance 1e-12 m on every leg; the residual is re-checked with numpy IK.

| method | implementation | batch | solves/s | mean iterations | max residual (m) | max pose error |
|---|---|---|---|---|---|---|
{chr(10).join(rows)}

Ratios in this run: compiled Newton / scipy loop = {best / scipy_rate:,.0f}×;
compiled Broyden / scipy loop = {results.get(('compiled', 'broyden'), 0) / scipy_rate:,.0f}×;
compiled / VM Newton = {best / results[('vm', 'newton')]:.1f}×.
Target: ≥ 500 000 solves/s and ≥ 50× the scipy loop.

What limits it: per batch, Newton makes two calls of the generated C function (each a step and
the residual after it) and one det(dF/dq) call for the assembly-mode check, then numpy
re-checks every residual by IK (about a third of the time) and indexes the still-active poses.
The CasADi VM path pays numpy↔DM copies and interpretation (about 3.5 ns per instruction,
~1,000 instructions per Newton step).
"""
    print(body)
    if not args.no_record:
        record("fk", body)


if __name__ == "__main__":
    main()
