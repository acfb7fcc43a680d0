"""``hexalign tune``: certified admittance gains for a design, and the tuned design file.

Pipeline: the surrogate search of :func:`hexalign.synthesis.tuning.tune_gains` on the design's own
asynchrony draws; the certificates of :func:`hexalign.certify` on the tuned gains
(nominal, robust to the design's drift, passivity, and at poses along every target motion); the
nine-condition campaign on the nonlinear loop as validation of the surrogate and of the specs;
then the tuned design file, written only when everything holds.
"""

from __future__ import annotations

import dataclasses
import datetime
from dataclasses import dataclass
import re
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .design.schema import UNITS
from .design.spec import Design, load_design
from .models.actuator import cylinder_physical_discrete
from .synthesis.admittance import AdmittanceGains
from .synthesis.certificate import max_certified_delay
from .certification import CertificationResult, certify
from .position import discrete_controller
from .simulation import campaign as run_campaign
from .synthesis.tuning import AXES, TuningError, TuningResult, axis_loops, tune_gains
from .design.cell import Cell, admittance_gains, cell_of
from .plan import build_plan
from .verify.campaign import CampaignSummary, disturbance_draw
from .verify.files import JsonResult, atomic_write_text, keyed
from .synthesis.certificate import cell_loop_parts

__all__ = ["tune", "TuneResult", "tuned_design_text", "with_gains", "file_units"]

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


def _positioning(campaign: CampaignSummary) -> bool:
    return all(all(np.all(getattr(c.acceptance, k)) for k in ("position", "orientation", "leg_length"))
               for c in campaign.conditions)


@dataclass(frozen=True)
class TuneResult(JsonResult):
    """What :func:`tune` found and proved.

    Attributes
    ----------
    accepted : bool
        Certified (nominal, robust, passivity, along the motions, every delay up to
        ``min_delay``) and every validation cell within Table 1.
    reason : str
        Why not, when not.
    written : Path or None
        The tuned design file (only when accepted and asked for).
    gains_start, gains : AdmittanceGains
        The design's gains and the tuned ones (SI).
    search : TuningResult
        The surrogate search (predicted worst-seed suppression per axis, margins, evaluations).
    certification : CertificationResult
        The certificates of the tuned gains.
    certified_delay_samples : int
        The requirement checked: the largest wrench delay certified robust to the drift at home on the
        rigid-drive loop, searched up to ``min_delay`` only. The delay margin of the tuned loop is
        ``certification.max_delay_samples`` (multibody, nominal, beside ``stable_delay_samples``), the
        number ``hexalign certify`` gives for the tuned design.
    campaign : CampaignSummary
        The validation on the nonlinear loop with the tuned gains.
    """

    SCHEMA = "hexalign.tune/1"
    accepted: bool
    reason: str
    written: Path | None
    gains_start: AdmittanceGains
    gains: AdmittanceGains
    search: TuningResult
    certification: CertificationResult
    certified_delay_samples: int
    campaign: CampaignSummary
    seeds: int
    modulus_margin: float
    min_delay: int
    wall: float = 0.0

    @property
    def positioning_within_spec(self) -> bool:
        """Pose and leg-length cells of the validation campaign within Table 1."""
        return _positioning(self.campaign)

    def _payload(self) -> dict[str, Any]:
        certs = self.certification
        return {
            "accepted": self.accepted, "reason": self.reason, "written": str(self.written) if self.written else None,
            "axes": list(AXES), "seeds": self.seeds, "modulus_margin": self.modulus_margin,
            "gains_start": file_units(self.gains_start), "gains_tuned": file_units(self.gains),
            "gains_tuned_si": {attr: np.asarray(getattr(self.gains, attr)).tolist()
                               for attr in ("mass", "damping", "stiffness")},
            "surrogate_worst_percent_start": keyed(AXES, self.search.predicted_worst_start, 100.0),
            "surrogate_worst_percent_tuned": keyed(AXES, self.search.predicted_worst, 100.0),
            "sensitivity_peak": keyed(AXES, self.search.sensitivity_peak),
            "spectral_radius": keyed(AXES, self.search.spectral_radius),
            "evaluations": self.search.evaluations, "search_wall_s": self.search.wall_time,
            "certificates": {"certified": certs.certified, "reason": certs.reason, "covers": certs.covers,
                             "decay_rate": certs.decay_rate, "drift": certs.drift,
                             "along_motion_certified": sum(a.certified for a in certs.along_motion),
                             "along_motion_total": len(certs.along_motion),
                             "min_delay_samples": self.min_delay,
                             "certified_delay_samples": self.certified_delay_samples,
                             "delay_margin": {"fidelity": certs.fidelity, "certified_samples": certs.max_delay_samples,
                                              "stable_samples": certs.stable_delay_samples}},
            "campaign": self.campaign.to_dict(), "positioning_within_spec": self.positioning_within_spec,
            "wall_s": self.wall,
        }


