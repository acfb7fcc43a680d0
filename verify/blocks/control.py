"""The position side of the loop: the leg commands (the secondary's IK of the compensated pose, the
primary's of its yield in shared impedance, the drives' software limit) and the twelve per-leg
position controllers."""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ...models.geometry import StewartGeometry
from ...models.symbolic_kinematics import euler_rate, lengths, rotation
from .base import Block, with_parameters

__all__ = ["LegCommands", "PositionControllers", "bushing_map_sym", "primary_bushing_map_sym"]


def bushing_map_sym(pose: Any) -> Any:
    """T (6, 6) of :func:`synthesis.compensation.bushing_map`, symbolically."""
    rot_t = rotation(pose[3:]).T
    z = ca.SX.zeros(3, 3) if isinstance(pose, ca.SX) else ca.MX.zeros(3, 3)
    return ca.vertcat(ca.horzcat(rot_t, z), ca.horzcat(z, ca.mtimes(rot_t, euler_rate(pose[3:]))))


def primary_bushing_map_sym(pose: Any, attachment: np.ndarray) -> Any:
    """T_1 (6, 6) of :func:`synthesis.compensation.primary_bushing_map`, symbolically."""
    rot, p = np.asarray(attachment, float)[:3, :3], np.asarray(attachment, float)[:3, 3]
    skew = np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
    adjoint_inv = np.zeros((6, 6))
    adjoint_inv[:3, :3], adjoint_inv[:3, 3:], adjoint_inv[3:, 3:] = rot.T, -rot.T @ skew, rot.T
    return -ca.mtimes(ca.DM(adjoint_inv), bushing_map_sym(pose))


class LegCommands(Block):
    """The twelve leg commands of a period (extensions, m).

    Inputs: the primary's planned commands ``l1_plan`` (6) and pose ``p1_plan`` (6), the secondary's
    planned pose ``p2_plan`` (6), the compensation ``q_c`` (6) and, in shared impedance, the primary's
    yield ``w`` (6) on the bushing's axes (its pose moves by ``-T_1^-1 w``). Outputs: ``cmd_raw`` (12)
    and ``cmd`` (12), the latter limited to the stroke window (the drives' software limit; with
    ``limit`` False, ``stroke_overrun`` other than ``end-stop``, the command itself).
    """

    name = "commands"
    outputs = (("cmd_raw", 12), ("cmd", 12))

    def __init__(self, primary: StewartGeometry, secondary: StewartGeometry, attachment: np.ndarray | None,
                 limit: bool = True, parametric: bool = False) -> None:
        self.primary, self.secondary, self.limit = primary, secondary, limit
        self.attachment = None if attachment is None else np.asarray(attachment, float)
        shared = self.attachment is not None
        self.inputs = (("l1_plan", 6), ("p1_plan", 6), ("p2_plan", 6), ("q_c", 6)) + ((("w", 6),) if shared else ())
        self.feedthrough = frozenset(n for n, _ in self.inputs)
        if parametric and limit:   # the window an input ``stroke`` (2: min, max, m), not the secondary's
            with_parameters(self, (("stroke", 2),))

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        g1, g2 = self.primary, self.secondary
        if self.attachment is None:
            l1 = u["l1_plan"]
        else:
            t1 = primary_bushing_map_sym(u["p1_plan"], self.attachment)
            l1 = lengths(g1, u["p1_plan"] - ca.solve(t1, u["w"])) - ca.DM(g1.home_lengths)
        l2 = lengths(g2, u["p2_plan"] + u["q_c"]) - ca.DM(g2.home_lengths)
        raw = ca.vertcat(l1, l2)
        low, high = (u["stroke"][0], u["stroke"][1]) if self.parameters else (g2.stroke_min, g2.stroke_max)
        cmd = ca.fmin(ca.fmax(raw, low), high) if self.limit else raw
        return {"cmd_raw": raw, "cmd": cmd}


class PositionControllers(Block):
    """Twelve copies of the discrete per-leg controller u = K(z) e, e = cmd - (actual + leg_step).

    States ``x`` (12 nk): controller j's states at ``j nk .. (j + 1) nk``. Inputs: ``cmd`` (12), the
    drives' ``actual`` extensions (12) and the output disturbance ``leg_step`` (12), m; with ``reads``,
    also ``seen`` (12, m): the extensions as the legs' length channels and their monitor hand them
    over (:class:`verify.blocks.LegLengthMonitorBlock`), from which the controllers then work,
    e = cmd - seen. Outputs: the true errors ``err`` (12) and the servo commands ``u`` (12), m.
    """

    name = "controllers"
    outputs = (("err", 12), ("u", 12))

    def __init__(self, controller: tuple[np.ndarray, ...], reads: bool = False) -> None:
        self.a, self.b, self.c, self.d = (np.asarray(m, dtype=float) for m in controller)
        self.order = self.a.shape[0]
        self.states = (("x", 12 * self.order),)
        self.inputs = (("cmd", 12), ("actual", 12), ("leg_step", 12)) + ((("seen", 12),) if reads else ())
        self.feedthrough = frozenset(n for n, _ in self.inputs)
        self.reads = reads

    def _error(self, u: dict[str, Any]) -> Any:
        """The error the controllers work from."""
        return u["cmd"] - u["seen"] if self.reads else u["cmd"] - (u["actual"] + u["leg_step"])

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        err = u["cmd"] - (u["actual"] + u["leg_step"])
        xk = ca.reshape(x["x"], self.order, 12)
        return {"err": err, "u": ca.mtimes(ca.DM(self.c), xk).T + self.d[0, 0] * self._error(u)}

    def update(self, x: dict[str, Any], u: dict[str, Any], y: dict[str, Any]) -> dict[str, Any]:
        xk = ca.reshape(x["x"], self.order, 12)
        nxt = ca.mtimes(ca.DM(self.a), xk) + ca.mtimes(ca.DM(self.b), self._error(u).T)
        return {"x": ca.reshape(nxt, 12 * self.order, 1)}
