"""From the bench to the machine: the certified controller (FMI 2.0 FMU, C99 library, JSON) and the
cell's multibody plant (FMI 2.0 FMU), generated from the period map the engines run
(:mod:`hexalign.export.controller`, :mod:`hexalign.export.plant`).

:func:`export` writes, for a design named ``<d>``:

- ``<d>_controller.fmu``: co-simulation, fixed step = the control period, its C sources inside and a
  binary for this platform; ``<d>_controller.h/.c`` with the generated ``hx_controller_map.c/.h``: the
  plain library (``<d>_init``, ``<d>_step``, ``<d>_reset``, a state struct); ``<d>_controller.json``
  (schema ``hexalign.controller/1``): every matrix, gain, limit, the trajectory knots and the map's
  layout;
- ``<d>_plant.fmu``: the multibody plant of the design's conditions.

The certificate travels with them (model description, header comment, JSON). The controller's and the
plant's variables are README's "Export" table. Everything is built in a temporary folder beside
``out`` and moved in at the end, so an error leaves ``out`` as it was.
"""

from __future__ import annotations

import shutil
import tempfile
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..design.spec import Design
from ..models.errors import HexalignError
from ..verify.files import JsonResult, to_json

__all__ = ["export", "ExportResult", "ExportError", "WHAT", "FORMATS", "controller_variables", "plant_variables"]

WHAT = ("controller", "plant")
FORMATS = ("fmu", "c", "json")
CONTROLLER_SCHEMA = "hexalign.controller/1"
_WRENCH_UNITS = tuple(zip(("Fx", "Fy", "Fz", "Mx", "My", "Mz"), ("N", "N", "N", "Nm", "Nm", "Nm")))
"""The wrench's components and units as the FMUs' variable names carry them."""


class ExportError(HexalignError):
    """An export asked for something it cannot give (the option and what would fix it)."""


@dataclass(frozen=True)
class ExportResult(JsonResult):
    """What :func:`export` wrote.

    Attributes
    ----------
    out : str
        The folder.
    files : tuple of str
        The files written there, by name.
    certified : bool
        Whether the certificate holds (False: every artifact is marked uncertified).
    certificate : dict
        The certificate the artifacts carry (verdict, fidelity, decay rate, delay margin, covers).
    built : bool
        Whether the binaries were built (False: sources and JSON only; ``not_built`` says why).
    not_built : str
    conditions, seeds : tuple of int
        What the FMUs' ``condition`` and ``seed`` parameters may be.
    notes : tuple of str
        What the export does not cover for this design.
    """

    SCHEMA = "hexalign.export/1"
    out: str
    files: tuple[str, ...]
    certified: bool
    certificate: dict
    built: bool
    not_built: str
    conditions: tuple[int, ...]
    seeds: tuple[int, ...]
    notes: tuple[str, ...]

    def _payload(self) -> dict[str, Any]:
        return {"out": self.out, "files": list(self.files), "certified": self.certified,
                "certificate": self.certificate, "built": self.built, "not_built": self.not_built,
                "conditions": list(self.conditions), "seeds": list(self.seeds), "notes": list(self.notes)}


def _choices(values: list[str] | tuple[str, ...], allowed: tuple[str, ...], option: str) -> tuple[str, ...]:
    values = tuple(dict.fromkeys(v.strip() for v in values if v.strip()))
    unknown = [v for v in values if v not in allowed]
    if unknown or not values:
        raise ExportError(f"{option}: {'unknown ' + ', '.join(map(repr, unknown)) if unknown else 'nothing asked for'}; "
                          f"choose from {', '.join(allowed)} (comma-separated)")
    return values


def _staging(out: Path) -> Path:
    """A temporary folder beside ``out`` (same file system: the files are renamed in)."""
    if out.exists() and not out.is_dir():
        raise ExportError(f"--out {out}: exists and is not a folder; give a folder")
    parent = out.parent if not out.exists() else out
    probe = parent
    while not probe.exists():
        probe = probe.parent
    try:
        return Path(tempfile.mkdtemp(prefix=".hexalign-export-", dir=probe))
    except OSError as exc:
        raise ExportError(f"--out {out}: cannot write there ({exc.strerror}); give a writable folder") from None


def _identifier(design: Design) -> str:
    name = "".join(ch if ch.isalnum() else "_" for ch in design.name.lower()).strip("_") or "design"
    return name if name[0].isalpha() else f"d_{name}"


