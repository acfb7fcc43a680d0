"""H-infinity synthesis: gamma gap and solve time, LMI vs Riccati, on the paper problem and the test set.

Run: ``.venv/bin/python benchmarks/hinf.py [--repeats 5]``. Times are medians over repeats of a
full synthesis (gamma, controller, far-pole removal, independent closed-loop check).
"""

from __future__ import annotations

import argparse
import statistics
import time
import warnings


# hexalign first: it sets BLAS threads to 1 before numpy loads, as in the CLI users run
from hexalign import load_design
import control as ct
import numpy as np

from record import machine, record
from hexalign.synthesis.hinf import HinfError, closed_loop, hinf_norm, mixed_sensitivity
from hexalign.synthesis.structured import hinfstruct
from hexalign.synthesis.plant import mixed_sensitivity_plant
from hexalign.problem import position_problem
from hexalign.synthesis.problems import problem_set, random_problems, sampled_problems, textbook_problems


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


def _mixsyn_norm(G, W1, W2, W3) -> float:
    """The closed-loop norm python-control's mixsyn controller achieves (inf: its loop is unstable)."""
    K = ct.mixsyn(G, W1, W2, W3)[0]
    return hinf_norm(closed_loop(mixed_sensitivity_plant(G, W1, W2, W3), K))


def _own_set(design, repeats: int) -> tuple[list[str], float, float]:
    rows, worst_gap, worst_time = [], 0.0, 0.0
    for name, (G, W1, W2, W3) in problem_set(position_problem(design)).items():
        t_lmi, lmi = timed(lambda: mixed_sensitivity(G, W1, W2, W3, method="lmi"), repeats)
        t_ric, ric = timed(lambda: mixed_sensitivity(G, W1, W2, W3, method="riccati"), repeats)
        failed = isinstance(lmi, Exception)
        gap = (lmi.gamma_opt / ric.gamma_opt - 1) if not failed else float("nan")
        alone = lmi.scaling.get("gamma_lmi") if not failed else None
        worst_gap = max(worst_gap, gap if not failed else np.inf)
        worst_time = max(worst_time, t_lmi)
        rows.append(f"| {name} | {ric.gamma_opt:.6f} | " + (
            f"{lmi.gamma_opt:.6f} | {gap:+.1e} | " + (f"{alone / ric.gamma_opt - 1:+.1e}" if alone else "–")
            + f" | {lmi.scaling['gamma_verified_by'].split(' (')[0]} | {lmi.closed_loop_norm / lmi.gamma_opt:.4f} | "
            if not failed else f"failed: {lmi} | | | | | ")
            + f"{t_lmi:.2f} | {t_ric:.2f} |")
    return rows, worst_gap, worst_time


def _sampled_set(repeats: int) -> list[str]:
    rows = []
    for name, (G, W1, W2, W3, dt) in sampled_problems().items():
        t_lmi, lmi = timed(lambda: mixed_sensitivity(G, W1, W2, W3, method="lmi", dt=dt), repeats)
        ric = mixed_sensitivity(G, W1, W2, W3, method="riccati", dt=dt)
        reference = min(ric.gamma_opt, ric.scaling.get("gamma_sb10dd", np.inf))
        rows.append(f"| {name} | {dt:g} | {reference:.6f} | {lmi.gamma_opt:.6f} | {lmi.gamma_opt / reference - 1:+.1e} "
                    f"| {lmi.closed_loop_norm / lmi.gamma_opt:.4f} | {t_lmi:.2f} |")
    return rows


def _external_set(seed: int, count: int) -> tuple[str, dict]:
    """The textbook pair and the seeded random problems against mixsyn's closed loop and the Riccati route."""
    problems = textbook_problems() | random_problems(seed, count)
    failures, above, mixsyn_unstable, lmi_alone_within, beats_mixsyn = [], [], 0, 0, 0
    t_lmi, t_mix = [], []
    for name, (G, W1, W2, W3) in problems.items():
        start = time.perf_counter()
        reference_mix = _mixsyn_norm(G, W1, W2, W3)
        t_mix.append(time.perf_counter() - start)
        ric = mixed_sensitivity(G, W1, W2, W3, method="riccati").gamma_opt
        start = time.perf_counter()
        try:
            lmi = mixed_sensitivity(G, W1, W2, W3, method="lmi")
        except HinfError as exc:
            failures.append(f"{name}: {exc}")
            continue
        finally:
            t_lmi.append(time.perf_counter() - start)
        reference = min(reference_mix, ric)
        above.append(lmi.gamma_opt / reference - 1)
        mixsyn_unstable += not np.isfinite(reference_mix)
        beats_mixsyn += lmi.gamma_opt < reference_mix * (1 - 1e-5)
        alone = lmi.scaling.get("gamma_lmi")
        lmi_alone_within += bool(alone) and alone <= reference * (1 + 1e-5)
    stats = {"problems": len(problems), "failures": failures, "worst_above": max(above),
             "mixsyn_unstable": mixsyn_unstable, "beats_mixsyn": beats_mixsyn, "lmi_alone_within": lmi_alone_within,
             "lmi_median": statistics.median(t_lmi), "lmi_max": max(t_lmi), "mixsyn_median": statistics.median(t_mix),
             "mixsyn_max": max(t_mix)}
    line = (f"| textbook + `random_problems({seed}, {count})` | {stats['problems']} | {len(failures)} | "
            f"{stats['worst_above']:+.1e} | {beats_mixsyn} | {mixsyn_unstable} | {lmi_alone_within} | "
            f"{stats['lmi_median']:.2f} / {stats['lmi_max']:.2f} | {stats['mixsyn_median']:.3f} / {stats['mixsyn_max']:.3f} |")
    return line, stats


