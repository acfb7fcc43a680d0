"""A random fault campaign (``hexalign campaign --faults random:N``, docs/readings.md §39): N scenarios
drawn from one seed, each one run with admittance carrying one fault of a sensor channel, and the
survival table over them.

A scenario is: a kind of :data:`models.faults.CHANNEL_FAULT_KINDS` (uniform), its channel (the bushing;
or a platform and leg, uniform), its start (uniform over the motion: a stuck reading of a cell at rest
is the value it would read, and is not a fault the loop can or need see), its duration (log-uniform,
10 ms to 1 s), a drift's rate (log-uniform magnitude, 0.2 to 20 mm/s, either sign), the working
condition (uniform over the design's) and the disturbance draw (uniform over the design's seeds). The
runs of ``leg_force_*`` scenarios are driven by the leg-force observer (the only reader of that
channel); the others by the bushing.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

from ..models.errors import HexalignError
from ..models.faults import CHANNEL_FAULT_KINDS, LegChannelFault, SensorFault
from .campaign import CampaignError, CampaignPlan, run_specs, simulate_runs
from .faults import fault_entry
from .leg_faults import residual_threshold
from .files import JsonResult
from .loop import LoopError, LoopModel, RunRecord, RunSpec

__all__ = ["Scenario", "draw_scenarios", "scenario_specs", "FaultCampaign", "run_fault_campaign",
           "parse_faults_option", "DETECTION_WINDOW"]

DETECTION_WINDOW = 0.010
"""s: how soon after its start a dropout must be caught (issue 33's survival criterion)."""
DURATION_RANGE = (0.01, 1.0)       # s, log-uniform
DRIFT_RATE_RANGE = (2e-4, 2e-2)    # m/s, log-uniform magnitude
CHUNK = 24                         # runs simulated together (the loop's records are (N, runs, ...))


def parse_faults_option(text: str) -> int:
    """N of ``--faults random:N`` (N >= 1).

    Raises
    ------
    CampaignError
        Naming the option and what it takes.
    """
    kind, _, count = text.partition(":")
    if kind != "random" or not count.isdigit() or int(count) < 1:
        raise CampaignError(f"--faults takes random:N with N >= 1 scenarios (e.g. random:20), got {text!r}")
    return int(count)


@dataclass(frozen=True)
class Scenario:
    """One drawn scenario: its fault, the condition id and the disturbance draw (seed offset)."""

    fault: SensorFault | LegChannelFault
    condition: int
    seed: int

    @property
    def label(self) -> str:
        where = f"{self.fault.platform} {self.fault.leg}" if isinstance(self.fault, LegChannelFault) else "bushing"
        return f"{self.fault.kind} {where} @{self.fault.start:.3f}s c{self.condition}/s{self.seed}"


def draw_scenarios(plan: CampaignPlan, count: int, seed: int) -> list[Scenario]:
    """``count`` scenarios (module docstring) from ``seed``."""
    rng = np.random.default_rng(seed)
    first, last = 0.1 * plan.motion_time, 0.9 * plan.motion_time
    out = []
    for _ in range(count):
        kind = str(rng.choice(CHANNEL_FAULT_KINDS))
        start = float(np.round(rng.uniform(first, last) / plan.period) * plan.period)
        duration = float(np.exp(rng.uniform(*np.log(DURATION_RANGE))))
        condition = int(rng.choice(plan.condition_ids))
        draw = int(rng.integers(plan.seeds))
        if kind.startswith("leg_"):
            platform, leg = str(rng.choice(["primary", "secondary"])), int(rng.integers(1, 7))
            rate = (float(rng.choice([-1.0, 1.0]) * np.exp(rng.uniform(*np.log(DRIFT_RATE_RANGE))))
                    if kind == "leg_length_drift" else 0.0)
            fault: SensorFault | LegChannelFault = LegChannelFault(kind, start, platform, leg, duration, rate)
        else:
            fault = SensorFault(kind, start, duration)
        out.append(Scenario(fault, condition, draw))
    return out


def scenario_specs(plan: CampaignPlan, scenarios: list[Scenario]) -> list[RunSpec]:
    """The runs of the scenarios (with admittance), labelled :attr:`Scenario.label` (numbered)."""
    specs = []
    for i, sc in enumerate(scenarios):
        (spec,) = run_specs(plan, [sc.condition], 1, admittance=(True,), seed_offset=sc.seed)
        source = "legs" if sc.fault.kind.startswith("leg_force") else "bushing"
        specs.append(dataclasses.replace(spec, label=f"#{i + 1} {sc.label}", faults=(sc.fault,), force_source=source))
    return specs


def _matches(event: dict[str, Any], fault: SensorFault | LegChannelFault) -> bool:
    """Whether a detection names the fault's channel (and leg)."""
    if isinstance(fault, SensorFault):
        return "channel" not in event
    return (event.get("channel") == f"leg_{fault.channel}" and event.get("platform") == fault.platform
            and event.get("leg") == fault.leg)


def below_threshold(fault: SensorFault | LegChannelFault, threshold: float) -> bool:
    """Whether ``fault`` cannot be seen by the length monitor at all: a drift whose whole bias (rate times
    duration) stays below the monitor's ``threshold`` m (:func:`verify.leg_faults.residual_threshold`), so
    that the readings never depart from the model by more than a healthy leg's (its harm is bounded by the
    threshold too)."""
    return (isinstance(fault, LegChannelFault) and fault.kind == "leg_length_drift"
            and abs(fault.rate) * fault.duration < threshold)


def judge(scenario: Scenario, record: RunRecord | None, error: str = "", threshold: float = 0.0) -> dict[str, Any]:
    """One scenario's outcome (JSON-safe, SI): detected, latency (s), false alarms (detections of another
    channel or before the start), peak |F_in| and its ratio to the trip level, non-finite values, and
    whether the fault is below the length monitor's ``threshold`` m (:func:`below_threshold`)."""
    fault = scenario.fault
    entry = {"fault": fault_entry(fault), "condition": scenario.condition, "seed": scenario.seed,
             "below_threshold": below_threshold(fault, threshold)}
    if record is None:
        return entry | {"ended": error, "detected": False, "latency_s": None, "false_alarms": 0,
                        "internal_force_peak_N": None, "peak_over_limit": None, "non_finite": True}
    events = record.info["faults_detected"]
    hits = [e for e in events if _matches(e, fault) and e["detected_at_s"] >= fault.start - 1e-9]
    latency = min((e["detected_at_s"] - fault.start for e in hits), default=None)
    limit = record.info.get("internal_force_limit_N")
    peak = float(record.info["internal_force_peak_N"])
    finite = all(np.all(np.isfinite(s)) for s in (record.internal_force, record.compensation, record.workpiece_pose,
                                                  record.leg_error))
    return entry | {"ended": "", "detected": bool(hits), "latency_s": latency,
                    "false_alarms": len(events) - len(hits), "internal_force_peak_N": peak,
                    "peak_over_limit": peak / limit if limit else None, "non_finite": not finite,
                    "protective_stop": record.info.get("protective_stop")}


def _kind_row(kind: str, outcomes: list[dict[str, Any]]) -> dict[str, Any]:
    latencies = [o["latency_s"] for o in outcomes if o["latency_s"] is not None]
    ratios = [o["peak_over_limit"] for o in outcomes if o["peak_over_limit"] is not None]
    dropout = kind.endswith("dropout")
    return {"kind": kind, "runs": len(outcomes), "detected": sum(o["detected"] for o in outcomes),
            "below_threshold": sum(o["below_threshold"] and not o["detected"] for o in outcomes),
            "detected_within_10_ms": sum(o["latency_s"] is not None and o["latency_s"] <= DETECTION_WINDOW + 1e-9
                                         for o in outcomes) if dropout else None,
            "detection_latency_max_s": max(latencies, default=None),
            "peak_over_limit_max": max(ratios, default=None),
            "false_alarms": sum(o["false_alarms"] for o in outcomes),
            "non_finite": sum(o["non_finite"] for o in outcomes),
            "ended": sum(bool(o["ended"]) for o in outcomes)}


@dataclass(frozen=True)
class FaultCampaign(JsonResult):
    """The survival table of a random fault campaign (per kind) and every scenario's outcome."""

    SCHEMA = "hexalign.fault_campaign/1"
    fidelity: str
    seed: int
    wall: float
    rows: tuple[dict[str, Any], ...]
    scenarios: tuple[dict[str, Any], ...]

    @property
    def survived(self) -> bool:
        """No non-finite value, no run ended by an error, every fault detected (but a drift whose whole
        bias stays below the monitor's threshold, :func:`below_threshold`: no monitor can see it), no false
        alarm, no peak above 1.5x the trip level, every dropout caught within :data:`DETECTION_WINDOW`."""
        return all(r["non_finite"] == 0 and r["ended"] == 0 and r["detected"] + r["below_threshold"] == r["runs"]
                   and r["false_alarms"] == 0 and (r["peak_over_limit_max"] or 0.0) <= 1.5
                   and r["detected_within_10_ms"] in (None, r["runs"]) for r in self.rows)

    def _payload(self) -> dict[str, Any]:
        return {"fidelity": self.fidelity, "seed": self.seed, "runs": len(self.scenarios), "wall_s": self.wall,
                "survived": self.survived, "kinds": list(self.rows), "scenarios": list(self.scenarios)}

    def lines(self) -> list[str]:
        """The survival table as text (ms, x the trip level)."""
        out = [f"fault campaign: {len(self.scenarios)} scenarios ({self.fidelity}, seed {self.seed}) in "
               f"{self.wall:.1f} s: {'survived' if self.survived else 'NOT survived'}",
               f"  {'kind':<22} {'runs':>4} {'detected':>8} {'unseeable':>9} {'<=10ms':>6} {'latency max ms':>14} "
               f"{'peak/trip max':>13} {'false alarms':>12} {'non-finite':>10} {'ended':>5}"]
        for r in self.rows:
            lat = "-" if r["detection_latency_max_s"] is None else f"{r['detection_latency_max_s'] * 1e3:.0f}"
            ratio = "-" if r["peak_over_limit_max"] is None else f"{r['peak_over_limit_max']:.2f}"
            within = "-" if r["detected_within_10_ms"] is None else str(r["detected_within_10_ms"])
            out.append(f"  {r['kind']:<22} {r['runs']:>4} {r['detected']:>8} {r['below_threshold']:>9} {within:>6} "
                       f"{lat:>14} {ratio:>13} "
                       f"{r['false_alarms']:>12} {r['non_finite']:>10} {r['ended']:>5}")
        return out


def run_fault_campaign(model: LoopModel, plan: CampaignPlan, count: int, seed: int, fidelity: str | None = None,
                       workers: int = 1, progress: Callable[[str], None] | None = None) -> FaultCampaign:
    """Draw ``count`` scenarios from ``seed`` (:func:`draw_scenarios`), run them on ``fidelity`` (default
    the plan's) in ``workers`` processes and return the survival table.

    Raises
    ------
    CampaignError
        ``count`` < 1 or an unknown fidelity.
    """
    if count < 1:
        raise CampaignError(f"--faults random:N needs N >= 1, got {count}")
    fidelity = fidelity or plan.fidelity
    threshold = residual_threshold(model.leg_sensor.second_noise, fidelity)
    started = time.perf_counter()
    scenarios = draw_scenarios(plan, count, seed)
    specs = scenario_specs(plan, scenarios)
    outcomes: list[dict[str, Any]] = []
    for i in range(0, len(specs), CHUNK):
        chunk, drawn = specs[i:i + CHUNK], scenarios[i:i + CHUNK]
        try:
            records = simulate_runs(model, chunk, workers, None, fidelity)
            outcomes += [judge(sc, rec, threshold=threshold) for sc, rec in zip(drawn, records)]
        except (LoopError, HexalignError):       # one run ended the batch: each on its own, to name it
            for sc, spec in zip(drawn, chunk):
                try:
                    (rec,) = simulate_runs(model, [spec], 1, None, fidelity)
                    outcomes.append(judge(sc, rec, threshold=threshold))
                except (LoopError, HexalignError) as exc:
                    outcomes.append(judge(sc, None, str(exc), threshold))
        if progress:
            progress(f"{len(outcomes)}/{len(specs)} fault scenarios")
    rows = tuple(_kind_row(kind, [o for o in outcomes if o["fault"]["kind"] == kind])
                 for kind in CHANNEL_FAULT_KINDS if any(o["fault"]["kind"] == kind for o in outcomes))
    return FaultCampaign(fidelity, seed, time.perf_counter() - started, rows, tuple(outcomes))