_CERTIFICATES: dict[str, Any] = {}
"""The certificates this process computed, by design and controller: exporting a design again (other
formats, what or folder) does not certify it again."""


def _certificate(design: Design, controller: Any, certify: Any, cell: Any) -> Any:
    """The multibody certificate of ``design`` (its ``cell``) with ``controller`` and its delay margin, as
    ``hexalign certify`` gives it (computed once per process for the same design contents and controller)."""
    from ..models.fingerprint import fingerprint  # noqa: PLC0415

    key = fingerprint("export-certificate", design.design_sha256,
                      [np.asarray(m, float) for m in (controller.A, controller.B, controller.C, controller.D)],
                      float(controller.dt))
    if key not in _CERTIFICATES:
        _CERTIFICATES[key] = certify(design, controller, delay=True, cell=cell)
    return _CERTIFICATES[key]


def _certificate_summary(result: Any) -> dict[str, Any]:
    return {"verdict": result.verdict, "certified": bool(result.certified), "fidelity": result.fidelity,
            "decay_rate": None if result.decay_rate is None else float(result.decay_rate), "delay_margin_samples": result.max_delay_samples,
            "drift": result.drift, "reason": result.reason, "covers": result.covers}


def _certificate_text(cert: dict[str, Any], design: Design, marked: bool) -> str:
    head = "UNCERTIFIED (exported with --uncertified): " if marked else ""
    margin, rate = cert["delay_margin_samples"], cert["decay_rate"]
    return (f"{head}certificate: {cert['verdict']} on the {cert['fidelity']} plant, decay rate "
            f"{'none' if rate is None else format(rate, '.6f')}, "
            f"drift +-{cert['drift']:g}, delay margin {margin if margin is not None else 'not searched'} samples"
            f"{' (' + cert['reason'] + ')' if cert['reason'] else ''}\n"
            f"design '{design.name}', design_sha256 {design.design_sha256}, file sha256 {design.sha256}\n"
            f"covers: {cert['covers']}")


def controller_variables(model: Any, condition: int, seed: int) -> list:
    """The controller FMU's variables (README "Export"), in value-reference order; ``condition`` and
    ``seed`` the parameters' start values (the first exported)."""
    from .fmu import Variable  # noqa: PLC0415

    home = np.concatenate([model.geometry.home_lengths, model.secondary_geometry.home_lengths]) * 1e3
    out, ref = [], 1
    for side, offset in (("primary", 0), ("secondary", 6)):
        for i in range(6):
            out.append(Variable(f"{side}_leg_length_mm_{i + 1}", "Real", ref, "input",
                                f"measured length of the {side}'s leg {i + 1}", float(home[offset + i])))
            ref += 1
    for axis, unit in _WRENCH_UNITS:
        out.append(Variable(f"bushing_{axis}_{unit}", "Real", ref, "input", "bushing wrench read (bushing frame)", 0.0))
        ref += 1
    for side in ("primary", "secondary"):
        for i in range(6):
            out.append(Variable(f"{side}_leg_command_mm_{i + 1}", "Real", ref, "output",
                                f"servo command of the {side}'s leg {i + 1} (as a length)"))
            ref += 1
    for axis, unit in _WRENCH_UNITS:
        out.append(Variable(f"internal_force_{axis}_{unit}", "Real", ref, "output", "F_in = F_mea - F_sync"))
        ref += 1
    out += [Variable("fault_detected", "Boolean", 0, "output", "the channel's reading is refused (dropout or frozen)"),
            Variable("protective_stop", "Boolean", 1, "output", "the internal force read passed the trip level"),
            Variable("verify_drift", "Boolean", 2, "parameter", "switch the admittance gains on the drift schedule "
                     "of the seed, as hexalign simulate does (off on a machine)", False),
            Variable("admittance", "Boolean", 3, "parameter", "the secondary complies (off: position control only)", True),
            Variable("condition", "Integer", 0, "parameter", "the planned motion of this working condition", condition),
            Variable("seed", "Integer", 1, "parameter", "the disturbance draw (the asynchrony and drift of the plan)", seed)]
    return out


