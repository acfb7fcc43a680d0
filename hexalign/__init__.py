"""hexalign: controller-design workbench for cooperative posture adjustment with two Stewart platforms.

The public API (numbers in SI; python-control systems in and out; results are frozen dataclasses
with ``.to_json()``)::

    import hexalign
    design = hexalign.load_design()                  # the paper's design, or a path to a TOML file
    syn = hexalign.synthesize(design)                # .controller, .discrete (StateSpace), .gamma_opt
    cert = hexalign.certify(design, syn.discrete)    # .certified, .decay_rate, .reason, .loads (multibody)
    smap = hexalign.stability_map(design)            # the multibody certificate over screw stiffness x load
    run = hexalign.simulate(design, condition=6)     # .condition (ConditionSummary), .records
    camp = hexalign.campaign(design, seeds=2)        # .conditions, .accepted
    sw = hexalign.sweep(None, ["loads.heavy.mass_kg=1200,1400"], "out/sweep")   # .rows, .table(), report.html
    tuned = hexalign.tune(design, out_path="tuned.toml")
    rep = hexalign.reproduce(design, "out")          # results.json, report.md/.html, figures
    run.traces, run.to_parquet("run.parquet")        # the runs' time series as columns, as a file
    fit = hexalign.identify(design, "steps.csv", out="identified.toml")   # eq. (16) from a measured log
    check = hexalign.replay(design, "run.parquet")   # logged commands drive the model: per-channel misfit

Importing ``hexalign`` is cheap: each name loads its stack (CasADi, Pinocchio, cvxpy) on first use.
"""

from __future__ import annotations

import os

# hexalign's matrices are small (12 to a few hundred rows) and its batches run in one process per
# core: OpenBLAS's threads only contend there (a multibody step measured 6x slower with two busy
# processes). Set before numpy loads; an explicit setting of the user's is kept.
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

from importlib import import_module  # noqa: E402
from typing import Any

__all__ = ["load_design", "synthesize", "certify", "stability_map", "simulate", "campaign", "tune", "reproduce",
           "Design", "SynthesisResult", "CertificationResult", "StabilityMap", "SimulationResult", "CampaignSummary",
           "ConditionSummary", "RunSummary", "TuneResult", "ReproduceResult", "HexalignError",
           "identify", "replay", "read_trace", "Traces", "IdentifyResult", "ReplayResult", "sweep", "SweepResult"]

# public name -> module that defines it (relative to this package)
_WHERE = {
    "load_design": ".design.spec", "Design": ".design.spec",
    "synthesize": ".position", "SynthesisResult": ".position",
    "stability_map": ".stability", "StabilityMap": ".stability",
    "certify": ".certification", "CertificationResult": ".certification",
    "simulate": ".simulation", "campaign": ".simulation", "SimulationResult": ".simulation",
    "CampaignSummary": ".verify.campaign", "ConditionSummary": ".verify.campaign", "RunSummary": ".verify.campaign",
    "tune": ".tuning", "TuneResult": ".tuning",
    "reproduce": ".pipeline", "ReproduceResult": ".results",
    "HexalignError": ".models.errors",
    "identify": ".identification", "IdentifyResult": ".identification",
    "replay": ".replay_log", "ReplayResult": ".replay_log",
    "read_trace": ".traces", "Traces": ".traces",
    "sweep": ".sweep", "SweepResult": ".sweep",
}


def __getattr__(name: str) -> Any:
    if name not in _WHERE:
        raise AttributeError(f"module 'hexalign' has no attribute {name!r}")
    value = getattr(import_module(_WHERE[name], __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))
