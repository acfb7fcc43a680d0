"""The report's fixed-structure study: a per-leg PID tuned by :func:`synthesis.structured.hinfstruct`
on the paper's mixed-sensitivity problem, side by side with the full-order controller (gamma, the
sampled loop's margins, the leg step, and the headline condition's suppression in the loop)."""

from __future__ import annotations

import control as ct
import numpy as np

from .problem import position_problem
from .design.cell import Cell
from .design.spec import Design
from .position import SynthesisResult
from .synthesis.plant import mixed_sensitivity_plant
from .synthesis.position_loop import DiscreteController, discretize, output_step_recovery
from .synthesis.structured import hinfstruct
from .studies import LoopEntry, PidStudy

__all__ = ["pid_study"]


def _loop_entry(design: Design, sampled: DiscreteController, gamma: float, condition: int,
                cell: Cell | None) -> LoopEntry:
    from .simulation import campaign  # noqa: PLC0415

    G = position_problem(design)[0]
    recovery, final = output_step_recovery(sampled, G, design.disturbances.step.size, design.acceptance.leg_length)
    cond = campaign(design, [condition], seeds=1, workers=1, controller=sampled.controller,
                    cell=cell).condition(condition)
    return LoopEntry(gamma, int(sampled.controller.nstates), sampled.gain_margin, sampled.phase_margin_deg,
                     sampled.delay_margin * 1e3, recovery * 1e3, final * 1e3, cond.suppression,
                     float(np.abs(cond.final_error[:3]).max() * 1e3))


def pid_study(design: Design, position: SynthesisResult, condition: int = 6,
              cell: Cell | None = None) -> tuple[PidStudy, ct.StateSpace]:
    """The PID and the full-order controller on the same problem (the design's route: continuous, or
    ZOH-sampled at the control period) and in the same loop (condition ``condition``, seed 0, in
    ``cell``: the design's as the command built it, else built); and the PID at the control period."""
    G, W1, W2, W3 = position_problem(design)
    period = design.simulation.control_period
    P = mixed_sensitivity_plant(G, W1, W2, W3)
    if design.position_route == "at-control-rate":
        # the full-order controller was synthesised on the sampled problem: so is the PID (a discrete PID)
        P = ct.c2d(P, period, method="zoh")
    pid = hinfstruct(P, 1, 1, "pid", lower_bound=position.gamma_opt)
    sampled = discretize(pid.controller, period, G)
    return PidStudy(condition, pid.parameters, pid.lower_bound, pid.certificate.gamma, pid.certificate.holds,
                    _loop_entry(design, sampled, pid.gamma, condition, cell),
                    _loop_entry(design, position.sampled, position.hinf.closed_loop_norm, condition, cell)), \
        sampled.controller