def plant_variables(condition: int, seed: int) -> list:
    """The plant FMU's variables (README "Export"), in value-reference order (``condition``, ``seed``: the
    parameters' start values)."""
    from .fmu import Variable  # noqa: PLC0415

    out, ref = [], 1
    for side in ("primary", "secondary"):
        for i in range(6):
            out.append(Variable(f"{side}_leg_command_mm_{i + 1}", "Real", ref, "input",
                                f"servo command of the {side}'s leg {i + 1} (as a length)", 0.0))
            ref += 1
    for side in ("primary", "secondary"):
        for i in range(6):
            out.append(Variable(f"{side}_leg_length_mm_{i + 1}", "Real", ref, "output", f"length of the {side}'s leg {i + 1}"))
            ref += 1
    for axis, unit in _WRENCH_UNITS:
        out.append(Variable(f"bushing_{axis}_{unit}", "Real", ref, "output", "bushing wrench (bushing frame)"))
        ref += 1
    for side in ("primary", "secondary"):
        for axis, unit in zip(("x", "y", "z", "phi", "theta", "psi"), ("mm", "mm", "mm", "deg", "deg", "deg")):
            out.append(Variable(f"{side}_{axis}_{unit}", "Real", ref, "output", f"the {side} platform's pose"))
            ref += 1
    out += [Variable("condition", "Integer", 0, "parameter", "the load and start pose of this working condition",
                     condition),
            Variable("seed", "Integer", 1, "parameter", "the disturbance draw (none acts on the plant in simulate)", seed)]
    return out


def _write_tables(path: Path, tables: Any, home: np.ndarray) -> None:
    """The tables file the FMUs read (``hx_tables.c``): magic, 8 int32, ids, seeds, float64 arrays."""
    t = tables
    head = np.array([t.samples, len(t.conditions), len(t.seeds), t.switch_steps.shape[1], t.delay_samples,
                     int(np.any(t.primary_coefficients)), t.plant_state0.shape[1], 0], dtype="<i4")
    with open(path, "wb") as f:
        f.write(b"HXTAB01\0")
        f.write(head.tobytes())
        f.write(np.asarray(t.conditions, "<i4").tobytes())
        f.write(np.asarray(t.seeds, "<i4").tobytes())
        for a in (t.l1_plan, t.p1_plan, t.p2_plan, t.sync, t.p1_start, t.p2_start, t.load_mass, t.plant_state0,
                  t.asynchrony, t.switch_steps, t.coefficients, t.primary_coefficients, t.free, home):
            f.write(np.ascontiguousarray(a, dtype="<f8").tobytes())


def _controller_json(design: Design, model: Any, plan: Any, pmap: Any, cert: dict, marked: bool,
                     conditions: tuple[int, ...], output_layout: dict) -> dict[str, Any]:
    from ..verify.blocks import coefficients_of_gains  # noqa: PLC0415
    from ..verify.faults import FROZEN_SAMPLES, MOTION_RESOLUTION  # noqa: PLC0415

    a, b, c, d = (np.asarray(m, float).tolist() for m in model.controller)

    def gains(g: Any) -> dict[str, Any] | None:
        return None if g is None else {"mass_kg_or_kg_m2": g.mass.tolist(), "damping_N_s_per_m_or_N_m_s_per_rad":
                                       g.damping.tolist(), "stiffness_N_per_m_or_N_m_per_rad": g.stiffness.tolist()}

    def geometry(g: Any) -> dict[str, Any]:
        return {"moving_points_m": g.moving_points.tolist(), "fixed_points_m": g.fixed_points.tolist(),
                "home_height_m": g.home_height, "home_lengths_m": g.home_lengths.tolist(),
                "stroke_min_m": g.stroke_min, "stroke_max_m": g.stroke_max}

    conds = []
    for cid in conditions:
        cond = plan.condition(cid)
        conds.append({"id": cid, "load": cond.load, "load_mass_kg": cond.mass, "target": cond.target,
                      "start_workpiece_pose_m_rad": np.asarray(plan.workpiece_home, float).tolist(),
                      "target_workpiece_pose_m_rad": np.asarray(cond.target_pose, float).tolist()})
    return {"schema": CONTROLLER_SCHEMA, "uncertified": marked, "certificate": cert,
            "design": {"name": design.name, "design_sha256": design.design_sha256, "file_sha256": design.sha256},
            "period_s": model.period,
            "position_controller": {"per_leg": "x+ = A x + B e, u = C x + D e, e = command - measured extension (m)",
                                    "A": a, "B": b, "C": c, "D": d},
            "admittance": {"mode": "shared" if model.shared else "primary-secondary", "gains": gains(model.gains),
                           "primary_gains": gains(model.primary_gains),
                           "coefficients_nominal": coefficients_of_gains(model.gains, model.period).tolist(),
                           "coefficients_layout": "verify.blocks.admittance: per axis [a11 a12 a21 a22 b1 b2]"},
            "channel": {"delay_samples": model.bushing_sensor.delay_samples,
                        "prediction_stiffness_N_per_m_or_N_m_per_rad": (np.asarray(model.bushing_stiffness).tolist()
                                                                         if model.wrench_prediction else None),
                        "prediction_horizon_samples": model.prediction_horizon},
            "monitor": {"frozen_samples": FROZEN_SAMPLES, "motion_resolution_m": MOTION_RESOLUTION,
                        "internal_force_limit_N": model.internal_force_limit},
            "primary": geometry(model.geometry), "secondary": geometry(model.secondary_geometry),
            "workpiece": {"bushing_attachment": np.asarray(model.workpiece.bushing_attachment).tolist()},
            "trajectory": {"blend": "s(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7, tau = t / motion_time",
                           "motion_time_s": plan.motion_time, "duration_s": plan.duration, "conditions": conds},
            "map": {"state": {k: [s.start, s.stop] for k, s in pmap.layout.items()},
                    "inputs": {k: [s.start, s.stop] for k, s in pmap.input_layout.items()},
                    "outputs": {k: [s.start, s.stop] for k, s in output_layout.items()}}}


