"""The controller half of the period map, as it is exported.

:func:`controller_map` is :func:`verify.period.loop_map` with :class:`verify.blocks.MeasuredPlantBlock`
in the plant's place: every block of the loop the engines run (the position controllers, the
commands with the software limit, the force channel's delay line, F_in = F_mea - F_sync, the wrench
prediction, the admittances of both modes, the channel's fault monitor), fed by what the machine
measures (the legs' lengths and the bushing wrench). It is the same wiring, not a second one: a block
changed in :mod:`verify.blocks` changes the simulated loop and the exported controller together.

:func:`controller_tables` are the inputs of the map a controller on the machine takes from its
planner: for each condition the primary's planned commands and pose, the secondary's planned pose and
F_sync at every sample; for each seed the asynchrony the simulation adds to the secondary's plan and the
admittance blocks of its drift schedule (the design's disturbances, drawn where the simulation draws
them).
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from ..plan import build_plan
from ..verify.blocks import ChannelMonitorBlock, MeasuredPlantBlock, MultibodyPlantBlock, coefficients_of_gains
from ..verify.campaign import CampaignPlan, run_specs
from ..verify.compiled_loop import definition, multibody_initial_state
from ..verify.faults import jammed_drives
from ..verify.loop import run_plans
from ..verify.model import LoopModel
from ..verify.period import loop_map
from ..verify.wire import PeriodMap
from ..design.spec import Design

__all__ = ["CONTROLLER_OUTPUTS", "controller_map", "controller_function", "ControllerTables", "controller_tables"]

CONTROLLER_OUTPUTS = ["controllers.u", "monitor.valid", "monitor.trip", "synced.f_in", "admittance.position",
                      "plant.residual"]
"""What the exported controller shows each sample, as ``block.port`` of the map: the twelve servo commands
(m, extensions), whether the channel's reading is accepted (1) or refused (0: a fault detected), the
protective stop's trip (1), F_in (6), the compensation q_c (6) and the secondary's forward-kinematics
residual (m)."""


def controller_map(model: LoopModel) -> PeriodMap:
    """The period map of ``model``'s controller (module docstring), the fault monitor included."""
    monitor = ChannelMonitorBlock(model.period, model.internal_force_limit)
    return loop_map(MeasuredPlantBlock(model.geometry, model.secondary_geometry), definition(model), monitor)


def controller_function(pmap: PeriodMap, name: str = "hx_controller_map") -> ca.Function:
    """The map as ``name(state, inputs) -> (state+, outputs)`` (SX, common subexpressions eliminated),
    the outputs :data:`CONTROLLER_OUTPUTS`."""
    return pmap.function(name, CONTROLLER_OUTPUTS, {"cse": True}, ca.SX)


@dataclass(frozen=True)
class ControllerTables:
    """The planner's side of the exported controller, at every sample ``k`` of the design's run (SI).

    Attributes
    ----------
    samples : int
        N, the samples of a run (``duration / period + 1``).
    conditions : tuple of int
        The condition ids tabulated, in order.
    seeds : tuple of int
        The disturbance seeds tabulated (offsets added to the design's seeds, as ``simulate --seed``).
    l1_plan, p1_plan, p2_plan, sync : ndarray (C, N, 6)
        Per condition: the primary's planned extensions, its planned pose, the secondary's planned pose
        without the asynchrony and F_sync.
    p1_start, p2_start : ndarray (C, 6)
        The start poses.
    load_mass : ndarray (C,)
        The workpiece's mass, kg.
    plant_state0 : ndarray (C, n)
        The multibody plant block's states at the start (:func:`verify.compiled_loop.multibody_initial_state`,
        laid out as the block's states).
    asynchrony : ndarray (S, N, 6)
        Per seed: what the simulation adds to the secondary's planned pose.
    switch_steps : ndarray (S, G) of int
        Per seed: the samples at which the drift schedule switches (G segments).
    coefficients, primary_coefficients : ndarray (S, G + 1, 36)
        Per seed: the secondary's (and, shared impedance, the primary's; else zeros) admittance blocks,
        nominal first, then after each switch.
    delay_samples : int
        The bushing channel's delay (the monitor judges a reading from the sample after it).
    free : ndarray (N, 12)
        1 where a drive moves, 0 where the design's ``[[faults]]`` jam it.
    """

    samples: int
    conditions: tuple[int, ...]
    seeds: tuple[int, ...]
    l1_plan: np.ndarray
    p1_plan: np.ndarray
    p2_plan: np.ndarray
    sync: np.ndarray
    p1_start: np.ndarray
    p2_start: np.ndarray
    load_mass: np.ndarray
    plant_state0: np.ndarray
    asynchrony: np.ndarray
    switch_steps: np.ndarray
    coefficients: np.ndarray
    primary_coefficients: np.ndarray
    delay_samples: int
    free: np.ndarray

    def inputs(self, pmap: PeriodMap, condition: int, seed: int, k: int, admittance: bool = True,
               drift: bool = False) -> dict[str, np.ndarray]:
        """The map's planner-side inputs at sample ``k`` (held at the last sample after the run), as
        the exported controller builds them (its C code does the same), by name."""
        c, s = self.conditions.index(condition), self.seeds.index(seed)
        k_t = min(k, self.samples - 1)
        block = int(np.searchsorted(self.switch_steps[s], k, side="right")) if drift else 0
        out = {"l1_plan": self.l1_plan[c, k_t], "p1_plan": self.p1_plan[c, k_t],
               "p2_plan": self.p2_plan[c, k_t] + self.asynchrony[s, k_t], "sync": self.sync[c, k_t],
               "first": np.array([1.0 if k == 0 else 0.0]), "on": np.array([1.0 if admittance else 0.0]),
               "coefficients": self.coefficients[s, block],
               "judged": np.array([1.0 if k > self.delay_samples else 0.0])}
        if "primary_coefficients" in pmap.input_layout:
            out["primary_coefficients"] = self.primary_coefficients[s, block]
        return out

    def run_inputs(self, pmap: PeriodMap, condition: int, seed: int, measured: np.ndarray, admittance: bool = True,
                   drift: bool = True) -> np.ndarray:
        """The map's whole input vector (N, inputs) of a recorded run: the planner's side as
        :meth:`inputs` builds it and ``measured`` (N, 18: the twelve leg lengths in mm and the bushing
        wrench in N and N m, as the FMUs name them) at every sample."""
        out = np.empty((measured.shape[0], pmap.input_size))
        for k, row in enumerate(np.asarray(measured, float)):
            values = self.inputs(pmap, condition, seed, k, admittance, drift)
            values["lengths"], values["wrench"] = row[:12] * 1e-3, row[12:]
            out[k] = pmap.pack(values, pmap.input_layout, pmap.input_size)
        return out


