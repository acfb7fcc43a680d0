"""``hexalign reproduce``: the workbench's main job on a design, as plain function calls.

kinematic study of the targets -> re-identification of the cylinder -> H-infinity synthesis
(:func:`hexalign.synthesize`) -> certificates (:func:`hexalign.certify`) -> the nine-condition
campaign on both plants (rigid drives, multibody) -> beyond the paper (observer, certified tuning, delay margins,
the admittance modes side by side) -> figures and the report.

The kinematic study: for every target of the design, both platforms' leg extensions, stroke margins
and Jacobian conditioning at the target; forward kinematics of the target's leg lengths from home by
Newton and by inverse Broyden, checked against the target; and FK tracking of the planned
rest-to-rest trajectory at the control period, warm-started from the previous sample.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .certification import certify
from .stability import stability_map
from .design.spec import Design
from .extensions import run_extensions
from .modes import mode_study
from .models.actuator import identify_actuator, step_response
from .design.cell import Cell, build_cell, cell_of
from .plan import build_plan
from .problem import position_problem
from .models.errors import HexalignError
from .models.geometry import StewartGeometry
from .models.kinematics import condition_number, forward_kinematics, inverse_kinematics, stroke_check
from .outputs import atomic_write_text, prepare_output_dir
from .structured_study import pid_study
from .studies import (ConditionEntry, CylinderIdentification, FigureRunsSummary, FkSolve, FkTracking,
                      KinematicStudy, PlatformKinematics, TargetKinematics)
from .position import synthesize
from .report.figures import (cell_3d, leg_tracking, loop_shapes, observer_vs_bushing, stability_map_figure,
                             step_response_figure, suppression_per_cell, workpiece_and_forces)
from .report.html import write_report
from .report.markdown import report_markdown
from .synthesis.position_loop import frequency_data, output_step_response
from .results import ReproduceResult
from .simulation import campaign as run_campaign
from .verify.campaign import run_specs
from .verify.loop import simulate
from .verify.trajectory import rest_to_rest
from .verify.model import loop_model

__all__ = ["kinematic_study", "actuator_identification", "reproduce", "ReproduceError", "ReproduceResult", "package_versions"]


def _fk_solves(geometry: StewartGeometry, pose: np.ndarray, lengths: np.ndarray) -> tuple[FkSolve, FkSolve]:
    """FK of ``lengths`` from home by Newton and by inverse Broyden, against ``pose``."""
    out = []
    for method in ("newton", "broyden"):
        fk = forward_kinematics(geometry, lengths, method=method)
        out.append(FkSolve(bool(fk.converged), int(fk.iterations), float(fk.residual), fk.pose - pose))
    return out[0], out[1]


def _platform_at_target(geometry: StewartGeometry, pose: np.ndarray, path: np.ndarray,
                        tracking: tuple[FkTracking, FkTracking]) -> PlatformKinematics:
    """One platform at a target (``pose``) and along its planned ``path`` (N, 6), with the FK ``tracking``
    of that path (Newton, Broyden)."""
    lengths = inverse_kinematics(geometry, pose)
    stroke = stroke_check(geometry, lengths)
    path_stroke = stroke_check(geometry, inverse_kinematics(geometry, path))
    return PlatformKinematics(pose, lengths, stroke.extension, float(stroke.extension.max()), float(stroke.min_margin),
                              bool(stroke.within), float(condition_number(geometry, pose)),
                              *_fk_solves(geometry, pose, lengths), bool(np.all(path_stroke.within)),
                              float(path_stroke.min_margin.min()), *tracking)


def _track(geometry: StewartGeometry, paths: np.ndarray, method: str) -> list[FkTracking]:
    """FK along S sampled pose paths (S, N, 6), each solve warm-started from the previous solution
    of its own path. The S paths advance in lockstep, one batched FK call per sample (the answers
    are those of S separate sequential trackings; ``wall_s`` is the batch's, shared by all S)."""
    n_paths, n = paths.shape[:2]
    lengths = inverse_kinematics(geometry, paths)
    guess = paths[:, 0].copy()
    worst_error = np.zeros(n_paths)
    iterations = np.empty((n, n_paths), dtype=int)
    failures = np.zeros(n_paths, dtype=int)
    start = time.perf_counter()
    for k in range(n):
        fk = forward_kinematics(geometry, lengths[:, k], guess=guess, method=method)
        failures += ~fk.converged
        iterations[k] = fk.iterations
        worst_error = np.maximum(worst_error, np.max(np.abs(fk.pose - paths[:, k]), axis=1))
        guess = fk.pose
    wall = time.perf_counter() - start
    return [FkTracking(int(n), int(failures[s]), float(iterations[:, s].mean()), int(iterations[:, s].max()),
                       float(worst_error[s]), wall, int(n_paths)) for s in range(n_paths)]


def kinematic_study(design: Design, cell: Cell | None = None) -> KinematicStudy:
    """Kinematics of every target of ``design`` (see the module docstring), on ``cell`` (the design's, as
    the calling command built it; built when omitted).

    Returns
    -------
    KinematicStudy
        SI inside; its ``to_dict()`` is JSON-ready, lengths in mm and angles in degrees.
    """
    cell = cell_of(design, cell)
    geometry, workpiece = cell.geometry, cell.workpiece      # each platform with its own legs below
    sim = design.simulation
    poses, paths = [], []       # per target and platform (primary, secondary alternate)
    for target in design.targets.values():
        trajectory = rest_to_rest(workpiece.home_pose, target.pose, sim.motion_time, sim.duration,
                                  sim.control_period)
        poses += list(workpiece.platform_poses(target.pose))
        paths += list(workpiece.platform_poses(trajectory.position))
    # one batch when both platforms are alike, else one each
    same = cell.geometry.cache_key() == cell.secondary_geometry.cache_key()
    batches = ([(geometry, list(range(len(paths))))] if same else
               [(own, list(range(i, len(paths), 2))) for i, own in enumerate(cell.geometries)])
    tracked: dict[str, dict[int, FkTracking]] = {"newton": {}, "broyden": {}}
    for method in ("newton", "broyden"):
        for own, mine in batches:
            tracked[method].update(zip(mine, _track(own, np.stack([paths[i] for i in mine]), method)))
    targets = {}
    for t, (name, target) in enumerate(design.targets.items()):
        primary, secondary = (_platform_at_target(own, poses[i], paths[i], (tracked["newton"][i], tracked["broyden"][i]))
                              for own, i in zip(cell.geometries, (2 * t, 2 * t + 1)))
        targets[name] = TargetKinematics(np.asarray(target.pose), primary, secondary)
    return KinematicStudy(design.name, geometry.home_lengths, cell.secondary_geometry.home_lengths,
                          (geometry.stroke_min, geometry.stroke_max), sim.control_period, targets,
                          tuple(ConditionEntry(c.id, c.load, c.mass, c.target.name) for c in design.conditions))


def actuator_identification(design: Design) -> CylinderIdentification:
    """Re-identify eq. (16) from a simulated step of the design's cylinder (seeded noise)."""
    a = design.actuator
    # the record spans 15 time constants of the slowest pole (at least 20 ms, the paper's cylinder's)
    slowest = float(np.min(np.abs(np.roots([a.a0, a.a1, a.a2]).real)))
    t = np.linspace(0.0, max(0.02, 15.0 / slowest), 401)
    size = design.disturbances.step.size
    rng = np.random.default_rng(a.identification_seed)
    y = step_response(a, t, size) + rng.normal(size=t.size) * a.identification_noise_fraction * size
    fit = identify_actuator(t, np.full(t.size, size), y)
    return CylinderIdentification(fit, {"a1": a.a1 / a.a0, "a2": a.a2 / a.a0, "b0": a.b0 / a.a0},
                                  {k: fit[k] / (getattr(a, k) / a.a0) - 1 for k in ("a1", "a2", "b0")},
                                  a.identification_noise_fraction, int(t.size))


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


def figure_runs(design: Design, cell: Cell, controller: Any) -> dict[str, Any]:
    """The runs behind Figs. 7 and 8 of the report (condition 6, seed 0).

    Fig. 7: each platform on its plan (no asynchrony, no admittance), with and without the
    leg step of ``[disturbances.step]``. Fig. 8: the disturbed headline run with and without
    admittance, on both plants (``fig8`` rigid-drive, ``fig8_multibody``). In ``cell`` (the design's, as
    :func:`reproduce` built it) with the discrete ``controller``.
    """
    cond = 6 if any(c.id == 6 for c in design.conditions) else design.conditions[0].id
    plan = build_plan(design)
    plain = run_specs(plan, [cond], 1, admittance=(False,))[0]
    stepped = run_specs(plan, [cond], 1, admittance=(False,), with_step=True)[0]
    fig7 = [dataclasses.replace(plain, label="fig7/no step", asynchrony=plain.asynchrony * 0),
            dataclasses.replace(stepped, label="fig7/step", asynchrony=stepped.asynchrony * 0)]
    fig8 = run_specs(plan, [cond], 1)
    model = loop_model(cell, controller)
    records = simulate(model, fig7 + fig8)
    on_multibody = {r.label: r for r in simulate(model, fig8, "multibody")}
    by = {r.label: r for r in records}
    step = design.disturbances.step
    err = by["fig7/step"].leg_error
    t = by["fig7/step"].time
    after = (t >= step.time) & np.any(np.abs(err) > design.acceptance.leg_length, axis=1)
    recovery = float(t[np.flatnonzero(after)[-1] + 1] - step.time) if np.any(after) else 0.0
    return {"condition": cond, "records": by, "step_recovery_in_loop_s": recovery,
            "fig8": (by[f"c{cond}/adm/s0"], by[f"c{cond}/none/s0"]), "fig8_multibody": (on_multibody[f"c{cond}/adm/s0"], on_multibody[f"c{cond}/none/s0"])}


def _cell_figure(design: Design, cell: Cell) -> bytes:
    """The cell in 3-D at home and at each target."""
    poses = {"home": cell.workpiece.home_pose} | {name: t.pose for name, t in design.targets.items()}
    return cell_3d(cell.geometries, cell.workpiece, poses)


def _step_responses(design: Design, controllers: dict[str, Any],
                    horizon: float = 0.05) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Leg error (m) of the sampled position loop after the design's output step, per discrete controller."""
    G, size = position_problem(design)[0], design.disturbances.step.size
    out = {label: output_step_response(K, G, size, horizon) for label, K in controllers.items()}
    return next(iter(out.values()))[0], {label: y for label, (_, y) in out.items()}


class ReproduceError(HexalignError):
    """A design the paper's pipeline cannot run."""


def reproduce(design: Design, out_dir: str | Path = "out", seeds: int | None = None,
              workers: int = 2, progress: Callable[[str], None] | None = None,
              delay_limit: int = 30) -> ReproduceResult:
    """Run the pipeline on ``design`` and write ``results.json``, ``report.md``, ``report.html``, the
    figures and (when the tuning is accepted) the tuned design file to ``out_dir``.

    Parameters
    ----------
    design : Design
    out_dir : str or Path
    seeds : int, optional
        Disturbance draws of the campaign (default: the design's).
    workers : int
        Local processes.
    progress : callable, optional
        ``progress(message)`` when each long step starts.
    delay_limit : int
        Where the robust delay-margin search of both gain sets stops (samples); each delay costs
        one certificate, growing with the delay.

    Raises
    ------
    OutputError
        When ``out_dir`` cannot be written (nothing is written then).
    ReproduceError
        For a design in shared impedance or predicting a delayed channel (reproduce its twin).
    """
    ad = design.admittance
    if ad.shared or (ad.delay_compensation == "wrench-prediction"
                     and (design.sensors.bushing.delay_samples or ad.prediction_horizon)):
        what = "shared impedance" if ad.shared else "the wrench prediction on a delayed channel"
        raise ReproduceError(f"reproduce: {design.source} uses {what}, which the paper's pipeline (its LMI "
                             "certificates, the tuning and its delay study model the secondary's loop alone) cannot "
                             "cover (hexalign certify covers it on either plant); reproduce its primary-secondary twin (mode = \"primary-secondary\", "
                             "delay_compensation = \"none\", keeping [admittance.shared]): the report compares it with "
                             "the shared twin, certified on the multibody linearisation")
    out = prepare_output_dir(out_dir)
    start = time.perf_counter()
    say = progress or (lambda _message: None)
    cell = build_cell(design)               # built once, handed to every step below
    say("kinematic study of the targets")
    kinematics = kinematic_study(design, cell)
    say("re-identifying the electric cylinder from a simulated step")
    identification = actuator_identification(design)
    say("H-infinity synthesis (LMI, Riccati cross-check) and discretisation")
    position = synthesize(design)
    controller = position.discrete
    say("stability certificates on the multibody cell (every load; nominal, robust, passivity, along the motion, "
        "max drift) and on rigid drives")
    certification = certify(design, controller, cell=cell)
    rigid_certification = certify(design, controller, fidelity="rigid-drive", cell=cell)
    say("stability map over the servo-screw stiffness")
    smap = stability_map(design, controller=controller, cell=cell)
    say("nine-condition campaign on rigid drives")
    campaign = run_campaign(design, seeds=seeds, workers=workers, controller=controller, cell=cell)
    say("nine-condition campaign on the multibody plant")
    multibody = run_campaign(design, seeds=seeds, workers=workers, controller=controller, fidelity="multibody",
                             cell=cell)
    say("fixed-structure H-infinity: a per-leg PID against the full-order controller")
    structured, pid_controller = pid_study(design, position, cell=cell)
    observer, tuning, delay, observer_record = run_extensions(design, cell, controller, out, seeds, workers, say,
                                                              delay_limit)
    say("admittance modes side by side: primary-secondary and shared impedance (campaign, multibody certificates, "
        "delay margins)")
    modes = mode_study(design, controller, seeds, workers, base=(campaign, certification), delay_limit=delay_limit,
                       say=say, cell=cell)
    say("figure runs and report")
    figs = figure_runs(design, cell, controller)
    G, W1, W2, W3 = position_problem(design)
    freq = frequency_data(G, position.controller,
                          position.gamma_opt, W1, W2, W3)
    by = figs["records"]
    images = {
        "loop_shapes.png": loop_shapes(freq, position.gamma_opt),
        "leg_tracking.png": leg_tracking(by["fig7/no step"].time,
                                         {"no step": by["fig7/no step"].leg_error,
                                          "step": by["fig7/step"].leg_error},
                                         design.acceptance.leg_length * 1e3),
        "workpiece_forces.png": workpiece_and_forces(*figs["fig8"]),
        "workpiece_forces_multibody.png": workpiece_and_forces(*figs["fig8_multibody"]),
        "observer.png": observer_vs_bushing(observer_record),
        "stability_map.png": stability_map_figure(smap.to_dict()["points"]),
        "cell.png": _cell_figure(design, cell),
        "suppression.png": suppression_per_cell(campaign.to_dict()["conditions"], design.acceptance.suppression * 100),
        "step_response.png": step_response_figure(*_step_responses(design, {"H-infinity, full order": controller,
                                                                     "PID (hinfstruct)": pid_controller}),
                                           design.disturbances.step.size * 1e3, design.acceptance.leg_length * 1e3),
    }
    result = ReproduceResult(
        {"name": design.name, "source": str(design.source), "sha256": design.sha256}, package_versions(),
        kinematics, identification, position, certification, campaign, observer, tuning, delay,
        FigureRunsSummary(figs["condition"], figs["step_recovery_in_loop_s"]),
        time.perf_counter() - start, out, rigid_certification=rigid_certification, stability_map=smap,
        structured=structured, multibody_campaign=multibody, modes=modes)
    files = [atomic_write_text(out / "results.json", result.to_json())]
    files += write_report(out, report_markdown(design, result), images, f"hexalign report: {design.name}")
    if tuning.written:
        files.append(Path(tuning.written))
    return dataclasses.replace(result, files=tuple(files))