def tune(design: Design, controller: Any = None, out_path: str | Path | None = None, seeds: int | None = None,
         modulus_margin: float = 0.5, max_evaluations: int = 150, workers: int = 2, min_delay: int = 5,
         delay_limit: int = 40, progress: Callable[[str], None] | None = None,
         cell: Cell | None = None) -> TuneResult:
    """Tune, certify, validate and (when all holds and ``out_path`` is given) write the design.

    Parameters
    ----------
    design : Design
    controller : control.StateSpace, optional
        Discrete per-leg position controller; synthesized from the design when omitted.
    out_path : str or Path, optional
        The tuned design file to write when accepted.
    seeds : int, optional
        Asynchrony draws of the search and of the validation (default: the design's).
    modulus_margin : float
        Least distance of each axis loop's Nyquist curve from -1, in (0, 1).
    max_evaluations : int
        Simplex evaluations per axis.
    workers : int
        Local processes of the validation campaign.
    min_delay : int
        Samples of wrench-measurement delay the tuned loop must tolerate; the search keeps its
        margins at every delay up to it and the LMI certificate (robust to the drift, at home) is
        required at every one of them.
    delay_limit : int
        Where the tuned loop's delay-margin search stops (samples; :func:`hexalign.certify`'s default;
        0 skips it).
    progress : callable, optional
        ``progress(message)`` at each step.
    cell : Cell, optional
        The design's cell as the calling command built it (built from ``design`` when omitted); the
        tuned loop is this cell with the tuned gains.

    Raises
    ------
    TuningError
        For a shared-impedance design (the surrogate models the secondary's loop alone).
    """
    import time  # noqa: PLC0415

    if design.admittance.shared:
        # how much of a held mismatch the primary takes: its spring in series with the secondary's
        k2, k1 = np.asarray(design.admittance.stiffness), np.asarray(design.admittance.primary[2])
        share = 100 * k2 / (k1 + k2)
        raise TuningError(f"tune: {design.source} uses shared impedance ([admittance] mode = \"shared\"); the tuning "
                          "surrogate models the secondary's axis loop alone, and here the primary's compliance takes "
                          f"{share.min():.0f}-{share.max():.0f} % of a held mismatch (K2 / (K1 + K2) over the axes), "
                          "so a surrogate without it would tune another loop; tune the primary-secondary twin "
                          "(mode = \"primary-secondary\") and certify the shared design (hexalign certify, either "
                          "fidelity)")
    begun = time.perf_counter()
    controller = discrete_controller(design) if controller is None else controller
    say = progress or (lambda _m: None)
    sim = design.simulation
    seeds = sim.seeds if seeds is None else seeds
    period = sim.control_period
    time_s = np.arange(int(round(sim.duration / period)) + 1) * period
    asynchrony = np.stack([disturbance_draw(build_plan(design), time_s, s)[0] for s in range(seeds)], axis=1)
    loops = axis_loops(controller, cylinder_physical_discrete(design.actuator, period), design.bushing.stiffness,
                       design.bushing.damping, period)
    start = admittance_gains(design)
    say(f"surrogate search on {seeds} asynchrony draws, margin {modulus_margin:g} at +-"
        f"{design.disturbances.drift.fraction:g} drift")
    result = tune_gains(loops, start, asynchrony, design.disturbances.drift.fraction, modulus_margin,
                        max_evaluations=max_evaluations, min_delay=min_delay, progress=say)
    tuned, tuned_cell = with_gains(design, result.gains), cell_of(design, cell).with_gains(result.gains)
    say("certificates of the tuned gains (nominal, robust, passivity, along the motions, the delay margin)")
    # the delay margin as hexalign certify finds it (multibody, nominal, every load): one number for this loop
    certs = certify(tuned, controller, max_drift=False, delay=delay_limit > 0, delay_limit=delay_limit,
                    cell=tuned_cell)
    if min_delay > 0:
        say(f"delay certificates of the tuned gains (robust, 1 .. {min_delay} samples)")
    parts = cell_loop_parts(tuned_cell, controller)
    certified_delay, delay_cert = (max_certified_delay(parts, design.disturbances.drift.fraction, limit=min_delay)
                                   if min_delay > 0 else (0, None))
    say("validation: the nine conditions on the nonlinear loop with the tuned gains")
    campaign = run_campaign(tuned, controller=controller, seeds=seeds, workers=workers, cell=tuned_cell)
    cells = campaign.suppression_cells() * 100
    worst_cells = campaign.suppression_cells(worst=True) * 100
    spec = design.acceptance.suppression * 100
    positioning = _positioning(campaign)
    reasons = []
    if not certs.certified:
        reasons.append(f"not certified: {certs.reason}")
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
                f"{modulus_margin:g} with up to {min_delay} samples of wrench delay; validated on {seeds} seeds x "
                f"{len(campaign.conditions)} conditions "
                f"(lowest cell {cells.min():.2f} %, worst seed {worst_cells.min():.2f} %).")
        text = tuned_design_text(Path(str(design.source)).read_text(encoding="utf-8"), result.gains, note)
        written = atomic_write_text(out_path, text)
        reloaded = load_design(written)
        for attr in ("mass", "damping", "stiffness"):
            if not np.allclose(getattr(reloaded.admittance, attr), getattr(result.gains, attr), rtol=1e-5):
                raise AssertionError(f"the written design does not load back to the tuned {attr}")
    return TuneResult(not reasons, "; ".join(reasons), written, start, result.gains, result, certs, certified_delay,
                      campaign, seeds, modulus_margin, min_delay, time.perf_counter() - begun)


def file_units(gains: AdmittanceGains) -> dict[str, list[float]]:
    """The gains as the six design-file keys (``mass_translation_N_s2_per_mm`` ...), file units."""
    return {f"{name}_{unit}": (np.asarray(getattr(gains, attr))[part] / UNITS[unit]).tolist()
            for name, unit, attr, part in _KEYS}
