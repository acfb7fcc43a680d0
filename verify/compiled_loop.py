"""The loop of :func:`verify.loop.simulate` compiled, on both plants: every period of a run in one C call.

One control period is the period map of :mod:`verify.period` (the blocks of :mod:`verify.blocks`
wired once: the plant's block, the channel's delay, F_in, the wrench prediction, the admittances of
both modes with the run's drift, the commands with the software limit, the per-leg controllers, the
event flags), the same map whose Jacobian the multibody certificate takes; as one CasADi function,
:class:`models.batched.ChainedFunction` runs it period after period, for every run of the batch, in
generated C (one call per batch). The numpy loop of :mod:`verify.loop`, written separately, stays the
reference this one is tested against (tests/verify/test_compiled_loop.py).

What it covers, and what it leaves to the reference (:func:`compiled_refusal` says why). A run takes
this path when its model and spec have nothing the chain does not model: the rigid-drive or multibody
plant, the bushing or the leg-force observer as the force source (the observer-driven runs of a batch
through a map of their own: the legs' channel with its filter and delay, the observer, the runs'
multiplicative force noise drawn outside it as an input sequence), filtered and delayed channels,
every stroke policy; both admittance modes, the wrench prediction, the sensors' noise and the faults
of every channel, the design's and each run's own (one at a time per channel and leg; noise drawn and
faults tabulated outside the map as the reference draws and injects them, :mod:`verify.fault_inputs`),
the bushing channel's monitor that holds the compensation, the legs' length monitor whose prediction
the controllers read where it refuses a reading (:class:`verify.blocks.LegLengthMonitorBlock`; its
detections rebuilt from the per-period flags the chain exposes), and jammed drives. Rigid-drive runs
with no noise, no fault of the legs' length channels and no jam run on the map without the length
monitor, which the reference's monitor provably never refuses there (:mod:`verify.unmonitored`; a run
whose premises failed, a frozen reading or a watched leg on a stop, runs again on the map with it). Each
platform has its own geometry in the chain (the design's calibrated legs, :class:`verify.model.LoopModel`),
so a calibrated cell runs here too. A run whose protective stop trips (on its force, judged over the channel's delay, or blind to it longer
than :data:`verify.leg_faults.BLIND_LIMIT`; bushing- or observer-driven) runs in two passes
(docs/readings.md §48): the chain finds the trip's sample, then runs the run again on the map with the
stop's reaction (:mod:`verify.blocks.stop`: the admittances held, q_c dropped, the secondary following
the primary), its plans tabulated along the path clock's ramp. The event-driven parts of the loop are
then checked after the chain: a run whose FK (the plant's, the observer's or the follower's) missed its
tolerance or left its assembly mode, whose state is not finite, whose second pass did not trip where
the first did, or that trips under the ``record`` or ``stop`` stroke policy, is run again by the
reference loop (which stops, reports or reacts as it always does); so is an observer-driven run whose
force reading the legs' monitor would have refused (the reference then drives the admittance from the
bushing). So every record is the one the reference would have made, to round-off.
"""

from __future__ import annotations

import dataclasses
import functools
import inspect
import sys
import threading
import time as _time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Any

import casadi as ca
import numpy as np

from ..models.batched import ChainedFunction
from ..models.fingerprint import fingerprint
from .endstops import END_STOP, EndStopLog, stroke_message
from .model import LoopModel, RunSpec
from .record import RunRecord
from ..models.symbolic_kinematics import FK_TOLERANCE
from .blocks import (ChannelMonitorBlock, FollowPrimary, LegForceObserverBlock, LegLengthMonitorBlock,
                     MultibodyPlantBlock, RigidDrivePlantBlock, coefficients_of_gains)
from .faults import FROZEN_SAMPLES, fault_entry, jammed_drives
from .fault_inputs import fault_inputs, noise_inputs, overlap_refusal
from .leg_faults import BLIND_LIMIT, LENGTH_WHY, departure_watched, length_events, residual_threshold
from .protective import REACTION, blind_reason, force_reason
from .unmonitored import monitor_idle, premises_hold
from .period import LoopDefinition, loop_map
from .blocks.base import Block
from .chain_parameters import parameter_values, skeleton
from .wire import PeriodMap
from .reduced_plant import static_servo_forces

__all__ = ["compiled_eligible", "compiled_refusal", "simulate_compiled", "chain_key", "period_map", "INPUT_FIELDS",
           "multibody_initial_state"]

_CACHE: dict[str, ChainedFunction] = {}
_CACHE_LOCK = threading.Lock()
_CSE = {"cse": True}
"""Common subexpressions eliminated in the generated steps (the rigid period: 22k -> 12k operations)."""
_CHUNK = 16
"""Runs whose inputs are built and chained together (bounds the input arrays to ~35 MB)."""

FIDELITIES = ("rigid-drive", "multibody")
"""The plants the period map has a block for (``multibody`` in pose coordinates; the Pinocchio assembly
has none): the keys of ``_PLANT_BLOCKS``, names of :data:`models.fidelities.SIMULATED`."""


def compiled_eligible(model: LoopModel, runs: list[RunSpec], fidelity: str = "rigid-drive") -> bool:
    """Whether the model and all ``runs`` are within what the compiled chain models (module docstring)."""
    return not compiled_refusal(model, runs, fidelity)


