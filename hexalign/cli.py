"""The ``hexalign`` command.

Numbers on the command line are in mm and degrees; JSON output carries the unit
in every key name. Any problem with the input prints one message naming what
was wrong and exits with code 2 (no traceback).
"""

from __future__ import annotations

import argparse
import sys
import time
from typing import Any, Sequence

from pathlib import Path

from .models.fidelities import CERTIFIED, SIMULATED

# Only what parsing needs is imported here: `hexalign --help` must not load CasADi, Pinocchio or
# cvxpy. Each command imports its stack when it runs.

__all__ = ["main"]

EXIT_USAGE = 2


def _add_design(parser: argparse.ArgumentParser, positional: bool) -> None:
    if positional:
        parser.add_argument("design", nargs="?", default=None, metavar="DESIGN",
                            help="design file (TOML); default: the paper's baseline ms17_657.toml")
    else:
        parser.add_argument("--design", default=None, metavar="DESIGN",
                            help="design file (TOML); default: the paper's baseline")


def _version() -> str:
    """The installed distribution's version (its metadata, as pip installed it).

    Returns
    -------
    str
        ``importlib.metadata.version("hexalign")``, or a sentence saying how to install it when
        the package runs from a source tree that was never installed.
    """
    from importlib.metadata import PackageNotFoundError, version  # noqa: PLC0415

    try:
        return version("hexalign")
    except PackageNotFoundError:
        return "(not installed: run make, which installs it into .venv)"


