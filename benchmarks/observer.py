"""Cost of the leg-force observer per control step, against the rest of the rigid-drive loop step.

Times ``LegForceObserver.update`` alone (median over samples of a recorded run), one headline
run segment with the admittance driven by the legs vs by the bushing on the numpy loop (the legs run
also computes the plant's true leg forces by inverse dynamics, two calls per step), and an
observer-driven ``simulate`` as ``hexalign simulate --condition 6`` runs it (condition 6 over its 4 s,
the run with admittance driven by the legs with the design's force noise and the run without) on
both plants: the compiled engine (the period map with the observer block) against the numpy loop,
which ran it before, in the same process (one warm-up call each first).

Run: ``.venv/bin/python benchmarks/observer.py [--seconds 1.0] [--repeats 3]``
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time


# hexalign first: it sets BLAS threads to 1 before numpy loads, as in the CLI users run
from hexalign import synthesize
import numpy as np

from hexalign import load_design
from hexalign.models.dynamics import StewartDynamics
from hexalign.models.observer import LegForceObserver
from hexalign.models.pose_dynamics import PlatformInverseDynamics
from record import machine, median_time, record
from hexalign.verify.campaign import run_specs
from hexalign.verify.loop import simulate
from hexalign.design.cell import build_cell
from hexalign.plan import build_plan
from hexalign.verify.model import loop_model


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=1.0, help="simulated seconds per timed run")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()
    design = load_design()
    controller = synthesize(design).discrete
    model = loop_model(build_cell(design), controller)
    n = int(round(args.seconds / model.period)) + 1
    base = run_specs(build_plan(design), [6], 1)[0]
    cut = dataclasses.replace(base, workpiece_path=base.workpiece_path[:n], asynchrony=base.asynchrony[:n], drift=None)
    legs = dataclasses.replace(cut, label="legs", force_source="legs", sensor_noise=0.01, sensor_seed=1)
    # both on the numpy loop: like for like
    t_bushing, _ = median_time(lambda: simulate(model, [cut], engine="numpy"), args.repeats)
    t_legs, recs = median_time(lambda: simulate(model, [legs], engine="numpy"), args.repeats)
    engines = _engines(design, model, args.repeats)
    # the observer alone on inputs of that run: extensions from the commanded path, forces from ID
    g, wp = build_cell(design).geometry, build_cell(design).workpiece
    dyn = StewartDynamics(g, build_cell(design).masses)
    obs = LegForceObserver(g, wp, build_cell(design).masses, model.period)
    p1, p2 = wp.platform_poses(cut.workpiece_path[::50])
    samples = []
    for a, b in zip(p1, p2):
        ext = np.concatenate([np.linalg.norm((a_rot @ g.moving_points.T).T + pp[:3] - g.fixed_points, axis=1)
                              for pp, a_rot in ((a, _rot(a)), (b, _rot(b)))]) - np.tile(g.home_lengths, 2)
        forces = np.concatenate([dyn.inverse_dynamics(a)[0], dyn.inverse_dynamics(b)[0]])
        samples.append((ext, np.zeros(12), forces))
    per_call = []
    for ext, rate, forces in samples:
        start = time.perf_counter()
        obs.update(ext, rate, forces)
        per_call.append(time.perf_counter() - start)
    t_obs = statistics.median(per_call)
    t_id_pin, _ = median_time(lambda: dyn.inverse_dynamics(p2[0], np.full(6, 0.01), np.full(6, 0.1)), 200)
    compiled = PlatformInverseDynamics(g, build_cell(design).masses)
    t_id, _ = median_time(lambda: compiled(p2[0], np.full(6, 0.01), np.full(6, 0.1)), 200)
    steps = n
    body = f"""## Leg-force observer (benchmarks/observer.py)

`{' '.join(['.venv/bin/python', 'benchmarks/observer.py'] + sys.argv[1:])}` — {machine()}; medians of {args.repeats} runs.

| quantity | value |
|---|---|
| observer update (FK of 12 legs, closed-chain inverse dynamics of both platforms, split), per step | {t_obs * 1e3:.2f} ms |
| closed-chain inverse dynamics, one platform, per call: compiled (pose coordinates) | {t_id * 1e3:.3f} ms |
| the same by Pinocchio (RNEA on the constrained tree; the peer, and the observer's before 2026-12-15) | {t_id_pin * 1e3:.3f} ms ({t_id_pin / t_id:.0f}x) |
| headline segment {args.seconds:g} s, admittance from the bushing (numpy loop) | {t_bushing:.2f} s ({t_bushing / steps * 1e3:.2f} ms/step, {args.seconds / t_bushing:.2f}x real time) |
| the same, admittance from the legs (observer + the plant's true leg forces) | {t_legs:.2f} s ({t_legs / steps * 1e3:.2f} ms/step, {args.seconds / t_legs:.2f}x real time) |
| ratio legs / bushing | {t_legs / t_bushing:.2f} |

Per step the legs run adds the observer (~{t_obs * 1e3:.1f} ms) and the rigid-drive plant's own inverse
dynamics of both loaded platforms (the "true" leg forces, two calls): four closed-chain inverse dynamics in all.
The observer alone takes {t_obs / 1e-3:.2f}x the 1 ms control period: it
{'fits a 1 kHz loop on this machine' if t_obs < 1e-3 else 'does not fit a 1 kHz loop on this machine'}
({'within' if t_obs <= 0.5e-3 else 'above'} the 0.5 ms budget that leaves half the period to the rest of the controller).

An observer-driven `simulate` of condition 6 (4 s; the run with admittance driven by the legs, 1 % force
noise, the legs' channel of the design, and the run without), compiled engine against the numpy loop in
the same process, medians of {args.repeats}:

| plant | numpy loop | compiled | numpy / compiled | engine of the runs |
|---|---|---|---|---|
{engines}
"""
    print(body)
    if not args.no_record:
        record("observer", body)


def _engines(design, model, repeats: int) -> str:
    """The table rows of an observer-driven condition 6 on both plants, compiled against the numpy loop."""
    ad = design.admittance
    specs = run_specs(build_plan(design), [6], 1)
    runs = [dataclasses.replace(specs[0], force_source="legs", sensor_noise=ad.leg_force_noise_fraction,
                                sensor_seed=ad.leg_force_noise_seed), specs[1]]
    rows = []
    for fidelity in ("rigid-drive", "multibody"):
        times = {}
        for engine in ("numpy", "compiled"):
            simulate(model, runs, fidelity, engine=engine)          # the warm-up: the chain loaded, caches filled
            times[engine], records = median_time(lambda: simulate(model, runs, fidelity, engine=engine), repeats)
        used = ", ".join(r.info["engine"] for r in records)
        rows.append(f"| {fidelity} | {times['numpy']:.2f} s | {times['compiled']:.2f} s | "
                    f"{times['numpy'] / times['compiled']:.1f}x | {used} |")
    return "\n".join(rows)


def _rot(pose):
    from hexalign.models.geometry import rotation_zyx  # noqa: PLC0415

    return rotation_zyx(pose[3:])


if __name__ == "__main__":
    main()
