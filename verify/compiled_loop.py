"""The loop of :func:`verify.loop.simulate` compiled, on both plants: every period of a run in one C call.

One control period (the plant observed: on rigid drives by :mod:`verify.rigid_observation`, on
multibody by the pose-coordinate assembly's outputs; the secondary's IK with the compensation, the
software limit of the commands, the bushing channel's delay, F_in, the per-leg controllers, the
admittance with the run's drift; the plant advanced: the cylinders with their hard stops, or the
assembly's substeps) is a CasADi function; :class:`models.batched.ChainedFunction` runs it period after period, for every run of
the batch, in generated C (one call per batch). The numpy loop of :mod:`verify.loop` stays
the readable reference this one is tested against (tests/verify/test_compiled_loop.py).

What it covers, and what it leaves to the reference. A run takes this path when its model and spec
have nothing the chain does not model: the rigid-drive or multibody plant, the bushing as the force source, a
bushing channel without a filter (a delay is modelled), no injected faults, ``stroke_overrun =
"end-stop"``, primary-secondary admittance and no wrench prediction on a delayed channel. Each
platform has its own geometry in the chain (the design's calibrated legs, :class:`verify.model.LoopModel`),
so a calibrated cell runs here too. The event-driven parts of the loop are then checked after the chain: a run whose FK
missed its tolerance or left its assembly mode, whose state is not finite, whose protective stop
would have tripped, or whose fault monitor would have judged its reading frozen, is run again by
the reference loop (which stops, reports or reacts as it always does). So every record is the one the
reference would have made, to round-off.
"""

from __future__ import annotations

import dataclasses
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
from ..models.pose_dynamics import AssemblyStepper
from ..synthesis.compensation import AdmittanceBlock
from .endstops import END_STOP, EndStopLog
from .faults import FROZEN_SAMPLES, MOTION_RESOLUTION
from .model import LoopModel, RunSpec
from .record import RunRecord
from ..models.symbolic_kinematics import FK_TOLERANCE, euler_rate, lengths, rotation
from .rigid_observation import observation_function
from .reduced_plant import static_servo_forces

__all__ = ["compiled_eligible", "simulate_compiled", "chain_key", "INPUT_FIELDS"]

_CACHE: dict[str, ChainedFunction] = {}
_CACHE_LOCK = threading.Lock()
_CSE = {"cse": True}
"""Common subexpressions eliminated in the generated steps (the rigid period: 22k -> 12k operations)."""
_CHUNK = 16
"""Runs whose inputs are built and chained together (bounds the input arrays to ~35 MB)."""
_OUTPUTS = (("workpiece", 6), ("err", 12), ("f_mea", 6), ("f_in", 6), ("q_c", 6), ("force", 12), ("p2", 6),
            ("cmd_raw", 12), ("held", 12), ("residual", 2), ("same_mode", 2), ("frozen", 1), ("trip", 1))


FIDELITIES = ("rigid-drive", "multibody")
"""The plants the chain has (``multibody`` in pose coordinates; the Pinocchio assembly has none)."""


def compiled_eligible(model: LoopModel, runs: list[RunSpec], fidelity: str = "rigid-drive") -> bool:
    """Whether the model and all ``runs`` are within what the compiled chain models (module docstring)."""
    if fidelity == "multibody" and (model.actuator is None or model.masses is None):
        return False
    predicted = model.wrench_prediction and (model.bushing_sensor.delay_samples > 0 or bool(model.prediction_horizon))
    return (fidelity in FIDELITIES and model.stroke_overrun == END_STOP and not model.faults
            and model.bushing_sensor.filter_order == 0 and not model.shared and not predicted
            and all(r.force_source == "bushing" or not r.admittance for r in runs))


