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
from hexalign.synthesis.hinf import HinfError, closed_loop, hinf_norm, mixed_sensitivity, optimal_gamma
from hexalign.synthesis.structured import hinfstruct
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
    # the peer: python-control's mixsyn (SLICOT sb10ad) on the paper problem, timed in this run
    G, W1, W2, W3 = position_problem(load_design())
    t_mixsyn, mix = timed(lambda: ct.mixsyn(G, W1, W2, W3), args.repeats)
    P = mixed_sensitivity_plant(G, W1, W2, W3)
    mix_norm = hinf_norm(closed_loop(P, mix[0]))
    period = load_design().simulation.control_period
    Pd = ct.c2d(P, period, method="zoh")
    t_d, disc = timed(lambda: mixed_sensitivity(G, W1, W2, W3, method="lmi", dt=period), args.repeats)
    t_dr, disc_r = timed(lambda: mixed_sensitivity(G, W1, W2, W3, method="riccati", dt=period), args.repeats)
    t_pid, pid = timed(lambda: hinfstruct(P, 1, 1, "pid"), max(1, args.repeats // 2))
    t_dpid, dpid = timed(lambda: hinfstruct(Pd, 1, 1, "pid"), max(1, args.repeats // 2))
    t_o2, o2 = timed(lambda: hinfstruct(P, 1, 1, "order", order=2), max(1, args.repeats // 2))
    extra = [
        f"| python-control `mixsyn` (peer), paper problem | {mix_norm:.6f} (its closed loop) | {t_mixsyn:.2f} |",
        f"| discrete LMI at {period * 1e3:g} ms (ZOH-sampled paper problem) | γ {disc.gamma_opt:.6f}, delivered "
        f"{disc.closed_loop_norm:.6f} | {t_d:.2f} |",
        f"| discrete Riccati at {period * 1e3:g} ms | γ {disc_r.gamma_opt:.6f}; {disc_r.notes[-1]} | {t_dr:.2f} |",
        f"| PID (hinfstruct), paper problem | {pid.gamma:.6f} (lower bound {pid.lower_bound:.6f}, certified at "
        f"{pid.certificate.gamma:.6f}) | {t_pid:.2f} |",
        f"| discrete PID at {period * 1e3:g} ms | {dpid.gamma:.6f} (lower bound {dpid.lower_bound:.6f}) | {t_dpid:.2f} |",
        f"| order-2 controller (hinfstruct) | {o2.gamma:.6f} | {t_o2:.2f} |"]
    body = f"""## H-infinity synthesis (benchmarks/hinf.py)

Command: `.venv/bin/python benchmarks/hinf.py --repeats {args.repeats}` ({machine()}; medians).
gamma_opt of each route is verified: Riccati = least gamma at which SLICOT's central controller exists and
its closed loop (poles, `linfnorm`) achieves it, by bisection from sb10ad's value; LMI = least gamma on a ladder
above the LMI estimate whose fixed-gamma LMIs solve to `optimal` and pass a numpy re-check.
"norm/γ" is the LMI controller's independently computed closed-loop norm over its gamma_opt (relaxation 0.5 %).

| problem | γ Riccati | γ LMI | gap | norm/γ (LMI) | LMI s | Riccati s | LMI/Riccati time | LMI controller |
|---|---|---|---|---|---|---|---|---|
{chr(10).join(rows)}

Worst |gap| {worst_gap:.1e} (target ≤ 1e-5, floor 1e-4); slowest LMI synthesis {worst_time:.2f} s (target ≤ 2 s).
On `six_decades` the LMI route reaches gamma but Scherer's controller LMI does not solve in any coordinates;
the controller is then SLICOT's central one at the LMIs' relaxed gamma (sb10fd), verified like any other.

Discrete-time and fixed-structure synthesis, with the peer in the same run (medians; hinfstruct over
{max(1, args.repeats // 2)} repeats). A plain Nelder-Mead over PID gains reaches 2.70024 on the paper problem.

| synthesis | closed-loop norm / gamma | s |
|---|---|---|
{chr(10).join(extra)}
"""
    print(body)
    if not args.no_record:
        record("hinf", body)


if __name__ == "__main__":
    main()
