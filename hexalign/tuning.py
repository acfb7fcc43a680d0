"""``hexalign tune``: certified admittance gains for a design, and the tuned design file.

Pipeline: the surrogate search of :func:`synthesis.tuning.tune_gains` on the design's own
asynchrony draws; the certificates of :func:`hexalign.pipeline.certify_design` on the tuned gains
(nominal, robust to the design's drift, passivity, and at poses along every target motion); the
nine-condition campaign on the nonlinear loop as validation of the surrogate and of the specs;
then the tuned design file, written only when everything holds.
"""

from __future__ import annotations

import dataclasses
import datetime
import re
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .design.schema import UNITS
from .design.spec import Design, load_design
from .models.actuator import cylinder_physical_discrete
from .models.geometry import WorkpieceGeometry
from .synthesis.admittance import AdmittanceGains
from .synthesis.certificate import loop_parts_from_design, max_certified_delay
from .synthesis.tuning import AXES, axis_loops, tune_gains
from .verify.campaign import disturbance_draw, run_campaign
from .verify.files import atomic_write_text

__all__ = ["tune_design", "tuned_design_text", "with_gains"]

_KEYS = (("mass_translation", "N_s2_per_mm", "mass", slice(0, 3)),
         ("mass_rotation", "N_mm_s2_per_rad", "mass", slice(3, 6)),
         ("damping_translation", "N_s_per_mm", "damping", slice(0, 3)),
         ("damping_rotation", "N_mm_s_per_rad", "damping", slice(3, 6)),
         ("stiffness_translation", "N_per_mm", "stiffness", slice(0, 3)),
         ("stiffness_rotation", "N_mm_per_rad", "stiffness", slice(3, 6)))


def with_gains(design: Design, gains: AdmittanceGains) -> Design:
    """The design with its admittance gains replaced (in memory)."""
    ad = dataclasses.replace(design.admittance, mass=gains.mass, damping=gains.damping, stiffness=gains.stiffness)
    return dataclasses.replace(design, admittance=ad)


def tuned_design_text(source_text: str, gains: AdmittanceGains, note: str) -> str:
    """The design file text with the six admittance gain keys set to ``gains`` (file units), the
    [meta] name suffixed ``_tuned`` and a header comment ``note``; every other line is kept."""
    lines = source_text.splitlines()
    start = next((i for i, line in enumerate(lines) if line.strip().startswith("[admittance]")), None)
    if start is None:
        raise ValueError("the design file has no [admittance] table")
    end = next((i for i in range(start + 1, len(lines)) if lines[i].lstrip().startswith("[")
                and "=" not in lines[i].split("#")[0]), len(lines))
    for name, unit, attr, part in _KEYS:
        key = f"{name}_{unit}"
        values = np.asarray(getattr(gains, attr))[part] / UNITS[unit]
        text = f"{key} = [" + ", ".join(f"{v:.6g}" for v in values) + "]"
        pattern = re.compile(rf"^\s*{re.escape(key)}\s*=\s*\[[^\]]*\](\s*#.*)?$")
        hits = [i for i in range(start + 1, end) if pattern.match(lines[i])]
        if len(hits) != 1:
            raise ValueError(f"[admittance] {key}: expected one line, found {len(hits)}")
        lines[hits[0]] = text + "  # tuned"
    name = re.compile(r'^(\s*name\s*=\s*")([^"]*)(".*)$')
    for i, line in enumerate(lines):
        match = name.match(line)
        if match:
            if not match.group(2).endswith("_tuned"):
                lines[i] = f"{match.group(1)}{match.group(2)}_tuned{match.group(3)}"
            break
    header = [f"# {line}" if line else "#" for line in note.splitlines()]
    return "\n".join(header + lines) + "\n"


