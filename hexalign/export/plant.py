"""The cell's multibody plant, as it is exported: the plant block the compiled engine runs
(:class:`verify.blocks.MultibodyPlantBlock`: both platforms, their legs, servo screws and motor sides,
the welded workpiece and the bushing, in pose coordinates, the period in the design's substeps), split
into what it shows at a sample and its advance over the period."""

from __future__ import annotations

import casadi as ca

from ..verify.blocks import MultibodyPlantBlock
from ..verify.blocks.base import split
from ..verify.model import LoopModel

__all__ = ["plant_functions", "PLANT_SHOWN"]

PLANT_SHOWN = (("actual", 12), ("f_mea", 6), ("pose", 12))
"""What the exported plant shows at a sample: the drives' extensions (m), the bushing wrench (N, N m) and
both platforms' poses (m, rad: primary then secondary)."""


def plant_functions(model: LoopModel) -> tuple[ca.Function, ca.Function, MultibodyPlantBlock]:
    """``hx_plant_output(x) -> shown`` (:data:`PLANT_SHOWN` stacked, at the state ``x``) and
    ``hx_plant_step(x, u, free) -> x+`` (the period under the servo commands ``u`` (12, m) with the
    drives ``free`` (12: 0 jammed)), and the block; ``x`` the block's states stacked."""
    block = MultibodyPlantBlock(model, sensor_filter=False)     # the wrench itself: a sensor's filter is the machine's
    x, u, free = ca.MX.sym("x", block.state_size), ca.MX.sym("u", 12), ca.MX.sym("free", 12)
    xs = split(x, block.states)
    y = block.output(xs, {})
    shown = ca.Function("hx_plant_output", [x], [ca.vertcat(y["actual"], y["f_mea"], xs["x"][:12])])
    nxt = block.update(xs, {"u": u, "free": free, "leg_step": ca.MX.zeros(12)}, y)
    step = ca.Function("hx_plant_step", [x, u, free], [ca.vertcat(*[nxt[n] for n, _ in block.states])])
    return shown, step, block
