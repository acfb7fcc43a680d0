"""The report's Markdown, rendered from the typed results of :func:`hexalign.reproduce`.

Published numbers appear only when the design declares a ``[reference]`` section; a user's own
design gets its own results and nothing else.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from ..certification import CertificationResult, switching_summary
from ..design.spec import Design
from ..modes import ModeStudy
from ..results import ReproduceResult
from ..stability import StabilityMap
from ..studies import DelayStudy, KinematicStudy, ObserverStudy, PidStudy
from ..synthesis.tuning import AXES
from ..tuning import TuneResult, file_units
from ..verify.campaign import CampaignSummary
from ..verify.files import POSE_AXES, WRENCH_AXES
from .tables import align_tables
from .summary import GREEK as _GREEK, reference_provenance, summary_lines

__all__ = ["report_markdown"]

def _mark(ok: bool) -> str:
    return "" if ok else " ✗"


def _kinematics(kin: KinematicStudy) -> list[str]:
    legs = {"primary": (kin.home_leg_lengths * 1e3).tolist(),
            "secondary": (kin.home_leg_lengths_secondary * 1e3).tolist()}
    spans = {k: (min(v), max(v)) for k, v in legs.items()}
    if len({round(x, 6) for v in spans.values() for x in v}) == 1:
        home = f"Home leg length: {legs['primary'][0]:.3f} mm (all twelve legs)"
    else:
        home = "Home leg lengths: " + ", ".join(f"{k} {lo:.3f} .. {hi:.3f} mm" for k, (lo, hi) in spans.items())
    lines = ["## Kinematics", "",
             f"{home}; stroke window "
             f"[{kin.stroke_window[0] * 1e3:.1f}, {kin.stroke_window[1] * 1e3:.1f}] mm about home.", "",
             "| target | platform | max extension (mm) | min margin (mm) | cond J | FK Newton it. | "
             "FK Broyden it. | tracking failures | tracking max error (m) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for name, entry in kin.targets.items():
        for label, e in entry.platforms:
            lines.append(
                f"| {name} | {label} | {e.max_extension * 1e3:.3f} | {e.min_stroke_margin * 1e3:.3f} | "
                f"{e.jacobian_condition:.1f} | {e.fk_newton.iterations} | {e.fk_broyden.iterations} | "
                f"{e.tracking_failures} | "
                f"{max(e.tracking_newton.max_pose_error, e.tracking_broyden.max_pose_error):.2e} |")
    return lines + ["", "Tracking: FK of the planned trajectory at the control period, each solve "
                    "warm-started from the previous one (Newton and inverse Broyden), tolerance 1e-12 m.", "",
                    "![The cell in 3-D: both platforms and the workpiece at home and at each target](cell.png)", ""]


def _certificate_table(cert: CertificationResult) -> list[str]:
    lines = ["| load | certificate | verdict | decay rate | claim |", "|---|---|---|---|---|"]
    rows = [(v.load, c) for v in cert.loads for c in (v.nominal, v.robust)] if cert.loads else \
        [("-", c) for c in (cert.nominal, cert.robust)]
    for load, c in rows + [("-", cert.passivity)]:
        rate = f"{c.decay_rate:.6f}" if c.decay_rate else "-"
        verdict = "certified" if c.certified else f"not certified: {c.reason}"
        lines.append(f"| {load} | {c.kind} | {verdict} | {rate} | {c.claim} |")
    ok = sum(a.certified for a in cert.along_motion)
    delay = ""
    if cert.max_delay_samples is not None:
        delay = f" Delay margin: {cert.max_delay_samples} extra samples of wrench delay (nominal gains)" + (
            f", the loop being stable up to {cert.stable_delay_samples}." if cert.stable_delay_samples is not None
            else ".")
    switching = switching_summary(cert)
    return lines + ["", f"Along the motion: {ok}/{len(cert.along_motion)} poses certified "
                    f"({'nominal gains' if cert.loads else f'drift {cert.drift:g}'}). Largest drift certified at "
                    f"home: {cert.max_drift:.3f}.{delay}", ""] + ([switching, ""] if switching else [])


def _certificates(cert: CertificationResult, rigid: CertificationResult | None,
                  smap: StabilityMap | None) -> list[str]:
    lines = ["## Stability certificates", "",
             f"Verdict on the {cert.fidelity} plant: **{'certified' if cert.certified else 'NOT certified'}**"
             + (f" ({cert.reason})" if cert.reason else ""), "",
             f"Plant covered: {cert.covers}.", ""]
    lines += _certificate_table(cert)
    if rigid is not None:
        lines += ["### On rigid drives (the paper's irreversible cylinders)", "",
                  f"Verdict: **{'certified' if rigid.certified else 'NOT certified'}**"
                  + (f" ({rigid.reason})" if rigid.reason else "") + f". Plant covered: {rigid.covers}.", ""]
        lines += _certificate_table(rigid)
    if smap is not None:
        loads = list(dict.fromkeys(p.load for p in smap.points))
        lines += ["### Stability map over the servo-screw stiffness", "",
                  f"Nominal multibody certificate at home and the target poses ({smap.poses_per_point} poses) "
                  "per load; the cell: largest spectral radius met, ✓ certified, ✗ refused.", "",
                  "| screw (N/mm) | " + " | ".join(loads) + " |", "|---" * (len(loads) + 1) + "|"]
        for k in dict.fromkeys(p.stiffness for p in smap.points):
            cells = {p.load: p for p in smap.points if p.stiffness == k}
            lines.append(f"| {k * 1e-3:.0e} | " + " | ".join(
                f"{'✓' if cells[n].certified else '✗'} {cells[n].spectral_radius:.4f}" for n in loads) + " |")
        refused = [p for p in smap.points if not p.certified]
        if refused:
            lines += ["", "Refused, first mode named: " + "; ".join(
                f"{p.stiffness * 1e-3:.0e} N/mm {p.load}: {p.reason.split('is unstable: ')[-1]}" for p in refused[:3])
                + ("; ..." if len(refused) > 3 else "") + "."]
        lines += ["", "![Stability map: largest spectral radius over the servo-screw stiffness, per load "
                  "(filled: certified)](stability_map.png)", ""]
    return lines


def _plants(camp: CampaignSummary, multibody: CampaignSummary | None) -> list[CampaignSummary]:
    return [camp] + ([multibody] if multibody is not None else [])


def _campaign(design: Design, camp: CampaignSummary, multibody: CampaignSummary | None = None) -> list[str]:
    acc, ref = design.acceptance, design.reference
    angles = " | ".join(f"{_GREEK[a]} (deg)" for a in POSE_AXES[3:])
    plants = _plants(camp, multibody)
    runs = "; ".join(f"{c.runs} runs on {c.fidelity} ({c.seeds} disturbance seeds) in {c.wall:.1f} s" for c in plants)
    lines = ["## Nine working conditions (Tables 5-7)", "",
             f"{runs}; mean and worst over the seeds. ✗ marks a cell outside Table 1 "
             f"(±{acc.position * 1e3:g} mm, ±{np.rad2deg(acc.orientation):g} deg, ≥ {acc.suppression:.0%}).", "",
             ("Each condition has a row per plant: rigid drives (irreversible cylinders, poses by FK) and the "
              "multibody assembly (both platforms with their legs' bodies, the welded workpiece, the bushing and "
              "the servo screws; verify/reduced_plant.py)." if multibody is not None else ""), "",
             "### Table 6: final workpiece pose error (actual − target, mean over seeds)", "",
             f"| id | load | range | plant | x (mm) | y (mm) | z (mm) | {angles} | legs at 4 s (mm) |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for row in zip(*(p.conditions for p in plants)):
        for k, (c, p) in enumerate(zip(row, plants)):
            a = c.acceptance
            cells = [f"{v * 1e3:+.4f}{_mark(ok)}" for v, ok in zip(c.final_error[:3], a.position)]
            cells += [f"{np.rad2deg(v):+.4f}{_mark(ok)}" for v, ok in zip(c.final_error[3:], a.orientation)]
            legs = f"{c.leg_error_final_max * 1e3:.4f}{_mark(bool(np.all(a.leg_length)))}"
            head = f"| {c.id} | {c.load} | {c.target} |" if k == 0 else "| | | |"
            lines.append(f"{head} {p.fidelity} | " + " | ".join(cells) + f" | {legs} |")
    provenance = reference_provenance(design)
    lines += ["", provenance] if provenance else []
    if ref is not None and ref.final_error is not None:
        cid, err = ref.final_error
        shown = [f"{a} {v * 1e3:+.4f} mm" for a, v in zip(POSE_AXES[:3], err[:3])]
        shown += [f"{a} {np.rad2deg(v):+.4f} deg" for a, v in zip(POSE_AXES[3:], err[3:])]
        lines += ["", f"Reference ({ref.source}), condition {cid}: " + ", ".join(shown)]
    lines += ["", "### Table 7: internal force-moment suppression, % (mean; worst over seeds)", "",
              "| id | load | range | plant | " + " | ".join(WRENCH_AXES) + " |", "|---|---|---|---|---|---|---|---|---|---|"]
    for row in zip(*(p.conditions for p in plants)):
        for k, (c, p) in enumerate(zip(row, plants)):
            ok = c.acceptance.suppression
            cells = [f"{m * 100:.1f}; {w * 100:.1f}{_mark(o)}" for m, w, o in zip(c.suppression, c.suppression_worst, ok)]
            head = f"| {c.id} | {c.load} | {c.target} |" if k == 0 else "| | | |"
            lines.append(f"{head} {p.fidelity} | " + " | ".join(cells) + " |")
    if ref is not None and ref.suppression:
        lines += ["", f"Reference ({ref.source}), %:", "", "| id | " + " | ".join(WRENCH_AXES) + " |",
                  "|---|---|---|---|---|---|---|"]
        for cid, row in sorted(ref.suppression.items()):
            lines.append(f"| {cid} | " + " | ".join(f"{v * 100:.1f}{_mark(v >= acc.suppression)}" for v in row) + " |")
    lines += ["", "Mean |F_in| without admittance (N, N m), condition by condition:", "",
              "| id | plant | " + " | ".join(WRENCH_AXES) + " |", "|---|---|---|---|---|---|---|---|"]
    for row in zip(*(p.conditions for p in plants)):
        for c, p in zip(row, plants):
            lines.append(f"| {c.id} | {p.fidelity} | " + " | ".join(f"{v:.4g}" for v in c.internal_force_without) + " |")
    lines += ["", "![Suppression per condition and component: mean over seeds and worst seed](suppression.png)"]
    for p in plants:
        lines += _end_stops(p, p.fidelity if multibody is not None else "")
    lines += ["", "In the rigid-drive plant the load does not enter the loop (irreversible drives), so "
              "conditions that share a target give the same numbers; the secondary's legs at 4 s still "
              "follow the moving asynchrony and are reported in results.json, not judged.", ""]
    if multibody is not None:
        lines += _load_effect(multibody)
    return lines


def _load_effect(camp: CampaignSummary) -> list[str]:
    """What the workpiece's mass changes on the multibody plant: per target, Table 6 and the worst
    cell of Table 7 for each load, and the spread over the loads."""
    by_target: dict[str, list[Any]] = {}
    for c in camp.conditions:
        by_target.setdefault(c.target, []).append(c)
    lines = ["### What the load changes (multibody)", "",
             "The screws yield under the load (force / servo stiffness) until the position loop takes them back, "
             "and the heavier workpiece's inertia is carried through the weld. Per target, each load's final "
             "error, worst leg error at 4 s and lowest worst-seed suppression, and the spread over the loads:", "",
             "| range | load | x (mm) | y (mm) | z (mm) | legs at 4 s (mm) | lowest cell (%) |",
             "|---|---|---|---|---|---|---|"]
    for target, conds in by_target.items():
        for c in conds:
            err = c.final_error[:3] * 1e3
            lines.append(f"| {target} | {c.load} ({c.mass:g} kg) | " + " | ".join(f"{v:+.4f}" for v in err)
                         + f" | {c.leg_error_final_max * 1e3:.4f} | {c.suppression_worst.min() * 100:.2f} |")
        if len(conds) > 1:
            err = np.array([c.final_error[:3] for c in conds]) * 1e3
            legs = np.array([c.leg_error_final_max for c in conds]) * 1e3
            low = np.array([c.suppression_worst.min() for c in conds]) * 100
            lines.append(f"| {target} | spread | " + " | ".join(f"{v:.4f}" for v in np.ptp(err, axis=0))
                         + f" | {np.ptp(legs):.4f} | {np.ptp(low):.2f} |")
    return lines + [""]


def _end_stops(camp: CampaignSummary, plant: str = "") -> list[str]:
    """The end-stop touches per condition and mode (``stroke_overrun = "end-stop"``), or the count of
    samples outside the window when the design lets legs pass through; ``plant`` names the campaign."""
    if not any(c.end_stops for c in camp.conditions):
        total = sum(c.stroke_events for c in camp.conditions)
        return ["", f"End stops are not modelled in this design (`stroke_overrun`): {total} leg samples "
                f"outside the stroke window were recorded and passed through{f' ({plant})' if plant else ''}."]
    lines = ["", f"### End stops{f' ({plant})' if plant else ''}", "",
             "Every command is limited to the stroke window and a drive that reaches an end is held on its "
             "stop (docs/readings.md §3). Runs that touched a stop, per condition:", "",
             "| id | mode | runs touching | leg-periods on a stop | first touch (s) | legs | command beyond (mm) |",
             "|---|---|---|---|---|---|---|"]
    for c in camp.conditions:
        for mode, label in (("adm", "with admittance"), ("none", "without")):
            e = c.end_stops.get(mode)
            if e is None:
                continue
            first = "—" if e["first_s"] is None else f"{e['first_s']:.3f}"
            legs = ", ".join(e["legs"]) or "—"
            lines.append(f"| {c.id} | {label} | {e['runs_touching']}/{e['runs']} | {e['leg_periods']} | {first} | "
                         f"{legs} | {e['command_beyond_max_mm']:.3f} |")
    return lines


ROUTE_LABELS = {"at-control-rate": "synthesised at the control period", "continuous-tustin":
                "continuous synthesis, then Tustin (the paper's route)"}


def _control_rate_rows(rate: dict[str, Any]) -> list[str]:
    """Both synthesis routes on the ZOH-sampled problem: closed-loop norm, order, the leg step."""
    if not rate:
        return []
    ms = rate["period_s"] * 1e3
    rows = [f"| synthesis route (delivered) | {ROUTE_LABELS[rate['route']]} |"]
    if "discrete_gamma_opt" in rate:
        rows.append(f"| gamma_opt on the plant sampled at {ms:g} ms (ZOH) | {rate['discrete_gamma_opt']:.6f} |")
    for key, label in (("discrete", f"synthesised at {ms:g} ms"), ("tustin", "continuous, then Tustin")):
        if f"{key}_norm" in rate:
            delivered = " (delivered)" if (key == "discrete") == (rate["route"] == "at-control-rate") else ""
            rows.append(f"| {label}{delivered}: closed-loop norm on the sampled plant, order, leg step | "
                        f"{rate[f'{key}_norm']:.6f}, order {rate[f'{key}_order']}, "
                        f"{rate[f'{key}_step_recovery_s'] * 1e3:.0f} ms |")
        elif f"{key}_error" in rate:
            rows.append(f"| {label} | refused: {rate[f'{key}_error']} |")
    return rows


def _position(design: Design, r: ReproduceResult) -> list[str]:
    pos, d = r.position, r.position.sampled
    ref = design.reference
    cross = (f"| gamma_opt ({pos.cross_check.method}, cross-check) | {pos.cross_check.gamma_opt:.6f} (gap "
             f"{pos.gamma_opt / pos.cross_check.gamma_opt - 1:+.1e}) |" if pos.cross_check is not None else
             f"| cross-check | refused: {pos.cross_check_error} |")
    paper = (f" (reference: about {ref.step_recovery * 1e3:g} ms)" if ref is not None and ref.step_recovery
             else "")
    return [
        "## Position controller (H-infinity mixed sensitivity, eqs. 9-12, 16, 17)", "",
        "| quantity | value |", "|---|---|",
        f"| gamma_opt ({pos.method}) | {pos.gamma_opt:.6f} |", cross,
        f"| closed-loop norm of the delivered controller | {pos.hinf.closed_loop_norm:.6f} "
        f"(relaxation {pos.hinf.relaxation:.1%}) |",
        f"| controller order | {int(pos.controller.nstates)} |",
        *[f"| {label} | {pos.hinf.scaling[key]:.4g} |" for key, label in (
            ("fastest_controller_pole_rad_s", "fastest controller pole (rad/s)"),
            ("reconstruction_condition", "conditioning of the controller reconstruction, cond(I - XY)"))
          if key in pos.hinf.scaling],
        *_control_rate_rows(pos.at_control_rate),
        f"| sampled loop at {d.period * 1e3:g} ms: gain margin | {d.gain_margin:.2f} |",
        f"| phase margin | {d.phase_margin_deg:.1f} deg at {d.crossover_frequency:.0f} rad/s |",
        f"| delay margin | {d.delay_margin * 1e3:.2f} ms ({d.delay_margin_samples:.1f} samples) |",
        f"| {design.disturbances.step.size * 1e3:g} mm output step back within "
        f"{design.acceptance.leg_length * 1e3:g} mm after | {pos.recovery_time * 1e3:.0f} ms{paper} |",
        f"| the same step on leg {design.disturbances.step.leg} in the closed loop (condition "
        f"{r.figure_runs.condition}) | {r.figure_runs.step_recovery_in_loop_s * 1e3:.0f} ms |",
        "",
        "![Loop shapes: S, T, KS against gamma/|W|](loop_shapes.png)",
        "",
        "![The 10 mm output step of the sampled loop: the full-order controller and the fixed-structure PID]"
        "(step_response.png)",
        "",
        "![Leg tracking errors of both platforms, with and without the leg step (Fig. 7a-d)](leg_tracking.png)",
        "",
        "![Workpiece pose and internal force and moment over time (Fig. 8a-d), rigid drives](workpiece_forces.png)",
        "",
        "![The same run on the multibody plant (Fig. 8a-d)](workpiece_forces_multibody.png)",
        "",
        "Figs. 7 and the first Fig. 8 are on rigid drives; the second Fig. 8 is the same disturbed run on the "
        "multibody plant, whose nine-condition campaign stands beside the rigid-drive one in Tables 6 and 7.", ""]


def _observer(obs: ObserverStudy) -> list[str]:
    def row(label: str, fractions: np.ndarray) -> str:
        return f"| {label} | " + " | ".join(f"{v * 100:.2f}" for v in fractions) + " |"

    rb, mb, cert = obs.rigid, obs.multibody, obs.certificate
    verdict = (f"certified (decay rate {cert.decay_rate:.6f} per sample, every load, nominal and robust)"
               if cert.certified else f"NOT certified: {cert.reason}")

    return ["### Internal force from the legs' own force sensors", "",
            f"Condition {obs.condition}, seed 0: the admittance is driven by the leg-force observer "
            f"(12 axial forces with {obs.noise_fraction:.0%} Gaussian noise of the reading; platform and leg "
            "dynamics removed by closed-chain inverse dynamics; the split of the two platforms' wrenches uses the "
            "plant's own load share, see models/coupling.py) instead of the bushing reading. Tracking error = "
            "RMS(estimate − bushing F_in) / RMS(bushing F_in); the band-limited one compares both below "
            f"{obs.band_hz:g} Hz (zero-phase low-pass), where the admittance acts.", "",
            "| | " + " | ".join(WRENCH_AXES) + " |", "|---|" + "---|" * 6,
            row("tracking error, raw (%)", rb.tracking_error),
            row(f"tracking error below {obs.band_hz:g} Hz (%)", rb.tracking_error_band),
            row("suppression, legs-driven (%)", rb.suppression_legs),
            row("suppression, bushing-driven (%)", rb.suppression_bushing),
            row("multibody: tracking error, raw (%)", mb.tracking_error),
            row(f"multibody: tracking error below {obs.band_hz:g} Hz (%)", mb.tracking_error_band),
            row("multibody: suppression, legs-driven (%)", mb.suppression_legs),
            row("multibody: suppression, bushing-driven (%)", mb.suppression_bushing), "",
            f"The leg force channels: {obs.leg_sensor} (`[sensors.legs]`); the observer's own kinematics "
            "(leg extensions and rates) pass through a copy of the same channel, so the inverse dynamics it "
            "removes is that of the instant its forces were sampled. On the rigid-drive plant the channel is fed "
            "once per period; on the multibody plant at every substep, so the filter sees the servo screws' fast "
            "leg modes before the sampler. The raw multibody error is mostly the channel's lag (filter and delay) "
            f"against the instantaneous bushing force. The observer-driven loop on the multibody linearisation "
            f"(the filter, the delays and the observer linearised in it): {verdict}.", "",
            f"Mean resultant of the two platforms' wrenches on the workpiece (should be its weight "
            f"{obs.expected_weight_N:.1f} N up): Fz {obs.resultant_mean[2]:.1f} N. "
            "The raw moment error is the sensors' noise floor: 1 % of legs that carry kilonewtons of force is "
            "several N m on moments of tens of N m; the admittance filters it (suppression is unchanged).", "",
            "![Internal force: bushing reading and the leg-force observer](observer.png)", ""]


def _tuning(tun: TuneResult, design_cells: np.ndarray) -> list[str]:
    verdict = "accepted" if tun.accepted else f"NOT accepted ({tun.reason})"
    cert, search = tun.certification, tun.search
    lines = ["### Certified tuning of the admittance gains", "",
             f"`hexalign tune`: {verdict}. Per-axis search on the design's {tun.seeds} asynchrony draws "
             f"(modulus margin {tun.modulus_margin:g} at every drift vertex and every wrench delay up to "
             f"{tun.min_delay} samples), {search.evaluations} surrogate evaluations in "
             f"{search.wall_time:.1f} s; certificates of the tuned gains: "
             f"{'certified' if cert.certified else 'NOT certified'} at drift {cert.drift:g}, "
             f"{sum(a.certified for a in cert.along_motion)}/{len(cert.along_motion)} poses along the motions, "
             f"delay certified up to {tun.certified_delay_samples} samples."
             + (f" Tuned design file: `{Path(tun.written).name}`." if tun.written else ""), "",
             "| key (design-file units) | design | tuned |", "|---|---|---|"]
    before, after = file_units(tun.gains_start), file_units(tun.gains)
    for key, values in before.items():
        lines.append(f"| {key} | {', '.join(f'{v:.4g}' for v in values)} | "
                     f"{', '.join(f'{v:.4g}' for v in after[key])} |")
    lines += ["", "| axis | surrogate worst seed, design (%) | surrogate worst seed, tuned (%) | "
              "sensitivity peak (tuned) |", "|---|---|---|---|"]
    for a, b, c, p in zip(AXES, search.predicted_worst_start, search.predicted_worst, search.sensitivity_peak):
        lines.append(f"| {a} | {b * 100:.2f} | {c * 100:.2f} | {p:.2f} |")
    cells = tun.campaign.suppression_cells() * 100
    worst = tun.campaign.suppression_cells(worst=True) * 100
    lines += ["", "Table 7 with the design's gains and with the tuned ones (nonlinear loop, mean over seeds; "
              "tuned worst seed in brackets), %:", "",
              "| id | " + " | ".join(WRENCH_AXES) + " |", "|---|" + "---|" * 6]
    for i, c in enumerate(tun.campaign.conditions):
        lines.append(f"| {c.id} | " + " | ".join(f"{p:.1f} → {t:.1f} ({w:.1f})" for p, t, w in
                                                zip(design_cells[i], cells[i], worst[i])) + " |")
    lines += ["", f"Lowest cell: design {design_cells.min():.2f} %, tuned {cells.min():.2f} % "
              f"(worst seed {worst.min():.2f} %); positioning within spec with the tuned gains: "
              f"{tun.positioning_within_spec}.", ""]
    return lines


def _delay(design: Design, dl: DelayStudy) -> list[str]:
    lines = ["### Delay margin of the admittance loop", "",
             f"Most extra samples ({dl.period_s * 1e3:g} ms each) of wrench-measurement delay for which the "
             "LMI certificate holds at every delay up to it (state augmentation, numpy re-check), at home; the "
             f"search stops at {dl.limit}.", "",
             f"| gains | certified delay, robust to ±{design.disturbances.drift.fraction:g} drift "
             "| stable up to (eigenvalues) | first failure |",
             "|---|---|---|---|"]
    for name, row in dl.rows:
        first = f"{row.first_failure_verdict}: {row.first_failure}" if row.first_failure else ""
        lines.append(f"| {name} | {row.robust_samples} samples "
                     f"({row.robust_samples * dl.period_s * 1e3:g} ms) | {row.stable_samples} samples | {first} |")
    return lines + ["", "The tuned gains buy suppression with speed: their admittance loop is faster and tolerates "
                    "less delay; `hexalign tune --min-delay-samples` sets the delay it must keep.", ""]


def _modes(design: Design, md: ModeStudy | None) -> list[str]:
    """Primary-secondary and shared impedance side by side (docs/readings.md §29)."""
    lines = ["### Admittance modes: primary-secondary and shared impedance", ""]
    if md is None or not md.available:
        return lines + [md.reason if md is not None else "Not run.", ""]
    period_ms = design.simulation.control_period * 1e3
    ids = md.primary_secondary.conditions
    lines += [f"The paper's mode (the secondary complies) beside shared impedance (both platforms comply, the "
              f"primary stiffer on the bushing's axes, and the admittances read the wrench predicted over the "
              f"channel's delay). Each: the {len(ids)} conditions over {md.seeds} seeds on the "
              f"{md.fidelity} plant, the multibody certificates (every load, nominal and robust at home, nominal "
              f"along the motions), and the multibody delay margin at home (extra samples of {period_ms:g} ms "
              "certified at every delay up to it, every load).", "",
              "| mode | delay compensation | certified (multibody) | delay margin certified / stable (samples) | "
              "lowest worst-seed suppression (%) | conditions within Table 1 | worst final position error (mm) | "
              "worst final orientation error (deg) |",
              "|---|---|---|---|---|---|---|---|"]
    for name in ("primary-secondary", "shared"):
        e = md.twin(name)
        dm = e.delay_margin
        bound = " (search limit)" if dm.at_limit else ""
        lines.append(f"| {name} | {e.delay_compensation} | {'yes' if e.certified else 'NO: ' + e.certificate_reason} | "
                     f"{dm.certified_samples}{bound} / {dm.stable_samples} | {e.suppression_worst_min_percent:.2f} | "
                     f"{e.conditions_accepted} of {len(ids)} | {e.final_position_error_worst_mm:.4f} | "
                     f"{e.final_orientation_error_worst_deg:.4f} |")
    bare = md.shared_without_prediction
    horizon = md.prediction_horizon_samples
    lines += ["", ("The prediction's horizon follows the delay: it is taken to know the channel's delay, and the "
                   "margin is the longest known delay it is certified for." if horizon is None else
                   f"The prediction's horizon is fixed at {horizon} samples: the margin is the longest delay, known to "
                   "it or not, it is certified for at every delay up to it.")]
    acc = md.acceptance
    lines += ["", "Worst-seed suppression per condition (%, Fx Fy Fz Mx My Mz), primary-secondary / shared:", "",
              "| condition | primary-secondary | shared |", "|---|---|---|"]
    for i, cid in enumerate(ids):
        row = [" ".join(f"{v:.2f}" for v in md.twin(name).suppression_worst_percent[i])
               for name in ("primary-secondary", "shared")]
        lines.append(f"| {cid} | {row[0]} | {row[1]} |")
    alone = md.primary_secondary_with_prediction
    ps_margin = md.primary_secondary.delay_margin.certified_samples
    shared_margin = md.shared.delay_margin.certified_samples
    if acc.margin_ratio is None:
        ratio = "not defined (the primary-secondary margin is 0)"
    else:
        ratio = f"at least {acc.margin_ratio:.2f}" if acc.shared_at_limit else f"{acc.margin_ratio:.2f}"
    verdict = {True: "met", False: "NOT met",
               None: "not judged: the primary-secondary margin is 0 or its search stopped at its limit, so it is "
                     "unmeasured (raise --delay-limit)"}[acc.met]
    sharing = ("lowers" if bare.certified_samples < ps_margin else
               "raises" if bare.certified_samples > ps_margin else "does not change")
    lines += ["", f"Delay margin ratio shared / primary-secondary: {ratio}; the lowest worst-seed suppression "
              f"{acc.suppression_min_shared_percent:.2f} % against {acc.suppression_min_primary_secondary_percent:.2f} %"
              f" ({acc.cells_below_primary_secondary} of {6 * len(ids)} cells lower in shared). Acceptance "
              f"(twice the margin at equal or better worst-seed suppression, both certified): {verdict}. The shared "
              f"twin is {'within' if acc.shared_within_table1 else 'outside'} Table 1 in every condition's worst "
              f"seed{'' if acc.shared_within_table1 else ' (see its final pose errors)'}.", "",
              f"Where the margin comes from: shared impedance without the prediction is certified to "
              f"{bare.certified_samples} samples (stable to {bare.stable_samples}), so the sharing alone "
              f"{sharing} the margin ({ps_margin} primary-secondary); the prediction on the primary-secondary mode "
              f"alone is certified to {alone.certified_samples}"
              f"{' (its search limit)' if alone.at_limit else ''} against the shared "
              f"mode's {shared_margin}. The suppression columns are at the design's own channel delay "
              f"({design.sensors.bushing.delay_samples} samples), where a prediction whose horizon follows the delay "
              "has nothing to predict. What the sharing costs: the primary yields its share of the mismatch, which "
              f"moves the workpiece off its plan (Table 1 allows {design.acceptance.position * 1e3:g} mm).", ""]
    return lines


def _structured(st: PidStudy | None) -> list[str]:
    """The per-leg PID of fixed-structure H-infinity beside the full-order controller."""
    if st is None:
        return []
    p = st.parameters
    lines = ["### A per-leg PID by fixed-structure H-infinity", "",
             f"`hexalign.synthesis.structured.hinfstruct` tunes K(s) = kp + ki/s + kd s/(tau s + 1) on the same "
             f"mixed-sensitivity problem: kp = {p['kp']:.4g}, ki = {p['ki']:.4g} 1/s, kd = {p['kd']:.3g} s, "
             f"tau = {p['tau']:.3g} s. Its norm is certified by a bounded-real LMI at {st.certified_gamma:.6f} "
             f"({'holds' if st.certificate_holds else 'FAILS'}); no controller of any order does better than "
             f"{st.lower_bound:.6f}. Condition {st.condition}, seed 0, in the loop:", "",
             "| controller | order | gamma | gain margin | phase margin (deg) | delay margin (ms) | 10 mm step in "
             "spec after (ms) | lowest suppression (%) | final position error max (mm) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for label, e in (("PID", st.pid), ("full order", st.full_order)):
        lines.append(f"| {label} | {e.order} | {e.gamma:.6f} | {e.gain_margin:.2f} | "
                     f"{e.phase_margin_deg:.1f} | {e.delay_margin_ms:.2f} | {e.step_recovery_ms:.0f} | "
                     f"{min(e.suppression) * 100:.2f} | {e.final_position_error_max_mm:.4f} |")
    return lines + [""]


def report_markdown(design: Design, r: ReproduceResult) -> str:
    """The whole report of a :class:`hexalign.pipeline.ReproduceResult` as Markdown."""
    versions = ", ".join(f"{k} {v}" for k, v in r.versions.items())
    ident = r.identification
    lines = [f"# hexalign report: {design.name}", ""] + summary_lines(design, r)
    lines += ["## Design file and versions", "", f"Design file `{design.source}` (sha256 `{design.sha256}`; design_sha256 `{design.design_sha256}`, "
              "its content without [meta] and [reference]).", "", f"Versions: {versions}.", ""]
    lines += _kinematics(r.kinematics)
    lines += _certificates(r.certification, r.rigid_certification, r.stability_map)
    lines += _campaign(design, r.campaign, r.multibody_campaign)
    lines += ["## Electric cylinder (eq. 16), re-identified from a simulated step", "",
              f"{ident.samples} samples, {ident.noise_fraction:.0%} noise: "
              + ", ".join(f"{k} = {ident.identified[k]:.6g} (design {ident.design[k]:.6g}, "
                          f"{ident.relative_error[k]:+.2%})" for k in ("a1", "a2", "b0")), ""]
    lines += _position(design, r)
    lines += ["## Beyond the paper", ""]
    lines += _observer(r.observer)
    lines += _tuning(r.tuning, r.campaign.suppression_cells() * 100)
    lines += _delay(design, r.delay)
    lines += _modes(design, r.modes)
    lines += _structured(r.structured)
    return align_tables("\n".join(lines))