def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hexalign", description="Controller-design workbench for dual-Stewart posture adjustment.")
    parser.add_argument("--version", action="version", version=f"hexalign {_version()}",
                        help="print 'hexalign <version>' (the installed package's) and exit")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("check", help="validate a design file and summarise its kinematics")
    _add_design(p, positional=True)
    p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("ik", help="leg lengths of a platform pose")
    p.add_argument("pose", nargs=6, type=float, metavar="POSE",
                   help="x y z (mm) phi theta psi (deg) of {P} in {B}")
    _add_design(p, positional=False)
    p.add_argument("--platform", choices=("primary", "secondary"), default="primary",
                   help="whose legs (a calibrated design has its own per platform; default primary)")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("fk", help="platform pose from six leg lengths")
    p.add_argument("lengths", nargs=6, type=float, metavar="LENGTH", help="leg lengths, mm")
    p.add_argument("--guess", nargs=6, type=float, metavar="G",
                   help="starting pose x y z (mm) phi theta psi (deg); default: home")
    p.add_argument("--method", choices=("newton", "broyden"), default="newton")
    p.add_argument("--tol-mm", type=float, default=1e-9, help="leg-length tolerance, mm (default 1e-9)")
    _add_design(p, positional=False)
    p.add_argument("--platform", choices=("primary", "secondary"), default="primary",
                   help="whose legs: with a calibrated platform the lengths are its legs' readings")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("calibrate", help="one platform's 42 kinematic parameters from measured poses and leg readings")
    _add_design(p, positional=True)
    p.add_argument("--platform", choices=("primary", "secondary"), required=True)
    p.add_argument("--measurements", default=None, metavar="FILE.csv",
                   help="one row per measurement: L1_mm..L6_mm, x_mm, y_mm, z_mm, phi_deg, theta_deg, psi_deg")
    p.add_argument("--out", default=None, metavar="CALIBRATED.toml", help="the calibrated design file to write")
    p.add_argument("--suggest", type=int, default=0, metavar="N", help="also plan N measurement poses (D-optimal)")
    p.add_argument("--poses-out", default=None, metavar="FILE.csv", help="where the planned poses go")
    p.add_argument("--seed", type=int, default=0, help="seed of the candidate poses (default 0)")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("identify", help="the cylinder of eq. (16) fitted to a measured command/response log")
    _add_design(p, positional=True)
    p.add_argument("--measurements", required=True, metavar="STEP.csv",
                   help="one row per sample: t_s, leg (1-6), command_mm, response_mm")
    p.add_argument("--out", default=None, metavar="IDENTIFIED.toml",
                   help="the design file to write with the identified cylinder")
    p.add_argument("--leg", type=int, default=None, metavar="N",
                   help="fit and write only leg N's cylinder (default: pooled over the log's legs)")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("synthesize", help="H-infinity position controller of a design (LMI + Riccati)")
    _add_design(p, positional=True)
    p.add_argument("--method", choices=("lmi", "riccati"), default="lmi")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("certify", help="stability certificates of the cell's loop (Lyapunov/LMI, re-checked); exit code 0 "
                       "when certified, 1 when not (not stable or not proven)")
    _add_design(p, positional=True)
    p.add_argument("--drift", type=float, default=None,
                   help="drift delta of M, D, K (default: the design's [disturbances.drift] fraction)")
    p.add_argument("--along", type=int, default=5, help="poses per target trajectory (default 5)")
    p.add_argument("--fidelity", choices=CERTIFIED, default="multibody",
                   help="plant the certificates cover: the linearised multibody cell at every load (default) "
                        "or the secondary's loop with rigid legs")
    p.add_argument("--delay-limit", type=int, default=40,
                   help="most samples of wrench delay the delay-margin search tries (default 40; 0 skips it)")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("simulate", help="one condition of Table 5 in the primary-secondary loop")
    _add_design(p, positional=True)
    p.add_argument("--condition", type=int, required=True, help="condition id of Table 5 (1-9)")
    p.add_argument("--fidelity", choices=SIMULATED, default=None,
                   help="plant (default: the design's); multibody-pinocchio is the Pinocchio assembly the "
                        "multibody plant is tested against, about 20x slower")
    p.add_argument("--no-admittance", action="store_true", help="only the run without admittance")
    p.add_argument("--seed", type=int, default=0, help="disturbance draw (added to the design's seeds)")
    p.add_argument("--trace", default=None, metavar="FILE",
                   help="write the runs' time series, a row per control sample (.csv or .parquet, by the extension)")
    p.add_argument("--plot", default=None, metavar="FILE.png",
                   help="draw the internal force with and without admittance and the leg commands (PNG)")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("replay", help="a logged run's leg commands drive the model: measured against simulated")
    _add_design(p, positional=True)
    p.add_argument("--log", required=True, metavar="RUN.csv",
                   help="a run in the trace schema (.csv or .parquet): t_s, the leg commands, measured lengths/wrench")
    p.add_argument("--fidelity", choices=SIMULATED, default=None, help="plant (default: the design's)")
    p.add_argument("--condition", type=int, default=None, metavar="N",
                   help="the condition whose load the run carried (default: from the run labels c<N>/...)")
    p.add_argument("--run", default=None, metavar="LABEL", help="replay only this run of the log")
    p.add_argument("--plot", default=None, metavar="FILE.png", help="measured against simulated (PNG)")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("campaign", help="the nine conditions, with and without admittance, over seeds")
    _add_design(p, positional=True)
    p.add_argument("--conditions", default=None, help="comma-separated ids (default: all)")
    p.add_argument("--seeds", type=int, default=None, help="disturbance draws (default: the design's)")
    p.add_argument("--processes", type=int, default=2,
                   help="local workers (default 2): threads of this process where the compiled chain runs the "
                        "loop, else processes")
    p.add_argument("--fidelity", choices=SIMULATED, default=None)
    p.add_argument("--monte-carlo", type=int, default=None, metavar="N",
                   help="Monte-Carlo: N seeds, statistics, resumable store in --out")
    p.add_argument("--workers", type=int, default=None, help="Monte-Carlo on a Dask LocalCluster of K workers")
    p.add_argument("--scheduler", default=None, help="Monte-Carlo on the Dask scheduler at ADDRESS")
    p.add_argument("--out", default="out/montecarlo", help="Monte-Carlo store folder (default out/montecarlo)")
    p.add_argument("--overwrite", action="store_true",
                   help="Monte-Carlo: clear the store's records in --out (of any design) and start again")
    p.add_argument("--trace", default=None, metavar="FILE",
                   help="write every run's time series (.csv or .parquet, by the extension; not with --monte-carlo)")
    p.add_argument("--faults", default=None, metavar="random:N",
                   help="a fault campaign: N scenarios (a sensor channel's fault, its start, duration, condition, "
                        "seed) drawn from --seed, and the survival table per kind")
    p.add_argument("--seed", type=int, default=None,
                   help="--faults: the scenarios' seed (default: the design's asynchrony seed)")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("sweep", help="a design sweep: check, certificate and campaign of every variant, on Dask")
    _add_design(p, positional=True)
    p.add_argument("--vary", action="append", required=True, metavar="KEY=V1,V2,...",
                   help="a design-file key path and its values, file units (e.g. bushing.stiffness_translation_N_per_mm"
                        "=2e4,3.5e4; [i] one element, 0-based); repeat for more keys; with --lhs KEY=LOW,HIGH")
    p.add_argument("--lhs", type=int, default=None, metavar="N", help="N points of a Latin hypercube instead of the grid")
    p.add_argument("--seed", type=int, default=0, help="seed of the Latin hypercube (default 0)")
    p.add_argument("--seeds", type=int, default=1, help="disturbance draws of each variant's campaign (default 1)")
    p.add_argument("--conditions", default=None, help="comma-separated condition ids of the campaign (default: all)")
    p.add_argument("--fidelity", choices=SIMULATED, default=None, help="the campaign's plant (default: the design's)")
    p.add_argument("--certificate", choices=CERTIFIED, default="multibody",
                   help="the plant the certificate covers (default multibody)")
    p.add_argument("--along", type=int, default=2, help="certificate poses per target motion (default 2)")
    p.add_argument("--delay-limit", type=int, default=20,
                   help="most samples of the delay-margin search (default 20; 0 skips it)")
    p.add_argument("--engine", choices=("auto", "compiled", "casadi", "numpy"), default="auto",
                   help="the campaign's loop engine (default auto: compiled per variant; casadi: no compile, "
                        "quicker for a few runs per variant)")
    p.add_argument("--workers", type=int, default=2, help="workers of the Dask LocalCluster (default 2)")
    p.add_argument("--scheduler", default=None, metavar="ADDRESS", help="run on the Dask scheduler at ADDRESS instead")
    p.add_argument("--out", required=True, metavar="DIR", help="folder of the records, the table and report.html")
    p.add_argument("--overwrite", action="store_true", help="clear the sweep's records in --out and start again")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("regress", help="compare a reduced run's key numbers with a stored baseline")
    _add_design(p, positional=True)
    p.add_argument("--baseline", required=True, help="baseline JSON (e.g. tests/baselines/ms17_657.json)")
    p.add_argument("--update", action="store_true", help="write the fresh numbers as the new baseline")
    p.add_argument("--seeds", type=int, default=None, help="seeds of the reduced campaign (default: the baseline's, or 1)")
    p.add_argument("--conditions", default=None, help="comma-separated ids (default: the baseline's, or all)")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("tune", help="certified admittance gains (surrogate search, LMI certificate, validation)")
    _add_design(p, positional=True)
    p.add_argument("--out", default=None, help="tuned design file to write (default: <design>_tuned.toml beside "
                   "the working directory); written only when certified and every cell meets the spec")
    p.add_argument("--seeds", type=int, default=None, help="asynchrony draws (default: the design's)")
    p.add_argument("--modulus-margin", type=float, default=0.5,
                   help="least distance of each axis loop's Nyquist curve from -1 (default 0.5)")
    p.add_argument("--max-evaluations", type=int, default=150, help="simplex evaluations per axis (default 150)")
    p.add_argument("--min-delay-samples", type=int, default=5,
                   help="wrench-measurement delay (samples) the tuned loop must tolerate, certified (default 5)")
    p.add_argument("--processes", type=int, default=2, help="local processes of the validation (default 2)")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("export", help="the certified controller (FMU, C99, JSON) and the multibody plant (FMU), "
                       "generated from the period map; exit code 1 when the binaries could not be built")
    _add_design(p, positional=True)
    p.add_argument("--out", required=True, help="output folder (files of the same names are replaced)")
    p.add_argument("--what", default="controller,plant", help="controller, plant or both (default both)")
    p.add_argument("--format", default="fmu,c,json", help="the controller's formats: fmu, c, json (default all)")
    p.add_argument("--conditions", default=None, help="conditions the FMUs may select, e.g. 1,6 (default all)")
    p.add_argument("--seeds", type=int, default=None,
                   help="disturbance draws the FMUs may select, 0 .. N-1 (default: the design's seeds)")
    p.add_argument("--uncertified", action="store_true",
                   help="export a design whose certificate does not hold, every artifact marked so")
    p.add_argument("--json", action="store_true", help="print JSON")

    p = sub.add_parser("reproduce", help="run the pipeline on a design and write the report")
    _add_design(p, positional=True)
    p.add_argument("--out", default="out", help="output folder (default: out/)")
    p.add_argument("--seeds", type=int, default=None, help="campaign seeds (default: the design's)")
    p.add_argument("--processes", type=int, default=2, help="local processes (default 2)")
    p.add_argument("--strict", action="store_true", help="exit 1 when a cell misses Table 1 or a certificate fails")
    p.add_argument("--delay-limit", type=int, default=30,
                   help="samples where the robust delay-margin search stops (default 30)")
    return parser


