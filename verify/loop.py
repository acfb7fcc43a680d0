"""The primary-secondary loop of Fig. 4 at the control period, batched: the numpy reference engine
(:func:`simulate` runs :mod:`verify.compiled_loop`'s chain instead where it covers the runs).

Primary: q_d -> IK -> leg extensions -> per-leg discrete H-infinity controller -> cylinder.
Secondary: its planned leg extensions from q_d + Delta q -> FK -> + q_c -> IK -> per-leg
controller -> cylinder. Admittance driven by F_in = F_mea - F_sync (eq. 18): F_mea the bushing
wrench of Table 2 from the relative pose and twist of the two attachment frames, read through the
bushing sensor's channel (:mod:`models.sensors`: anti-aliasing filter and delay), F_sync the
same wrench at the planned (synchronized) poses of the model; or the leg-force observer's estimate
of F_mea (``force_source = "legs"``) from the legs' axial forces, extensions and rates, all read
through the leg sensors' channel (the kinematics matched to the forces).

Two plants behind one loop: ``rigid-drive`` (paper Sect. 4.2: irreversible cylinders): leg
length = home length + cylinder extension (+ U-joint clearance); platform poses by warm-started
FK; workpiece pose from the primary (welded); leg forces quasi-static (gravity through J^-T), for
the record and for the clearance model. Many runs advance together: every array has a leading run
axis and each FK call solves all platforms of all runs at once. ``multibody``: both platforms with
their legs' bodies, the welded workpiece, the bushing and the servos as force sources, in pose
coordinates (:mod:`verify.reduced_plant`, docs/readings.md §24); ``multibody-pinocchio``: the same
assembly as a Pinocchio tree (models.dynamics.DualAssembly), the reference it is tested against. The
first is integrated by exponential steps of its stiff linear part (the servo screws and the bushing;
docs/readings.md §35), the second by linearly implicit trapezoidal steps (§19). With screws softer than the design's, the cantilevered workpiece rocks on the primary's
screws and the closed loop diverges; ``hexalign certify`` (the multibody certificate) tells where.

Safety and faults (docs/readings.md §3, §21, §22): with ``stroke_overrun = "end-stop"`` every command
is limited to the stroke window and the plants hold a drive that reaches an end on its stop
(:mod:`verify.endstops`); injected faults of the bushing channel are caught by a monitor that is not
told (:mod:`verify.faults`), and so are those of the legs' length and force channels, whose readings
carry the sensors' noise (:mod:`verify.leg_faults`, docs/readings.md §39); a jammed cylinder is answered by the protective stop, which brings the
primary to rest on its path when the internal force read (predicted over the channel's delay) passes
the design's limit, the secondary following the primary's measured pose (:mod:`verify.protective`,
:mod:`verify.follow`, docs/readings.md §38).

The loop acts on extensions (docs/readings.md §7): G maps commanded to actual extension. The linear
blocks are those of :mod:`synthesis.compensation`, the ones the certificate wires: the loop
steps the admittance blocks (one per run, switched with the drift schedule) and the
controller bank; the rigid-drive plant steps the cylinder bank. The nonlinear parts (IK/FK,
the plants of :mod:`verify.plants`, the bushing from the poses) are here and there.
"""

from __future__ import annotations

import dataclasses
import time as _time
import warnings
from typing import Any

import numpy as np

from ..models.geometry import StewartGeometry
from ..models.kinematics import forward_kinematics, inverse_kinematics
from ..models.observer import LegForceObserver, ObserverError
from ..models.sensors import SensorChannels
from ..synthesis.compensation import AdmittanceBank, AdmittanceBlock, ControllerBank, bushing_map, primary_bushing_map
from .endstops import END_STOP, EndStopLog, stroke_message
from .faults import MOTION_RESOLUTION, ChannelMonitor, fault_entry, inject, jammed_drives
from .leg_faults import (BLIND_LIMIT, ChannelNoise, LegForceMonitor, LegLengthMonitor, departure_watched, inject_bushing,
                         inject_legs, moving_legs)