def export(design: Design, out: str | Path, what: tuple[str, ...] | list[str] = WHAT,
           formats: tuple[str, ...] | list[str] = FORMATS, uncertified: bool = False,
           conditions: list[int] | None = None, seeds: list[int] | None = None,
           certificate: Any | None = None, controller: Any | None = None) -> ExportResult:
    """Export the design's controller and plant (module docstring).

    Parameters
    ----------
    design : Design
    out : str or Path
        The folder (created; files of the same names replaced).
    what : sequence of {"controller", "plant"}
    formats : sequence of {"fmu", "c", "json"}
        The controller's formats (the plant is an FMU only: ``fmu`` must be asked for to export it).
    uncertified : bool
        Export a design whose certificate does not hold, marking every artifact.
    conditions : list of int, optional
        The working conditions the FMUs' ``condition`` may select (default: all of the design's).
    seeds : list of int, optional
        The disturbance draws the ``seed`` parameter may select (default: 0 .. the design's seeds - 1).
    certificate : CertificationResult, optional
        The multibody certificate of the design (default: computed, as ``hexalign certify``).
    controller : control.StateSpace, optional
        The discrete per-leg controller (default: synthesized).

    Raises
    ------
    ExportError
        An unknown ``what``/``format``, an unwritable ``out``, an uncertified design without
        ``uncertified``, a condition the design does not have, a seed < 0.
    """
    what = _choices(list(what), WHAT, "--what")
    formats = _choices(list(formats), FORMATS, "--format")
    if "plant" in what and "fmu" not in formats:
        raise ExportError("--what plant: the plant is exported as an FMU only; add fmu to --format")
    out = Path(out)
    known = [c.id for c in design.conditions]
    conditions = known if conditions is None else list(dict.fromkeys(conditions))
    bad = [c for c in conditions if c not in known]
    if bad or not conditions:
        raise ExportError(f"--conditions: {bad or 'none'} not in the design (it has {known})")
    seeds = list(range(design.simulation.seeds)) if seeds is None else list(dict.fromkeys(seeds))
    if not seeds or any(s < 0 for s in seeds):
        raise ExportError(f"--seeds: give seeds >= 0, got {seeds}")
    staging = _staging(out)
    try:
        result = _export(design, out, staging, what, formats, uncertified, conditions, seeds, certificate, controller)
    finally:
        shutil.rmtree(staging, ignore_errors=True)
    return result


