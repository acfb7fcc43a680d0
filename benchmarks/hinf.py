"""H-infinity synthesis: gamma gap and solve time, LMI vs Riccati, on the paper problem and the test set.

Run: ``.venv/bin/python benchmarks/hinf.py [--repeats 5]``. Times are medians over repeats of a
full synthesis (gamma, controller, far-pole removal, independent closed-loop check).
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings


import control as ct

from hexalign import load_design
from record import machine, record
from hexalign.synthesis.hinf import HinfError, mixed_sensitivity, optimal_gamma
from hexalign.synthesis.plant import mixed_sensitivity_plant
from hexalign.design.cell import position_problem
from hexalign.synthesis.problems import problem_set


def timed(fn, repeats):
    times, out = [], None
    for _ in range(repeats):
        start = time.perf_counter()
        try:
            out = fn()
        except HinfError as exc:
            out = exc
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    rows = []
    worst_gap, worst_time = 0.0, 0.0
    for name, (G, W1, W2, W3) in problem_set(position_problem(load_design())).items():
        t_lmi, lmi = timed(lambda: mixed_sensitivity(G, W1, W2, W3, method="lmi"), args.repeats)
        t_ric, ric = timed(lambda: mixed_sensitivity(G, W1, W2, W3, method="riccati"), args.repeats)
        P = mixed_sensitivity_plant(G, W1, W2, W3)
        ny, nu = ct.ss(G).noutputs, ct.ss(G).ninputs
        g_lmi = lmi.gamma_opt if not isinstance(lmi, Exception) else optimal_gamma(P, ny, nu, "lmi")
        g_ric = ric.gamma_opt if not isinstance(ric, Exception) else optimal_gamma(P, ny, nu, "riccati")
        gap = g_lmi / g_ric - 1
        worst_gap = max(worst_gap, abs(gap))
        worst_time = max(worst_time, t_lmi)
        ctrl = "ok" if not isinstance(lmi, Exception) else "no controller (LMI)"
        norm = f"{lmi.closed_loop_norm / lmi.gamma_opt:.4f}" if not isinstance(lmi, Exception) else "–"
        rows.append(f"| {name} | {g_ric:.6f} | {g_lmi:.6f} | {gap:+.1e} | {norm} | {t_lmi:.2f} | "
                    f"{t_ric:.2f} | {t_lmi / t_ric:.1f}× | {ctrl} |")
    body = f"""## H-infinity synthesis (benchmarks/hinf.py)

Command: `.venv/bin/python benchmarks/hinf.py --repeats {args.repeats}` ({machine()}; medians).
gamma_opt of each route is verified: Riccati = least gamma at which SLICOT's central controller exists and
its closed loop (poles, `linfnorm`) achieves it, by bisection from sb10ad's value; LMI = least gamma on a ladder
above the LMI estimate whose fixed-gamma LMIs solve to `optimal` and pass a numpy re-check.
"norm/γ" is the LMI controller's independently computed closed-loop norm over its gamma_opt (relaxation 0.5 %).

| problem | γ Riccati | γ LMI | gap | norm/γ (LMI) | LMI s | Riccati s | LMI/Riccati time | LMI controller |
|---|---|---|---|---|---|---|---|---|
{chr(10).join(rows)}

Worst |gap| {worst_gap:.1e} (target ≤ 1e-4); slowest LMI synthesis {worst_time:.2f} s (target ≤ 2 s).
On `six_decades` the LMI route reaches gamma but Scherer's controller LMI does not solve (Clarabel reports
infeasible/solver error at every relaxation tried up to 5 %): a known limitation.
"""
    print(body)
    if not args.no_record:
        record("hinf", body)


if __name__ == "__main__":
    main()