def _emit(data: dict[str, Any] | Any, as_json: bool, lines: Sequence[str], schema: str = "") -> None:
    """Print ``lines``, or the JSON of ``data``: a typed result's ``to_json()``, or a dict given its schema."""
    if as_json:
        if hasattr(data, "to_json"):
            sys.stdout.write(data.to_json())
        else:
            from .verify.files import to_json  # noqa: PLC0415

            sys.stdout.write(to_json({"schema": schema, **data} if schema else data))
    else:
        sys.stdout.write("\n".join(lines) + "\n")


def _fmt(values: Sequence[float], digits: int = 4) -> str:
    return ", ".join(f"{v:.{digits}f}" for v in values)


def _cmd_check(args: argparse.Namespace, design: Any) -> int:
    from .design.cell import build_cell  # noqa: PLC0415
    from .pipeline import kinematic_study  # noqa: PLC0415

    from .validation import validate_design  # noqa: PLC0415

    cell = build_cell(design)                # built once: the study and the lines below share it
    geometry = cell.geometry
    study = kinematic_study(design, cell)
    found = validate_design(design)
    import numpy as np  # noqa: PLC0415

    homes = np.concatenate([g.home_lengths for g in cell.geometries]) * 1e3
    home = (f"home leg length {homes[0]:.3f} mm" if np.ptp(homes) < 1e-6 else
            f"home leg lengths {homes.min():.3f} .. {homes.max():.3f} mm (primary and secondary, calibrated)")
    lines = [f"{design.source}: valid design '{design.name}' (sha256 {design.sha256[:12]}, "
             f"design_sha256 {design.design_sha256})",
             f"{home}, stroke window "
             f"[{geometry.stroke_min * 1e3:g}, {geometry.stroke_max * 1e3:g}] mm, "
             f"{len(design.conditions)} conditions"]
    for name, entry in study.targets.items():
        for label, e in entry.platforms:
            lines.append(f"  target {name:<10} {label:<9} max extension {e.max_extension * 1e3:8.3f} mm, "
                         f"margin {e.min_stroke_margin * 1e3:7.3f} mm, cond J {e.jacobian_condition:6.1f}")
    cross = "" if found["cross_check_gamma"] is None else f" (Riccati {found['cross_check_gamma']:.6g})"
    lines.append(f"position controller: gamma {found['gamma']:.6g}{cross}, sampled loop stable; "
                 "cylinder re-identified from its step")
    ad = design.admittance
    lines.append(f"admittance: {ad.mode} ({'both platforms comply, the primary on the bushing axes' if ad.shared else 'the secondary complies'}), "
                 f"delay compensation {ad.delay_compensation}"
                 + ("; [admittance.shared] declares the primary's gains" if ad.primary is not None and not ad.shared else ""))
    if design.calibration:
        lines.append(f"calibration: {_calibration_note(design)}")
    admittance = {"mode": ad.mode, "delay_compensation": ad.delay_compensation, "shared_gains": ad.primary is not None}
    _emit({"valid": True, "design_sha256": design.design_sha256, **study.to_dict(), "validation": found, "admittance": admittance}, args.json, lines, "hexalign.check/1")
    return 0


def _cmd_ik(args: argparse.Namespace, design: Any) -> int:
    from .design.spec import platform_geometry  # noqa: PLC0415
    from .models.kinematics import condition_number, inverse_kinematics, stroke_check  # noqa: PLC0415
    from .outputs import pose_keyed, pose_si  # noqa: PLC0415

    geometry, offsets = platform_geometry(design, args.platform)
    pose = pose_si(args.pose)
    lengths = inverse_kinematics(geometry, pose)
    stroke = stroke_check(geometry, lengths)
    data = {**pose_keyed(pose), "platform": args.platform, "calibrated": args.platform in design.calibration,
            "leg_lengths_mm": (lengths * 1e3).tolist(), "length_readings_mm": ((lengths + offsets) * 1e3).tolist(),
            "extension_mm": (stroke.extension * 1e3).tolist(),
            "within_stroke": bool(stroke.within),
            "min_stroke_margin_mm": float(stroke.min_margin * 1e3),
            "jacobian_condition": float(condition_number(geometry, pose))}
    lines = [f"leg lengths (mm): {_fmt(data['leg_lengths_mm'])}"
             + (f"\nreadings (mm):    {_fmt(data['length_readings_mm'])}  (calibrated {args.platform})"
                if data["calibrated"] else ""),
             f"extension (mm):   {_fmt(data['extension_mm'])}",
             f"within stroke: {'yes' if data['within_stroke'] else 'NO'} "
             f"(min margin {data['min_stroke_margin_mm']:.3f} mm), cond J {data['jacobian_condition']:.1f}"]
    _emit(data, args.json, lines, "hexalign.ik/1")
    return 0


def _cmd_fk(args: argparse.Namespace, design: Any) -> int:
    import numpy as np  # noqa: PLC0415

    from .models.errors import HexalignError  # noqa: PLC0415
    from .design.spec import platform_geometry  # noqa: PLC0415
    from .models.kinematics import forward_kinematics, stroke_check  # noqa: PLC0415
    from .outputs import pose_keyed, pose_mm_deg, pose_si  # noqa: PLC0415

    geometry, offsets = platform_geometry(design, args.platform)
    lengths = np.asarray(args.lengths) * 1e-3 - offsets      # a calibrated platform's readings -> lengths
    if not np.all(lengths > 0):
        raise HexalignError(f"fk: leg lengths must be > 0 mm, got {args.lengths}")
    if not args.tol_mm > 0:
        raise HexalignError(f"fk: --tol-mm must be > 0, got {args.tol_mm}")
    guess = pose_si(args.guess) if args.guess is not None else None
    fk = forward_kinematics(geometry, lengths, guess=guess, method=args.method, tol=args.tol_mm * 1e-3)
    if not fk.converged:
        raise HexalignError(f"fk: no pose found for leg lengths {args.lengths} mm "
                            f"({args.method}): {fk.reason[0]}")
    stroke = stroke_check(geometry, lengths)
    data = {**pose_keyed(fk.pose), "method": fk.method, "iterations": int(fk.iterations),
            "residual_mm": float(fk.residual * 1e3), "converged": True,
            "within_stroke": bool(stroke.within)}
    lines = [f"pose (x, y, z mm; phi, theta, psi deg): {_fmt(pose_mm_deg(fk.pose), 6)}",
             f"{fk.method}: {data['iterations']} iterations, residual {data['residual_mm']:.2e} mm"
             + ("" if stroke.within else "  (WARNING: lengths outside the stroke window)")]
    _emit(data, args.json, lines, "hexalign.fk/1")
    return 0