def controller_tables(design: Design, model: LoopModel, conditions: list[int], seeds: list[int],
                      plan: CampaignPlan | None = None) -> ControllerTables:
    """The tables of ``conditions`` and ``seeds`` (module docstring), from the same plans and draws
    :func:`hexalign.simulate` runs (:func:`verify.campaign.run_specs`, :func:`verify.loop.run_plans`)."""
    plan = plan or build_plan(design)
    per: dict[str, list[np.ndarray]] = {k: [] for k in ("l1", "p1", "p2", "sync", "p1s", "p2s", "mass", "x0")}
    plant = MultibodyPlantBlock(model, sensor_filter=False)     # the plant FMU's states (plant.py)
    for cid in conditions:
        runs = run_specs(plan, [cid], 1, admittance=(True,), seed_offset=seeds[0])
        p = run_plans(model, runs)
        p2_nominal = p["p2_cmd_plan"][:, 0] - runs[0].asynchrony
        per["l1"].append(p["l1_cmd"][:, 0])
        per["p1"].append(p["p1_plan"][:, 0])
        per["p2"].append(p2_nominal)
        per["sync"].append(p["f_sync"][:, 0])
        per["p1s"].append(p["p1"][0])
        per["p2s"].append(p["p2"][0])
        per["mass"].append(runs[0].load_mass)
        start = multibody_initial_state(model, p["p1"][:1], p["p2"][:1], np.array([runs[0].load_mass]))
        x0, at = np.zeros(plant.state_size), 0
        for name, size in plant.states:
            if f"plant.{name}" in start:
                x0[at:at + size] = start[f"plant.{name}"][0]
            at += size
        per["x0"].append(x0)
    asynchrony, steps, coefficients, primary = [], [], [], []
    for s in seeds:
        run = run_specs(plan, [conditions[0]], 1, admittance=(True,), seed_offset=s)[0]
        asynchrony.append(run.asynchrony)
        factors = np.vstack([np.ones(3), run.drift.factors])
        steps.append(np.asarray(run.drift.steps, int))
        coefficients.append([coefficients_of_gains(model.gains.scaled(*f), model.period) for f in factors])
        primary.append([coefficients_of_gains(model.primary_gains.scaled(*f), model.period)
                        if model.primary_gains is not None else np.zeros(36) for f in factors])
    n = plan.time.size
    free = np.ones((n, 12))
    for k, t in enumerate(plan.time):
        jammed = jammed_drives(model.faults, t)
        if jammed is not None:
            free[k, jammed] = 0.0
    return ControllerTables(n, tuple(conditions), tuple(seeds), np.array(per["l1"]), np.array(per["p1"]),
                            np.array(per["p2"]), np.array(per["sync"]), np.array(per["p1s"]),
                            np.array(per["p2s"]), np.array(per["mass"], float), np.array(per["x0"]),
                            np.array(asynchrony), np.array(steps), np.array(coefficients), np.array(primary),
                            int(model.bushing_sensor.delay_samples), free)
