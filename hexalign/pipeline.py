"""The workbench pipeline as plain function calls.

So far: the kinematic study of a design and the position controller. For every target of the design, both
platforms' leg extensions, stroke margins and Jacobian conditioning at the
target; forward kinematics of the target's leg lengths from home by Newton and
by inverse Broyden, checked against the target; and FK tracking of the planned
rest-to-rest trajectory at the control period, warm-started from the previous
sample, checked for assembly-mode changes. The position controller: H-infinity
mixed sensitivity of the cylinder G(s) with the design's weights by LMI, with the
Riccati route as cross-check, discretised at the control period, with its margins
and the recovery from the design's leg step. Certificates and the closed loop
join here as they land.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .outputs import atomic_write_text, pose_mm_deg, prepare_output_dir, to_json
from .design.spec import Design
from .models.actuator import cylinder_transfer_function, identify_actuator, step_response
from .models.geometry import StewartGeometry, WorkpieceGeometry
from .models.kinematics import (condition_number, forward_kinematics, inverse_kinematics,
                               stroke_check)
from .synthesis.admittance import AdmittanceGains
from .synthesis.certificate import (Certificate, certify, certify_passivity, loop_parts_from_design,
                                   max_certified_delay, max_certified_drift, secondary_poses_along)
from .synthesis.hinf import HinfError, HinfResult, mixed_sensitivity
from .synthesis.position_loop import DiscreteController, discretize, output_step_recovery
from .synthesis.weights import weights_from_design
from .figures import leg_tracking, loop_shapes, observer_vs_bushing, workpiece_and_forces
from .report import write_report
from .synthesis.position_loop import frequency_data
from .verify.campaign import run_campaign, run_specs
from .verify.loop import LoopModel, simulate
from .verify.trajectory import rest_to_rest

__all__ = ["kinematic_study", "position_design", "PositionDesign", "certify_design", "reproduce",
           "PipelineResult"]

_PLATFORMS = ("primary", "secondary")


def _platform_at_target(geometry: StewartGeometry, pose: np.ndarray) -> dict[str, Any]:
    lengths = inverse_kinematics(geometry, pose)
    stroke = stroke_check(geometry, lengths)
    out: dict[str, Any] = {
        "pose_mm_deg": pose_mm_deg(pose),
        "leg_lengths_mm": (lengths * 1e3).tolist(),
        "extension_mm": (stroke.extension * 1e3).tolist(),
        "max_extension_mm": float(stroke.extension.max() * 1e3),
        "min_stroke_margin_mm": float(stroke.min_margin * 1e3),
        "within_stroke": bool(stroke.within),
        "jacobian_condition": float(condition_number(geometry, pose)),
    }
    for method in ("newton", "broyden"):
        fk = forward_kinematics(geometry, lengths, method=method)
        out[f"fk_{method}"] = {
            "converged": bool(fk.converged),
            "iterations": int(fk.iterations),
            "residual_mm": float(fk.residual * 1e3),
            "pose_error_mm_deg": (np.asarray(pose_mm_deg(fk.pose)) - pose_mm_deg(pose)).tolist(),
        }
    return out


def _track(geometry: StewartGeometry, poses: np.ndarray, method: str) -> dict[str, Any]:
    """FK along sampled poses (N, 6), each solve warm-started from the previous solution."""
    lengths = inverse_kinematics(geometry, poses)
    guess = poses[0]
    worst_error = 0.0
    iterations = []
    failures = 0
    start = time.perf_counter()
    for k in range(poses.shape[0]):
        fk = forward_kinematics(geometry, lengths[k], guess=guess, method=method)
        failures += int(not fk.converged)
        iterations.append(int(fk.iterations))
        worst_error = max(worst_error, float(np.max(np.abs(fk.pose - poses[k]))))
        guess = fk.pose
    wall = time.perf_counter() - start
    return {"samples": int(poses.shape[0]), "failures": failures,
            "mean_iterations": float(np.mean(iterations)), "max_iterations": int(np.max(iterations)),
            "max_pose_error": worst_error, "wall_s": wall}


def kinematic_study(design: Design) -> dict[str, Any]:
    """Kinematics of every target of ``design`` (see the module docstring).

    Returns
    -------
    dict
        JSON-ready, lengths in mm and angles in degrees.
    """
    geometry = StewartGeometry.from_design(design)
    workpiece = WorkpieceGeometry.from_design(design)
    sim = design.simulation
    targets = {}
    for name, target in design.targets.items():
        poses = workpiece.platform_poses(target.pose)
        entry: dict[str, Any] = {"workpiece_pose_mm_deg": pose_mm_deg(target.pose)}
        trajectory = rest_to_rest(workpiece.home_pose, target.pose, sim.motion_time, sim.duration,
                                  sim.control_period)
        path = workpiece.platform_poses(trajectory.position)
        for label, pose, along in zip(_PLATFORMS, poses, path):
            entry[label] = _platform_at_target(geometry, pose)
            path_stroke = stroke_check(geometry, inverse_kinematics(geometry, along))
            entry[label]["trajectory_within_stroke"] = bool(np.all(path_stroke.within))
            entry[label]["trajectory_min_stroke_margin_mm"] = float(path_stroke.min_margin.min() * 1e3)
            entry[label]["tracking"] = {m: _track(geometry, along, m) for m in ("newton", "broyden")}
        targets[name] = entry
    return {
        "design": design.name,
        "home_leg_length_mm": (geometry.home_lengths * 1e3).tolist(),
        "stroke_window_mm": [geometry.stroke_min * 1e3, geometry.stroke_max * 1e3],
        "control_period_s": sim.control_period,
        "targets": targets,
        "conditions": [{"id": c.id, "load": c.load, "mass_kg": c.mass, "target": c.target.name}
                       for c in design.conditions],
    }


@dataclass(frozen=True)
class PositionDesign:
    """The per-leg position controller of a design and the evidence for it.

    ``result`` is the synthesis by ``method``, ``cross_check`` the other route (None
    when it refused the problem, with ``cross_check_error`` saying why).
    """

    result: HinfResult
    cross_check: HinfResult | None
    cross_check_error: str
    discrete: DiscreteController
    recovery_time: float
    recovery_final_error: float

    def summary(self) -> dict[str, Any]:
        """JSON-ready numbers (units in the keys)."""
        r, d = self.result, self.discrete
        out: dict[str, Any] = {
            "method": r.method, "gamma_opt": r.gamma_opt, "relaxation": r.relaxation,
            "closed_loop_norm": r.closed_loop_norm, "status": r.status, "solve_time_s": r.solve_time,
            "singular": r.singular, "notes": list(r.notes), "scaling": r.scaling,
            "controller_order": int(r.controller.nstates),
            "controller_poles_rad_s": [[float(p.real), float(p.imag)]
                                       for p in np.linalg.eigvals(np.asarray(r.controller.A))],
            "discrete": {"period_s": d.period, "prewarp_rad_s": d.prewarp_frequency,
                         "gain_margin": d.gain_margin, "phase_margin_deg": d.phase_margin_deg,
                         "crossover_rad_s": d.crossover_frequency, "delay_margin_s": d.delay_margin,
                         "delay_margin_samples": d.delay_margin_samples,
                         "spectral_radius": d.spectral_radius},
            "step_recovery_s": self.recovery_time,
            "step_final_error_mm": self.recovery_final_error * 1e3,
        }
        if self.cross_check is not None:
            out["cross_check"] = {"method": self.cross_check.method,
                                  "gamma_opt": self.cross_check.gamma_opt,
                                  "closed_loop_norm": self.cross_check.closed_loop_norm,
                                  "gamma_gap": r.gamma_opt / self.cross_check.gamma_opt - 1}
        else:
            out["cross_check"] = {"error": self.cross_check_error}
        return out


def actuator_identification(design: Design) -> dict[str, Any]:
    """Re-identify eq. (16) from a simulated step of the design's cylinder (seeded noise)."""
    a = design.actuator
    t = np.linspace(0.0, 0.02, 401)
    size = design.disturbances.step.size
    rng = np.random.default_rng(a.identification_seed)
    y = step_response(a, t, size) + rng.normal(size=t.size) * a.identification_noise_fraction * size
    fit = identify_actuator(t, np.full(t.size, size), y)
    return {"identified": fit, "design": {"a1": a.a1 / a.a0, "a2": a.a2 / a.a0, "b0": a.b0 / a.a0},
            "relative_error": {k: fit[k] / (getattr(a, k) / a.a0) - 1 for k in ("a1", "a2", "b0")},
            "noise_fraction": a.identification_noise_fraction, "samples": int(t.size)}