from .model import LoopModel, RunSpec
from .record import RunRecord
from .protective import PathClock, at_path_time
from .follow import FollowPrimary
from ..models.batched import CompilerUnavailable
from .fidelities import PLANTS
from .plants import LoopError, MultibodyPlant, Plant, RigidDrivePlant, relative_pose

__all__ = ["LoopError", "LoopModel", "RunSpec", "RunRecord", "simulate", "run_plans", "Plant", "RigidDrivePlant",
           "MultibodyPlant"]


def _check_stroke(geometry: StewartGeometry, extension: np.ndarray, what: str, t: float,
                  labels: list[str], policy: str, events: list[list[str]], rows: np.ndarray | None = None) -> None:
    """Stop (policy ``stop``) or note in ``events[run]`` (``record``) legs outside the window; with
    ``rows`` (R,) bool, of those runs only."""
    bad = (extension < geometry.stroke_min) | (extension > geometry.stroke_max)
    if rows is not None:
        bad &= np.asarray(rows, bool)[:, None]
    if not np.any(bad):
        return
    for r, leg in np.argwhere(bad):
        message = stroke_message(geometry, labels[r], t, what, int(leg), float(extension[r, leg]))
        if policy == "stop":
            raise LoopError(message)
        events[r].append(message)


def _followed(follow: FollowPrimary, which: np.ndarray, cmd: np.ndarray, ext: np.ndarray, f_sync: np.ndarray,
              secondary: StewartGeometry, t: float, labels: list[str]) -> np.ndarray:
    """The commands (R, 12), m, with the secondary's of the runs ``which`` (R,) bool replaced by the legs
    that follow the primary's measured extensions ``ext[:, :6]`` (:class:`verify.follow.FollowPrimary`)."""
    runs = np.flatnonzero(which)
    if runs.size == 0:
        return cmd
    cmd = cmd.copy()
    target = follow.secondary_pose(runs, ext[runs, :6], f_sync[runs], t, labels)
    cmd[runs, 6:] = inverse_kinematics(secondary, target) - secondary.home_lengths
    return cmd


def _follow_drift(model: LoopModel, runs: list[RunSpec], step: int, admittance: AdmittanceBank,
                  factors: np.ndarray, primary: AdmittanceBank | None = None) -> None:
    """Switch each run's admittance block (and its M, D, K factors (R, 3), in place) to its drift
    schedule's gains at ``step``; the primary's blocks too (shared impedance: the same factors)."""
    for r, run in enumerate(runs):
        if run.drift is not None:
            f = run.drift.factors_at(step)
            if not np.array_equal(f, factors[r]):
                admittance.set(r, AdmittanceBlock.from_gains(model.gains.scaled(*f), model.period))
                if primary is not None:
                    primary.set(r, AdmittanceBlock.from_gains(model.primary_gains.scaled(*f), model.period))
                factors[r] = f


class _WrenchPrediction:
    """The delay compensation of docs/readings.md §29: the admittances read
    ``F_read - K_b (z_k - z_(k-d))``, z = T q_c - w the bushing deviation the compensation commands
    (the secondary's T q_c, the primary's yield w), d the prediction's horizon (R,) in samples: the
    design's ``prediction_horizon_samples``, or the driving channel's delay."""

    def __init__(self, stiffness: np.ndarray, delays: np.ndarray, samples: int) -> None:
        self.stiffness, self.delays = stiffness, delays
        self.base = int(delays.max(initial=0))                    # z_k sits at row base + k; z before k = 0 is 0
        self.z = np.zeros((samples + self.base, delays.size, 6))

    def correct(self, k: int, drive: np.ndarray, z_now: np.ndarray) -> np.ndarray:
        """The predicted wrench (R, 6) at sample ``k`` from the delivered one and z_k (R, 6)."""
        self.z[self.base + k] = z_now
        old = self.z[self.base + k - self.delays, np.arange(self.delays.size)]
        return drive - self.stiffness * (z_now - old)