def _cmd_synthesize(args: argparse.Namespace, design: Any) -> int:
    from .position import synthesize  # noqa: PLC0415

    res = synthesize(design, args.method)
    d, cross = res.sampled, res.cross_check
    lines = [f"gamma_opt ({res.method}): {res.gamma_opt:.6f}  "
             f"[{res.hinf.solve_time:.2f} s, status {res.hinf.status}]"]
    if cross is not None:
        lines.append(f"gamma_opt ({cross.method}): {cross.gamma_opt:.6f}  gap {res.gamma_opt / cross.gamma_opt - 1:+.2e}")
    else:
        lines.append(f"cross-check: {res.cross_check_error}")
    sc = res.hinf.scaling
    lines += [f"delivered controller: order {int(res.controller.nstates)}, closed-loop norm "
              f"{res.hinf.closed_loop_norm:.6f} (relaxation {res.hinf.relaxation:.1%})"
              + (f", fastest pole {sc['fastest_controller_pole_rad_s']:.4g} rad/s"
                 if "fastest_controller_pole_rad_s" in sc else "")
              + (f", reconstruction cond(I - XY) {sc['reconstruction_condition']:.3g}"
                 if "reconstruction_condition" in sc else ""),
              f"sampled at {d.period * 1e3:g} ms: gain margin {d.gain_margin:.2f}, phase margin "
              f"{d.phase_margin_deg:.1f} deg, delay margin {d.delay_margin * 1e3:.2f} ms",
              f"leg step {design.disturbances.step.size * 1e3:g} mm: within "
              f"{design.acceptance.leg_length * 1e3:g} mm after {res.recovery_time * 1e3:.0f} ms"]
    rate = res.at_control_rate
    if rate:
        lines.append(f"route: {rate['route']}; on the plant sampled at {rate['period_s'] * 1e3:g} ms (ZOH):")
        for key, label in (("discrete", "synthesised at that period"), ("tustin", "continuous, then Tustin")):
            if f"{key}_norm" in rate:
                lines.append(f"  {label}: closed-loop norm {rate[f'{key}_norm']:.6f}, leg step "
                             f"{rate[f'{key}_step_recovery_s'] * 1e3:.0f} ms")
            elif f"{key}_error" in rate:
                lines.append(f"  {label}: {rate[f'{key}_error']}")
    lines += [f"note: {n}" for n in res.hinf.notes]
    _emit(res, args.json, lines)
    return 0


def _cmd_certify(args: argparse.Namespace, design: Any) -> int:
    from .certification import certify, switching_summary  # noqa: PLC0415

    out = certify(design, drift=args.drift, along=args.along, delay=args.delay_limit > 0, fidelity=args.fidelity,
                  delay_limit=max(args.delay_limit, 0))
    lines = [out.verdict.upper() + (f": {out.reason}" if out.reason else ""),
             f"  plant covered: {out.covers}"]

    def verdict_line(c: Any, prefix: str = "") -> str:
        rate = f", decay rate {c.decay_rate:.9f}" if c.decay_rate else ""
        return (f"  {prefix}{c.kind:<10} {c.verdict}{rate}: {c.claim}"
                + (f" -- {c.reason}" if c.reason else ""))

    for load in out.loads:
        lines += [verdict_line(c, f"load {load.load} ({load.mass:g} kg) ") for c in (load.nominal, load.robust)]
    lines += [verdict_line(c) for c in ((out.passivity,) if out.loads else (out.nominal, out.robust, out.passivity))]
    ok = sum(a.certified for a in out.along_motion)
    where = ("nominal gains" + (", and the drift's switching" if out.drift > 0 else "")) if out.loads else \
        f"drift {out.drift:g}"
    lines.append(f"  along the motion: {ok}/{len(out.along_motion)} poses certified ({where})")
    switching = switching_summary(out)
    lines += [f"  {switching}"] if switching else []
    lines.append(f"  largest certified drift: {out.max_drift:.3f}")
    if out.max_delay_samples is not None:
        stable = (f"; the loop is stable up to {out.stable_delay_samples}" if out.stable_delay_samples is not None
                  else "")
        lines.append(f"  delay margin ({out.fidelity}): {out.max_delay_samples} extra samples "
                     f"({out.max_delay_samples * design.simulation.control_period * 1e3:g} ms) certified, "
                     f"nominal gains{stable}")
    _emit(out, args.json, lines)
    return 0 if out.certified else 1      # CI can gate on it, as on reproduce --strict


def _condition_lines(rows: Sequence[Any]) -> list[str]:
    import numpy as np  # noqa: PLC0415

    lines = ["  id load    target     final error x y z (mm) / phi theta psi (deg)          legs(mm)  "
             "suppression % Fx Fy Fz Mx My Mz (mean; worst)   spec"]
    for c in rows:
        sup = (" ".join(f"{v * 100:5.1f}" for v in c.suppression) + "; "
               + " ".join(f"{v * 100:5.1f}" for v in c.suppression_worst)) if c.suppression is not None else "-"
        err = " ".join(f"{v:+.4f}" for v in np.concatenate([c.final_error[:3] * 1e3, np.rad2deg(c.final_error[3:])]))
        lines.append(f"  {c.id:>2} {c.load:<7} {c.target:<10} {err}  {c.leg_error_final_max * 1e3:.4f}  "
                     f"{sup}  {'ok' if c.accepted else 'MISS'}")
    return lines