def tune_design(design: Design, controller: Any, out_path: str | Path | None = None, seeds: int | None = None,
                modulus_margin: float = 0.5, max_evaluations: int = 150, workers: int = 2, min_delay: int = 5,
                progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Tune, certify, validate and (when all holds and ``out_path`` is given) write the design.

    ``min_delay``: samples of wrench-measurement delay the tuned loop must tolerate; the search
    keeps its margins at every delay up to it and the LMI certificate (robust to the drift, at home)
    is required at every one of them.

    Returns
    -------
    dict
        ``accepted``, ``reason``, the gains (file units) before and after, the surrogate's and the
        campaign's suppression per cell, the certificates, timings, and ``written`` (path or None).
    """
    from .pipeline import certify_design  # noqa: PLC0415 (pipeline imports this module's users)

    say = progress or (lambda _m: None)
    sim = design.simulation
    seeds = sim.seeds if seeds is None else seeds
    period = sim.control_period
    time_s = np.arange(int(round(sim.duration / period)) + 1) * period
    asynchrony = np.stack([disturbance_draw(design, time_s, s)[0] for s in range(seeds)], axis=1)
    loops = axis_loops(controller, cylinder_physical_discrete(design.actuator, period), design.bushing.stiffness,
                       design.bushing.damping, period)
    start = AdmittanceGains.from_design(design)
    say(f"surrogate search on {seeds} asynchrony draws, margin {modulus_margin:g} at +-"
        f"{design.disturbances.drift.fraction:g} drift")
    result = tune_gains(loops, start, asynchrony, design.disturbances.drift.fraction, modulus_margin,
                        max_evaluations=max_evaluations, min_delay=min_delay, progress=say)
    tuned = with_gains(design, result.gains)
    say("certificates of the tuned gains (nominal, robust, passivity, along the motions)")
    certs = certify_design(tuned, controller, search_max_drift=False)
    if min_delay > 0:
        say(f"delay certificates of the tuned gains (robust, 1 .. {min_delay} samples)")
    workpiece = WorkpieceGeometry.from_design(design)
    parts = loop_parts_from_design(tuned, controller, workpiece.platform_poses(workpiece.home_pose)[1])
    certified_delay, delay_cert = (max_certified_delay(parts, design.disturbances.drift.fraction, limit=min_delay)
                                   if min_delay > 0 else (0, None))
    say("validation: the nine conditions on the nonlinear loop with the tuned gains")
    campaign = run_campaign(tuned, controller, seeds=seeds, workers=workers)
    cells = np.array([[row["suppression_percent"][c] for c in row["suppression_percent"]]
                      for row in campaign["conditions"]])
    worst_cells = np.array([[row["suppression_percent_worst"][c] for c in row["suppression_percent_worst"]]
                            for row in campaign["conditions"]])
    spec = design.acceptance.suppression * 100
    positioning = all(all(row["acceptance"][k]) for row in campaign["conditions"]
                      for k in ("position", "orientation", "leg_length"))
    reasons = []
    if not certs["certified"]:
        reasons.append(f"not certified: {certs['reason']}")
    if certified_delay < min_delay:
        reasons.append(f"delay certificate holds up to {certified_delay} samples, not {min_delay}: "
                       f"{delay_cert.reason if delay_cert else ''}")
    if cells.min() < spec:
        reasons.append(f"{int((cells < spec).sum())} of {cells.size} cells below {spec:g} % (lowest {cells.min():.2f} %)")
    if not positioning:
        reasons.append("positioning, orientation or leg-length spec missed in the validation campaign")
    written = None
    if not reasons and out_path is not None:
        stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d")
        note = (f"Admittance gains tuned by `hexalign tune` from {Path(str(design.source)).name} on {stamp}:\n"
                f"worst-seed surrogate suppression per axis {np.round(result.predicted_worst * 100, 2).tolist()} %,\n"
                f"certified robust to +-{design.disturbances.drift.fraction:g} drift, modulus margin "
                f"{modulus_margin:g} with up to {min_delay} samples of wrench delay; validated on {seeds} seeds x {len(campaign['conditions'])} conditions "
                f"(lowest cell {cells.min():.2f} %, worst seed {worst_cells.min():.2f} %).")
        text = tuned_design_text(Path(str(design.source)).read_text(encoding="utf-8"), result.gains, note)
        written = atomic_write_text(out_path, text)
        reloaded = load_design(written)
        for attr in ("mass", "damping", "stiffness"):
            if not np.allclose(getattr(reloaded.admittance, attr), getattr(result.gains, attr), rtol=1e-5):
                raise AssertionError(f"the written design does not load back to the tuned {attr}")
    return {
        "accepted": not reasons, "reason": "; ".join(reasons), "written": str(written) if written else None,
        "axes": list(AXES), "seeds": seeds, "modulus_margin": modulus_margin,
        "gains_start": _file_units(start), "gains_tuned": _file_units(result.gains),
        "gains_tuned_si": {attr: np.asarray(getattr(result.gains, attr)).tolist()
                           for attr in ("mass", "damping", "stiffness")},
        "surrogate_worst_percent_start": (result.predicted_worst_start * 100).tolist(),
        "surrogate_worst_percent_tuned": (result.predicted_worst * 100).tolist(),
        "sensitivity_peak": result.sensitivity_peak.tolist(), "spectral_radius": result.spectral_radius.tolist(),
        "evaluations": result.evaluations, "search_wall_s": result.wall_time,
        "certificates": {"certified": certs["certified"], "reason": certs["reason"],
                         "decay_rate": certs["decay_rate"], "drift": certs["drift"],
                         "along_motion_certified": sum(a["certified"] for a in certs["along_motion"]),
                         "along_motion_total": len(certs["along_motion"]),
                         "min_delay_samples": min_delay, "certified_delay_samples": certified_delay},
        "campaign_suppression_percent": cells.tolist(), "campaign_suppression_percent_worst": worst_cells.tolist(),
        "condition_ids": [row["id"] for row in campaign["conditions"]], "positioning_within_spec": positioning,
        "campaign_wall_s": campaign["wall_s"],
    }


def _file_units(gains: AdmittanceGains) -> dict[str, list[float]]:
    return {f"{name}_{unit}": (np.asarray(getattr(gains, attr))[part] / UNITS[unit]).tolist()
            for name, unit, attr, part in _KEYS}