class _Channels:
    """The runs' sensor channels (:class:`models.sensors.SensorChannels`): the bushing's (R, 6) and,
    for the runs whose admittance the leg-force observer drives, the legs' forces, extensions and rates
    (36 per run: the observer's kinematics through a copy of the force channel, matched to it)."""

    def __init__(self, model: LoopModel, plant: Plant, legs_runs: list[int], wrench: np.ndarray,
                 legs: np.ndarray) -> None:
        substep = model.period / plant.sensor_substeps
        self.plant, self.legs_runs = plant, legs_runs
        self.bushing = SensorChannels(model.bushing_sensor, wrench, substep)
        self.legs = SensorChannels(model.leg_sensor, legs, substep) if legs_runs else None

    def read(self, k: int, wrench: np.ndarray, legs: np.ndarray) -> tuple[np.ndarray, np.ndarray | None]:
        """Feed the substeps of the period that ended (none at k = 0) and this sample's signals
        (wrench (R, 6), legs (L, 36)); the readings handed over now."""
        if k > 0:
            lr = self.legs_runs
            for wrench_j, force_j, ext_j, rate_j in self.plant.interior():
                self.bushing.feed(wrench_j)
                if self.legs is not None:
                    self.legs.feed(np.hstack([force_j[lr], ext_j[lr], rate_j[lr]]))
        self.bushing.feed(wrench)
        if self.legs is None:
            return self.bushing.sample(), None
        self.legs.feed(legs)
        return self.bushing.sample(), self.legs.sample()


ENGINES = ("auto", "compiled", "casadi", "numpy")
"""How :func:`simulate` runs the loop: ``compiled`` the period map of :mod:`verify.period` chained in
generated C (:mod:`verify.compiled_loop`), ``casadi`` the same map in CasADi's virtual machine (no C
compiler needed), ``numpy`` the readable reference loop below (written separately: the oracle the map
is tested against), ``auto`` the compiled map where it covers the runs and the reference elsewhere."""


def simulate(model: LoopModel, runs: list[RunSpec], fidelity: str = "rigid-drive",
             engine: str = "auto", threads: int = 1) -> list[RunRecord]:
    """Simulate the runs together (same length N) on a plant fidelity and return their records.

    The loop (commands, controllers, admittance, F_in) is the same for every fidelity; the plant
    (``rigid-drive``, ``multibody`` or ``multibody-pinocchio``) turns controller outputs into leg
    motion, poses and the bushing wrench. ``engine`` (:data:`ENGINES`): ``auto`` runs the compiled period
    map where :func:`verify.compiled_loop.compiled_refusal` finds nothing it does not cover (each record
    of the numpy loop says why in ``info["engine_reason"]``); a run whose map meets an event it does not
    model (an FK failure, a state not finite, a refused leg force) is redone by the reference loop, so the records are
    the reference's in every case. ``threads``:
    how many threads step the compiled chain's chunks of runs.

    Raises
    ------
    LoopError
        On a NaN state, an FK failure or a stroke overrun, naming the time, run, platform and leg.
    """
    if fidelity not in PLANTS:
        raise LoopError(f"fidelity must be one of {sorted(PLANTS)}, got {fidelity!r}")
    if engine not in ENGINES:
        raise LoopError(f"engine must be one of {ENGINES}, got {engine!r}")
    unknown = sorted({r.force_source for r in runs} - {"bushing", "legs"})
    if unknown:
        raise LoopError(f"force_source must be 'bushing' or 'legs', got {unknown}")
    from ..models.batched import default_backend  # noqa: PLC0415
    from .compiled_loop import compiled_refusal, simulate_compiled  # noqa: PLC0415 (it builds on this module)

    refusal = compiled_refusal(model, runs, fidelity)
    if engine in ("compiled", "casadi") and refusal:
        raise LoopError(f"engine {engine!r} does not cover these runs: {refusal}; use engine 'auto' or 'numpy'")
    own_blocks = [b.name for b in model.drive_blocks]
    if own_blocks and (engine == "numpy" or refusal):
        raise LoopError(f"the loop has blocks of its own ({', '.join(own_blocks)}), which only the period map runs "
                        f"(engine 'compiled' or 'casadi'), and the map does not cover these runs: "
                        f"{refusal or 'engine numpy was asked for'}")
    if engine == "auto" and not refusal and default_backend() == "vm":
        refusal = "HEXALIGN_CASADI_BACKEND=vm (use engine 'casadi' for the map in the virtual machine)"
    if engine == "numpy" or (engine == "auto" and refusal):
        return _noted(_simulate_reference(model, runs, fidelity), refusal or "engine 'numpy' was asked for")
    machine = "casadi" if engine == "casadi" else "compiled"
    started = _time.perf_counter()           # the records' wall time includes the planning, as the reference's
    plans = _plans(model, runs)
    try:
        records, redo = simulate_compiled(model, runs, plans, threads, started, fidelity, machine)
    except CompilerUnavailable as exc:       # no working C compiler: the chain cannot exist
        if engine == "compiled":
            raise LoopError(f"engine 'compiled' needs a C compiler: {exc}") from exc
        warnings.warn(f"hexalign: the compiled loop is not available ({exc}); using "
                      f"{'the period map in the CasADi VM' if own_blocks else 'the numpy loop'}",
                      RuntimeWarning, stacklevel=2)
        if own_blocks:
            return simulate(model, runs, fidelity, "casadi", threads)
        return _noted(_simulate_reference(model, runs, fidelity), f"no C compiler: {exc}")
    if redo and own_blocks:
        raise LoopError(f"run '{runs[redo[0]].label}' meets an event the period map does not model (an FK miss, a "
                        "state that is not finite, a trip under the record or stop stroke policy), which the numpy "
                        f"loop would take over, but it cannot run the loop's own blocks ({', '.join(own_blocks)})")
    if redo:
        again = _noted(_simulate_reference(model, [runs[i] for i in redo], fidelity),
                       "an event the chain does not model (an FK miss, a state that is not finite, a leg force "
                       "reading the observer's monitor refuses, a protective stop's trip under the record or stop "
                       "stroke policy): the numpy loop redid the run")
        for i, rec in zip(redo, again):
            records[i] = rec
    return records