def _export(design: Design, out: Path, staging: Path, what: tuple[str, ...], formats: tuple[str, ...],
            uncertified: bool, conditions: list[int], seeds: list[int], certificate: Any, controller: Any) -> ExportResult:
    from importlib.metadata import version  # noqa: PLC0415

    __version__ = version("hexalign")
    from ..certification import certify  # noqa: PLC0415
    from ..design.cell import build_cell  # noqa: PLC0415
    from ..plan import build_plan  # noqa: PLC0415
    from ..validation import validated_synthesis  # noqa: PLC0415
    from ..verify.model import loop_model  # noqa: PLC0415
    from . import csource, fmu  # noqa: PLC0415
    from .controller import CONTROLLER_OUTPUTS, controller_function, controller_map, controller_tables  # noqa: PLC0415
    from .plant import plant_functions  # noqa: PLC0415

    _, synthesis = validated_synthesis(design)
    ctrl = controller if controller is not None else synthesis.discrete
    cell = build_cell(design)               # built once: the loop model and the certificate share it
    model = loop_model(cell, ctrl)
    from ..verify.compiled_loop import compiled_refusal  # noqa: PLC0415
    from ..verify.campaign import run_specs  # noqa: PLC0415

    plan = build_plan(design)
    refusal = compiled_refusal(model, run_specs(plan, conditions[:1], 1, admittance=(True,)), "multibody")
    if not refusal and model.bushing_sensor.filter_order:
        refusal = ("a filtered bushing channel: the plant FMU shows the bushing wrench itself, not the sensor's "
                   "filtered reading")
    if not refusal and design.admittance.force_source == "legs":
        refusal = ("the leg-force observer drives the admittance: the exported controller reads the bushing wrench, "
                   "not the legs' forces")
    if refusal:
        raise ExportError(f"{design.source}: the period map does not cover this design yet ({refusal}), so "
                          "there is no exported controller that is the simulated one")
    cert_result = certificate if certificate is not None else _certificate(design, ctrl, certify, cell)
    cert = _certificate_summary(cert_result)
    if not cert["certified"] and not uncertified:
        raise ExportError(f"{design.source}: the {cert['fidelity']} certificate does not hold ({cert['verdict']}"
                          f"{': ' + cert['reason'] if cert['reason'] else ''}); nothing was exported. Export it "
                          "anyway, marked as such, with --uncertified")
    marked = not cert["certified"]
    text = _certificate_text(cert, design, marked)
    notes = []
    if any(type(f).__name__ != "LegJam" for f in model.faults):
        notes.append("the design's sensor faults are not injected by the plant FMU (its jams are)")
    notes.append("the protective stop's trip is an output (protective_stop); bringing the platforms to rest on their "
                 "paths after it is not in the exported controller")
    tables = controller_tables(design, model, conditions, seeds, plan)
    home = np.concatenate([model.geometry.home_lengths, model.secondary_geometry.home_lengths])
    prefix = _identifier(design)
    made: list[Path] = []
    fmus: list[tuple[Path, str]] = []
    try:
        headers = fmu.fmi2_headers() if "fmu" in formats else []
    except fmu.BuildFailed as exc:
        raise ExportError(f"--format fmu: {exc}; reinstall hexalign (make), or export --format c,json") from None
    guid_base = f"{design.design_sha256}:{__version__}:{cert['verdict']}"

    if "controller" in what:
        pmap = controller_map(model)
        f = controller_function(pmap)
        layout = pmap.output_layout(CONTROLLER_OUTPUTS)
        src = staging / "controller_sources"
        src.mkdir()
        csource.generate_function([f], src, "hx_controller_map.c")
        sizes = csource.work_sizes(f)
        (src / f"{prefix}_controller.h").write_text(csource.library_header(
            prefix, design.name, __version__, text, model.period, pmap.layout, pmap.input_layout, layout, sizes))
        (src / f"{prefix}_controller.c").write_text(csource.library_source(prefix))
        if "c" in formats:
            for name in ("hx_controller_map.c", "hx_controller_map.h", f"{prefix}_controller.h", f"{prefix}_controller.c"):
                shutil.copy(src / name, staging / name)
                made.append(staging / name)
        if "json" in formats:
            doc = _controller_json(design, model, plan, pmap, cert, marked, tuple(conditions), layout)
            path = staging / f"{prefix}_controller.json"
            path.write_text(to_json(doc))
            made.append(path)
        if "fmu" in formats:
            identifier = f"{prefix}_controller"
            folder, guid = _fmu_folder(staging, identifier, guid_base, headers, tables, home)
            for p in src.iterdir():
                shutil.copy(p, folder / "sources" / p.name)
            (folder / "sources" / f"{identifier}_fmi2.c").write_text(csource.controller_fmu_source(
                identifier, prefix, __version__, text.replace("\n", " | "), guid, model.period, model.shared))
            annotation = {**{k: ("" if v is None else v) for k, v in cert.items() if k != "covers"},
                          "certified": str(not marked).lower(),
                          "design_sha256": design.design_sha256, "conditions": " ".join(map(str, conditions)),
                          "seeds": " ".join(map(str, seeds))}
            (folder / "modelDescription.xml").write_text(fmu.model_description(
                identifier, guid, ("UNCERTIFIED. " if marked else "") + f"hexalign controller of '{design.name}': "
                + text.replace("\n", "; "), __version__, model.period, plan.duration,
                controller_variables(model, conditions[0], seeds[0]), True, annotation))
            fmus.append((folder, identifier))

    if "plant" in what:
        shown, step, _ = plant_functions(model)
        identifier = f"{prefix}_plant"
        folder, guid = _fmu_folder(staging, identifier, guid_base, headers, tables, home)
        csource.generate_function([shown, step], folder / "sources", "hx_plant_map.c")
        sizes = {k: max(csource.work_sizes(shown)[k], csource.work_sizes(step)[k]) for k in ("arg", "res", "iw", "w")}
        (folder / "sources" / f"{identifier}_fmi2.c").write_text(csource.plant_fmu_source(
            identifier, design.name, __version__, guid, model.period, sizes, tables.plant_state0.shape[1]))
        annotation = {"design_sha256": design.design_sha256, "fidelity": "multibody",
                      "substeps": str(model.substeps), "conditions": " ".join(map(str, conditions))}
        (folder / "modelDescription.xml").write_text(fmu.model_description(
            identifier, guid, f"hexalign multibody plant of '{design.name}' (both platforms, cylinders, screws, "
            "the welded workpiece, the bushing)", __version__, model.period, plan.duration,
            plant_variables(conditions[0], seeds[0]), False,
            annotation))
        fmus.append((folder, identifier))

    built, not_built = _build(fmus)
    for folder, identifier in fmus:
        path = staging / f"{identifier}.fmu"
        fmu.zip_fmu(folder, path)
        made.append(path)

    out.mkdir(parents=True, exist_ok=True)
    for p in made:
        p.replace(out / p.name)
    return ExportResult(str(out), tuple(p.name for p in made), not marked, cert, built, not_built,
                        tuple(conditions), tuple(seeds), tuple(notes))