def compiled_refusal(model: LoopModel, runs: list[RunSpec], fidelity: str = "rigid-drive") -> str:
    """Why the compiled chain does not cover the model and ``runs`` ("" when it does)."""
    if fidelity not in FIDELITIES:
        return f"the {fidelity} plant has no compiled step"
    if fidelity == "multibody" and (model.actuator is None or model.masses is None):
        return "the loop model has no servo or masses for the multibody plant"
    for run in runs:
        refusal = overlap_refusal(tuple(model.faults) + tuple(run.faults))
        if refusal:
            return refusal
    return ""


def observed(run: RunSpec) -> bool:
    """Whether the leg-force observer drives ``run``'s admittance (as the reference loop decides it)."""
    return run.force_source == "legs" and run.admittance


_EXPOSED = ["plant.workpiece", "controllers.err", "plant.f_mea", "synced.f_in", "admittance.position", "plant.force",
            "plant.p2", "commands.cmd_raw", "plant.held", "plant.residual", "plant.same_mode", "monitor.valid",
            "monitor.finite", "monitor.trip"]
"""The chain's outputs per period, as ``block.port`` of the period map."""

_LENGTHS_EXPOSED = ["lengths.flags"]
"""Exposed too by the map with the length monitor: its per-period flags (the detections)."""

_STROKE_EXPOSED = ["commands.cmd", "plant.actual"]
"""Exposed too under the ``stop`` and ``record`` stroke policies: the commands and extensions their
events are judged on (24 numbers a period and run: 110 MB over the 144-run campaign, so not otherwise)."""


_OBSERVER_EXPOSED = ["observer.wrench", "observer.resultant", "observer.residual", "observer.same_mode",
                     "observer.refused", "deviation.z"]
"""Exposed too by the chain of the observer-driven runs: the estimate and the resultant (the records'),
the observer's checks, and the bushing deviation z (the protective stop's prediction over the delay)."""


_STOP_EXPOSED = ["followed.sent_raw", "follower.fk_residual", "follower.fk_mode", "synced.drive"]
"""Exposed too by the map of the runs that trip (the second pass, docs/readings.md §48): the commands sent
before the limit, the follower's FK checks and the drive the protective stop judges."""

_READINGS_KEPT = ("monitor.last", "faults.held", "lengths.last", "lengths_read.held", "observer.forces",
                  "observer.force_held")
"""The map's states that keep a reading (NaN in a dropout), not a dynamic state of the loop."""


def _exposed(model: LoopModel, legs: bool = False, lengths: bool = True, stop: bool = False) -> list[str]:
    """The chain's outputs for ``model`` (:data:`_EXPOSED`, with :data:`_STROKE_EXPOSED` where its policy needs
    them, and :data:`_OBSERVER_EXPOSED` for the observer-driven runs' chain); with ``lengths`` the length
    monitor's flags, without the extensions the check of :func:`verify.unmonitored.premises_hold` reads;
    with ``stop`` (the map of the runs that trip) :data:`_STOP_EXPOSED`. The bushing-driven runs of a
    model with a delayed channel show the drive and z, from which the trip's prediction over the
    delay is judged (:func:`_first_trip`)."""
    stroke = model.stroke_overrun != END_STOP
    # not on whether the model is guarded: the force limit is a parameter of the chain, out of its key
    # (verify.chain_parameters), so what the chain shows may depend only on its key's fields
    delayed = not legs and model.bushing_sensor.delay_samples > 0
    return (_EXPOSED + (_STROKE_EXPOSED if stroke else []) + (_OBSERVER_EXPOSED if legs else [])
            + (_LENGTHS_EXPOSED if lengths else [] if stroke else ["plant.actual"])
            + (_STOP_EXPOSED if stop else ["synced.drive"] if delayed else []) + (["deviation.z"] if delayed else []))

_PLANT_BLOCKS = {"rigid-drive": RigidDrivePlantBlock, "multibody": functools.partial(MultibodyPlantBlock, parametric=True)}
"""The plant blocks of the chain, reading the model's parameters as inputs (:mod:`verify.chain_parameters`)."""


def definition(model: LoopModel, legs: bool = False, parameters: bool = False, stop: bool = False) -> LoopDefinition:
    """The loop's wiring of ``model`` (:class:`verify.period.LoopDefinition`), the bushing channel driving,
    or with ``legs`` the legs' channel through the leg-force observer (:class:`verify.blocks.LegForceObserverBlock`);
    with ``parameters`` the stroke window and the prediction's stiffness as the map's inputs (the chain's);
    with ``stop``, the protective stop's reaction (the follower, :class:`verify.blocks.FollowPrimary`)."""
    g1, g2 = model.geometries
    observer = LegForceObserverBlock(g1, g2, model.workpiece, model.masses, model.period) if legs else None
    return LoopDefinition(model.geometry, model.secondary_geometry, tuple(model.controller),
                          (model.leg_sensor if legs else model.bushing_sensor).delay_samples,
                          model.workpiece.bushing_attachment if model.shared else None,
                          np.asarray(model.bushing_stiffness, float) if model.wrench_prediction else None,
                          model.prediction_horizon, observer, drive_blocks=tuple(model.drive_blocks),
                          stroke_limit=model.stroke_overrun == END_STOP, parameters=parameters,
                          follower=FollowPrimary(g1, model.workpiece, np.asarray(model.bushing_stiffness, float),
                                                 model.cylinder, model.period, parametric=parameters) if stop else None)


_MAPS: dict[str, PeriodMap] = {}


