"""The secondary's compensation loop as blocks, and the one builder of its sampled-loop matrices.

The loop (paper Fig. 4, linearised about an operating pose of the secondary), for ``n`` pose
axes (6 coupled axes for the certificate, 1 axis for the tuning surrogate):

    F -> admittance (ZOH, eq. 15) -> q_c -> l_c = J (q_c + Delta q) -> n per-leg position loops
    (H-infinity controller + ZOH cylinder) -> extensions l and rates l' -> pose deviation
    J^-1 l -> bushing wrench (stiffness K_b and damping D_b in the bushing frame, map T) ->
    generalised force F = -T^T (K_b T J^-1 l + D_b T J^-1 l') -> (d samples of wrench delay) -> F

The blocks (:class:`AdmittanceBlock`, :class:`ControllerBank`, :class:`CylinderBank`,
:class:`BushingBlock`, :class:`WrenchDelay`) hold the discrete matrices; the certificate and
the tuning surrogate wire them with :func:`sampled_loop`, and the nonlinear simulation
(:mod:`verify.loop`) steps the same blocks: the runs' admittance blocks in an
:class:`AdmittanceBank`, the controller bank, and (in its rigid-drive plant) the cylinder bank.

State layout of :func:`sampled_loop` (see :class:`SampledLoop`): admittance ``[q_c (n); q_c' (n)]``,
cylinders ``[l_1, l_1', l_2, l_2', ...]``, controllers (``nk`` states per leg, leg by leg), wrench
delay line ``d_1 (newest), ..., d_d`` (``n`` each).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import TYPE_CHECKING, Any

import numpy as np

from ..models.geometry import euler_rate_matrix, rotation_zyx
from .admittance import AdmittanceGains, admittance_axes_zoh

if TYPE_CHECKING:
    import control as ct

__all__ = ["AdmittanceBlock", "AdmittanceBank", "ControllerBank", "CylinderBank", "BushingBlock", "WrenchDelay", "SampledLoop",
           "sampled_loop", "bushing_map", "primary_bushing_map", "PrimaryCompliance"]


def _bank(matrix: np.ndarray, copies: int) -> np.ndarray:
    """Block-diagonal of ``copies`` copies of ``matrix``."""
    return np.kron(np.eye(copies), matrix)


@dataclass(frozen=True)
class AdmittanceBlock:
    """The discrete admittance of ``n`` decoupled pose axes (eq. 15, exact for a held input).

    Attributes
    ----------
    a, b : ndarray (2n, 2n), (2n, n)
        :func:`synthesis.admittance.admittance_axes_zoh` (ZOH): state ``[q_c (n); q_c' (n)]`` (m or
        rad, m/s or rad/s), input the generalised force F (n,) in N or N m.
    period : float
        The control period, s.
    """

    a: np.ndarray
    b: np.ndarray
    period: float

    @property
    def system(self) -> ct.StateSpace:
        """The block as python-control's :func:`synthesis.admittance.admittance_axes_discrete` gives it:
        outputs ``[q_c; q_c']``, ``dt`` the period."""
        import control as ct  # noqa: PLC0415

        return ct.ss(self.a, self.b, np.eye(self.b.shape[0]), np.zeros(self.b.shape), self.period)

    @classmethod
    def discretise(cls, mass: Any, damping: Any, stiffness: Any, period: float) -> "AdmittanceBlock":
        """The block of the diagonal gains (n,) each (SI), or scalars for one axis, at ``period`` s.

        Raises
        ------
        AdmittanceError
            A period that is not > 0.
        """
        return cls(*admittance_axes_zoh(mass, damping, stiffness, period), float(period))

    @classmethod
    def from_gains(cls, gains: AdmittanceGains, period: float) -> "AdmittanceBlock":
        """The six-axis block (x, y, z, phi, theta, psi) of ``gains`` at ``period`` s."""
        return cls.discretise(gains.mass, gains.damping, gains.stiffness, period)

    @property
    def axes(self) -> int:
        """Number n of pose axes."""
        return self.b.shape[1]

    def frequency_response(self, z: np.ndarray) -> np.ndarray:
        """q_c / F at the points ``z`` (W,) of the z-plane, one axis only (n = 1): (W,)."""
        if self.axes != 1:
            raise ValueError(f"frequency_response is for a one-axis block, this one has {self.axes} axes")
        aa, ba = self.a, self.b
        # [1, 0] (zI - A)^-1 B in closed form (2 x 2)
        det = (z - aa[0, 0]) * (z - aa[1, 1]) - aa[0, 1] * aa[1, 0]
        return ((z - aa[1, 1]) * ba[0, 0] + aa[0, 1] * ba[1, 0]) / det



class AdmittanceBank:
    """One :class:`AdmittanceBlock` per run, stepped together: the blocks' matrices stacked
    (R, 2n, 2n) and (R, 2n, n), one run's replaced when its gains change (drift)."""

    def __init__(self, block: AdmittanceBlock, runs: int) -> None:
        self.a = np.stack([block.a] * runs)
        self.b = np.stack([block.b] * runs)

    def set(self, run: int, block: AdmittanceBlock) -> None:
        """Run ``run`` steps ``block`` from now on (its state carries over)."""
        self.a[run], self.b[run] = block.a, block.b

    def step(self, state: np.ndarray, force: np.ndarray) -> np.ndarray:
        """Next states (R, 2n) from the states (R, 2n) and the forces (R, n) held over the period."""
        return np.einsum("rij,rj->ri", self.a, state) + np.einsum("rij,rj->ri", self.b, force)


@dataclass(frozen=True)
class ControllerBank:
    """``legs`` copies of the discrete SISO per-leg position controller, u = K(z) e.

    Attributes
    ----------
    a, b, c, d : ndarray
        The controller's (nk, nk), (nk, 1), (1, nk), (1, 1) matrices: error e in m, output u the
        cylinder command in m.
    legs : int
        Number of copies.
    """

    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    legs: int

    @classmethod
    def of(cls, controller: Any, legs: int) -> "ControllerBank":
        """From a discrete StateSpace or an (A, B, C, D) tuple."""
        mats = (controller.A, controller.B, controller.C, controller.D) if hasattr(controller, "A") else controller
        return cls(*(np.asarray(m, dtype=float) for m in mats), legs)

    @property
    def order(self) -> int:
        """States nk of one controller."""
        return self.a.shape[0]

    @cached_property
    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """The bank's block-diagonal (A, B, C, D): (legs nk, legs nk), (legs nk, legs), (legs, legs nk),
        (legs, legs)."""
        return tuple(_bank(m, self.legs) for m in (self.a, self.b, self.c, self.d))

    def rest(self, batch: tuple[int, ...] = ()) -> np.ndarray:
        """The zero state (*batch, legs, nk)."""
        return np.zeros(batch + (self.legs, self.order))

    def step(self, state: np.ndarray, error: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Outputs u (..., legs) and next state (..., legs, nk) from the state and the errors e (..., legs)."""
        u = np.einsum("ij,...lj->...li", self.c, state)[..., 0] + self.d[0, 0] * error
        return u, np.einsum("ij,...lj->...li", self.a, state) + self.b[:, 0] * error[..., None]


@dataclass(frozen=True)
class CylinderBank:
    """``legs`` copies of the ZOH cylinder G(z) with state (and outputs) [extension l (m), rate l' (m/s)].

    Attributes
    ----------
    a, b : ndarray
        One cylinder's (2, 2) and (2, 1) matrices; input the command u (m).
    legs : int
    """

    a: np.ndarray
    b: np.ndarray
    legs: int

    @classmethod
    def of(cls, cylinder: Any, legs: int) -> "CylinderBank":
        """From a discrete StateSpace or an (A, B) tuple."""
        mats = (cylinder.A, cylinder.B) if hasattr(cylinder, "A") else cylinder
        return cls(*(np.asarray(m, dtype=float) for m in mats), legs)

    @cached_property
    def matrices(self) -> tuple[np.ndarray, np.ndarray]:
        """The bank's (A, B): (2 legs, 2 legs), (2 legs, legs)."""
        return _bank(self.a, self.legs), _bank(self.b, self.legs)

    @cached_property
    def picks(self) -> tuple[np.ndarray, np.ndarray]:
        """Maps (legs, 2 legs) from the bank's state to the extensions l and to the rates l'."""
        return _bank(np.array([[1.0, 0.0]]), self.legs), _bank(np.array([[0.0, 1.0]]), self.legs)

    def step(self, state: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Next state (..., legs, 2) from the state and the commands u (..., legs) held over the period."""
        return np.einsum("ij,...lj->...li", self.a, state) + self.b[:, 0] * u[..., None]


def bushing_map(pose: np.ndarray) -> np.ndarray:
    """T (..., 6, 6): small pose-coordinate deviation of the secondary's {P} -> relative pose of
    the bushing frame (translation and small rotation in the frame aligned with {P}).

    ``pose`` (..., 6): the secondary's pose (m, rad; ZYX Euler angles).
    """
    pose = np.asarray(pose, dtype=float)
    rot_t = np.swapaxes(rotation_zyx(pose[..., 3:]), -1, -2)
    out = np.zeros(pose.shape[:-1] + (6, 6))
    out[..., :3, :3] = rot_t
    out[..., 3:, 3:] = rot_t @ euler_rate_matrix(pose[..., 3:])
    return out


def primary_bushing_map(primary_pose: np.ndarray, attachment: np.ndarray) -> np.ndarray:
    """T_1 (..., 6, 6): small pose-coordinate deviation of the primary's {P} -> relative pose of the
    bushing frame, at a relaxed bushing (the relative pose near zero).

    The bushing's attachment frame rides on the primary (the workpiece is welded to it) at the fixed
    transform X of {P_1}; a body twist xi of {P_1} moves it by Ad(X^-1) xi, which the relative pose
    of the secondary's {P} in it sees with the opposite sign: T_1 = -Ad(X^-1) B(q_1), with B the body
    twist of a pose deviation (:func:`bushing_map`).

    Parameters
    ----------
    primary_pose : ndarray (..., 6)
        The primary's pose (m, rad; ZYX Euler angles).
    attachment : ndarray (4, 4)
        X: the attachment frame in the primary's {P} (homogeneous, m).
    """
    rot, p = np.asarray(attachment, dtype=float)[:3, :3], np.asarray(attachment, dtype=float)[:3, 3]
    skew = np.array([[0.0, -p[2], p[1]], [p[2], 0.0, -p[0]], [-p[1], p[0], 0.0]])
    adjoint_inv = np.zeros((6, 6))
    adjoint_inv[:3, :3], adjoint_inv[:3, 3:], adjoint_inv[3:, 3:] = rot.T, -rot.T @ skew, rot.T
    return -adjoint_inv @ bushing_map(primary_pose)


@dataclass(frozen=True)
class PrimaryCompliance:
    """The primary's side of shared impedance at one pose (SI).

    The primary's admittance acts on the bushing's axes (the port where the two platforms meet):
    its state w is the deviation of the bushing's attachment frame it yields, driven by the reaction
    -F of the bushing wrench F; the primary's pose moves by ``q_c1 = -T_1^-1 w`` (so the relative pose
    changes by -w). Gains on the port, not on the primary's pose axes: there a rotation of the
    primary swings the bushing on a 1.3 m arm, and the bushing's translational stiffness would load
    the primary's rotational admittance ~1.7 m^2 x K_b (the loop was unstable at any delay).

    Attributes
    ----------
    gains : AdmittanceGains
        The primary's admittance on the bushing axes (stiffer than the secondary's).
    leg_jacobian : ndarray (6, 6)
        dl/dq of the primary at its pose.
    bushing_map : ndarray (6, 6)
        T_1 of :func:`primary_bushing_map`.
    """

    gains: AdmittanceGains
    leg_jacobian: np.ndarray
    bushing_map: np.ndarray

    @property
    def pose_map(self) -> np.ndarray:
        """-T_1^-1 (6, 6): the port deviation w -> the primary's pose deviation."""
        return -np.linalg.inv(self.bushing_map)


@dataclass(frozen=True)
class BushingBlock:
    """The bushing and the geometric maps that tie it to the legs, for ``n`` pose axes.

    Attributes
    ----------
    stiffness, damping : ndarray (n,)
        K_b and D_b in the bushing frame (N/m and N m/rad; N s/m and N m s/rad).
    leg_jacobian : ndarray (n, n)
        J = dl/dq of the secondary at the operating pose (1 for one axis).
    bushing_map : ndarray (n, n)
        T: pose-coordinate deviation -> relative pose in the bushing frame (1 for one axis).
    """

    stiffness: np.ndarray
    damping: np.ndarray
    leg_jacobian: np.ndarray
    bushing_map: np.ndarray

    @classmethod
    def axis(cls, stiffness: float, damping: float) -> "BushingBlock":
        """One pose axis: J = T = 1."""
        one = np.ones((1, 1))
        return cls(np.array([stiffness], dtype=float), np.array([damping], dtype=float), one, one)

    @property
    def axes(self) -> int:
        """Number n of pose axes."""
        return self.stiffness.shape[0]

    def force_of_legs(self, cylinders: CylinderBank) -> np.ndarray:
        """The generalised force F (n,) from the cylinder bank's state (2n,): (n, 2n)."""
        pick_l, pick_v = cylinders.picks
        jq_inv = np.linalg.inv(self.leg_jacobian)
        t = self.bushing_map
        f_pos = -t.T @ np.diag(self.stiffness) @ t @ jq_inv @ pick_l
        f_vel = -t.T @ np.diag(self.damping) @ t @ jq_inv @ pick_v
        return f_pos + f_vel


@dataclass(frozen=True)
class WrenchDelay:
    """A line of ``samples`` wrench samples (n each) in front of the admittance: d_1 <- F (newest),
    d_j <- d_(j-1), the admittance reads d_samples."""

    samples: int
    axes: int

    def __post_init__(self) -> None:
        if self.samples < 0:
            raise ValueError(f"the wrench delay must be >= 0 samples, got {self.samples}")

    @property
    def states(self) -> int:
        """Number of states, samples x axes."""
        return self.samples * self.axes

    def shift(self) -> np.ndarray:
        """The line's own state matrix (d n, d n): each sample moves one place on."""
        return np.kron(np.eye(self.samples, k=-1), np.eye(self.axes))


@dataclass(frozen=True)
class SampledLoop:
    """The sampled compensation loop ``x+ = A x + B Delta q``, ``F = C_force x``, ``q_c = C_error x``.

    Attributes
    ----------
    a : ndarray (s, s)
    b : ndarray (s, n)
        Input: the asynchrony Delta q (n,), m or rad, entering the leg commands with q_c.
    c_force : ndarray (n, s)
        The generalised bushing force F (N, N m).
    c_error : ndarray (n, s)
        q_c (zero without admittance); add Delta q for the mismatch the bushing sees.
    admittance, cylinders, controllers, delay : slice
        Where each block's states sit in x.
    """

    a: np.ndarray
    b: np.ndarray
    c_force: np.ndarray
    c_error: np.ndarray
    admittance: slice
    cylinders: slice
    controllers: slice
    delay: slice


def _layout(admittance: AdmittanceBlock | None, cylinders: CylinderBank, controllers: ControllerBank,
            delay: WrenchDelay) -> tuple[slice, slice, slice, slice]:
    """State slices of admittance, cylinders, controllers and delay line."""
    n = cylinders.legs
    sizes = np.cumsum([0, 0 if admittance is None else 2 * n, 2 * n, n * controllers.order,
                       0 if admittance is None else delay.states])
    return tuple(slice(int(lo), int(hi)) for lo, hi in zip(sizes[:-1], sizes[1:]))


def _check_axes(admittance: AdmittanceBlock | None, controllers: ControllerBank, cylinders: CylinderBank,
                bushing: BushingBlock, delay: WrenchDelay) -> None:
    counts = {"controllers": controllers.legs, "cylinders": cylinders.legs, "bushing": bushing.axes,
              "delay line": delay.axes}
    if admittance is not None:
        counts["admittance"] = admittance.axes
    if len(set(counts.values())) != 1:
        raise ValueError(f"the blocks must have the same number of axes, got {counts}")


def sampled_loop(controllers: ControllerBank, cylinders: CylinderBank, bushing: BushingBlock,
                 admittance: AdmittanceBlock | None = None, delay: WrenchDelay | None = None) -> SampledLoop:
    """Wire the blocks into the sampled compensation loop of ``n`` pose axes.

    Parameters
    ----------
    controllers : ControllerBank
        n per-leg controllers, error e = l_c - l.
    cylinders : CylinderBank
        n cylinders.
    bushing : BushingBlock
        Stiffness, damping, J and T for the n axes.
    admittance : AdmittanceBlock, optional
        None: no admittance (q_c = 0, and no delay line).
    delay : WrenchDelay, optional
        Samples of wrench-measurement delay in front of the admittance (default none).

    Returns
    -------
    SampledLoop
        The loop matrices; ``a`` is the autonomous loop (Delta q = 0), of size
        ``2n + 2n + n nk + n d`` (``2n + n nk`` without admittance).
    """
    n = cylinders.legs
    delay = WrenchDelay(0, n) if delay is None else delay
    _check_axes(admittance, controllers, cylinders, bushing, delay)
    ia, ig, ik, idl = _layout(admittance, cylinders, controllers, delay)
    size = idl.stop
    a, b = np.zeros((size, size)), np.zeros((size, n))
    c_force, c_error = np.zeros((n, size)), np.zeros((n, size))
    ak, bk, ck, dk = controllers.matrices
    ag, bg = cylinders.matrices
    pick_l, _ = cylinders.picks
    jac = bushing.leg_jacobian
    # the position loops: e = l_c - l, l_c = J (q_c + Delta q)
    a[ik, ik] = ak
    a[ik, ig] = -bk @ pick_l
    a[ig, ig] = ag - bg @ dk @ pick_l
    a[ig, ik] = bg @ ck
    b[ik] = bk @ jac
    b[ig] = bg @ dk @ jac
    f_of_g = bushing.force_of_legs(cylinders)
    c_force[:, ig] = f_of_g
    if admittance is None:
        return SampledLoop(a, b, c_force, c_error, ia, ig, ik, idl)
    cmd_of_a = jac @ np.hstack([np.eye(n), np.zeros((n, n))])
    a[ik, ia] = bk @ cmd_of_a
    a[ig, ia] = bg @ dk @ cmd_of_a
    c_error[:, ia] = np.eye(n, 2 * n)
    # the admittance, driven by the wrench directly or through the delay line
    a[ia, ia] = admittance.a
    if delay.samples == 0:
        a[ia, ig] = admittance.b @ f_of_g
    else:
        a[idl, idl] = delay.shift()
        a[idl.start:idl.start + n, ig] = f_of_g
        a[ia, idl.stop - n:idl.stop] = admittance.b
    return SampledLoop(a, b, c_force, c_error, ia, ig, ik, idl)