def _admittance_axes(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The 36 numbers (6 axes x [a_pp, a_pv, a_vp, a_vv, b_p, b_v]) of a decoupled admittance block."""
    idx = np.arange(6)
    out = np.stack([a[idx, idx], a[idx, 6 + idx], a[6 + idx, idx], a[6 + idx, 6 + idx], b[idx, idx], b[6 + idx, idx]],
                   axis=1)
    rebuilt_a, rebuilt_b = np.zeros_like(a), np.zeros_like(b)
    rebuilt_a[idx, idx], rebuilt_a[idx, 6 + idx], rebuilt_a[6 + idx, idx], rebuilt_a[6 + idx, 6 + idx] = out[:, :4].T
    rebuilt_b[idx, idx], rebuilt_b[6 + idx, idx] = out[:, 4], out[:, 5]
    if not (np.array_equal(rebuilt_a, a) and np.array_equal(rebuilt_b, b)):
        raise ValueError("internal: the admittance block is not decoupled per axis")
    return out.reshape(36)


_NOW = (("actual", 12), ("rate", 12), ("p2", 6), ("workpiece", 6), ("f_mea", 6), ("force", 12))
"""What a plant shows the loop at a sample: actual extensions and rates, the secondary's pose, the
workpiece pose, the bushing wrench F_mea and the legs' forces."""


def _split(vector: Any, sizes: list[tuple[str, int]]) -> dict[str, Any]:
    parts, at = {}, 0
    for name, n in sizes:
        parts[name] = vector[at:at + n]
        at += n
    return parts


def _loop_sizes(model: LoopModel) -> list[tuple[str, int]]:
    """The loop's state: controllers (12 nk), admittance (12), the bushing channel's delay line (6 per
    sample, newest first), the last reading (6) and command (12), the frozen counter, with admittance
    (1) and first period (1)."""
    nk = np.asarray(model.controller[0]).shape[0]
    return [("xk", 12 * nk), ("xa", 12), ("line", 6 * model.bushing_sensor.delay_samples), ("last", 6),
            ("cmd_last", 12), ("repeats", 1), ("adm", 1), ("first", 1)]


def _logic_function(model: LoopModel) -> ca.Function:
    """The loop around the plant for one period (SX): (loop state, the period's inputs, what the plant
    shows) -> (loop state, the servo commands u (12), the period's outputs), as verify.loop steps it."""
    g = model.secondary_geometry        # the secondary's IK; one stroke window for all 12 legs (LoopModel)
    ctrl_a, ctrl_b, ctrl_c, ctrl_d = (np.asarray(m, dtype=float) for m in model.controller)
    nk, delay = ctrl_a.shape[0], model.bushing_sensor.delay_samples
    limit = np.inf if model.internal_force_limit is None else float(model.internal_force_limit)
    sizes = _loop_sizes(model)
    state = ca.SX.sym("loop", sum(n for _, n in sizes))
    inputs = ca.SX.sym("inputs", _INPUTS)              # l1_cmd, p2_cmd_plan, f_sync, leg_step, admittance
    now = ca.SX.sym("now", sum(n for _, n in _NOW))
    parts, seen = _split(state, sizes), _split(now, list(_NOW))
    l1_now, p2_now, sync, leg_step, adm_axes = (inputs[0:6], inputs[6:12], inputs[12:18], inputs[18:30],
                                               inputs[30:66])
    adm, first = parts["adm"], parts["first"]
    q_c = adm * parts["xa"][:6]
    l2_cmd = lengths(g, p2_now + q_c) - ca.DM(g.home_lengths)
    cmd_raw = ca.vertcat(l1_now, l2_cmd)
    cmd = ca.fmin(ca.fmax(cmd_raw, g.stroke_min), g.stroke_max)      # the drives' software limit
    ext = seen["actual"] + leg_step
    f_mea = seen["f_mea"]
    # the bushing channel: no filter, ``delay`` samples of delay (the line starts at the first reading)
    if delay:
        line = ca.if_else(first, ca.repmat(f_mea, delay, 1), parts["line"])
        reading = line[6 * (delay - 1):]
        line_next = ca.vertcat(f_mea, line[:6 * (delay - 1)])
    else:
        reading, line_next = f_mea, ca.SX.zeros(0)
    f_in = f_mea - sync
    drive = reading - sync
    # what the event-driven parts would do (checked after the chain): the monitor's frozen judgement
    # (verify.faults.ChannelMonitor) and the protective stop's trip (verify.protective.PathClock)
    moving = (1 - first) * ca.fmax(ca.mmax(ca.fabs(cmd - parts["cmd_last"])) > MOTION_RESOLUTION,
                                   adm * (ca.mmax(ca.fabs(parts["xa"][6:])) * model.period > MOTION_RESOLUTION))
    same = (1 - first) * (ca.mmax(ca.fabs(reading - parts["last"])) == 0)
    # the delay line's fill repeats the first sample (the reference loop does not judge it): the count
    # starts at -delay, so the chain never calls a reading frozen before the reference would
    repeats = ca.if_else(first, -float(delay), ca.if_else(same * moving, parts["repeats"] + 1, 0))
    frozen = moving * (repeats >= FROZEN_SAMPLES - 1)
    trip = adm * (ca.norm_2(drive[:3]) > limit)
    # the bushing map T(p2) (synthesis.compensation.bushing_map): F = T^T drive
    p2 = seen["p2"]
    rot_t = rotation(p2[3:]).T
    gen_force = ca.vertcat(ca.mtimes(rot_t.T, drive[:3]), ca.mtimes(ca.mtimes(rot_t, euler_rate(p2[3:])).T, drive[3:]))
    # the per-leg controllers, u = C x + D e, x+ = A x + B e
    err = cmd - ext
    xk = ca.reshape(parts["xk"], nk, 12)
    u = ca.mtimes(ca.DM(ctrl_c), xk).T + ctrl_d[0, 0] * err
    xk_next = ca.mtimes(ca.DM(ctrl_a), xk) + ca.mtimes(ca.DM(ctrl_b), err.T)
    # the admittance, per axis: [q_c; q_c'] <- A [q_c; q_c'] + B F (drift: this period's block)
    axes = ca.reshape(adm_axes, 6, 6)                   # row: a_pp, a_pv, a_vp, a_vv, b_p, b_v; column: axis
    pos, vel = parts["xa"][:6], parts["xa"][6:]
    xa_next = ca.vertcat(axes[0, :].T * pos + axes[1, :].T * vel + axes[4, :].T * gen_force,
                         axes[2, :].T * pos + axes[3, :].T * vel + axes[5, :].T * gen_force)
    state_next = ca.vertcat(ca.reshape(xk_next, 12 * nk, 1), xa_next, line_next, reading, cmd, repeats, adm, 0)
    outputs = ca.vertcat(seen["workpiece"], err, f_mea, f_in, q_c, seen["force"], p2, cmd_raw, frozen, trip)
    return ca.Function("hx_loop_logic", [state, inputs, now], [state_next, u, outputs], _CSE)


def _rigid_plant(model: LoopModel) -> tuple[list[tuple[str, int]], Any, Any]:
    """The rigid-drive plant for the chain: its state sizes, ``observe(state, leg_step) -> (now,
    poses, residual, same_mode)`` and ``advance(state, poses, u) -> (state, held)`` (SX)."""
    g = model.geometry
    cyl_a, cyl_b = (np.asarray(m, dtype=float) for m in model.cylinder)
    observation = observation_function(g, model.workpiece, model.clearance, np.asarray(model.bushing_stiffness, float),
                                       np.asarray(model.bushing_damping, float), model.secondary_geometry)
    sizes = [("xg", 24), ("guess", 12), ("mass", 2)]     # cylinders ([l, l'] per leg), previous poses, masses

    def observe(state: Any, leg_step: Any) -> tuple[Any, ...]:
        parts = _split(state, sizes)
        xg = ca.reshape(parts["xg"], 2, 12)               # column j: [l, l'] of leg j
        actual, rate = xg[0, :].T, xg[1, :].T
        poses, residual, same_mode, workpiece, f_mea, force = observation(parts["guess"], actual + leg_step, rate,
                                                                          parts["mass"])
        return ca.vertcat(actual, rate, poses[6:], workpiece, f_mea, force), poses, residual, same_mode

    def advance(state: Any, poses: Any, u: Any) -> tuple[Any, Any]:
        parts = _split(state, sizes)
        xg_next = ca.mtimes(ca.DM(cyl_a), ca.reshape(parts["xg"], 2, 12)) + ca.mtimes(ca.DM(cyl_b), u.T)
        position, speed = xg_next[0, :], xg_next[1, :]      # the hard stops (verify.endstops.hold_at_stops)
        below, above = position < g.stroke_min, position > g.stroke_max
        speed = ca.if_else(below, ca.fmax(speed, 0), ca.if_else(above, ca.fmin(speed, 0), speed))
        xg_next = ca.vertcat(ca.fmin(ca.fmax(position, g.stroke_min), g.stroke_max), speed)
        return ca.vertcat(ca.reshape(xg_next, 24, 1), poses, parts["mass"]), ca.fmax(below, above).T

    return sizes, observe, advance


def _multibody_plant(model: LoopModel) -> tuple[list[tuple[str, int]], Any, Any]:
    """The multibody plant in pose coordinates for the chain (models.pose_dynamics.AssemblyStepper):
    its state sizes, ``observe`` and ``advance`` as :func:`_rigid_plant`'s (MX: the substeps are calls)."""
    g = model.geometry
    stepper = AssemblyStepper(model.geometry, model.workpiece, model.masses, model.actuator, model.bushing_stiffness,
                              model.bushing_damping, model.period, model.substeps,
                              secondary_geometry=model.secondary_geometry)
    period, outputs = stepper.functions
    sizes = [("x", 24), ("motor", 24), ("ff", 12), ("load", 1)]

    def observe(state: Any, leg_step: Any) -> tuple[Any, ...]:
        del leg_step                                       # the assembly has its own legs
        parts = _split(state, sizes)
        ext, rate, wrench, workpiece, servo = outputs(parts["x"], parts["motor"], parts["ff"], parts["load"])
        return (ca.vertcat(ext, rate, parts["x"][6:12], workpiece, wrench, servo), None,
                ca.MX.zeros(2), ca.MX.ones(2))

    def advance(state: Any, poses: Any, u: Any) -> tuple[Any, Any]:
        parts = _split(state, sizes)
        x, motor, held, *_ = period(parts["x"], parts["motor"], u, ca.MX.ones(12), g.stroke_min, g.stroke_max,
                                    parts["ff"], parts["load"])
        return ca.vertcat(x, motor, parts["ff"], parts["load"]), held

    return sizes, observe, advance


_INPUTS = 6 + 6 + 6 + 12 + 36


def _period_function(model: LoopModel, fidelity: str) -> ca.Function:
    """One period of one run on ``fidelity``: (state, inputs of the period) -> (state, outputs of the
    period), the plant observed, the loop stepped, the plant advanced. SX (inlined) on rigid drives,
    MX on multibody (its substeps stay calls of one generated step)."""
    sym = ca.SX if fidelity == "rigid-drive" else ca.MX
    plant_sizes, observe, advance = (_rigid_plant if fidelity == "rigid-drive" else _multibody_plant)(model)
    loop_size = sum(n for _, n in _loop_sizes(model))
    state = sym.sym("state", loop_size + sum(n for _, n in plant_sizes))
    inputs = sym.sym("inputs", _INPUTS)
    loop_state, plant_state = state[:loop_size], state[loop_size:]
    now, poses, residual, same_mode = observe(plant_state, inputs[18:30])
    loop_next, u, logic_out = _logic_function(model)(loop_state, inputs, now)
    plant_next, held = advance(plant_state, poses, u)
    # the outputs in the order of _OUTPUTS: the logic's first eight, then the plant's, then the checks
    outputs = ca.vertcat(logic_out[:66], held, residual, same_mode, logic_out[66:])
    return ca.Function(f"hx_loop_period_{fidelity.replace('-', '_')}", [state, inputs],
                       [ca.vertcat(loop_next, plant_next), outputs], _CSE if sym is ca.SX else {})


INPUT_FIELDS = frozenset({"gains"})
"""The :class:`LoopModel` fields the chain reads as inputs, not as code (the admittance blocks of the
drift schedule are built from ``gains`` for every run): the only fields left out of its key."""


def chain_key(model: LoopModel, fidelity: str) -> str:
    """The key of ``model``'s chain on ``fidelity``: a fingerprint of every field of the model
    (:func:`models.fingerprint.fingerprint`, recursively through its dataclasses) but
    :data:`INPUT_FIELDS`. A field added to :class:`LoopModel` is in the key by construction."""
    fields = {f.name: getattr(model, f.name) for f in dataclasses.fields(model) if f.name not in INPUT_FIELDS}
    return fingerprint("chain", fidelity, fields)


def _chain(model: LoopModel, fidelity: str) -> ChainedFunction:
    """The compiled chain of ``model`` on ``fidelity``, built once per :func:`chain_key`."""
    key = chain_key(model, fidelity)
    with _CACHE_LOCK:                        # one build per key, whichever thread asks first
        if key not in _CACHE:
            _CACHE[key] = _build_chain(model, fidelity, key)
        return _CACHE[key]


def _build_chain(model: LoopModel, fidelity: str, key: str) -> ChainedFunction:
    """The chain looked up on disk by ``key`` and the source of the code that writes it, else built."""
    # the step is fixed by these parameters and by the code that writes it
    from ..models import actuator as actuator_model, dynamics, geometry, pose_dynamics  # noqa: PLC0415
    from ..models import symbolic_kinematics  # noqa: PLC0415
    from . import faults, reduced_plant, rigid_observation  # noqa: PLC0415

    modules = (sys.modules[__name__], rigid_observation, reduced_plant, pose_dynamics, symbolic_kinematics,
               dynamics, actuator_model, geometry, faults)
    code = b"".join(Path(m.__file__).read_bytes() for m in modules)
    return ChainedFunction.cached(key.encode() + code, lambda: _period_function(model, fidelity))


def simulate_compiled(model: LoopModel, runs: list[RunSpec], plan: dict[str, np.ndarray],
                      threads: int = 1, started: float | None = None,
                      fidelity: str = "rigid-drive") -> tuple[list[Any], list[int]]:
    """The runs through the compiled chain (see the module docstring).

    ``plan`` holds the loop's precomputed plans (``l1_cmd``, ``p2_cmd_plan``, ``f_sync``: (N, R, d)) and
    the start poses ``p1``, ``p2`` (R, 6). The chunks of runs go to ``threads`` threads (the chain
    runs in C without the GIL). Returns the records of the runs that passed the checks (None for the
    others) and the indices of the runs the reference loop must redo. The records' wall time counts
    from ``started`` (a ``time.perf_counter()``; default: now), so that it can include the planning.
    """
    start = _time.perf_counter() if started is None else started
    n, nr, g = runs[0].workpiece_path.shape[0], len(runs), model.geometry
    ctrl_order = np.asarray(model.controller[0]).shape[0]
    delay = model.bushing_sensor.delay_samples
    chain = _chain(model, fidelity)
    blocks: dict[tuple, np.ndarray] = {}

    def drift_table(run: RunSpec) -> tuple[np.ndarray, np.ndarray]:
        """The run's switch periods and its admittance blocks (36 numbers each), nominal first."""
        if run.drift is None:
            steps, factors = np.zeros(1, dtype=int), np.ones((1, 3))
        else:
            steps, factors = np.concatenate([[-1], run.drift.steps]), np.vstack([np.ones(3), run.drift.factors])
        for f in factors:
            if tuple(f) not in blocks:
                block = AdmittanceBlock.from_gains(model.gains.scaled(*f), model.period)
                blocks[tuple(f)] = _admittance_axes(block.a, block.b)
        return steps, np.array([blocks[tuple(f)] for f in factors])

    # discretised here, once, before any thread (the block cache is a plain dict)
    tables = [drift_table(run) for run in runs]

    use_adm = np.array([[float(r.admittance)] for r in runs])
    loop0 = np.concatenate([np.zeros((nr, 12 * ctrl_order + 12 + 6 * delay + 6 + 12 + 1)), use_adm, np.ones((nr, 1))],
                           axis=1)
    if fidelity == "rigid-drive":        # cylinders at rest, the plan's start poses, the carried masses
        masses = np.array([[r.load_mass + model.platform_mass, model.platform_mass] for r in runs])
        plant0 = np.concatenate([np.zeros((nr, 24)), plan["p1"], plan["p2"], masses], axis=1)
    else:                                # at rest at the start poses, motor sides at zero, the static feedforward
        load = np.array([[r.load_mass] for r in runs])
        feedforward = static_servo_forces(model, plan["p1"], plan["p2"], load[:, 0])
        plant0 = np.concatenate([plan["p1"], plan["p2"], np.zeros((nr, 12 + 24)), feedforward, load], axis=1)
    state0 = np.concatenate([loop0, plant0], axis=1)
    flat = np.empty((nr, n, chain.output_size))
    final = np.empty((nr, chain.state_size))
    size = min(_CHUNK, -(-nr // max(threads, 1)))     # every thread gets work, at most _CHUNK runs a chunk

    def chunk(lo: int) -> None:              # the inputs a chunk of runs at a time (memory)
        hi = min(nr, lo + size)
        seq = np.empty((hi - lo, n, chain.input_size))
        for i, r in enumerate(range(lo, hi)):
            run = runs[r]
            seq[i, :, 0:6], seq[i, :, 6:12], seq[i, :, 12:18] = (plan["l1_cmd"][:, r], plan["p2_cmd_plan"][:, r],
                                                                  plan["f_sync"][:, r])
            seq[i, :, 18:30] = 0.0 if run.leg_step is None else run.leg_step
            steps, table = tables[r]          # each period's block: the schedule's factors there
            seq[i, :, 30:66] = table[np.searchsorted(steps, np.arange(n), side="right") - 1]
        flat[lo:hi], final[lo:hi] = chain(state0[lo:hi], seq)

    starts = range(0, nr, size)
    if threads > 1 and len(starts) > 1:
        with ThreadPoolExecutor(max_workers=threads) as pool:
            list(pool.map(chunk, starts))
    else:
        for lo in starts:
            chunk(lo)
    out, at = {}, 0
    for name, k in _OUTPUTS:
        out[name] = flat[..., at:at + k]
        at += k
    wall = _time.perf_counter() - start
    records, redo = [None] * nr, []
    time = np.arange(n) * model.period
    for r, run in enumerate(runs):
        ok = (np.all(out["residual"][r] <= FK_TOLERANCE) and np.all(out["same_mode"][r] > 0.5)
              and np.all(np.isfinite(flat[r])) and np.all(np.isfinite(final[r]))
              and not np.any(out["frozen"][r] > 0.5)
              and not np.any(out["trip"][r] > 0.5))
        if not ok:
            redo.append(r)
            continue
        log = EndStopLog(1, g.stroke_min, g.stroke_max)
        log.replay(0, time, out["cmd_raw"][r], out["held"][r] > 0.5)
        f_in = out["f_in"][r]
        records[r] = RunRecord(                # copies: a kept record does not hold the whole batch
            run.label, time, out["workpiece"][r].copy(), run.workpiece_path, out["err"][r].copy(),
            out["f_mea"][r].copy(), f_in.copy(), out["q_c"][r].copy(), out["force"][r].copy(), wall,
            {"batch": nr, "fidelity": fidelity, "engine": "compiled", "stroke_events": log.periods(0),
             "first_stroke_event": "", "end_stops": log.entries(0), "force_source": "bushing",
             "faults_injected": [], "faults_detected": [], "protective_stop": None,
             "internal_force_peak_N": float(np.max(np.linalg.norm(f_in[:, :3], axis=1))),
             "internal_force_limit_N": model.internal_force_limit},
            None, None, out["p2"][r].copy())
    return records, redo