def _fmu_folder(staging: Path, identifier: str, guid_base: str, headers: list[Path], tables: Any,
                home: np.ndarray) -> tuple[Path, str]:
    """The folder of FMU ``identifier`` in ``staging`` with what every exported FMU holds (the FMI 2.0
    headers and the tables' reader in ``sources/``, the tables in ``resources/``), and its GUID (a
    UUID of the design, the version, the verdict and the identifier)."""
    from . import csource  # noqa: PLC0415

    folder = staging / identifier
    (folder / "sources").mkdir(parents=True)
    (folder / "resources").mkdir()
    th, tc = csource.tables_source()
    (folder / "sources" / "hx_tables.h").write_text(th)
    (folder / "sources" / "hx_tables.c").write_text(tc)
    for h in headers:
        shutil.copy(h, folder / "sources" / h.name)
    _write_tables(folder / "resources" / "hx_tables.bin", tables, home)
    return folder, "{" + str(uuid.uuid5(uuid.NAMESPACE_URL, f"{guid_base}:{identifier}")) + "}"


def _build(fmus: list[tuple[Path, str]]) -> tuple[bool, str]:
    """Each FMU's binary for this platform from its sources, built at once (a failure is reported, not
    raised: the FMU keeps its sources); (all built, why not)."""
    from . import fmu  # noqa: PLC0415

    jobs = []
    for folder, identifier in fmus:
        target = folder / "binaries" / fmu.platform_folder() / f"{identifier}{fmu.shared_suffix()}"
        target.parent.mkdir(parents=True)
        jobs.append((sorted((folder / "sources").glob("*.c")), folder / "sources", target))
    why = fmu.compile_libraries(jobs)
    for (folder, _), reason in zip(fmus, why):
        if reason:
            shutil.rmtree(folder / "binaries")
    failed = [w for w in why if w]
    return not failed, failed[0] if failed else ""