def position_design(design: Design, method: str = "lmi") -> PositionDesign:
    """Synthesize, cross-check and discretise the position controller of ``design``.

    The step-recovery band is the design's leg-length spec and the step its
    ``[disturbances.step]`` size.

    Raises
    ------
    HinfError, WeightError
        When the weights or the synthesis fail (the message says why).
    """
    G = cylinder_transfer_function(design.actuator)
    W1, W2, W3 = weights_from_design(design)
    result = mixed_sensitivity(G, W1, W2, W3, method=method)
    other = "riccati" if method == "lmi" else "lmi"
    try:
        cross, cross_error = mixed_sensitivity(G, W1, W2, W3, method=other), ""
    except HinfError as exc:
        cross, cross_error = None, str(exc)
    discrete = discretize(result, design.simulation.control_period, G)
    recovery, final = output_step_recovery(discrete, G, design.disturbances.step.size,
                                           design.acceptance.leg_length)
    return PositionDesign(result, cross, cross_error, discrete, recovery, final)


def certify_design(design: Design, controller=None, drift: float | None = None,
                   along_samples: int = 5, search_max_drift: bool = True,
                   search_delay: bool = False) -> dict[str, Any]:
    """Certificates of the secondary's compensation loop (see :mod:`synthesis.certificate`).

    Parameters
    ----------
    controller : control.StateSpace, optional
        Discrete per-leg position controller; synthesized from the design when omitted.
    drift : float, optional
        Drift delta for the robust certificate; default the design's ``[disturbances.drift]``.
    along_samples : int
        Poses per target trajectory (home to target) at which the robust certificate is repeated.
    search_delay : bool
        Also find the delay margin: the most extra samples of wrench delay for which the nominal
        certificate holds at every delay up to it (tens of seconds).

    Returns
    -------
    dict
        ``certified`` (all of them), ``decay_rate``, ``max_drift``, ``reason`` and the
        certificates (``nominal``, ``robust``, ``passivity``, ``along_motion``) as dicts.
    """
    if controller is None:
        controller = position_design(design).discrete.controller
    drift = design.disturbances.drift.fraction if drift is None else drift
    workpiece = WorkpieceGeometry.from_design(design)
    _, home = workpiece.platform_poses(workpiece.home_pose)
    parts = loop_parts_from_design(design, controller, home)
    nominal = certify(parts, 0.0)
    robust = certify(parts, drift)
    passivity = certify_passivity(AdmittanceGains.from_design(design), drift)
    along: list[dict[str, Any]] = []
    failed_at = ""
    for name, target in design.targets.items():
        for k, pose in enumerate(secondary_poses_along(design, target.pose, along_samples)):
            cert = certify(loop_parts_from_design(design, controller, pose), drift, grid=1)
            along.append({"target": name, "sample": k, "secondary_pose_mm_deg": pose_mm_deg(pose),
                          "certified": cert.certified, "decay_rate": cert.decay_rate, "reason": cert.reason})
            if not cert.certified and not failed_at:
                failed_at = f"along the motion to '{name}', sample {k}: {cert.reason}"
    max_drift = max_certified_drift(parts) if search_max_drift else None
    max_delay, _ = max_certified_delay(parts, 0.0) if search_delay else (None, None)
    certs: list[Certificate] = [nominal, robust, passivity]
    reasons = [f"{c.kind}: {c.reason}" for c in certs if not c.certified] + ([failed_at] if failed_at else [])
    return {
        "certified": not reasons,
        "decay_rate": robust.decay_rate,
        "max_drift": max_drift,
        "max_delay_samples": max_delay,
        "drift": drift,
        "reason": "; ".join(reasons),
        "nominal": asdict(nominal), "robust": asdict(robust), "passivity": asdict(passivity),
        "along_motion": along,
    }