def _noted(records: list[RunRecord], reason: str) -> list[RunRecord]:
    """The records with ``info["engine_reason"]``: why the numpy loop ran them."""
    for rec in records:
        rec.info["engine_reason"] = reason
    return records


def compiled_covers(model: LoopModel, runs: list[RunSpec], fidelity: str) -> bool:
    """Whether :func:`simulate` (engine ``auto``) runs these runs on the compiled chain (never with
    ``HEXALIGN_CASADI_BACKEND=vm``: the chain is generated C or nothing)."""
    from ..models.batched import default_backend  # noqa: PLC0415
    from .compiled_loop import compiled_eligible  # noqa: PLC0415 (it builds on this module)

    return default_backend() != "vm" and compiled_eligible(model, runs, fidelity)


def _distinct(arrays: list[np.ndarray]) -> list[int]:
    """For each array, the index of its distinct content (0, 1, ... in order of first appearance)."""
    seen: dict[bytes, int] = {}
    return [seen.setdefault(a.tobytes(), len(seen)) for a in arrays]


def _plans(model: LoopModel, runs: list[RunSpec]) -> dict[str, np.ndarray]:
    """The plans every loop engine starts from: the primary's commanded extensions ``l1_cmd`` and
    planned poses ``p1_plan``, the secondary's planned poses through its own legs ``p2_cmd_plan`` and
    ``f_sync`` (N, R, 6 each),
    the start poses ``p1``, ``p2`` (R, 6) and the sample times ``time`` (N,)."""
    (g1, g2), wp = model.geometries, model.workpiece
    n = runs[0].workpiece_path.shape[0]
    if any(r.workpiece_path.shape[0] != n or r.asynchrony.shape[0] != n for r in runs):
        raise ValueError("all runs must have the same number of samples")
    labels = [r.label for r in runs]
    time = np.arange(n) * model.period
    # runs share their paths (a condition's, with and without admittance, over the seeds) and their
    # asynchrony draws: each distinct path and (path, draw) is planned once
    path_of = _distinct([r.workpiece_path for r in runs])
    draw_of = _distinct([np.concatenate([r.workpiece_path, r.asynchrony], axis=1) for r in runs])
    paths = np.stack([runs[path_of.index(u)].workpiece_path for u in sorted(set(path_of))], axis=1)   # (N, P, 6)
    p1_u, p2_u = wp.platform_poses(paths)
    l1_u = inverse_kinematics(g1, p1_u) - g1.home_lengths                    # primary commands
    # F_sync: the bushing wrench at the planned, synchronized poses (zero for a consistent plan)
    att_u = wp.platform_poses(wp.workpiece_pose_from_primary(p1_u))[1]
    f_sync_u = -relative_pose(att_u, p2_u) * model.bushing_stiffness
    # secondary: its planned leg curves (with the asynchrony) turned back into poses by FK (Fig. 4)
    firsts = [draw_of.index(u) for u in sorted(set(draw_of))]
    p2_async = np.stack([p2_u[:, path_of[r]] + runs[r].asynchrony for r in firsts], axis=1)   # (N, D, 6)
    fk_plan = forward_kinematics(g2, inverse_kinematics(g2, p2_async).reshape(-1, 6),
                                 guess=p2_async.reshape(-1, 6))
    if not fk_plan.all_converged:
        i = int(np.flatnonzero(~fk_plan.converged)[0])
        raise LoopError(f"run '{labels[firsts[i % len(firsts)]]}' at t = {time[i // len(firsts)]:.3f} s: FK of the "
                        f"secondary's planned legs failed: {fk_plan.reason[i]}")
    p2_cmd_u = fk_plan.pose.reshape(n, len(firsts), 6)
    p1_plan, p2_plan = p1_u[:, path_of], p2_u[:, path_of]
    l1_cmd, f_sync, p2_cmd_plan = l1_u[:, path_of], f_sync_u[:, path_of], p2_cmd_u[:, draw_of]
    return {"l1_cmd": l1_cmd, "p2_cmd_plan": p2_cmd_plan, "f_sync": f_sync, "p1": p1_plan[0], "p2": p2_plan[0],
            "p1_plan": p1_plan, "time": time}