def _cmd_simulate(args: argparse.Namespace, design: Any) -> int:
    import numpy as np  # noqa: PLC0415

    from .simulation import simulate  # noqa: PLC0415
    from .traces import check_trace_path, plot_traces  # noqa: PLC0415

    if args.trace is not None:        # refused before anything runs
        check_trace_path(args.trace)
    if args.plot is not None:
        check_trace_path(args.plot, "--plot", {".png": "png"})
    res = simulate(design, args.condition, fidelity=args.fidelity, admittance=not args.no_admittance,
                   seed=args.seed)
    written = []
    if args.trace is not None:
        written.append(f"trace {res.traces.write(args.trace)} "
                       f"({res.traces.rows} rows, {len(res.traces.runs)} runs)")
    if args.plot is not None:
        title = f"{design.name}: condition {args.condition} ({res.fidelity}, seed {args.seed})"
        written.append(f"figure {plot_traces(res.traces, args.plot, title)}")
    lines = [f"condition {args.condition} ({res.fidelity}, seed {args.seed})"]
    for run in res.runs:
        lines.append(f"  {'with' if run.admittance else 'without'} admittance: final error "
                     f"{_fmt(run.final_error[:3] * 1e3)} mm, {_fmt(np.rad2deg(run.final_error[3:]))} deg; "
                     f"mean |F_in| {', '.join(f'{v:.4g}' for v in run.internal_force_mean_abs)}; "
                     + (f"{run.stroke_events} stroke events" if not run.end_stops else
                        "end stops: " + "; ".join(f"{e['platform']} leg {e['leg']} {e['side']} "
                                                  f"{e['first_s']:.3f}-{e['last_s']:.3f} s, command "
                                                  f"{e['command_beyond_mm']:.3f} mm beyond" for e in run.end_stops)))
    if res.observer_tracking_error is not None:
        lines.append(f"  leg-force observer drives the admittance: RMS error vs the bushing "
                     f"{_fmt(res.observer_tracking_error * 100, 2)} % (below 10 Hz "
                     f"{_fmt(res.observer_tracking_error_band * 100, 2)} %)")
    if res.condition.suppression is not None:
        lines.append(f"  suppression %: {_fmt(res.condition.suppression * 100, 1)}")
    lines += [f"  wrote {w}" for w in written]
    _emit(res, args.json, lines)
    return 0