@dataclass(frozen=True)
class PipelineResult:
    """What :func:`reproduce` wrote: the output folder and the results."""

    out_dir: Path
    results: dict[str, Any]
    files: tuple[Path, ...]


def package_versions() -> dict[str, str]:
    """Versions of Python and of the packages the results depend on."""
    import importlib.metadata as md  # noqa: PLC0415
    import platform  # noqa: PLC0415

    out = {"python": platform.python_version()}
    for name in ("hexalign", "numpy", "scipy", "casadi", "cvxpy", "clarabel", "control", "slycot", "pin",
                 "matplotlib"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = "not installed"
    return out


def _report_markdown(design: Design, results: dict[str, Any]) -> str:
    kin = results["kinematics"]
    versions = ", ".join(f"{k} {v}" for k, v in results["versions"].items())
    lines = [
        f"# hexalign report: {design.name}",
        "",
        f"Design file `{design.source}` (sha256 `{design.sha256}`).",
        "",
        f"Versions: {versions}.",
        "",
        "## Kinematics",
        "",
        f"Home leg length: {kin['home_leg_length_mm'][0]:.3f} mm (all six legs); stroke window "
        f"[{kin['stroke_window_mm'][0]:.1f}, {kin['stroke_window_mm'][1]:.1f}] mm about home.",
        "",
        "| target | platform | max extension (mm) | min margin (mm) | cond J | FK Newton it. | "
        "FK Broyden it. | tracking failures | tracking max error (m) |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for name, entry in kin["targets"].items():
        for label in _PLATFORMS:
            e = entry[label]
            tr = e["tracking"]
            lines.append(
                f"| {name} | {label} | {e['max_extension_mm']:.3f} | {e['min_stroke_margin_mm']:.3f} | "
                f"{e['jacobian_condition']:.1f} | {e['fk_newton']['iterations']} | "
                f"{e['fk_broyden']['iterations']} | "
                f"{tr['newton']['failures'] + tr['broyden']['failures']} | "
                f"{max(tr['newton']['max_pose_error'], tr['broyden']['max_pose_error']):.2e} |")
    lines += ["", "Tracking: FK of the planned trajectory at the control period, each solve "
              "warm-started from the previous one (Newton and inverse Broyden), tolerance 1e-12 m.", ""]
    lines += _certificate_markdown(results["certificates"])
    lines += _campaign_markdown(design, results["campaign"])
    ident = results["actuator_identification"]
    lines += ["## Electric cylinder (eq. 16), re-identified from a simulated step", "",
              f"{ident['samples']} samples, {ident['noise_fraction']:.0%} noise: "
              + ", ".join(f"{k} = {ident['identified'][k]:.6g} (design {ident['design'][k]:.6g}, "
                          f"{ident['relative_error'][k]:+.2%})" for k in ("a1", "a2", "b0")), ""]
    pos = results["position_controller"]
    d = pos["discrete"]
    cross = pos["cross_check"]
    lines += [
        "## Position controller (H-infinity mixed sensitivity, eqs. 9-12, 16, 17)", "",
        "| quantity | value |", "|---|---|",
        f"| gamma_opt ({pos['method']}) | {pos['gamma_opt']:.6f} |",
        (f"| gamma_opt ({cross['method']}, cross-check) | {cross['gamma_opt']:.6f} (gap "
         f"{cross['gamma_gap']:+.1e}) |" if "gamma_opt" in cross else
         f"| cross-check | refused: {cross['error']} |"),
        f"| closed-loop norm of the delivered controller | {pos['closed_loop_norm']:.6f} "
        f"(relaxation {pos['relaxation']:.1%}) |",
        f"| controller order | {pos['controller_order']} |",
        f"| sampled loop at {d['period_s'] * 1e3:g} ms: gain margin | {d['gain_margin']:.2f} |",
        f"| phase margin | {d['phase_margin_deg']:.1f} deg at {d['crossover_rad_s']:.0f} rad/s |",
        f"| delay margin | {d['delay_margin_s'] * 1e3:.2f} ms ({d['delay_margin_samples']:.1f} samples) |",
        f"| {design.disturbances.step.size * 1e3:g} mm output step back within "
        f"{design.acceptance.leg_length * 1e3:g} mm after | {pos['step_recovery_s'] * 1e3:.0f} ms "
        "(paper: about 20 ms) |",
        f"| the same step on leg {design.disturbances.step.leg} in the closed loop (condition "
        f"{results['figure_runs']['condition']}) | {results['figure_runs']['step_recovery_in_loop_s'] * 1e3:.0f} ms |",
        "",
        "![Loop shapes: S, T, KS against gamma/|W|](loop_shapes.png)",
        "",
        "![Leg tracking errors of both platforms, with and without the leg step (Fig. 7a-d)](leg_tracking.png)",
        "",
        "![Workpiece pose and internal force and moment over time (Fig. 8a-d)](workpiece_forces.png)",
        "",
        "Not yet in this report: the multibody fidelity (experimental).", ""]
    if "extensions" in results:
        from .extensions import extensions_markdown  # noqa: PLC0415

        paper_cells = np.array([list(r["suppression_percent"].values()) for r in results["campaign"]["conditions"]])
        lines += extensions_markdown(design, results["extensions"], paper_cells)
    return "\n".join(lines)


# the paper's Table 7 is not in the seed text as numbers per cell; Table 4 (condition 6) is
PAPER_TABLE4 = {"Fx": 94.0135, "Fy": 96.8041, "Fz": 96.8998, "Mx": 98.7399, "My": 98.3256, "Mz": 98.4955}
PAPER_TABLE3_ERROR = {"x_mm": -0.0012, "y_mm": 0.0013, "z_mm": -0.0218, "phi_deg": -0.0011,
                      "theta_deg": -0.0009, "Phi_deg": -0.0016}  # actual - target


def _certificate_markdown(cert: dict[str, Any]) -> list[str]:
    lines = ["## Stability certificates of the admittance loop", "",
             f"Verdict: **{'certified' if cert['certified'] else 'NOT certified'}**"
             + (f" ({cert['reason']})" if cert["reason"] else ""), "",
             "| certificate | verdict | decay rate | claim |", "|---|---|---|---|"]
    for kind in ("nominal", "robust", "passivity"):
        c = cert[kind]
        rate = f"{c['decay_rate']:.6f}" if c["decay_rate"] else "-"
        lines.append(f"| {kind} | {'certified' if c['certified'] else 'not certified'} | {rate} | {c['claim']} |")
    ok = sum(a["certified"] for a in cert["along_motion"])
    lines += ["", f"Along the motion: {ok}/{len(cert['along_motion'])} poses certified at drift "
              f"{cert['drift']:g}. Largest certified drift: {cert['max_drift']:.3f}."
              + (f" Delay margin: {cert['max_delay_samples']} extra samples of wrench delay (nominal gains)."
                 if cert.get("max_delay_samples") is not None else ""), ""]
    return lines


def _mark(ok: bool) -> str:
    return "" if ok else " ✗"


def _campaign_markdown(design: Design, camp: dict[str, Any]) -> list[str]:
    acc = design.acceptance
    lines = ["## Nine working conditions (Tables 5-7)", "",
             f"{camp['runs']} runs ({camp['fidelity']}, {camp['seeds']} disturbance seeds, mean and worst "
             f"over the seeds) in {camp['wall_s']:.1f} s. ✗ marks a cell outside Table 1 "
             f"(±{acc.position * 1e3:g} mm, ±{np.rad2deg(acc.orientation):g} deg, ≥ {acc.suppression:.0%}).", "",
             "### Table 6: final workpiece pose error (actual − target, mean over seeds)", "",
             "| id | load | range | x (mm) | y (mm) | z (mm) | φ (deg) | θ (deg) | Φ (deg) | legs at 4 s (mm) |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in camp["conditions"]:
        a = r["acceptance"]
        cells = [f"{v:+.4f}{_mark(ok)}" for v, ok in zip(r["final_error_mm"], a["position"])]
        cells += [f"{v:+.4f}{_mark(ok)}" for v, ok in zip(r["final_error_deg"], a["orientation"])]
        legs = f"{r['leg_error_final_max_mm']:.4f}{_mark(all(a['leg_length']))}"
        lines.append(f"| {r['id']} | {r['load']} | {r['target']} | " + " | ".join(cells) + f" | {legs} |")
    lines += ["", "Paper, Table 3 (condition 6): " + ", ".join(f"{k} {v:+.4f}" for k, v in PAPER_TABLE3_ERROR.items()),
              "", "### Table 7: internal force-moment suppression, % (mean; worst over seeds)", "",
              "| id | load | range | Fx | Fy | Fz | Mx | My | Mz |", "|---|---|---|---|---|---|---|---|---|"]
    for r in camp["conditions"]:
        ok = r["acceptance"]["suppression"]
        cells = [f"{m:.1f}; {w:.1f}{_mark(o)}" for m, w, o in zip(r["suppression_percent"].values(),
                                                                  r["suppression_percent_worst"].values(), ok)]
        lines.append(f"| {r['id']} | {r['load']} | {r['target']} | " + " | ".join(cells) + " |")
    lines += ["", "Paper, Table 4 (condition 6): " + ", ".join(f"{k} {v:.1f}" for k, v in PAPER_TABLE4.items()),
              "", "Mean |F_in| without admittance (N, N m), condition by condition:", "",
              "| id | Fx | Fy | Fz | Mx | My | Mz |", "|---|---|---|---|---|---|---|"]
    for r in camp["conditions"]:
        lines.append(f"| {r['id']} | " + " | ".join(f"{v:.4g}" for v in r["internal_force_mean_abs_without"].values())
                     + " |")
    lines += ["", "In the rigid-drive plant the load does not enter the loop (irreversible drives), so "
              "conditions that share a target give the same numbers; the secondary's legs at 4 s still "
              "follow the moving asynchrony and are reported in results.json, not judged.", ""]
    return lines


def figure_runs(design: Design, controller) -> dict[str, Any]:
    """The runs behind Figs. 7 and 8 of the report (condition 6, seed 0).

    Fig. 7: each platform on its plan (no asynchrony, no admittance), with and without the
    leg step of ``[disturbances.step]``. Fig. 8: the disturbed headline run with and without
    admittance.
    """
    import dataclasses  # noqa: PLC0415

    cond = 6 if any(c.id == 6 for c in design.conditions) else design.conditions[0].id
    plain = run_specs(design, [cond], 1, admittance=(False,))[0]
    stepped = run_specs(design, [cond], 1, admittance=(False,), with_step=True)[0]
    fig7 = [dataclasses.replace(plain, label="fig7/no step", asynchrony=plain.asynchrony * 0),
            dataclasses.replace(stepped, label="fig7/step", asynchrony=stepped.asynchrony * 0)]
    fig8 = run_specs(design, [cond], 1)
    records = simulate(LoopModel.from_design(design, controller), fig7 + fig8)
    by = {r.label: r for r in records}
    step = design.disturbances.step
    err = by["fig7/step"].leg_error
    t = by["fig7/step"].time
    after = (t >= step.time) & np.any(np.abs(err) > design.acceptance.leg_length, axis=1)
    recovery = float(t[np.flatnonzero(after)[-1] + 1] - step.time) if np.any(after) else 0.0
    return {"condition": cond, "records": by, "step_recovery_in_loop_s": recovery,
            "fig8": (by[f"c{cond}/adm/s0"], by[f"c{cond}/none/s0"])}


def reproduce(design: Design, out_dir: str | Path = "out", seeds: int | None = None,
              workers: int = 2, progress=None) -> PipelineResult:
    """Run the pipeline on ``design`` and write ``results.json`` and ``report.md`` to ``out_dir``.

    ``seeds`` disturbance draws for the campaign (default: the design's), on ``workers`` processes;
    ``progress(message)`` is told when each long step starts.

    Raises
    ------
    OutputError
        When ``out_dir`` cannot be written (nothing is written then).
    """
    out = prepare_output_dir(out_dir)
    start = time.perf_counter()
    say = progress or (lambda _message: None)
    results: dict[str, Any] = {"design": {"name": design.name, "source": str(design.source),
                                          "sha256": design.sha256}, "versions": package_versions()}
    say("kinematic study of the targets")
    results["kinematics"] = kinematic_study(design)
    say("re-identifying the electric cylinder from a simulated step")
    results["actuator_identification"] = actuator_identification(design)
    say("H-infinity synthesis (LMI, Riccati cross-check) and discretisation")
    position = position_design(design)
    controller = position.discrete.controller
    results["position_controller"] = position.summary()
    say("stability certificates (nominal, robust, passivity, along the motion, max drift)")
    results["certificates"] = certify_design(design, controller)
    say("nine-condition campaign")
    results["campaign"] = run_campaign(design, controller, seeds=seeds, workers=workers)
    from .extensions import run_extensions  # noqa: PLC0415 (extensions import this module)

    results["extensions"], observer_record = run_extensions(design, controller, out, seeds, workers, say)
    say("figure runs and report")
    figs = figure_runs(design, controller)
    results["figure_runs"] = {"condition": figs["condition"],
                              "step_recovery_in_loop_s": figs["step_recovery_in_loop_s"]}
    W1, W2, W3 = weights_from_design(design)
    freq = frequency_data(cylinder_transfer_function(design.actuator), position.result.controller,
                          position.result.gamma_opt, W1, W2, W3)
    by = figs["records"]
    images = {
        "loop_shapes.png": loop_shapes(freq, position.result.gamma_opt),
        "leg_tracking.png": leg_tracking(by["fig7/no step"].time,
                                         {"no step": by["fig7/no step"].leg_error,
                                          "step": by["fig7/step"].leg_error},
                                         design.acceptance.leg_length * 1e3),
        "workpiece_forces.png": workpiece_and_forces(*figs["fig8"]),
        "observer.png": observer_vs_bushing(observer_record),
    }
    results["wall_s"] = time.perf_counter() - start
    files = [atomic_write_text(out / "results.json", to_json(results))]
    files += write_report(out, _report_markdown(design, results), images, f"hexalign report: {design.name}")
    if results["extensions"]["tuning"]["written"]:
        files.append(Path(results["extensions"]["tuning"]["written"]))
    return PipelineResult(out, results, tuple(files))