def period_map(model: LoopModel, fidelity: str, legs: bool = False, lengths: bool = True,
               stop: bool = False) -> PeriodMap:
    """The period map the chain runs on ``fidelity``: :func:`verify.period.loop_map` around the
    plant's block, with the event flags (one per :func:`chain_key`; the plant's functions are built
    only when the step is written); with ``legs``, of the runs the leg-force observer drives; without
    ``lengths``, without the legs' length monitor and their readings' noise and faults (the controllers
    read the extensions: :mod:`verify.unmonitored` says when); with ``stop`` (and ``lengths``), of the runs
    that trip, the protective stop's reaction in it (docs/readings.md §48). Written from the model's
    :func:`verify.chain_parameters.skeleton`: its parameters are the map's inputs (NaN in the code)."""
    key = chain_key(model, fidelity, legs, lengths, stop)
    if key not in _MAPS:
        skel = skeleton(model, fidelity)
        monitor = ChannelMonitorBlock(skel.period, skel.internal_force_limit, parametric=True)
        judge = (LegLengthMonitorBlock(skel.cylinder, residual_threshold(skel.leg_sensor.second_noise, fidelity),
                                       parametric=True) if lengths else None)
        _MAPS[key] = loop_map(_PLANT_BLOCKS[fidelity](skel, legs=legs),
                              dataclasses.replace(definition(skel, legs, parameters=True, stop=stop),
                                                  length_monitor=judge),
                              monitor)
    return _MAPS[key]


def _period_function(model: LoopModel, fidelity: str, legs: bool = False, lengths: bool = True,
                     stop: bool = False) -> ca.Function:
    """One period of one run on ``fidelity``: (state, inputs of the period) -> (state, outputs of the
    period). SX (inlined) on rigid drives, MX on multibody (its substeps stay calls of one generated step)."""
    sym = ca.SX if fidelity == "rigid-drive" else ca.MX
    name = (f"hx_loop_period_{fidelity.replace('-', '_')}{'_legs' if legs else ''}{'' if lengths else '_unmonitored'}"
            f"{'_stop' if stop else ''}")
    return period_map(model, fidelity, legs, lengths, stop).function(name, _exposed(model, legs, lengths, stop),
                                                                     _CSE if sym is ca.SX else {}, sym)


INPUT_FIELDS = frozenset({"gains", "faults"})
"""The :class:`LoopModel` fields the chain reads as inputs, not as code (the admittance blocks of the
drift schedule are built from ``gains`` for every run; the faults' effect at each sample is a table of
inputs): left out of its key, with the parameters of :mod:`verify.chain_parameters` (at NaN in it)."""


def chain_key(model: LoopModel, fidelity: str, legs: bool = False, lengths: bool = True, stop: bool = False) -> str:
    """The key of ``model``'s chain on ``fidelity`` (with ``legs``: of the observer-driven runs; without
    ``lengths``: of the map without the length monitor; with ``stop``: of the map with the protective stop's
    reaction, the second pass of the runs that trip): a
    fingerprint of every field of the model (:func:`models.fingerprint.fingerprint`, recursively
    through its dataclasses) but :data:`INPUT_FIELDS`, the parameters at NaN (:func:`verify.chain_parameters.skeleton`,
    which the chain is written from). A field added to :class:`LoopModel` is in the key by construction."""
    skel = skeleton(model, fidelity)
    fields = {f.name: getattr(skel, f.name) for f in dataclasses.fields(skel) if f.name not in INPUT_FIELDS}
    # a user's blocks: their parameters (fields) and the code of their classes
    sources = [inspect.getsource(type(b)) for b in model.drive_blocks if isinstance(b, Block)]
    return fingerprint("chain", fidelity, fields, sources, *(("legs",) if legs else ()),
                       *(() if lengths else ("unmonitored",)), *(("stop",) if stop else ()))


