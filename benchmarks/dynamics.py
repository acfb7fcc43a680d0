"""Pinocchio dynamics: µs per inverse and forward dynamics call (one platform, the assembly) and
the real-time factor of a 4 s assembly run (RK4, held static actuator forces, 0.2 mm initial
bushing mismatch).

Run: ``.venv/bin/python benchmarks/dynamics.py [--repeats 200] [--step 0.001]``
"""

from __future__ import annotations

import argparse
import statistics
import time

# hexalign first: it sets BLAS threads to 1 before numpy loads, as in the CLI users run
from hexalign import load_design
import numpy as np

from hexalign.models.dynamics import (DualAssembly, StewartDynamics, implicit_step,
                             static_actuator_forces)
from hexalign.design.cell import build_cell
from record import machine, record


def per_call(fn, repeats):
    samples = []
    for _ in range(5):
        start = time.perf_counter()
        for _ in range(repeats):
            fn()
        samples.append((time.perf_counter() - start) / repeats * 1e6)
    return statistics.median(samples)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=200)
    parser.add_argument("--step", type=float, default=2.5e-4)
    parser.add_argument("--duration", type=float, default=4.0)
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()
    design = load_design()
    g, wp = build_cell(design).geometry, build_cell(design).workpiece
    masses = build_cell(design).masses
    one = StewartDynamics(g, masses)
    pose = g.home_pose + np.array([0.01, -0.005, 0.05, 0.03, -0.02, 0.04])
    rate, acc = np.full(6, 0.01), np.full(6, 0.1)
    q = one.configuration(pose)
    v = one.velocity(q, rate, pose)
    tau, _ = one.inverse_dynamics(pose, rate, acc)
    t_id = per_call(lambda: one.inverse_dynamics(pose, rate, acc), args.repeats)
    t_fd = per_call(lambda: one.forward_dynamics(q, v, tau), args.repeats)
    mass = design.condition(6).mass
    asm = DualAssembly(g, wp, masses, mass, design.bushing.stiffness, design.bushing.damping)
    p1, p2 = wp.platform_poses(wp.home_pose)
    qa = asm.configuration(p1, p2 + np.array([0.0002, 0, 0, 0, 0, 0]))
    va = np.zeros(asm.model.nv)
    forces = static_actuator_forces(one, wp, p1, p2, mass)
    t_afd = per_call(lambda: asm.forward_dynamics(qa, va, forces), max(1, args.repeats // 4))
    start = time.perf_counter()
    run = asm.simulate(qa, va, forces, args.duration, args.step)
    wall = time.perf_counter() - start
    stable = bool(np.all(np.isfinite(run.q))) and float(np.nanmax(run.closure_error)) < 1e-6
    # the same assembly with the servo screws, linearly implicit at the control period
    act = design.actuator
    q_i, v_i, motor = qa.copy(), va.copy(), np.zeros((12, 2))
    period = design.simulation.control_period
    start = time.perf_counter()
    for _ in range(int(round(args.duration / period))):
        q_i, v_i, _ = implicit_step(asm, q_i, v_i, act, motor, forces, period)
    wall_i = time.perf_counter() - start
    implicit_ok = bool(np.all(np.isfinite(q_i)))
    body = f"""## Dynamics (benchmarks/dynamics.py)

Command: `.venv/bin/python benchmarks/dynamics.py --repeats {args.repeats} --step {args.step:g}` ({machine()}; medians).

| call | µs |
|---|---|
| one platform, inverse dynamics (IK of the legs, closure velocities and accelerations, RNEA, solve) | {t_id:.0f} |
| one platform, constrained forward dynamics (`constraintDynamics`) | {t_fd:.0f} |
| assembly (2 platforms + welded workpiece, bushing wrench), forward dynamics | {t_afd:.0f} |

A {args.duration:g} s assembly run, RK4 at {args.step * 1e3:g} ms under held forces: {wall:.1f} s wall,
real-time factor {args.duration / wall:.2f}× (target ≥ 1×); {'stable' if stable else 'closure NOT kept below 1e-6 m'},
largest closure error {np.nanmax(run.closure_error):.1e} m (RK4 at 1 ms diverges: the bushing is too stiff).
With the servo screws ({act.servo_stiffness:.0e} N/m) and the linearly implicit step the multibody plant uses,
at {period * 1e3:g} ms: {wall_i:.1f} s wall, real-time factor {args.duration / wall_i:.2f}×
({'stable' if implicit_ok else 'DIVERGED'}). The inverse dynamics is dominated by Python (configuration and
the closure Jacobian assembled per call), not by Pinocchio.
"""
    print(body)
    if not args.no_record:
        record("dynamics", body)


if __name__ == "__main__":
    main()