run_plans = _plans
"""The plans of runs (:func:`_plans`), as every engine starts from them; public for what is built on
the same plans outside the loop (the exported controller's tables, :mod:`hexalign.export`)."""


def _simulate_reference(model: LoopModel, runs: list[RunSpec], fidelity: str) -> list[RunRecord]:
    """The loop in numpy, period by period (the reference of every engine)."""
    start = _time.perf_counter()
    (g, g2), wp = model.geometries, model.workpiece     # the stroke window is the same for both (LoopModel)
    n = runs[0].workpiece_path.shape[0]
    nr = len(runs)
    labels = [r.label for r in runs]
    plans = _plans(model, runs)
    time, l1_cmd, p2_cmd_plan, f_sync = plans["time"], plans["l1_cmd"], plans["p2_cmd_plan"], plans["f_sync"]
    leg_step = np.stack([r.leg_step if r.leg_step is not None else np.zeros((n, 12)) for r in runs], axis=1)
    use_adm = np.array([r.admittance for r in runs])
    plant: Plant = PLANTS[fidelity](model, runs, plans["p1"], plans["p2"])
    controllers = ControllerBank.of(model.controller, 12)      # primary legs 0-5, secondary 6-11
    xk = controllers.rest((nr,))
    xa = np.zeros((nr, 12))
    admittance = AdmittanceBank(AdmittanceBlock.from_gains(model.gains, model.period), nr)
    # shared impedance: the primary yields w on the bushing's axes, its pose moves by -T_1^-1 w
    primary = AdmittanceBank(AdmittanceBlock.from_gains(model.primary_gains, model.period), nr) if model.shared else None
    xa1 = np.zeros((nr, 12))
    p1_plan, attachment = plans["p1_plan"], wp.bushing_attachment
    factors_now = np.ones((nr, 3))
    unknown = sorted({r.force_source for r in runs} - {"bushing", "legs"})
    if unknown:
        raise LoopError(f"force_source must be 'bushing' or 'legs', got {unknown}")
    legs_runs = [r for r, run in enumerate(runs) if run.force_source == "legs" and run.admittance]
    delays = np.array([(model.leg_sensor if r in legs_runs else model.bushing_sensor).delay_samples for r in range(nr)])
    horizons = delays if model.prediction_horizon is None else np.full(nr, model.prediction_horizon)
    prediction = (_WrenchPrediction(model.bushing_stiffness, horizons, n)
                  if model.wrench_prediction and np.any(horizons > 0) else None)
    observers = {r: LegForceObserver(g, wp, model.masses, model.period, g2) for r in legs_runs}
    noise = {r: np.random.default_rng(runs[r].sensor_seed) for r in legs_runs}
    rec_est = np.full((n, nr, 6), np.nan)
    rec_res = np.full((n, nr, 6), np.nan)
    rec_pose = np.empty((n, nr, 6))
    rec_err = np.empty((n, nr, 12))
    rec_fb = np.empty((n, nr, 6))
    rec_fin = np.empty((n, nr, 6))
    rec_qc = np.empty((n, nr, 6))
    rec_p2 = np.empty((n, nr, 6))
    rec_force = np.empty((n, nr, 12))
    events: list[list[str]] = [[] for _ in runs]
    end_stops = EndStopLog(nr, g.stroke_min, g.stroke_max) if model.stroke_overrun == END_STOP else None
    monitor, stuck_values = ChannelMonitor(nr, model.period), {}
    # the sensor channels' own faults (each run's: the design's and its own), noise and monitors
    run_faults = [tuple(model.faults) + tuple(run.faults) for run in runs]
    own_faults = [tuple(run.faults) for run in runs]
    own_stuck: dict = {}
    seeds = [run.sensor_seed for run in runs]
    bushing_noise = ChannelNoise(seeds, np.repeat([model.bushing_sensor.noise, model.bushing_sensor.second_noise], 3), 0)
    length_noise = ChannelNoise(seeds, np.full(12, model.leg_sensor.second_noise), 1)
    force_noise = ChannelNoise(seeds, np.full(12, model.leg_sensor.noise), 2)
    lengths = LegLengthMonitor(nr, model.period, model.cylinder, model.leg_sensor.second_noise, fidelity,
                               departure_watched(runs))
    forces = LegForceMonitor(nr, model.period, legs_runs)
    length_held: dict = {}
    force_held: dict = {}
    sent: list = [None, None]       # the commands sent in the last two periods (R, 12), newest first
    blind = np.zeros(nr, dtype=int)  # samples each run's driving force reading has been refused for
    reads_bushing = ~np.isin(np.arange(nr), legs_runs)       # the observer-driven runs do not read it
    # the protective stop guards the cell as operated, with admittance (the runs without are the
    # paper's reference of what the asynchrony alone would do)
    clock = PathClock(nr, model.period, model.internal_force_limit, model.protective_stop_time, use_adm)
    # after a trip the secondary follows the primary's measured pose (docs/readings.md §38); the trip
    # judges the reading predicted over its channel's delay (what was commanded since it was taken)
    follow = FollowPrimary(g, wp, model.bushing_stiffness, plans["p1"], model.cylinder, model.period)
    stop_prediction = _WrenchPrediction(model.bushing_stiffness, delays, n) if np.any(delays > 0) else None
    peak = np.zeros(nr)
    for k in range(n):
        t = time[k]
        _follow_drift(model, runs, k, admittance, factors_now, primary)
        q_c = np.where((use_adm & ~clock.stopping)[:, None], xa[:, :6], 0.0)   # dropped once stopping
        if np.any(clock.stopping):    # the plans at each run's path time (k itself while none stops)
            l1_now, p2_now, sync_now, p1_now = (at_path_time(a, clock.tau) for a in (l1_cmd, p2_cmd_plan, f_sync,
                                                                                       p1_plan))
        else:
            l1_now, p2_now, sync_now, p1_now = l1_cmd[k], p2_cmd_plan[k], f_sync[k], p1_plan[k]
        if primary is not None:
            yield_w = np.where(use_adm[:, None], xa1[:, :6], 0.0)
            pose_maps = -np.linalg.inv(primary_bushing_map(p1_now, attachment))
            l1_now = inverse_kinematics(g, p1_now + np.einsum("rij,rj->ri", pose_maps, yield_w)) - g.home_lengths
        l2_cmd = inverse_kinematics(g2, p2_now + q_c) - g2.home_lengths
        cmd = np.concatenate([l1_now, l2_cmd], axis=1)                         # (R, 12)
        actual, rate = plant.legs()
        ext = actual + leg_step[k]                                             # the extensions
        # what the legs' length channels read (noise, faults) and what the controllers read: the
        # reading, or the cylinder model's prediction where the monitor refuses it (verify.leg_faults)
        ext_read = inject_legs(run_faults, "length", t, length_noise.add(ext), length_held)
        # a leg moves when the (limited) command sent in the last period changed: what drove this reading
        moving_leg = moving_legs(*sent) if sent[1] is not None else np.zeros((nr, 12), bool)
        ext_seen = lengths.update(k, ext_read, moving_leg, ~plant.held_at_stops())
        ext_follow = np.where(np.isfinite(ext_read), ext_read, ext_seen)      # the follower's
        cmd = _followed(follow, clock.stopping, cmd, ext_follow, sync_now, g2, t, labels)
        if end_stops is not None:       # the drives' software limit; the plant has the hard stops
            cmd = end_stops.limit(t, cmd)
        else:
            _check_stroke(g, cmd, "the commanded extension", t, labels, model.stroke_overrun, events)
            _check_stroke(g, ext, "the extension", t, labels, model.stroke_overrun, events)
        p2, workpiece, f_mea, force = plant.observe(ext, rate, t, labels)
        true_axial = np.array([plant.axial_forces(r, f_mea[r], runs[r].load_mass) for r in legs_runs]).reshape(-1, 12)
        leg_signals = np.hstack([true_axial, actual[legs_runs], rate[legs_runs]])     # (L, 36)
        if k == 0:
            channels = _Channels(model, plant, legs_runs, f_mea, leg_signals)
        bushing_reading, leg_reading = channels.read(k, f_mea, leg_signals)
        f_in = f_mea - sync_now                                                # the true internal force
        peak = np.maximum(peak, np.linalg.norm(f_in[:, :3], axis=1))
        reading = inject_bushing(own_faults, t, inject(model.faults, t, bushing_noise.add(bushing_reading),
                                                       stuck_values), own_stuck)
        # the cell moves when its commands change or its compensation is moving (judged frozen only then);
        # while the channel's delay line fills, its readings repeat the first sample: not judged either
        moving = (np.any(np.abs(cmd - cmd_before) > MOTION_RESOLUTION, axis=1)
                  | (use_adm & np.any(np.abs(xa[:, 6:]) * model.period > MOTION_RESOLUTION, axis=1))
                  if k > model.bushing_sensor.delay_samples else np.zeros(nr, bool))
        cmd_before = cmd
        valid = monitor.update(k, reading, reads_bushing, moving)              # faults caught, not known
        drive = np.where(valid[:, None], reading, 0.0) - sync_now             # what the admittance reads
        if legs_runs:
            measured = np.stack([leg_reading[i, :12] * (1.0 + runs[r].sensor_noise * noise[r].standard_normal(12))
                                 for i, r in enumerate(legs_runs)])
            measured = inject_legs(run_faults, "force", t, force_noise.add(measured, legs_runs), force_held, legs_runs)
            forces_valid = forces.update(k, measured, moving_leg[legs_runs])
        for i, r in enumerate(legs_runs):
            seen_ext = leg_reading[i, 12:24] + leg_step[k, r]
            seen_rate = leg_reading[i, 24:]
            try:
                est = observers[r].update(seen_ext, seen_rate, measured[i])
            except ObserverError as exc:
                raise LoopError(f"run '{labels[r]}' at t = {t:.3f} s: {exc}") from exc
            drive[r] = est.bushing_wrench - sync_now[r]
            rec_est[k, r], rec_res[k, r] = drive[r], est.resultant
            if not forces_valid[i]:       # the admittance reads the bushing while a leg's force is refused
                drive[r] = (reading[r] if np.all(np.isfinite(reading[r])) else 0.0) - sync_now[r]
        t2 = bushing_map(p2)
        z_now = np.einsum("rij,rj->ri", t2, q_c) - (yield_w if primary is not None else 0.0)
        was_stopping = clock.stopping.copy()
        clock.judge(k, drive if stop_prediction is None else stop_prediction.correct(k, drive, z_now), valid)
        # a run whose driving force reading has been refused for longer than BLIND_LIMIT stops: the
        # compensation is held and the stop cannot see the force it carries (docs/readings.md §39)
        seen = np.where(reads_bushing, valid, True)
        if legs_runs:
            seen[legs_runs] = forces_valid | np.all(np.isfinite(reading[legs_runs]), axis=1)
        blind = np.where(seen, 0, blind + 1)
        clock.blind(k, blind * model.period > BLIND_LIMIT + 1e-9, blind * model.period)
        tripped = clock.stopping & ~was_stopping
        if np.any(tripped):      # the runs tripped now follow from this sample on; their commands looked at again
            follow.extensions.begin(tripped, lengths.estimate[tripped, :6])
            cmd = _followed(follow, tripped, cmd, ext, sync_now, g2, t, labels)
            if end_stops is not None:
                cmd = end_stops.limit(t, cmd, tripped)
            else:
                _check_stroke(g, cmd, "the commanded extension", t, labels, model.stroke_overrun, events, tripped)
        if prediction is not None:
            drive = prediction.correct(k, drive, z_now)
        gen_force = np.einsum("rji,rj->ri", t2, drive)
        # controllers, then the plant over one period, then the admittance with this sample's wrench
        err = cmd - ext
        u, xk = controllers.step(xk, cmd - ext_seen)
        sent = [cmd, sent[0]]
        plant.advance(u, jammed_drives(model.faults, t))
        lengths.advance(u)
        follow.extensions.advance(u)
        clock.advance(k)
        if end_stops is not None:
            end_stops.held(t, plant.held_at_stops(), cmd)
        # a run whose reading is invalid, or that is stopping, holds its compensation: position kept,
        # velocity zeroed (with a jammed leg the compensation would push the other five legs on)
        adapting = valid & ~clock.stopping
        xa = np.where(adapting[:, None], admittance.step(xa, gen_force), np.concatenate([xa[:, :6], 0 * xa[:, 6:]], 1))
        if primary is not None:         # the primary yields to the reaction -F, on the bushing's axes
            xa1 = np.where(adapting[:, None], primary.step(xa1, -drive), np.concatenate([xa1[:, :6], 0 * xa1[:, 6:]], 1))
        bad = ~(plant.finite() & np.all(np.isfinite(xa), axis=1) & np.all(np.isfinite(xa1), axis=1))
        if np.any(bad):
            raise LoopError(f"run '{labels[int(np.flatnonzero(bad)[0])]}' at t = {t:.3f} s: the state is not "
                            "finite (NaN/inf)")
        rec_pose[k], rec_err[k], rec_fb[k], rec_fin[k], rec_qc[k], rec_force[k], rec_p2[k] = (
            workpiece, err, f_mea, f_in, q_c, force, p2)
    wall = _time.perf_counter() - start
    return [RunRecord(run.label, time, rec_pose[:, r], run.workpiece_path, rec_err[:, r], rec_fb[:, r],
                      rec_fin[:, r], rec_qc[:, r], rec_force[:, r], wall,
                      {"batch": nr, "fidelity": fidelity, "engine": "numpy",
                       "stroke_events": end_stops.periods(r) if end_stops is not None else len(events[r]),
                       "first_stroke_event": events[r][0] if events[r] else "",
                       "end_stops": end_stops.entries(r) if end_stops is not None else [],
                       "force_source": run.force_source if r in observers else "bushing",
                       "faults_injected": [fault_entry(f) for f in run_faults[r]],
                       "faults_detected": monitor.events[r] + lengths.events[r] + forces.events.get(r, []),
                       "protective_stop": clock.stops[r], "internal_force_peak_N": float(peak[r]),
                       "internal_force_limit_N": model.internal_force_limit},
                      rec_est[:, r] if r in observers else None, rec_res[:, r] if r in observers else None,
                      rec_p2[:, r])
            for r, run in enumerate(runs)]