class VirtualMachineChain:
    """The period map chained over the periods in CasADi's virtual machine (``Function.mapaccum``):
    no C compiler needed, the same step as the compiled chain, several times slower. Called as
    :class:`models.batched.ChainedFunction`."""

    def __init__(self, step: ca.Function) -> None:
        self.step = step
        self.state_size, self.input_size, self.output_size = step.nnz_in(0), step.nnz_in(1), step.nnz_out(1)
        self._accumulated: dict[int, ca.Function] = {}

    def __call__(self, state0: np.ndarray, inputs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        runs, periods = inputs.shape[:2]
        if periods not in self._accumulated:
            self._accumulated[periods] = self.step.mapaccum("hx_loop_accumulated", periods)
        acc = self._accumulated[periods]
        outputs, final = np.empty((runs, periods, self.output_size)), np.empty((runs, self.state_size))
        for r in range(runs):
            states, outs = acc(state0[r], inputs[r].T)
            outputs[r] = np.asarray(outs).T
            final[r] = np.asarray(states)[:, -1]
        return outputs, final


_VM_CACHE: dict[str, VirtualMachineChain] = {}


def _vm_chain(model: LoopModel, fidelity: str, legs: bool = False, lengths: bool = True,
              stop: bool = False) -> VirtualMachineChain:
    """The period map of ``model`` on ``fidelity`` in CasADi's virtual machine, built once per key."""
    key = chain_key(model, fidelity, legs, lengths, stop)
    with _CACHE_LOCK:
        if key not in _VM_CACHE:
            _VM_CACHE[key] = VirtualMachineChain(_period_function(model, fidelity, legs, lengths, stop))
        return _VM_CACHE[key]


def _chain(model: LoopModel, fidelity: str, legs: bool = False, lengths: bool = True,
           stop: bool = False) -> ChainedFunction:
    """The compiled chain of ``model`` on ``fidelity``, built once per :func:`chain_key`."""
    key = chain_key(model, fidelity, legs, lengths, stop)
    with _CACHE_LOCK:                        # one build per key, whichever thread asks first
        if key not in _CACHE:
            _CACHE[key] = _build_chain(model, fidelity, key, legs, lengths, stop)
        return _CACHE[key]


def _build_chain(model: LoopModel, fidelity: str, key: str, legs: bool = False, lengths: bool = True,
                 stop: bool = False) -> ChainedFunction:
    """The chain looked up on disk by ``key`` and the source of the code that writes it, else built."""
    # the step is fixed by these parameters and by the code that writes it
    from ..models import actuator as actuator_model, dynamics, geometry, observer, pose_dynamics  # noqa: PLC0415
    from ..models import fingerprint as fingerprints, matrix_exponential, sensors, symbolic_kinematics  # noqa: PLC0415
    from ..models import zoh  # noqa: PLC0415  (the ZOH samplings of the cylinder and the admittance)
    from ..synthesis import admittance, compensation  # noqa: PLC0415
    from . import faults, follow, period, reduced_plant, rigid_observation, wire  # noqa: PLC0415
    from . import chain_parameters, leg_faults  # noqa: PLC0415
    from .blocks import admittance as admittance_block, base, channel, control, legs as legs_block, plants  # noqa: PLC0415
    from .blocks import observer as observer_block, stop as stop_block  # noqa: PLC0415

    modules = (sys.modules[__name__], rigid_observation, reduced_plant, pose_dynamics, symbolic_kinematics,
               dynamics, actuator_model, geometry, faults, period, wire, base, channel, control, plants,
               admittance_block, admittance, compensation, observer, observer_block, sensors, leg_faults, legs_block,
               chain_parameters, matrix_exponential, fingerprints, zoh, follow, stop_block)
    code = b"".join(Path(m.__file__).read_bytes() for m in modules)
    return ChainedFunction.cached(key.encode() + code, lambda: _period_function(model, fidelity, legs, lengths, stop))


def _detections(valid: np.ndarray, finite: np.ndarray, period: float) -> list[dict[str, Any]]:
    """The monitor's detections (as :class:`verify.faults.ChannelMonitor` records them) from the
    per-sample validity (N,) and finiteness (N,) of the reading."""
    events: list[dict[str, Any]] = []
    valid = np.asarray(valid, dtype=bool)
    for k in np.flatnonzero(valid != np.concatenate([[True], valid[:-1]])).tolist():   # where it changes
        if not valid[k]:
            what = "non-finite reading (dropout)" if not finite[k] else f"frozen reading ({FROZEN_SAMPLES} equal samples)"
            events.append({"detected": what, "detected_at_s": k * period, "cleared_at_s": None,
                           "reaction": "admittance compensation held"})
        else:
            events[-1]["cleared_at_s"] = k * period
    return events


def _length_detections(flags: np.ndarray, period: float) -> list[dict[str, Any]]:
    """The length monitor's detections (as :class:`verify.leg_faults.LegLengthMonitor` records them) from
    the per-sample flags (N, 3) of :class:`verify.blocks.LegLengthMonitorBlock`: the legs invalid, of those
    the non-finite and the frozen, 12 bits each."""
    log = length_events(1, period)
    bits = flags.astype(np.int64)
    legs = np.arange(12)
    for k in np.flatnonzero(np.diff(bits[:, 0], prepend=0) != 0):       # the samples where the invalid legs change
        invalid, nonfinite, frozen = (((bits[k, j] >> legs) & 1).astype(bool) for j in range(3))
        why = np.where(nonfinite, LENGTH_WHY[0], np.where(frozen, LENGTH_WHY[1], LENGTH_WHY[2]))
        log.record(int(k), invalid[None], why[None])
    return log.events[0]


def multibody_initial_state(model: LoopModel, p1: np.ndarray, p2: np.ndarray, load_mass: np.ndarray) -> dict[str, np.ndarray]:
    """The multibody plant block's states at the start of runs (``"plant.<state>"`` -> (R, size); states
    not named start at zero): at rest at the start poses ``p1``, ``p2`` (R, 6), motor sides at zero, the
    servos' static feedforward for the workpiece's ``load_mass`` (R,) kg."""
    nr = p1.shape[0]
    return {"plant.x": np.concatenate([p1, p2, np.zeros((nr, 12))], axis=1),
            "plant.ff": static_servo_forces(model, p1, p2, load_mass), "plant.load": np.asarray(load_mass, float)[:, None]}


def _stroke_events(geometry: Any, cmd: np.ndarray, ext: np.ndarray, time: np.ndarray, label: str) -> tuple[int, str]:
    """Under ``stroke_overrun = "record"``: how many leg-samples of one run's commands ``cmd`` and measured
    extensions ``ext`` (N, 12), m, lie outside the stroke window, and the reference loop's message for the
    first of them (:func:`verify.endstops.stroke_message`; at a sample the commands are judged before the
    extensions, legs in order), "" when none."""
    outside = [(v < geometry.stroke_min) | (v > geometry.stroke_max) for v in (cmd, ext)]
    count = int(outside[0].sum() + outside[1].sum())
    if not count:
        return 0, ""
    k = int(np.flatnonzero(outside[0].any(axis=1) | outside[1].any(axis=1))[0])
    which = 0 if outside[0][k].any() else 1
    leg = int(np.flatnonzero(outside[which][k])[0])
    value = (cmd, ext)[which][k, leg]
    return count, stroke_message(geometry, label, float(time[k]), ("the commanded extension", "the extension")[which],
                                 leg, float(value))


def simulate_compiled(model: LoopModel, runs: list[RunSpec], plan: dict[str, np.ndarray],
                      threads: int = 1, started: float | None = None,
                      fidelity: str = "rigid-drive", machine: str = "compiled") -> tuple[list[Any], list[int]]:
    """The runs through the compiled chain (see the module docstring).

    ``plan`` holds the loop's precomputed plans (``l1_cmd``, ``p2_cmd_plan``, ``f_sync``: (N, R, d)) and
    the start poses ``p1``, ``p2`` (R, 6). The chunks of runs go to ``threads`` threads (the chain
    runs in C without the GIL). Returns the records of the runs that passed the checks (None for the
    others) and the indices of the runs the reference loop must redo. The records' wall time counts
    from ``started`` (a ``time.perf_counter()``; default: now), so that it can include the planning.
    ``machine``: ``compiled`` (generated C) or ``casadi`` (the same map in CasADi's virtual machine).
    The runs the leg-force observer drives go through their own map (:func:`period_map` with ``legs``).
    """
    start = _time.perf_counter() if started is None else started
    records: list[Any] = [None] * len(runs)
    redo: list[int] = []
    for legs in (False, True):
        which = [r for r, run in enumerate(runs) if observed(run) == legs]
        if not which:
            continue
        part = plan if len(which) == len(runs) else _plan_of(plan, which)     # no copy when it is every run
        got, again = _simulate_group(model, [runs[r] for r in which], part, threads, start, fidelity, machine, legs,
                                     len(runs))
        for i, r in enumerate(which):
            records[r] = got[i]
        redo += [which[i] for i in again]
    return records, sorted(redo)


def _plan_of(plan: dict[str, np.ndarray], which: list[int]) -> dict[str, np.ndarray]:
    """The plans of the runs ``which`` (indices into the plan's runs)."""
    return {k: (v if k == "time" else v[which] if k in ("p1", "p2") else v[:, which]) for k, v in plan.items()}


def _observer_noise(run: RunSpec, n: int) -> np.ndarray:
    """The factors (N, 12) ``1 + sigma n`` of an observer-driven run's force readings, drawn as the
    reference loop draws them: from ``np.random.default_rng(run.sensor_seed)``, 12 a period, in order."""
    return 1.0 + run.sensor_noise * np.random.default_rng(run.sensor_seed).standard_normal((n, 12))


def _judged(model: LoopModel, drive: np.ndarray, z: np.ndarray, delay: int) -> np.ndarray:
    """What the reference's protective stop judges: the ``drive`` (N, 6, reading - F_sync) predicted over
    the channel's ``delay`` (samples) by the bushing deviation ``z`` (N, 6) the compensation commanded
    (docs/readings.md §38; z = 0 before the first sample)."""
    before = np.concatenate([np.zeros((delay, 6)), z])[:z.shape[0]]
    return drive - np.asarray(model.bushing_stiffness, float) * (z - before)


def _first_trip(model: LoopModel, out: dict[str, np.ndarray], r: int, delay: int,
                drive: np.ndarray | None = None) -> tuple[int, str] | None:
    """The sample at which the reference's protective stop trips run ``r`` with admittance, and why (the
    reason only where the map showed the drive, else ""); None when it does not trip. It trips at the
    first sample whose valid reading (predicted over the channel's ``delay``) has a force above the
    limit, or, driven by the bushing, whose reading has been refused for longer than
    :data:`verify.leg_faults.BLIND_LIMIT` (docs/readings.md §39), the force judged first. ``drive`` (N, 6):
    an observer-driven run's (estimate - F_sync; its reading always valid to the stop, and never blind:
    a refused leg force sends the run to the reference)."""
    limit = model.internal_force_limit
    legs = drive is not None
    valid = np.ones(out["valid"].shape[1], bool) if legs else out["valid"][r, :, 0] > 0.5
    if legs or "drive" in out:
        drive = out["drive"][r] if drive is None else drive
        magnitude = np.linalg.norm((_judged(model, drive, out["z"][r], delay) if delay else drive)[:, :3], axis=1)
        over = valid & (magnitude > limit)
    else:
        magnitude, over = None, out["trip"][r, :, 0] > 0.5
    samples = np.arange(valid.size)
    blind = samples - np.maximum.accumulate(np.where(valid, samples, -1))      # samples refused so far
    blind_over = blind * model.period > BLIND_LIMIT + 1e-9
    firsts = [int(np.argmax(f)) if np.any(f) else valid.size for f in (over, blind_over)]
    k = min(firsts)
    if k == valid.size:
        return None
    if firsts[0] == k:
        return k, "" if magnitude is None else force_reason(magnitude[k], limit)
    return k, blind_reason(blind[k] * model.period)


def _path_clock(n: int, trip: int, period: float, stop_time: float) -> tuple[np.ndarray, int | None]:
    """The path time (N,), samples, of a run that trips at sample ``trip``: the clock's rate ramps from 1
    to 0 over ``stop_time`` s from the period after the trip (:class:`verify.protective.PathClock`, whose
    steps this repeats operation for operation), and the sample at whose end it came to rest (None)."""
    ramp = period / stop_time if stop_time > 0 else np.inf
    tau, at, rate, rest = np.empty(n), 0.0, 1.0, None
    for k in range(n):
        tau[k] = at
        at += rate
        if k >= trip:
            moving = rate > 0
            rate = max(rate - ramp, 0.0)
            if moving and rate == 0 and rest is None:
                rest = k
    return tau, rest


def _along_clock(table: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """One run's plan ``table`` (N, d) at the path times ``tau`` (N,), samples, linear between samples."""
    n = table.shape[0]
    low = np.clip(np.floor(tau).astype(int), 0, n - 1)
    high = np.minimum(low + 1, n - 1)
    frac = (np.clip(tau, 0, n - 1) - low)[:, None]
    return table[low] + frac * (table[high] - table[low])


_CLOCKED = ("l1_cmd", "p2_cmd_plan", "f_sync", "p1_plan")
"""The plans read at the path time (the primary's commands and pose, the secondary's pose, F_sync)."""


def _stopping_plan(model: LoopModel, plan: dict[str, np.ndarray], trips: list[tuple[int, int]]
                   ) -> tuple[dict[str, np.ndarray], list[int | None]]:
    """The plans of the runs that trip, ``trips`` (run index into ``plan``, trip sample), each tabulated
    along its path clock (:func:`_path_clock`), and the samples at whose end each clock came to rest."""
    part = _plan_of(plan, [r for r, _ in trips])
    n, rests = plan["time"].shape[0], []
    for i, (r, k) in enumerate(trips):
        tau, rest = _path_clock(n, k, model.period, model.protective_stop_time)
        rests.append(rest)
        for name in _CLOCKED:
            part[name][:, i] = _along_clock(plan[name][:, r], tau)
    return part, rests


def _simulate_group(model: LoopModel, runs: list[RunSpec], plan: dict[str, np.ndarray], threads: int, start: float,
                    fidelity: str, machine: str, legs: bool, batch: int,
                    lengths: bool | None = None,
                    trips: list[tuple[int, int | None]] | None = None) -> tuple[list[Any], list[int]]:
    """:func:`simulate_compiled` of runs that share a map (all driven by the bushing, or all by the
    observer: ``legs``); ``batch`` the size of the whole batch (the records' ``info``). ``lengths``: the
    map with the length monitor (default: unless :func:`verify.unmonitored.monitor_idle`; the runs of the
    map without it whose premises did not hold are run again with it). The runs (bushing- or observer-driven) whose
    protective stop trips (:func:`_first_trip`) are run again, the second pass, with ``trips`` (per run:
    its trip sample and the sample its path clock came to rest at) on the map with the stop's reaction,
    ``plan`` tabulated along their path clocks (:func:`_stopping_plan`; docs/readings.md §48)."""
    n, nr, g = runs[0].workpiece_path.shape[0], len(runs), model.geometry
    stop = trips is not None
    if lengths is None:
        lengths = not monitor_idle(model, runs, fidelity, legs)
    chain = (_chain if machine == "compiled" else _vm_chain)(model, fidelity, legs, lengths, stop)
    pmap = period_map(model, fidelity, legs, lengths, stop)  # its layout only (the step itself is the cached chain)
    blocks: dict[tuple, np.ndarray] = {}

    def coefficients(gains: Any, f: np.ndarray) -> np.ndarray:
        key = (id(gains), tuple(f))
        if key not in blocks:
            blocks[key] = coefficients_of_gains(gains.scaled(*f), model.period)
        return blocks[key]

    def drift_table(run: RunSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """The run's switch periods and its admittance blocks (36 numbers each; the primary's too,
        shared impedance: the same factors), nominal first."""
        if run.drift is None:
            steps, factors = np.zeros(1, dtype=int), np.ones((1, 3))
        else:
            steps, factors = np.concatenate([[-1], run.drift.steps]), np.vstack([np.ones(3), run.drift.factors])
        primary = (None if model.primary_gains is None else
                   np.array([coefficients(model.primary_gains, f) for f in factors]))
        return steps, np.array([coefficients(model.gains, f) for f in factors]), primary

    # discretised here, once, before any thread (the block cache is a plain dict)
    tables = [drift_table(run) for run in runs]
    if fidelity == "rigid-drive":        # cylinders at rest, the plan's start poses, the carried masses
        masses = np.array([[r.load_mass + model.platform_mass, model.platform_mass] for r in runs])
        plant0 = {"plant.guess": np.concatenate([plan["p1"], plan["p2"]], axis=1), "plant.mass": masses}
        if legs:                         # the true leg forces' load
            plant0["plant.load"] = np.array([[r.load_mass] for r in runs])
    else:
        plant0 = multibody_initial_state(model, plan["p1"], plan["p2"], np.array([r.load_mass for r in runs]))
    # what the faults do at each sample: the jams (the design's), and per run its channels' faults (the
    # design's [[faults]] and its own) and noise, tabulated as the reference injects and draws them
    time = np.arange(n) * model.period
    free = np.ones((n, 12))
    for k, t in enumerate(time):
        jammed = jammed_drives(model.faults, t)
        if jammed is not None:
            free[k, jammed] = 0.0
    watched = departure_watched(runs)          # the length monitor's, as the reference's
    judged = (np.arange(n) > model.bushing_sensor.delay_samples).astype(float)
    if legs:        # the observer-driven runs do not read the bushing: its monitor is not theirs
        judged = np.zeros(n)
    tabled: dict[tuple, dict[str, np.ndarray]] = {}

    def channel_inputs(run: RunSpec) -> dict[str, np.ndarray]:
        faults = tuple(model.faults) + tuple(run.faults)
        if faults not in tabled:
            tabled[faults] = fault_inputs(faults, time)
        out = dict(tabled[faults])
        out.update(noise_inputs(model.bushing_sensor, model.leg_sensor, run.sensor_seed, n, legs))
        if legs:        # nor are the bushing's faults and noise (the map's injection sits on the observer's estimate)
            out["dropout"], out["stuck"], out["bushing_noise"] = np.zeros(n), np.zeros(n), np.zeros((n, 6))
        else:           # nor the legs' force channels' theirs
            del out["force_dropout"], out["force_stuck"]
        if not lengths:  # no noise, no length fault (monitor_idle): the map without the monitor reads none
            for name in ("bushing_noise", "length_noise", "length_dropout", "length_stuck", "length_bias"):
                del out[name]
        return out
    state0 = np.zeros((nr, chain.state_size))
    for name, value in plant0.items():
        state0[:, pmap.layout[name]] = value
    flat = np.empty((nr, n, chain.output_size))
    final = np.empty((nr, chain.state_size))
    size = min(_CHUNK, -(-nr // max(threads, 1)))     # every thread gets work, at most _CHUNK runs a chunk
    at = pmap.input_layout
    parameters = {k: v for k, v in parameter_values(model, fidelity).items() if k in at}   # the model's, every period

    def chunk(lo: int) -> None:              # the inputs a chunk of runs at a time (memory)
        hi = min(nr, lo + size)
        seq = np.zeros((hi - lo, n, chain.input_size))
        for i, r in enumerate(range(lo, hi)):
            run = runs[r]
            seq[i, :, at["l1_plan"]], seq[i, :, at["p2_plan"]], seq[i, :, at["sync"]] = (
                plan["l1_cmd"][:, r], plan["p2_cmd_plan"][:, r], plan["f_sync"][:, r])
            seq[i, :, at["p1_plan"]] = plan["p1_plan"][:, r]
            if run.leg_step is not None:
                seq[i, :, at["leg_step"]] = run.leg_step
            seq[i, 0, at["first"]] = 1.0
            for name, value in channel_inputs(run).items():
                seq[i, :, at[name]] = value.reshape(n, -1)
            seq[i, :, at["free"]], seq[i, :, at["judged"]] = free, judged[:, None]
            seq[i, :, at["on"]] = float(run.admittance)
            if lengths:
                seq[i, :, at["watched"]] = float(watched[r])
            steps, table, primary = tables[r]          # each period's block: the schedule's factors there
            which = np.searchsorted(steps, np.arange(n), side="right") - 1
            seq[i, :, at["coefficients"]] = table[which]
            if primary is not None:
                seq[i, :, at["primary_coefficients"]] = primary[which]
            if legs:
                seq[i, :, at["noise"]] = _observer_noise(run, n)
            for name, value in parameters.items():
                seq[i, :, at[name]] = value
            if stop:                                    # the trip's sample on: stopping; at it: tripped
                seq[i, trips[r][0]:, at["stopping"]] = 1.0
                seq[i, trips[r][0], at["tripped"]] = 1.0
        flat[lo:hi], final[lo:hi] = chain(state0[lo:hi], seq)

    starts = range(0, nr, size)
    if threads > 1 and len(starts) > 1:
        with ThreadPoolExecutor(max_workers=threads) as pool:
            list(pool.map(chunk, starts))
    else:
        for lo in starts:
            chunk(lo)
    out = {name: flat[..., where] for name, where in pmap.output_layout(_exposed(model, legs, lengths, stop)).items()}
    if legs:        # the observer's own checks beside the plant's
        estimate = out.pop("observer.wrench") - plan["f_sync"].transpose(1, 0, 2)    # as the reference records it
        for check in ("residual", "same_mode"):
            out[f"plant.{check}"] = np.concatenate([out[f"plant.{check}"], out.pop(f"observer.{check}")], axis=2)
    out = {name.split(".", 1)[1]: value for name, value in out.items()}
    out["q_c"] = out.pop("position")
    wall = _time.perf_counter() - start
    records, redo, monitored, tripping = [None] * nr, [], [], []
    # the reference loop trips on the reading predicted over the channel's delay (docs/readings.md §38)
    delay = np.array([(model.leg_sensor if run.force_source == "legs" else model.bushing_sensor).delay_samples
                      for run in runs])
    guarded = model.internal_force_limit is not None
    # the dynamic states must end finite; the last readings a monitor keeps and the values a stuck fault
    # latched may end NaN (a dropout until the run's end), as the reference's do
    dynamic = np.ones(chain.state_size, bool)
    for name in _READINGS_KEPT:
        if name in pmap.layout:
            dynamic[pmap.layout[name]] = False
    for r, run in enumerate(runs):
        # a run whose protective stop trips (on its force, or blind to it: docs/readings.md §39) runs again on
        # the map with the stop's reaction, along its path clock (docs/readings.md §48)
        trip = (_first_trip(model, out, r, int(delay[r]), estimate[r] if legs else None)
                if guarded and run.admittance else None)
        if trip is not None and not stop and model.stroke_overrun == END_STOP:
            tripping.append((r, trip[0]))
            continue
        ok = (np.all(out["residual"][r] <= FK_TOLERANCE) and np.all(out["same_mode"][r] > 0.5)
              and np.all(np.isfinite(flat[r])) and np.all(np.isfinite(final[r, dynamic]))
              # a leg force the observer's monitor refuses: the reference drives the admittance from the bushing
              and not (legs and np.any(out["refused"][r] > 0.5)))
        if stop:        # the second pass trips where the first did, and the follower's FK met its tolerance
            after = slice(trips[r][0], None)
            ok = ok and (trip is not None and trip[0] == trips[r][0]
                         and np.all(out["fk_residual"][r, after] <= FK_TOLERANCE) and np.all(out["fk_mode"][r, after] > 0.5))
        else:
            ok = ok and trip is None
        strokes = _stroke_events(g, out["cmd"][r], out["actual"][r] + (0.0 if run.leg_step is None else run.leg_step),
                                 time, run.label) if model.stroke_overrun != END_STOP else (0, "")
        # stroke_overrun = "stop": a run that leaves the window is the reference's to stop (its error names
        # the first leg out, as the reference, which then sees only such runs, finds it)
        if not ok or (model.stroke_overrun == "stop" and strokes[0]):
            redo.append(r)
            continue
        if not lengths and not _premises(model, out, r, run):
            monitored.append(r)         # the length monitor might have refused: the map with it decides
            continue
        log = EndStopLog(1, g.stroke_min, g.stroke_max)
        if stop:        # at the trip's sample the commands before the follower are limited too (the reference's)
            k = trips[r][0]
            held = out["held"][r] > 0.5
            # the reference notes a drive held on a stop once a period: not again on the side the commands
            # before the follower were already limited on at the trip's sample (EndStopLog.held)
            before, followed = out["cmd_raw"][r, k], np.clip(out["sent_raw"][r, k], g.stroke_min, g.stroke_max)
            held[k] &= ~np.where(followed <= 0.5 * (g.stroke_min + g.stroke_max),
                                 before < g.stroke_min, before > g.stroke_max)
            log.replay(0, np.insert(time, k, time[k]), np.insert(out["sent_raw"][r], k, before, axis=0),
                       np.insert(held, k, False, axis=0))
        elif model.stroke_overrun == END_STOP:
            log.replay(0, time, out["cmd_raw"][r], out["held"][r] > 0.5)
        f_in = out["f_in"][r]
        records[r] = RunRecord(                # copies: a kept record does not hold the whole batch
            run.label, time, out["workpiece"][r].copy(), run.workpiece_path, out["err"][r].copy(),
            out["f_mea"][r].copy(), f_in.copy(), out["q_c"][r].copy(), out["force"][r].copy(), wall,
            {"batch": batch, "fidelity": fidelity, "engine": machine,
             "stroke_events": log.periods(0) if model.stroke_overrun == END_STOP else strokes[0],
             "first_stroke_event": strokes[1], "end_stops": log.entries(0),
             "force_source": "legs" if legs else "bushing",
             "faults_injected": [fault_entry(f) for f in tuple(model.faults) + tuple(run.faults)],
             "faults_detected": (_detections(out["valid"][r, :, 0] > 0.5, out["finite"][r, :, 0] > 0.5, model.period)
                                 + (_length_detections(out["flags"][r], model.period) if lengths else [])),
             "protective_stop": _stop_entry(model, trip[0], trip[1], trips[r][1]) if stop else None,
             "internal_force_peak_N": float(np.max(np.linalg.norm(f_in[:, :3], axis=1))),
             "internal_force_limit_N": model.internal_force_limit},
            estimate[r].copy() if legs else None, out["resultant"][r].copy() if legs else None, out["p2"][r].copy())
    if monitored:
        got, again = _simulate_group(model, [runs[r] for r in monitored], _plan_of(plan, monitored), threads, start,
                                     fidelity, machine, legs, batch, lengths=True)
        for i, r in enumerate(monitored):
            records[r] = got[i]
        redo = sorted(redo + [monitored[i] for i in again])
    if tripping:        # the second pass: the map with the stop's reaction, the plans along the path clocks
        part, rests = _stopping_plan(model, plan, tripping)
        got, again = _simulate_group(model, [runs[r] for r, _ in tripping], part, threads, start, fidelity, machine,
                                     legs, batch, lengths=True, trips=[(k, rest) for (_, k), rest in zip(tripping, rests)])
        for i, (r, _) in enumerate(tripping):
            records[r] = got[i]
        redo = sorted(redo + [tripping[i][0] for i in again])
    return records, redo


def _stop_entry(model: LoopModel, trip: int, reason: str, rest: int | None) -> dict[str, Any]:
    """The record's ``protective_stop`` of a run that tripped at sample ``trip`` for ``reason``, its path
    clock at rest at the end of sample ``rest`` (None: still moving at the run's end), as the reference's
    :class:`verify.protective.PathClock` writes it."""
    return {"tripped_at_s": trip * model.period, "reason": reason, "path_time_s": float(trip * model.period),
            "at_rest_at_s": None if rest is None else (rest + 1) * model.period, "reaction": REACTION}


def _premises(model: LoopModel, out: dict[str, np.ndarray], r: int, run: RunSpec) -> bool:
    """:func:`verify.unmonitored.premises_hold` of run ``r`` of the map without the length monitor, from its
    exposed outputs: the readings the extensions plus the run's leg step, the commands sent (under the
    end-stop policy the raw ones limited to the stroke window, as :class:`verify.blocks.LegCommands` limits them)."""
    reading = out["actual"][r] + (0.0 if run.leg_step is None else run.leg_step)
    if "cmd" in out:
        cmd = out["cmd"][r]
    else:
        g2 = model.geometries[1]
        cmd = np.fmin(np.fmax(out["cmd_raw"][r], g2.stroke_min), g2.stroke_max)
    return premises_hold(out["held"][r], reading, cmd, bool(departure_watched([run])[0]))