def _parse_ids(text: str | None, option: str) -> list[int] | None:
    from .models.errors import HexalignError  # noqa: PLC0415

    if not text:
        return None
    try:
        return [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise HexalignError(f"{option} must be comma-separated integers, got {text!r}") from None


def _cmd_campaign(args: argparse.Namespace, design: Any) -> int:
    from .simulation import campaign  # noqa: PLC0415
    from .verify.campaign import CampaignError, stderr_progress  # noqa: PLC0415

    ids = _parse_ids(args.conditions, "--conditions")
    if args.processes < 1:
        raise CampaignError(f"--processes must be >= 1, got {args.processes}")
    if args.monte_carlo is None and (args.workers is not None or args.scheduler is not None or args.overwrite):
        raise CampaignError("--workers, --scheduler and --overwrite go with --monte-carlo N")
    if args.workers is not None and args.scheduler is not None:
        raise CampaignError("give --workers (a local Dask cluster) or --scheduler (an existing one), not both")
    if args.workers is not None and args.workers < 1:
        raise CampaignError(f"--workers must be >= 1, got {args.workers}")
    if args.trace is not None and args.monte_carlo is not None:
        raise CampaignError("--trace writes a campaign's runs; a Monte-Carlo study keeps its records in its store "
                            "(--out), not as traces: drop one of them")
    if args.seed is not None and args.faults is None:
        raise CampaignError("--seed goes with --faults random:N (the scenarios' seed)")
    if args.faults is not None:
        from .simulation import fault_campaign  # noqa: PLC0415
        from .verify.fault_campaign import parse_faults_option  # noqa: PLC0415

        count = parse_faults_option(args.faults)
        clash = [name for name, given in (("--monte-carlo", args.monte_carlo is not None), ("--trace", args.trace),
                                          ("--conditions", args.conditions), ("--seeds", args.seeds is not None))
                 if given]
        if clash:
            raise CampaignError(f"--faults draws its own conditions and seeds and writes no traces: drop {clash[0]}")
        if args.seed is not None and args.seed < 0:
            raise CampaignError(f"--seed must be >= 0, got {args.seed}")
        result = fault_campaign(design, count, args.seed, args.fidelity, workers=args.processes,
                                progress=None if args.json else stderr_progress)
        _emit(result, args.json, result.lines())
        return 0
    if args.monte_carlo is not None:
        from .design.cell import build_cell  # noqa: PLC0415
        from .plan import build_plan  # noqa: PLC0415
        from .outputs import prepare_output_dir  # noqa: PLC0415
        from .simulation import delivered_controller as discrete_controller  # noqa: PLC0415
        from .verify.model import loop_model  # noqa: PLC0415
        from .verify.montecarlo import run_monte_carlo  # noqa: PLC0415

        prepare_output_dir(args.out)
        model = loop_model(build_cell(design), discrete_controller(design))
        out = run_monte_carlo(build_plan(design), model, args.monte_carlo, args.out, ids, args.processes,
                              args.workers, args.scheduler, None if args.json else stderr_progress,
                              design=design, overwrite=args.overwrite)
        lines = [f"Monte-Carlo: {out['records']} records ({out['seeds']} seeds) of design '{design.name}' "
                 f"(sha256 {design.sha256[:12]}) in {out['store']}",
                 "  id  suppression % mean (worst, p5..p95) Fx Fy Fz Mx My Mz"]
        for row in out["conditions"]:
            cells = "  ".join(f"{v['mean']:.1f} ({v['worst']:.1f}, {v['p5']:.1f}..{v['p95']:.1f})"
                              for v in row["suppression_percent"].values())
            lines.append(f"  {row['id']:>2}  {cells}")
        _emit(out, args.json, lines)
        return 0
    out = campaign(design, ids, args.seeds, args.fidelity, workers=args.processes,
                   progress=None if args.json else stderr_progress, trace=args.trace)
    lines = [f"{out.runs} runs ({out.fidelity}, {out.seeds} seeds) in {out.wall:.1f} s"]
    if args.trace is not None:
        lines.append(f"  wrote trace {args.trace} ({out.runs} runs)")
    lines += _condition_lines(out.conditions)
    _emit(out, args.json, lines)
    return 0


def _cmd_sweep(args: argparse.Namespace, design: Any) -> int:
    from .sweep import sweep  # noqa: PLC0415

    started = time.perf_counter()

    def progress(message: str) -> None:
        print(f"[{time.perf_counter() - started:6.1f} s] {message}", file=sys.stderr, flush=True)

    res = sweep(args.design, args.vary, args.out, args.lhs, args.seed, args.seeds,
                _parse_ids(args.conditions, "--conditions"), args.fidelity, args.certificate, args.along,
                args.delay_limit, args.engine, args.workers, args.scheduler, args.overwrite, progress)
    rows = res.table()
    lines = [f"{len(rows)} variants ({res.sampling}), {res.computed} computed now, "
             f"{sum(bool(r['certified']) for r in rows)} certified, {sum(r['status'] != 'ok' for r in rows)} refused"]
    for r in rows:
        keys = ", ".join(f"{k}={r[k]}" for k in res.key_names)
        lines.append(f"  {keys}: " + (f"refused by {r['refused_by']}: {r['reason']}" if r["status"] != "ok" else
                                      f"{r['verdict']}, delay margin {r['delay_margin_samples']}, worst suppression "
                                      f"{r['suppression_worst_min_percent']:.2f} %" + (" (Pareto)" if r["pareto"] else "")))
    lines.append("wrote " + ", ".join(str(f) for f in res.files))
    _emit(res, args.json, lines)
    return 0


def _cmd_regress(args: argparse.Namespace, design: Any) -> int:
    from .models.errors import HexalignError  # noqa: PLC0415
    from .regress import compare, key_numbers, load_baseline, write_baseline  # noqa: PLC0415

    baseline = None if args.update else load_baseline(args.baseline)
    seeds = args.seeds or (baseline or {}).get("seeds") or 1
    conditions = _parse_ids(args.conditions, "--conditions") or (baseline or {}).get("conditions")
    if seeds < 1:
        raise HexalignError(f"regress: --seeds must be >= 1, got {seeds}")
    fresh = key_numbers(design, seeds, conditions)
    if args.update:
        path = write_baseline(args.baseline, design, fresh, seeds, conditions)
        _emit({"updated": str(path), "values": fresh}, args.json,
              [f"baseline updated: {path} ({len(fresh)} key numbers, {seeds} seed(s))"], "hexalign.regress/1")
        return 0
    moved = compare(baseline["values"], fresh)
    lines = [f"{len(fresh)} key numbers against {args.baseline}: "
             + ("all within tolerance" if not moved else f"{len(moved)} moved")]
    if baseline.get("design_sha256") != design.sha256:
        lines.append("note: the design file differs from the one the baseline was made with")
    lines += [f"  {m}" for m in moved]
    _emit({"moved": [m.__dict__ for m in moved], "checked": len(fresh), "values": fresh}, args.json, lines,
          "hexalign.regress/1")
    return 1 if moved else 0


def _cmd_reproduce(args: argparse.Namespace, design: Any) -> int:
    from .models.errors import HexalignError  # noqa: PLC0415
    from .pipeline import reproduce  # noqa: PLC0415

    if args.seeds is not None and args.seeds < 1:
        raise HexalignError(f"reproduce: --seeds must be >= 1, got {args.seeds}")
    if args.processes < 1:
        raise HexalignError(f"reproduce: --processes must be >= 1, got {args.processes}")
    if args.delay_limit < 0:
        raise HexalignError(f"reproduce: --delay-limit must be >= 0, got {args.delay_limit}")
    started = time.perf_counter()

    def progress(message: str) -> None:
        print(f"[{time.perf_counter() - started:6.1f} s] {message} ...", file=sys.stderr, flush=True)

    r = reproduce(design, args.out, seeds=args.seeds, workers=args.processes, progress=progress,
                  delay_limit=args.delay_limit)
    print(f"wrote {', '.join(str(f) for f in r.files)} ({r.wall:.1f} s)")
    for name, entry in r.kinematics.targets.items():
        fails = entry.primary.tracking_failures + entry.secondary.tracking_failures
        print(f"  {name:<10} primary max extension {entry.primary.max_extension * 1e3:8.3f} mm, "
              f"secondary {entry.secondary.max_extension * 1e3:8.3f} mm, FK tracking failures {fails}")
    pos = r.position
    print(f"  H-infinity: gamma_opt {pos.gamma_opt:.6f} ({pos.method}), step recovery "
          f"{pos.recovery_time * 1e3:.0f} ms, phase margin {pos.sampled.phase_margin_deg:.1f} deg")
    cert = r.certification
    print(f"  certificates: {'certified' if cert.certified else 'NOT certified'} ({cert.covers.split(':')[0]}), "
          f"decay rate {cert.decay_rate:.6f}, largest certified drift {cert.max_drift:.3f}")
    camp = r.campaign
    misses: list[str] = []
    for plant in (camp, r.multibody_campaign):
        if plant is None:
            continue
        print(f"  campaign ({plant.fidelity}): {plant.runs} runs, {plant.seeds} seeds, {plant.wall:.1f} s")
        print("\n".join(_condition_lines(plant.conditions)))
        missed = [c.id for c in plant.conditions if not c.accepted]
        misses += [f"{plant.fidelity} {i}" for i in missed]
        print(f"  acceptance (Table 1, {plant.fidelity}): "
              f"{'all cells within spec' if not missed else f'conditions {missed} miss a cell'}")
    obs, tun = r.observer, r.tuning
    print(f"  leg-force observer (condition {obs.condition}): tracking error below {obs.band_hz:g} Hz "
          f"{_fmt(obs.rigid.tracking_error_band * 100, 2)} %, raw "
          f"{_fmt(obs.rigid.tracking_error * 100, 2)} %; on multibody below "
          f"{obs.band_hz:g} Hz {_fmt(obs.multibody.tracking_error_band * 100, 2)} %, "
          f"certified: {obs.certificate.certified}")
    print(f"  tuned gains: {'accepted' if tun.accepted else 'NOT accepted: ' + tun.reason}; lowest cell "
          f"{tun.campaign.suppression_cells().min() * 100:.2f} % (design {camp.suppression_cells().min() * 100:.2f} %)"
          + (f", written to {tun.written}" if tun.written else ""))
    print("  robust delay margin (rigid-drive): " + ", ".join(
        f"{k} {v.robust_samples} samples certified, {v.stable_samples} stable" for k, v in r.delay.rows))
    md = r.modes
    if md is not None and md.available:
        ps, sh, acc = md.primary_secondary, md.shared, md.acceptance
        verdict = {True: "met", False: "NOT met", None: "not judged"}[acc.met]
        print(f"  admittance modes (multibody delay margin, samples): primary-secondary "
              f"{ps.delay_margin.certified_samples}, shared with the wrench prediction "
              f"{sh.delay_margin.certified_samples}{' (search limit)' if acc.shared_at_limit else ''}, "
              f"shared without it {md.shared_without_prediction.certified_samples}; lowest "
              f"worst-seed suppression {ps.suppression_worst_min_percent:.2f} / {sh.suppression_worst_min_percent:.2f} %; "
              f"shared worst final position error {sh.final_position_error_worst_mm:.4f} mm; acceptance {verdict}")
    if args.strict and (misses or not cert.certified):
        return 1
    return 0


def _cmd_tune(args: argparse.Namespace, design: Any) -> int:
    from .models.errors import HexalignError  # noqa: PLC0415
    from .synthesis.tuning import AXES  # noqa: PLC0415
    from .design.cell import build_cell  # noqa: PLC0415
    from .position import discrete_controller  # noqa: PLC0415
    from .tuning import file_units, tune  # noqa: PLC0415

    if args.seeds is not None and args.seeds < 1:
        raise HexalignError(f"tune: --seeds must be >= 1, got {args.seeds}")
    if not 0 < args.modulus_margin < 1:
        raise HexalignError(f"tune: --modulus-margin must be in (0, 1), got {args.modulus_margin}")
    if args.min_delay_samples < 0:
        raise HexalignError(f"tune: --min-delay-samples must be >= 0, got {args.min_delay_samples}")
    if args.max_evaluations < 4:
        raise HexalignError(f"tune: --max-evaluations must be >= 4, got {args.max_evaluations}")
    if args.processes < 1:
        raise HexalignError(f"tune: --processes must be >= 1, got {args.processes}")
    out = Path(args.out) if args.out else Path(f"{Path(str(design.source)).stem}_tuned.toml")
    if not out.parent.is_dir():
        raise HexalignError(f"tune: --out {out}: folder {out.parent} does not exist; create it or choose another")
    started = time.perf_counter()

    def progress(message: str) -> None:
        print(f"[{time.perf_counter() - started:6.1f} s] {message}", file=sys.stderr, flush=True)

    # the command synthesises the controller and builds the cell once; tune hands both down
    res = tune(design, discrete_controller(design), out, seeds=args.seeds, modulus_margin=args.modulus_margin,
               max_evaluations=args.max_evaluations, workers=args.processes,
               min_delay=args.min_delay_samples, progress=progress, cell=build_cell(design))
    lines = [f"{'ACCEPTED' if res.accepted else 'NOT ACCEPTED'}" + (f": {res.reason}" if res.reason else ""),
             "  gains (design-file units): key: start -> tuned"]
    before, after = file_units(res.gains_start), file_units(res.gains)
    for key, values in before.items():
        lines.append(f"    {key:<32} [{', '.join(f'{v:.4g}' for v in values)}] -> "
                     f"[{', '.join(f'{v:.4g}' for v in after[key])}]")
    lines.append("  surrogate worst-seed suppression %, start -> tuned: "
                 + ", ".join(f"{a} {b * 100:.2f} -> {c * 100:.2f}" for a, b, c in
                             zip(AXES, res.search.predicted_worst_start, res.search.predicted_worst)))
    cert = res.certification
    lines.append(f"  certificates: {cert.verdict} at drift {cert.drift:g}, "
                 f"{sum(a.certified for a in cert.along_motion)}/{len(cert.along_motion)} poses along the motions, "
                 f"the required wrench delay: certified (rigid-drive, robust to the drift) at every delay up to "
                 f"{res.certified_delay_samples} of the {res.min_delay} samples required (a requirement checked, "
                 f"not searched as a margin)")
    if cert.max_delay_samples is not None:
        lines.append(f"  delay margin of the tuned loop ({cert.fidelity}, nominal gains, as hexalign certify): "
                     f"{cert.max_delay_samples} extra samples certified; stable up to {cert.stable_delay_samples}")
    cells, worst = res.campaign.suppression_cells() * 100, res.campaign.suppression_cells(worst=True) * 100
    lines.append(f"  validation ({res.seeds} seeds): lowest of {cells.size} cells {cells.min():.2f} % (mean over "
                 f"seeds), worst seed {worst.min():.2f} %; positioning within spec: {res.positioning_within_spec}")
    lines.append(f"  wrote {res.written}" if res.written else "  no design file written")
    lines.append(f"  {res.wall:.1f} s (search {res.search.wall_time:.1f} s, {res.search.evaluations} evaluations)")
    _emit(res, args.json, lines)
    return 0 if res.accepted else 1


def _cmd_calibrate(args: argparse.Namespace, design: Any) -> int:
    import numpy as np  # noqa: PLC0415

    from .calibration import calibrate_design  # noqa: PLC0415

    res = calibrate_design(design, args.platform, args.measurements, args.out, args.suggest, args.poses_out,
                           args.seed)
    lines = []
    r = res.result
    if r is not None:
        lines.append(f"calibrated the {res.platform} from {r.measurements} measurements ({r.iterations} Gauss-Newton "
                     f"iterations); fit residual rms per leg (mm): {_fmt(list(r.residual_rms * 1e3))}")
        change = np.array([r.params.leg(i) - r.nominal.leg(i) for i in range(6)]) * 1e3
        for i in range(6):
            lines.append(f"  leg {i + 1}: b {_fmt(list(change[i, :3]), 3)}, a {_fmt(list(change[i, 3:6]), 3)}, offset "
                         f"{change[i, 6]:+.3f} mm from nominal; singular values {r.singular_values[i, 0]:.3g} .. "
                         f"{r.singular_values[i, -1]:.3g}, O1 {r.observability[i]:.4f}")
        lines.append("  cannot tell apart: " + ("; ".join(f"leg {leg}: {c}" for leg, c in r.unidentifiable)
                                               if r.unidentifiable else "nothing (every leg's 7 parameters identified)"))
        lines.append(f"  observability index of the measured poses (worst leg): {res.measured_observability:.4f}")
    if res.suggested is not None:
        lines.append(f"planned {len(res.suggested)} measurement poses, observability index {res.suggested_observability:.4f}")
    lines.append("wrote " + ", ".join(res.written))
    _emit(res, args.json, lines)
    return 0


def _cmd_identify(args: argparse.Namespace, design: Any) -> int:
    import numpy as np  # noqa: PLC0415

    from .identification import identify  # noqa: PLC0415

    res = identify(design, args.measurements, args.out, args.leg)
    fit, before = res.fit, res.design_cylinder
    units = {"a1": "1/s", "a2": "1/s^2", "b0": "1/s^2"}
    wn, zeta = np.sqrt(fit.a2 / fit.a0), fit.a1 / (2 * np.sqrt(fit.a2 * fit.a0))
    lines = [f"identified the cylinder from {args.measurements}: leg(s) {', '.join(map(str, fit.legs))}, "
             f"{fit.samples} samples, {fit.iterations} Levenberg-Marquardt iterations (a0 kept at the design's "
             f"{fit.a0:g}: G's scale)",
             *(f"  {k} = {fit.coefficient(k):.6g} +- {fit.interval[k]:.3g} {units[k]} (95 %; design "
               f"{before[k]:.6g}, {fit.coefficient(k) / before[k] - 1:+.1%})" for k in units),
             f"  natural frequency {wn:.1f} rad/s, damping {zeta:.3f}, static gain {fit.b0 / fit.a2:.4f}",
             "  leg  NRMSE %  residual lag-1  Ljung-Box p" + ("   own fit a1, a2, b0" if res.per_leg else "")]
    own = {f.legs[0]: f for f in res.per_leg}
    for g in fit.legs:
        extra = ""
        if g in own:
            f = own[g]
            extra = "   " + ", ".join(f"{f.coefficient(k):.6g} +- {f.interval[k]:.2g}" for k in units)
        lines.append(f"  {g:>3}  {fit.nrmse[g] * 100:7.3f}  {fit.autocorrelation_lag1[g]:+14.3f}  "
                     f"{fit.ljung_box_p[g]:11.3g}{extra}")
    lines += [f"  warning: {w}" for w in res.warnings]
    lines.append(f"wrote {res.written}" if res.written else "no design written (give --out IDENTIFIED.toml)")
    _emit(res, args.json, lines)
    return 0


def _cmd_replay(args: argparse.Namespace, design: Any) -> int:
    from .replay_log import LENGTH_COLUMNS, WRENCH_COLUMNS, replay  # noqa: PLC0415

    res = replay(design, args.log, args.fidelity, args.condition, args.run, plot=args.plot)
    lines = [f"replayed {len(res.runs)} run(s) of {args.log} on the {res.fidelity} model of '{design.name}' "
             "(logged commands -> position loops -> plant)"]
    for run in res.runs:
        ch = run["channels"]
        lines.append(f"  run {run['label']} ({run['samples']} samples, load {run['load_kg']:g} kg): channel NRMSE %, "
                     "largest error")
        for c in (c for c in (*LENGTH_COLUMNS, *WRENCH_COLUMNS) if c in ch):
            unit = {"N": "N", "Nm": "N m"}.get(c.rsplit("_", 1)[1], "mm")
            lines.append(f"    {c:<28} {ch[c]['nrmse'] * 100:10.3g} %  {ch[c]['max_error']:10.3g} {unit}")
    lines.append(f"  worst NRMSE: leg lengths {res.worst(LENGTH_COLUMNS) * 100:.3g} %, bushing wrench "
                 f"{res.worst(WRENCH_COLUMNS) * 100:.3g} %")
    lines += [f"  warning: {w}" for w in res.warnings]
    if args.plot:
        lines.append(f"  wrote {args.plot}")
    _emit(res, args.json, lines)
    return 0


def _cmd_export(args: argparse.Namespace, design: Any) -> int:
    from .export import ExportError, export  # noqa: PLC0415

    try:
        conditions = None if args.conditions is None else [int(c) for c in args.conditions.split(",") if c.strip()]
    except ValueError:
        raise ExportError(f"--conditions: give condition ids separated by commas, e.g. 1,6; got {args.conditions!r}") from None
    if args.seeds is not None and args.seeds < 1:
        raise ExportError(f"--seeds: give a number of draws >= 1, got {args.seeds}")
    res = export(design, args.out, args.what.split(","), args.format.split(","), args.uncertified, conditions,
                 None if args.seeds is None else list(range(args.seeds)))
    cert = res.certificate
    lines = [f"{'UNCERTIFIED' if not res.certified else 'certified'} controller of '{design.name}' "
             f"({cert['verdict']} on the {cert['fidelity']} plant, decay rate {cert['decay_rate'] or 0:.6f}, delay margin "
             f"{cert['delay_margin_samples']} samples), conditions {', '.join(map(str, res.conditions))}, "
             f"seeds 0..{max(res.seeds)}"]
    lines += [f"  wrote {res.out}/{name}" for name in res.files]
    lines += [f"  note: {n}" for n in res.notes]
    if not res.built:
        lines.append(f"  the binaries were not built ({res.not_built}): the FMUs hold their sources only")
    _emit(res, args.json, lines)
    return 0 if res.built else 1


def _calibration_note(design: Any) -> str:
    platforms = " and ".join(sorted(design.calibration))
    both = len(design.calibration) == 2
    rest = "" if both else " (the other one: the symmetric layout of [platform])"
    return (f"{design.source} calibrates the {platforms} ([calibration.*]): every command models "
            f"{'each' if both else 'it'} with its own legs{rest}")


_COMMANDS = {"check": _cmd_check, "ik": _cmd_ik, "fk": _cmd_fk, "calibrate": _cmd_calibrate, "identify": _cmd_identify,
             "synthesize": _cmd_synthesize,
             "certify": _cmd_certify, "simulate": _cmd_simulate, "replay": _cmd_replay, "campaign": _cmd_campaign, "sweep": _cmd_sweep,
             "regress": _cmd_regress, "tune": _cmd_tune, "reproduce": _cmd_reproduce, "export": _cmd_export}


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``hexalign`` console script; returns the exit code."""
    args = _parser().parse_args(argv)
    from .models.errors import HexalignError  # noqa: PLC0415

    try:
        from .design.spec import load_design  # noqa: PLC0415

        design = load_design(args.design)
        return _COMMANDS[args.command](args, design)
    except HexalignError as exc:
        print(f"hexalign: error: {exc}", file=sys.stderr)
        return EXIT_USAGE


if __name__ == "__main__":
    sys.exit(main())
