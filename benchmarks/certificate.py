"""Time to certify the paper's compensation loop: nominal, robust (drift 0.05), along the motion,
max certified drift; and the full 54-state single LMI as the peer the block decomposition replaces.

Run: ``.venv/bin/python benchmarks/certificate.py [--repeats 5] [--full-lmi]``
"""

from __future__ import annotations

import argparse
import dataclasses
import time
import warnings


from hexalign import synthesize
from hexalign import load_design
from record import machine, median_time, record
from hexalign.design.cell import build_cell
from hexalign.synthesis.certificate import (_lyapunov_lmi, certify, compensation_loop,
                                   max_certified_drift, secondary_poses_along,
                                   spectral_radius)
from hexalign.synthesis.certificate import cell_loop_parts


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--full-lmi", action="store_true", help="also time one full 54-state LMI")
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    design = load_design()
    controller = synthesize(design).discrete
    workpiece = build_cell(design).workpiece
    _, home = workpiece.platform_poses(workpiece.home_pose)
    parts = cell_loop_parts(build_cell(design), controller, home)
    t_nom, nom = median_time(lambda: certify(parts, 0.0), args.repeats)
    t_rob, rob = median_time(lambda: certify(parts, 0.05), args.repeats)

    def along():
        return [certify(cell_loop_parts(build_cell(design), controller, pose), 0.05, grid=1).certified
                for target in design.targets.values()
                for pose in secondary_poses_along(build_cell(design).workpiece, target.pose, 5)]

    t_along, ok = median_time(along, max(1, args.repeats // 2))
    t_max, dmax = median_time(lambda: max_certified_drift(parts), 1)
    delayed = dataclasses.replace(parts, delay=10)
    t_delay, dcert = median_time(lambda: certify(delayed, 0.05, grid=1), max(1, args.repeats // 2))
    full = "not run (pass --full-lmi; about 60 s for 17 Clarabel iterations here)"
    if args.full_lmi:
        a = compensation_loop(parts)
        start = time.perf_counter()
        status, _ = _lyapunov_lmi([a], 1 - 0.5 * (1 - spectral_radius(a)))
        full = f"{time.perf_counter() - start:.1f} s (status {status})"
    body = f"""## Certificates (benchmarks/certificate.py)

Command: `.venv/bin/python benchmarks/certificate.py --repeats {args.repeats}` ({machine()}; medians).
The loop has {{a_n}} states; the LMIs are solved per group of coupled pose axes (blocks {rob.extra.get('blocks')}),
because the six identical leg loops commute with the leg Jacobian.

| certificate | time | verdict |
|---|---|---|
| nominal | {t_nom:.2f} s | {'certified' if nom.certified else 'not'}, decay rate {nom.decay_rate:.6f} |
| robust, drift 0.05 (8 vertices + 27 grid re-checks) | {t_rob:.2f} s | {'certified' if rob.certified else 'not'}, decay rate {rob.decay_rate:.6f} |
| along the motion (3 targets x 5 poses, robust) | {t_along:.2f} s | {sum(ok)}/{len(ok)} certified |
| largest certified drift (bisection to 0.005) | {t_max:.1f} s | {dmax:.3f} |
| robust, drift 0.05, with 10 samples of wrench delay ({dcert.extra.get('states')} states; identical axis blocks share one LMI) | {t_delay:.2f} s | {'certified' if dcert.certified else 'not: ' + dcert.reason} |
| peer: one full-state LMI, nominal | {full} | |

Target: robust certificate ≤ 5 s.
""".replace("{a_n}", str(compensation_loop(parts).shape[0]))
    print(body)
    if not args.no_record:
        record("certificate", body)


if __name__ == "__main__":
    main()
