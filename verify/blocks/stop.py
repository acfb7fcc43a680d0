"""The protective stop's reaction as blocks of the loop (docs/readings.md §22, §38, §48): from the trip's
sample on the compensation is held and dropped, and the secondary follows the primary's measured pose.

When a run trips is found outside these blocks (the compiled engine runs the chain once to the first
sample the map flags, :mod:`verify.compiled_loop`), and so is the path clock's ramp, which moves the
plans' time: the map then takes ``stopping`` (1 from the trip's sample on) and ``tripped`` (1 at that
sample only) as inputs, beside the plans tabulated along the ramp. The blocks:

- :class:`ProtectiveStop`, :class:`StopHold`: the secondary's compensation q_c is dropped after the
  trip's sample; the admittances adapt only while the reading is valid and the run is not stopping;
- :class:`FollowPrimary`: the pose the secondary follows (the law of :class:`verify.follow.FollowPrimary`,
  written separately there as the reference): the primary's extensions as
  :class:`verify.follow.FollowedExtensions` takes them (the cylinder model G(z) anchored at the trip to
  the length monitor's prediction, plus the measured departure, its first
  :data:`verify.follow.FAST_DEPARTURE` low-passed at :data:`verify.follow.FOLLOW_CORNER`), FK of the
  primary, the welded workpiece's attachment frame, the planned relative pose ``-F_sync / K_b`` on top;
- :class:`FollowedCommands`: the secondary's commands replaced by its IK of that pose, then the drives'
  software limit; beside them what the channel's monitor judges at the trip's sample (the commands as
  they were before the trip was found, as the reference judges them).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ...models.geometry import StewartGeometry, WorkpieceGeometry
from ...models.symbolic_kinematics import lengths, rotation, warm_newton
from ..follow import FAST_DEPARTURE, FOLLOW_CORNER
from .base import Block, with_parameters

__all__ = ["ProtectiveStop", "StopHold", "FollowPrimary", "FollowedCommands", "FOLLOW_ITERATIONS"]

FOLLOW_ITERATIONS = 6
"""Newton iterations of the follower's FK per sample: at the trip it starts from the primary's planned
pose (the tracking error away: micrometres, millimetres with a jammed leg), then from its last pose; an
iterate within half of the FK tolerance is kept, so the extra iterations cost nothing in precision."""


class ProtectiveStop(Block):
    """What the trip changes in the secondary's compensation. Inputs: ``stopping`` (1 from the trip's
    sample on), ``tripped`` (1 at the trip's sample) and ``on`` (1: the run has admittance). Output:
    ``compensating`` (on, but 0 after the trip's sample: q_c dropped)."""

    name = "stop"
    inputs = (("stopping", 1), ("tripped", 1), ("on", 1))
    outputs = (("compensating", 1),)
    feedthrough = frozenset(n for n, _ in inputs)

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        return {"compensating": u["on"] * (1 - u["stopping"] + u["tripped"])}


class StopHold(Block):
    """What the trip changes in the admittances' adaptation (a block apart from :class:`ProtectiveStop`:
    the reading's validity depends on the commands, which depend on q_c). Inputs: the monitor's ``valid``
    (1) and ``stopping`` (1). Output: ``adapting`` (valid and not stopping: the compensation is held,
    position kept and rate zeroed, from the trip's sample on)."""

    name = "hold"
    inputs = (("valid", 1), ("stopping", 1))
    outputs = (("adapting", 1),)
    feedthrough = frozenset(n for n, _ in inputs)

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        return {"adapting": u["valid"] * (1 - u["stopping"])}


def _rotation_of_vector(v: Any) -> Any:
    """The rotation matrix of a rotation vector ``v`` (3,), rad (Rodrigues; its series below 1e-4 rad)."""
    theta2 = ca.dot(v, v)
    theta = ca.sqrt(theta2)
    small = theta2 < 1e-8
    a = ca.if_else(small, 1 - theta2 / 6 + theta2 ** 2 / 120, ca.sin(theta) / ca.fmax(theta, 1e-300))
    b = ca.if_else(small, 0.5 - theta2 / 24 + theta2 ** 2 / 720, (1 - ca.cos(theta)) / ca.fmax(theta2, 1e-300))
    k = ca.vertcat(ca.horzcat(0, -v[2], v[1]), ca.horzcat(v[2], 0, -v[0]), ca.horzcat(-v[1], v[0], 0))
    return ca.SX.eye(3) + a * k + b * ca.mtimes(k, k)


def _angles(rot: Any) -> Any:
    """ZYX Euler angles (phi, theta, psi) of ``rot`` (3, 3), the branch |theta| <= pi/2 (as
    :func:`models.geometry.euler_zyx`)."""
    return ca.vertcat(ca.atan2(rot[2, 1], rot[2, 2]), ca.asin(ca.fmin(ca.fmax(-rot[2, 0], -1.0), 1.0)),
                      ca.atan2(rot[1, 0], rot[0, 0]))


def follow_function(primary: StewartGeometry, workpiece: WorkpieceGeometry, stiffness: np.ndarray | None = None
                    ) -> ca.Function:
    """(FK guess (6), the primary's followed extensions (6), m, F_sync (6)) -> (the secondary's target pose
    (6), the primary's pose (6), FK residual (1), m, assembly mode kept (1)), one SX function; the bushing's
    ``stiffness`` (6) written into it, or with None a fourth input of the function."""
    guess, ext, sync = ca.SX.sym("guess", 6), ca.SX.sym("ext", 6), ca.SX.sym("sync", 6)
    k_b = ca.SX.sym("stiffness", 6) if stiffness is None else ca.DM(np.asarray(stiffness, float))
    pose, residual, mode = warm_newton(primary, guess, ca.DM(primary.home_lengths) + ext, FOLLOW_ITERATIONS)
    rot = rotation(pose[3:])               # the workpiece's and the attachment frames' axes are the primary's
    centre = ca.DM(workpiece.primary_base) + pose[:3] - ca.mtimes(rot, ca.DM(workpiece.primary_attachment))
    attachment = centre + ca.mtimes(rot, ca.DM(workpiece.secondary_attachment)) - ca.DM(workpiece.secondary_base)
    planned = -sync / k_b                                             # the planned relative pose
    target = ca.vertcat(attachment + ca.mtimes(rot, planned[:3]),
                        _angles(ca.mtimes(rot, _rotation_of_vector(planned[3:]))))
    arguments = [guess, ext, sync] + ([k_b] if stiffness is None else [])
    return ca.Function("hx_follow_primary", arguments, [target, pose, residual, mode], {"cse": True})


class FollowPrimary(Block):
    """The secondary's target pose after the trip (module docstring).

    Inputs: ``stopping``, ``tripped`` (1 each), the drives' ``actual`` extensions and the ``leg_step``
    (12 each: the true extensions the follower takes at the trip's sample), the length channels'
    ``reading`` (12: taken after the trip where finite) and the monitor's ``seen`` (12: else), its
    prediction ``anchor`` (24: [l, l'] leg by leg, :class:`verify.blocks.LegLengthMonitorBlock`'s
    ``estimate``: G(z) is anchored to the primary's at the trip), the servo commands ``u`` (12), F_sync
    ``sync`` (6) and the primary's planned pose ``p1_plan`` (6: FK's start at the trip). Outputs:
    ``target`` (6), the FK's ``fk_residual`` (1, m) and ``fk_mode`` (1: the assembly mode kept). States:
    G(z) of the primary's legs ``model`` (12, [l, l'] leg by leg), the low-passed departure ``slow`` (6),
    FK's warm start ``guess`` (6).

    Parameters
    ----------
    primary : StewartGeometry
    workpiece : WorkpieceGeometry
    stiffness : ndarray (6,)
        The bushing's stiffness, N/m and N m/rad.
    cylinder : tuple of ndarray
        G(z), (A (2, 2), B (2, 1)) with state [l, l'].
    period : float
        s.
    parametric : bool
        The stiffness read as the input ``prediction_stiffness`` (6; the bushing's, as the wrench prediction
        reads it) instead of written into the code (the compiled chain's map: :mod:`verify.chain_parameters`).
    """

    name = "follower"
    inputs = (("stopping", 1), ("tripped", 1), ("actual", 12), ("leg_step", 12), ("reading", 12), ("seen", 12),
              ("anchor", 24), ("u", 12), ("sync", 6), ("p1_plan", 6))
    outputs = (("target", 6), ("fk_residual", 1), ("fk_mode", 1))
    states = (("model", 12), ("slow", 6), ("guess", 6))
    feedthrough = frozenset(n for n, _ in inputs if n != "u")

    def __init__(self, primary: StewartGeometry, workpiece: WorkpieceGeometry, stiffness: np.ndarray,
                 cylinder: tuple[np.ndarray, ...], period: float, parametric: bool = False) -> None:
        self.primary, self.workpiece, self.stiffness = primary, workpiece, np.asarray(stiffness, float)
        self.a, self.b = (np.asarray(m, float) for m in cylinder[:2])
        self.gain = 1.0 - np.exp(-2.0 * np.pi * FOLLOW_CORNER * period)
        self._follow = follow_function(primary, workpiece, None if parametric else self.stiffness)
        if parametric:
            with_parameters(self, (("prediction_stiffness", 6),))

    def _follows(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        tripped, stopping = u["tripped"], u["stopping"]
        true = u["actual"][:6] + u["leg_step"][:6]
        reading = u["reading"][:6]
        later = ca.if_else(ca.fabs(reading) < np.inf, reading, u["seen"][:6])
        measured = ca.if_else(tripped, true, later)
        model = ca.if_else(tripped, ca.reshape(u["anchor"][:12], 2, 6), ca.reshape(x["model"], 2, 6))
        expected = model[0, :].T
        departure = measured - expected
        small = ca.fmin(ca.fmax(departure, -FAST_DEPARTURE), FAST_DEPARTURE)
        slow = ca.if_else(tripped, ca.DM.zeros(6, 1), x["slow"])
        slow = slow + self.gain * (small - slow)
        # before the trip the followed extensions are the true ones (the output unused, kept finite)
        followed = ca.if_else(stopping, expected + (departure - small) + slow, true)
        guess = ca.if_else(stopping * (1 - tripped), x["guess"], u["p1_plan"])
        stiffness = [u["prediction_stiffness"]] if self.parameters else []
        target, pose, residual, mode = self._follow(guess, followed, u["sync"], *stiffness)
        return {"target": target, "fk_residual": residual, "fk_mode": mode, "_model": model, "_slow": slow,
                "_pose": pose}

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        return self._follows(x, u)

    def update(self, x: dict[str, Any], u: dict[str, Any], y: dict[str, Any]) -> dict[str, Any]:
        stopping = u["stopping"]
        advanced = ca.mtimes(ca.DM(self.a), y["_model"]) + ca.mtimes(ca.DM(self.b), u["u"][:6].T)
        return {"model": ca.if_else(stopping, ca.reshape(advanced, 12, 1), ca.DM.zeros(12, 1)),
                "slow": ca.if_else(stopping, y["_slow"], ca.DM.zeros(6, 1)),
                "guess": ca.if_else(stopping, y["_pose"], u["p1_plan"])}


class FollowedCommands(Block):
    """The twelve commands after the trip: the secondary's replaced by its IK of the follower's
    ``target`` while ``stopping``, then limited to the stroke window (with ``limit``).

    Inputs: the commands before the limit ``cmd_raw`` (12, m, :class:`verify.blocks.LegCommands`'),
    ``target`` (6), ``stopping`` and ``tripped`` (1 each). Outputs: ``sent_raw`` (12: before the limit;
    at the trip's sample the primary's already limited, as the reference limits the commands once before
    the trip is found and the followed ones again), ``sent`` (12: what the drives get) and ``judged``
    (12: what the channel's monitor compares, the limited commands before the follower at the trip's
    sample, the sent ones otherwise)."""

    name = "followed"
    inputs = (("cmd_raw", 12), ("target", 6), ("stopping", 1), ("tripped", 1))
    outputs = (("sent_raw", 12), ("sent", 12), ("judged", 12))
    feedthrough = frozenset(n for n, _ in inputs)

    def __init__(self, secondary: StewartGeometry, low: float, high: float, limit: bool = True,
                 parametric: bool = False) -> None:
        self.secondary, self.low, self.high, self.limit = secondary, float(low), float(high), limit
        if parametric and limit:   # the window an input ``stroke`` (2: min, max, m), as LegCommands reads it
            with_parameters(self, (("stroke", 2),))

    def _limited(self, cmd: Any, u: dict[str, Any]) -> Any:
        if not self.limit:
            return cmd
        low, high = (u["stroke"][0], u["stroke"][1]) if self.parameters else (self.low, self.high)
        return ca.fmin(ca.fmax(cmd, low), high)

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        plain = u["cmd_raw"]
        follows = lengths(self.secondary, u["target"]) - ca.DM(self.secondary.home_lengths)
        primary = ca.if_else(u["tripped"], self._limited(plain[:6], u), plain[:6])
        raw = ca.vertcat(primary, ca.if_else(u["stopping"], follows, plain[6:]))
        sent = self._limited(raw, u)
        return {"sent_raw": raw, "sent": sent, "judged": ca.if_else(u["tripped"], self._limited(plain, u), sent)}