def _singular_set(seed: int, count: int) -> str:
    """The random problems with W3 and without W2 (D12 rank-deficient): no Riccati route; the reference is
    the least verified Riccati gamma over the regular problems with W2 scaled by 1e-2, 1e-3, 1e-4 (their
    infimum approaches the singular one from above)."""
    failures, ratios, times, failed_names = 0, [], [], []
    for name, (G, W1, W2, W3) in random_problems(seed, count).items():
        if W3 is None:
            continue
        start = time.perf_counter()
        try:
            gamma = mixed_sensitivity(G, W1, None, W3).gamma_opt
        except HinfError:
            failures += 1
            failed_names.append(name)
            continue
        finally:
            times.append(time.perf_counter() - start)
        limits = []
        for factor in (1e-2, 1e-3, 1e-4):
            try:
                limits.append(mixed_sensitivity(G, W1, W2 * factor, W3, method="riccati").gamma_opt)
            except HinfError:
                pass
        if limits:
            ratios.append(gamma / min(limits) - 1)
    above = [r for r in ratios if r > 1e-3]
    failed = "".join(f"; failed: {name}" for name in failed_names)
    return (f"| singular: `random_problems({seed}, {count})` with W3, without W2 | {len(times)} | {failures} | "
            f"{max(ratios):+.1e} | – | – | {len(ratios) - len(above)} within 1e-3 of the regular limit; "
            f"{len(above)} above it{failed} | {statistics.median(times):.2f} / {max(times):.2f} | – |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--random", type=int, default=40, help="random problems in the external set")
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    design = load_design()
    rows, worst_gap, worst_time = _own_set(design, args.repeats)
    sampled_rows = _sampled_set(args.repeats)
    external, stats = _external_set(2, args.random)
    singular = _singular_set(3, 24)
    # the peer: python-control's mixsyn (SLICOT sb10ad) on the paper problem, timed in this run
    G, W1, W2, W3 = position_problem(design)
    t_mixsyn, mix = timed(lambda: ct.mixsyn(G, W1, W2, W3), args.repeats)
    P = mixed_sensitivity_plant(G, W1, W2, W3)
    mix_norm = hinf_norm(closed_loop(P, mix[0]))
    period = design.simulation.control_period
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
        f"| discrete Riccati at {period * 1e3:g} ms | γ {disc_r.gamma_opt:.6f}; sb10dd on the sampled plant "
        f"{disc_r.scaling.get('gamma_sb10dd', float('nan')):.6f} | {t_dr:.2f} |",
        f"| PID (hinfstruct), paper problem | {pid.gamma:.6f} (lower bound {pid.lower_bound:.6f}, certified at "
        f"{pid.certificate.gamma:.6f}) | {t_pid:.2f} |",
        f"| discrete PID at {period * 1e3:g} ms | {dpid.gamma:.6f} (lower bound {dpid.lower_bound:.6f}) | {t_dpid:.2f} |",
        f"| order-2 controller (hinfstruct) | {o2.gamma:.6f} (lower bound {o2.lower_bound:.6f}) | {t_o2:.2f} |"]
    failures = "".join(f"\n- {f}" for f in stats["failures"]) or " none."
    body = f"""## H-infinity synthesis (benchmarks/hinf.py)

Command: `.venv/bin/python benchmarks/hinf.py --repeats {args.repeats} --random {args.random}` ({machine()}; medians).
Riccati γ = the least closed-loop norm verified (poles, `synthesis.norms.hinf_norm`) for SLICOT's central
controller, by bisection from sb10ad's estimate. LMI route γ = the lesser of the LMIs' own verified γ
(fixed-γ LMIs `optimal` and re-checked with numpy) and, on a regular problem, the central controller's
(docs/readings.md §28); "LMIs alone" is the LMIs' own, recorded when within 1e-5 above the central
controller's. "norm/γ": the delivered controller's closed-loop norm over γ (relaxation 0.5 %).

| problem | γ Riccati | γ LMI route | gap | LMIs alone | γ verified by | norm/γ | LMI s | Riccati s |
|---|---|---|---|---|---|---|---|---|
{chr(10).join(rows)}

Worst gap {worst_gap:+.1e} (target ≤ 1e-5, floor 1e-4); slowest LMI synthesis {worst_time:.2f} s (target ≤ 2 s).

At a sampling period (`sampled_problems`; reference = the lesser of the Riccati route's γ and SLICOT's discrete
routine sb10dd on the sampled plant):

| problem | dt (s) | reference | γ LMI route | gap | norm/γ | LMI s |
|---|---|---|---|---|---|---|
{chr(10).join(sampled_rows)}

Problems the project did not choose: Skogestad & Postlethwaite's Example 2.11 with both weights, and seeded
random SISO plants (natural frequencies 0.1 to 1e4 rad/s, gains 1e-3 to 1e4, unstable poles, far RHP zeros,
W3 in half). Reference = the lesser of mixsyn's closed-loop norm and the verified Riccati γ; "beats mixsyn" =
γ more than 1e-5 below mixsyn's closed loop; "LMIs alone" = problems where the LMIs' own γ is within 1e-5 of
the reference; times median / max, the LMI route against mixsyn (the peer) in the same run.

| set | problems | failures | worst γ above reference | beats mixsyn | mixsyn's loop unstable | LMIs alone | LMI route s | mixsyn s |
|---|---|---|---|---|---|---|---|---|
{external}
{singular}

Failures:{failures}
The singular set's reference is the least Riccati γ of the same problem with W2 scaled by 1e-2, 1e-3 and 1e-4
(regular problems whose infimum approaches the singular one from above).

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
