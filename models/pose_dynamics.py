"""Closed-chain dynamics in pose coordinates, written out in CasADi and compiled.

The Pinocchio models of :mod:`models.dynamics` carry every body of a platform (the moving
platform, per leg a cylinder body on its U-joint and a rod body on the prismatic joint) as a tree
closed by 3-D constraints: 6 + 6 x 3 coordinates per platform, 18 closure constraints, a proximal
solve per evaluation and the closure held by Baumgarte terms. Every body's placement is a
function of the platform pose alone (the leg direction fixes the U-joint angles, the leg length
the prismatic joint), so the same mechanism has exactly 6 coordinates per platform: the pose
``q = (x, y, z, phi, theta, psi)`` of eq. (1). Here the kinetic and potential energy of the same
bodies (same masses, inertias and centres as :func:`models.dynamics._add_platform`) are written as
expressions of ``(q, q')``, and Lagrange's equations give

    M(q) q'' + c(q, q') + dV/dq = J_l(q)^T f + Q_ext,

with ``J_l = dl/dq`` (:func:`models.kinematics.pose_jacobian`) and ``f`` the axial leg forces.
The closure holds by construction (its residual is the round-off of one norm, ~1e-16 m); the
Jacobians a linearly implicit integrator needs are exact (CasADi's algorithmic differentiation).
The functions are generated as C and batched over runs (:class:`models.batched.BatchedFunction`).

Two users: the leg-force observer (:class:`PlatformInverseDynamics`, the closed-chain inverse
dynamics of one platform) and the fast multibody plant (:class:`AssemblyStepper`, both platforms,
the welded workpiece, the bushing and the servos). Both are tested against the Pinocchio models
(RNEA on the constrained tree; constraint dynamics integrated), which stay the reference.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from .batched import BatchedFunction
from .fingerprint import fingerprint
from .dynamics import STANDARD_GRAVITY, Masses
from .geometry import StewartGeometry, WorkpieceGeometry
from .symbolic_kinematics import euler_rate, rotation, rotation_vector

__all__ = ["PlatformInverseDynamics", "AssemblyStepper", "OPERATOR_SIZE", "REFRESH_TOLERANCE", "LEG_RADIUS",
           "PLATFORM_THICKNESS"]

LEG_RADIUS = 0.02
"""Radius (m) of the cylinder and rod bodies (as in :func:`models.dynamics._rod_inertia`)."""
PLATFORM_THICKNESS = 0.02
"""Thickness (m) of the moving platform's disc (as in :func:`models.dynamics._add_platform_body`)."""


def _leg_frame(direction: np.ndarray) -> np.ndarray:
    """The rotation whose z axis is ``direction`` (as :func:`models.dynamics._leg_frame`)."""
    from .dynamics import _leg_frame as frame  # noqa: PLC0415 (one definition of the U-joint frames)

    return frame(direction)


class _Body:
    """A rigid body of the mechanism as expressions of (q, q'): mass (kg), centre (3,) in {B},
    angular velocity (3,) and inertia about the centre (3x3), both in fixed axes."""

    def __init__(self, mass: float | ca.SX, centre: ca.SX, omega: ca.SX, inertia: ca.SX) -> None:
        self.mass, self.centre, self.omega, self.inertia = mass, centre, omega, inertia


def _axisymmetric(mass: float, radius: float, length: float, axis: ca.SX) -> ca.SX:
    """Inertia (3x3, fixed axes, about the centre) of a solid cylinder whose axis is the unit ``axis``:
    ``I_side (1 - a a^T) + I_axial a a^T`` (no need for the spin angle about the axis)."""
    side = mass * (3 * radius**2 + length**2) / 12
    axial = mass * radius**2 / 2
    return side * ca.SX.eye(3) + (axial - side) * ca.mtimes(axis, axis.T)


class _Platform:
    """The bodies and leg kinematics of one platform and its legs, symbolic in (q, q').

    A leg's two bodies turn with its U-joint: perpendicular to the leg at ``n x n'`` (n the unit
    leg direction), about it at ``alpha' (x0 . n)`` (alpha the U-joint's first angle about its
    fixed axis x0; the second axis is perpendicular to the leg), as in the Pinocchio tree.
    """

    def __init__(self, geometry: StewartGeometry, masses: Masses, q: ca.SX, qd: ca.SX) -> None:
        from .geometry import rotation_zyx  # noqa: PLC0415

        rot = rotation(q[3:])
        home, home_length = geometry.home_pose, geometry.home_lengths
        rot_home = rotation_zyx(home[3:])
        radius = float(np.linalg.norm(geometry.moving_points[0, :2]))
        # the moving platform: a disc centred at {P}'s origin
        self.bodies = [_Body(masses.platform, q[:3], ca.mtimes(euler_rate(q[3:]), qd[3:]),
                             _axisymmetric(masses.platform, radius, PLATFORM_THICKNESS, rot[:, 2]))]
        lengths = []
        for i in range(6):
            b = ca.DM(geometry.fixed_points[i])
            leg = ca.mtimes(rot, ca.DM(geometry.moving_points[i])) + q[:3] - b
            length = ca.norm_2(leg)
            n = leg / length
            n_rate = ca.jtimes(n, q, qd)
            lengths.append(length)
            frame = _leg_frame(rot_home @ geometry.moving_points[i] + home[:3] - geometry.fixed_points[i])
            d, d_rate = ca.mtimes(ca.DM(frame.T), n), ca.mtimes(ca.DM(frame.T), n_rate)
            # alpha = atan2(-d1, d2): z of Rx(alpha) Ry(beta) = (sin b, -sin a cos b, cos a cos b)
            alpha_rate = (d[0 + 1] * d_rate[2] - d[2] * d_rate[1]) / (d[1] ** 2 + d[2] ** 2)
            omega = ca.cross(n, n_rate) + alpha_rate * ca.dot(ca.DM(frame[:, 0]), n) * n
            half = 0.5 * home_length[i]
            for mass, centre in ((masses.cylinder, b + 0.5 * half * n),              # cylinder body
                                 (masses.rod, b + (length - 0.5 * half) * n)):      # rod body
                self.bodies.append(_Body(mass, centre, omega, _axisymmetric(mass, LEG_RADIUS, half, n)))
        self.rotation = rot
        self.lengths = ca.vertcat(*lengths)
        self.leg_jacobian = ca.jacobian(self.lengths, q)       # dl/dq (6, 6)
        self.extensions = self.lengths - ca.DM(home_length)


def _inertial_forces(bodies: list[_Body], q: ca.SX, qd: ca.SX, acc: ca.SX, gravity: float) -> ca.SX:
    """Kane's generalised inertia and gravity forces: sum over bodies of the partial velocities
    transposed times (m (a - g), I alpha + w x I w); the left side of Lagrange's equations."""
    out = ca.SX.zeros(q.shape[0])
    lift = ca.DM([0.0, 0.0, gravity])
    for body in bodies:
        velocity = ca.jtimes(body.centre, q, qd)
        accel = ca.jtimes(velocity, q, qd) + ca.jtimes(velocity, qd, acc)
        out += ca.jtimes(velocity, qd, body.mass * (accel + lift), True)
        inertia = body.inertia
        alpha = ca.jtimes(body.omega, q, qd) + ca.jtimes(body.omega, qd, acc)
        moment = ca.mtimes(inertia, alpha) + ca.cross(body.omega, ca.mtimes(inertia, body.omega))
        out += ca.jtimes(body.omega, qd, moment, True)
    return out


def _mass_matrix(bodies: list[_Body], q: ca.SX, qd: ca.SX) -> ca.SX:
    """M(q) = sum of m J_v^T J_v + J_w^T I J_w over the bodies (J the partial velocities)."""
    out = ca.SX.zeros(qd.shape[0], qd.shape[0])
    for body in bodies:
        jv, jw = ca.jacobian(body.centre, q), ca.jacobian(body.omega, qd)
        inertia = body.inertia
        out += body.mass * ca.mtimes(jv.T, jv) + ca.mtimes(jw.T, ca.mtimes(inertia, jw))
    return out


def _wrench_force(q: ca.SX, wrench: ca.SX) -> ca.SX:
    """Generalised force (6,) of a wrench (force, moment; {B} axes) at the platform origin."""
    return ca.vertcat(wrench[:3], ca.mtimes(euler_rate(q[3:]).T, wrench[3:]))


_CACHE: dict[str, Any] = {}


class PlatformInverseDynamics:
    """Closed-chain inverse dynamics of one platform with its legs (pose coordinates, compiled).

    ``tau = J_l^-T (M q'' + c + dV/dq - Q(wrench))``: the axial leg forces (N) that move the
    platform along (q, q', q'') while the wrench (force N, moment N m; at the platform origin,
    {B} axes) acts on it. The same quantity as
    :meth:`models.dynamics.StewartDynamics.inverse_dynamics`, by a second method.

    Parameters
    ----------
    geometry : StewartGeometry
    masses : Masses
    gravity : float
        Along -z of {B}, m/s^2.
    """

    def __init__(self, geometry: StewartGeometry, masses: Masses, gravity: float = STANDARD_GRAVITY,
                 backend: str | None = None) -> None:
        key = fingerprint("id", geometry, masses, gravity, backend)
        if key not in _CACHE:
            q, qd, qdd, w = (ca.SX.sym(s, 6) for s in ("q", "qd", "qdd", "w"))
            body = _Platform(geometry, masses, q, qd)
            generalised = _inertial_forces(body.bodies, q, qd, qdd, gravity) - _wrench_force(q, w)
            tau = ca.solve(body.leg_jacobian.T, generalised)
            fn = ca.Function("hx_platform_id", [q, qd, qdd, w], [tau], {"cse": True})
            _CACHE[key] = BatchedFunction.build([fn], backend)[0]
        self._id = _CACHE[key]

    def __call__(self, pose: np.ndarray, pose_rate: np.ndarray, pose_acc: np.ndarray,
                 wrench: np.ndarray | None = None) -> np.ndarray:
        """Axial leg forces (N, 6), N, for N platform states (each input (N, 6) or (6,))."""
        pose = np.atleast_2d(pose)
        n = pose.shape[0]
        args = [np.broadcast_to(np.asarray(x, dtype=float), (n, 6))
                for x in (pose, pose_rate, pose_acc, np.zeros(6) if wrench is None else wrench)]
        return self._id(*args)[0]


OPERATOR_SIZE = 1 + 12 + 24 * 12 + 24 * 12 + 24 * 24
"""Length of the stored step operator of :class:`AssemblyStepper` per run: a valid flag, the pose
it was computed at (12) and the step's matrices P_q (24x12), P_v M^-1 (24x12) and Q (24x24),
column-major."""

REFRESH_TOLERANCE = 5e-4
"""How far (m, rad; largest coordinate of the 12 poses) the poses may move from where the step
operator was computed before it is computed again (docs/readings.md §35)."""


class AssemblyStepper:
    """Both platforms, the welded workpiece, the bushing and the servos in pose coordinates:
    12 coordinates ``q = (q1, q2)`` (each platform's {P} in its {B}), compiled and batched over runs.

    One step of length h is an exponential integrator (exponential Euler with a stored Jacobian):
    with y = (q, v), the motor sides m and the servo command u held,

        y' = f(y, m),  f = (v, a0),  a0 the root of  M(q) a + c(q, v) = Q(q, v, m)  (c: inertial, gravity),
        y+ = y + P f(y, m) + Q (m - m*(u))  =  y + P_q v + (P_v M^-1)(Q - c) + Q (m - m*(u)),

    where, for the linear part L = [[0, I], [-M^-1 F_q, -M^-1 F_v]] (F_q, F_v the stiff parts of the
    equations' Jacobian: the servo screws ``k J_l^T J_l``, ``d J_l^T J_l`` and the bushing
    ``J_t^T K J_delta``, ``J_t^T D J_t``) and the motor sides' exact dynamics G(s) (``A_m``, ``B_m``),
    the blocks of ``exp(h [[L, L_m, 0], [0, A_m, B_m], [0, 0, 0]])`` (E_yy, E_ym, E_yu) give
    ``P = L^-1 (E_yy - I) = h phi1(h L)`` and ``Q = E_ym - P L_m``; ``m*(u)`` is the motor sides' rest
    point for the held command (``A_m m* + B_m u = 0``), where ``Q m* + E_yu u = 0`` exactly, so the
    command's block E_yu is not needed and Q multiplies only the motor sides' offset from rest (not
    their whole travel, which would scale Q's round-off by the legs' stroke). The step is exact
    for the linearisation about the point where L was taken (every mode, whatever its frequency),
    holds every equilibrium exactly (f = 0 there), and the rest of the Jacobian (inertia, Coriolis,
    gravity, the leg forces' geometric stiffness; slow next to 1/h) is explicit. The operator
    (P, Q; :data:`OPERATOR_SIZE` numbers a run; e^(hL) by Padé, the motor coupling by a Sylvester
    equation) is computed inside the generated step when the
    poses have moved by more than ``refresh_tolerance`` from where it was last computed (or it was
    never computed: a zero operator state), and carried as state, with M^-1 of the same pose (so the
    step itself needs no mass matrix; docs/readings.md §35). A drive that
    is jammed or held on an end stop in a step has its motor side frozen over that step.

    State layout per run: ``x`` (24,) = (q1, q2, v1, v2); motor sides (24,) = 12 legs x
    (position, rate), primary legs first; the servo's load feedforward (12,), N; the workpiece
    mass (1,), kg; the operator (:data:`OPERATOR_SIZE`,).

    ``geometry`` is the primary's, ``secondary_geometry`` the secondary's (default: the primary's).
    """

    def __init__(self, geometry: StewartGeometry, workpiece: WorkpieceGeometry, masses: Masses, actuator: Any,
                 bushing_stiffness: np.ndarray, bushing_damping: np.ndarray, period: float, substeps: int,
                 refresh_tolerance: float = REFRESH_TOLERANCE, gravity: float = STANDARD_GRAVITY,
                 backend: str | None = None, secondary_geometry: StewartGeometry | None = None) -> None:
        from .actuator import cylinder_physical_zoh  # noqa: PLC0415

        stiff, damp = float(actuator.servo_stiffness), float(actuator.servo_damping)
        step = period / substeps
        motor_a, motor_b = cylinder_physical_zoh(actuator, step)
        motor_b = motor_b[:, 0]
        continuous = (np.array([[0.0, 1.0], [-actuator.a2 / actuator.a0, -actuator.a1 / actuator.a0]]),
                      np.array([0.0, actuator.b0 / actuator.a0]))
        second = geometry if secondary_geometry is None else secondary_geometry
        key = fingerprint("asm-exp", geometry, second, workpiece, masses, stiff, damp,
                          np.asarray(bushing_stiffness, float), np.asarray(bushing_damping, float), step, substeps,
                          motor_a, motor_b, continuous, refresh_tolerance, gravity, backend)
        if key not in _CACHE:
            _CACHE[key] = self._build((geometry, second), workpiece, masses, stiff, damp, np.asarray(bushing_stiffness, float),
                                      np.asarray(bushing_damping, float), step, substeps, motor_a, motor_b, continuous,
                                      refresh_tolerance, gravity, backend)
        self._period, self._outputs, self._rate = _CACHE[key]
        self.substeps = substeps

    @property
    def functions(self) -> tuple[ca.Function, ca.Function]:
        """The period and outputs functions themselves (CasADi), for a caller that composes them
        (the compiled loop of verify.compiled_loop): the arguments of :meth:`advance` and :meth:`outputs`."""
        return self._period.fn, self._outputs.fn

    @property
    def rate(self) -> ca.Function:
        """The continuous equations the step integrates (CasADi, not compiled): (x (24), motor sides
        (24), feedforward (12), load (1)) -> x' (24) = (v, a0); for a fine-step reference integration."""
        return self._rate

    @staticmethod
    def _build(geometries, workpiece, masses, stiff, damp, k_b, d_b, h, substeps, motor_a, motor_b, continuous,
               tolerance, gravity, backend):
        from .matrix_exponential import expm_mx, squarings_for  # noqa: PLC0415

        x = ca.SX.sym("x", 24)
        motor, command, free = ca.SX.sym("m", 24), ca.SX.sym("u", 12), ca.SX.sym("free", 12)
        low, high = ca.SX.sym("low"), ca.SX.sym("high")
        # the motor sides over the step: G(s) exactly (ZOH), a jammed drive (free = 0) held, a drive
        # past an end stop put back on it with its outward rate removed (verify.endstops.hold_at_stops)
        position = free * (motor_a[0, 0] * motor[0::2] + motor_a[0, 1] * motor[1::2] + motor_b[0] * command) \
            + (1 - free) * motor[0::2]
        speed = free * (motor_a[1, 0] * motor[0::2] + motor_a[1, 1] * motor[1::2] + motor_b[1] * command)
        below, above = position < low, position > high
        speed = ca.if_else(below, ca.fmax(speed, 0), ca.if_else(above, ca.fmin(speed, 0), speed))
        position = ca.fmin(ca.fmax(position, low), high)
        motor_next = ca.reshape(ca.horzcat(position, speed).T, 24, 1)
        held = ca.fmax(below, above)
        feedforward, load = ca.SX.sym("ff", 12), ca.SX.sym("load", 1)
        acc = ca.SX.sym("a", 12)
        q, v = x[:12], x[12:]
        q1, q2, v1, v2 = q[:6], q[6:], v[:6], v[6:]
        first, second = _Platform(geometries[0], masses, q1, v1), _Platform(geometries[1], masses, q2, v2)
        # the workpiece: welded to the primary's {P} (attachment frames aligned with the workpiece)
        base1, base2 = ca.DM(workpiece.primary_base), ca.DM(workpiece.secondary_base)
        rot1, rot2 = first.rotation, second.rotation
        centre = base1 + q1[:3] - ca.mtimes(rot1, ca.DM(workpiece.primary_attachment))
        omega1 = first.bodies[0].omega
        omega2 = second.bodies[0].omega
        sx, sy, sz = (float(s) for s in workpiece.size)
        box = ca.diag(ca.vertcat(sy**2 + sz**2, sx**2 + sz**2, sx**2 + sy**2)) * load / 12
        bodies = first.bodies + second.bodies + [_Body(load, centre, omega1, ca.mtimes(rot1, ca.mtimes(box, rot1.T)))]
        inertial = _inertial_forces(bodies, q, v, acc, gravity)
        bias = ca.substitute(inertial, acc, ca.DM.zeros(12))
        # the bushing: pose and twist of the secondary {P} relative to the workpiece's attachment frame
        origin2 = base2 + q2[:3]
        attachment = centre + ca.mtimes(rot1, ca.DM(workpiece.secondary_attachment))
        delta = ca.vertcat(ca.mtimes(rot1.T, origin2 - attachment), rotation_vector(ca.mtimes(rot1.T, rot2)))
        centre_rate = ca.jtimes(centre, q, v)
        point_rate = centre_rate + ca.cross(omega1, origin2 - centre)   # workpiece point at the secondary's origin
        twist = ca.vertcat(ca.mtimes(rot1.T, v2[:3] - point_rate), ca.mtimes(rot1.T, omega2 - omega1))
        wrench = -ca.DM(k_b) * delta - ca.DM(d_b) * twist
        q_bushing = ca.jtimes(twist, v, wrench, True)
        # the servos: the screw ties each leg to its motor side; the load feedforward on top
        leg_jacobian = ca.diagcat(first.leg_jacobian, second.leg_jacobian)
        ext = ca.vertcat(first.extensions, second.extensions)
        rate = ca.mtimes(leg_jacobian, v)
        servo = stiff * (motor[0::2] - ext) + damp * (motor[1::2] - rate) + feedforward
        applied = q_bushing + ca.mtimes(leg_jacobian.T, servo)
        mass_matrix = _mass_matrix(bodies, q, v)
        derivative = ca.vertcat(v, ca.solve(mass_matrix, applied - bias))          # f(y, m) = (v, a0)
        # the stiff linear part: the servo screws and the bushing, and the screws' pull of the motor sides
        servo_metric = ca.mtimes(leg_jacobian.T, leg_jacobian)
        twist_jacobian = ca.jacobian(twist, v)
        f_q = stiff * servo_metric + ca.mtimes(twist_jacobian.T, ca.mtimes(ca.diag(ca.DM(k_b)), ca.jacobian(delta, q)))
        f_v = damp * servo_metric + ca.mtimes(twist_jacobian.T, ca.mtimes(ca.diag(ca.DM(d_b)), twist_jacobian))
        # M and [F_q, F_v, J_l^T] as expressions; M^-1 of them by a numeric solve (MX) in the refresh:
        # a symbolic 12 x 12 solve of 36 columns would be most of the generated code
        pieces = ca.Function("hx_assembly_stiff_part", [x, load], [mass_matrix, ca.horzcat(f_q, f_v, leg_jacobian.T)],
                             {"cse": True})

        def parts(state, mass):
            """[L, L_f] (24, 36) and M^-1 (12, 12) at ``state``."""
            matrix, columns = pieces(state, mass)
            columns = ca.horzcat(columns, ca.DM.eye(12))
            solved = ca.solve(matrix, columns, "qr") if isinstance(matrix, ca.MX) else ca.solve(matrix, columns)
            return ca.vertcat(ca.horzcat(ca.DM.zeros(12, 12), ca.DM.eye(12), ca.DM.zeros(12, 12)),
                              ca.horzcat(-solved[:, :24], solved[:, 24:36])), solved[:, 36:]
        # the step: P f = P_q v + (P_v M^-1)(Q - c) with M from where the operator was taken (it moves with
        # the poses as slowly as the stiff part does), so the step itself needs no mass matrix
        # The motor sides enter as their offset from the rest point of the held command, m - m*(u) with
        # A m* + B u = 0: Q m* + R u = 0 exactly (a motor side at rest there moves nothing but through
        # P f), so R = E_yu is not needed, and Q (|Q| ~ 1e3 per m) no longer multiplies the legs' whole
        # travel, whose product with Q's round-off cancelled against R u in the old Q m + R u
        pq_sym, pr_sym = ca.SX.sym("Pq", 24, 12), ca.SX.sym("Pr", 24, 12)
        q_sym = ca.SX.sym("Q", 24, 24)
        moving = free * (1 - held)                      # jammed or stopped drives: motor side frozen this step
        pair = ca.reshape(ca.horzcat(moving, moving).T, 24, 1)
        rest = -np.linalg.solve(continuous[0], continuous[1])                # m* per unit command (2,)
        offset = motor - ca.reshape(ca.horzcat(rest[0] * command, rest[1] * command).T, 24, 1)
        x_next = x + ca.mtimes(pq_sym, v) + ca.mtimes(pr_sym, applied - bias) + ca.mtimes(q_sym, pair * offset)
        step = ca.Function("hx_assembly_substep", [x, motor, command, free, low, high, feedforward, load,
                                                   pq_sym, pr_sym, q_sym],
                           [x_next, motor_next, held], {"cse": True})
        workpiece_pose = ca.vertcat(centre, q1[3:])
        outputs = ca.Function("hx_assembly_outputs", [x, motor, feedforward, load],
                              [ext, rate, wrench, workpiece_pose, servo], {"cse": True})
        # the operator, the blocks of exp(h [[L, C, 0], [0, A, B], [0, 0, 0]]) (C = L_f times the screws):
        # E_yy = exp(h L) by Pade (24 x 24), the coupling X = [X_m, X_u] from F e^F = e^F F, which for
        # F = [[L, G], [0, N]] reads L X - X N = e^L G - G e^N (a Sylvester equation; L and N share no
        # eigenvalue): e^N = [[e^(hA), B_d], [0, I]] is the motor sides' own ZOH (motor_a, motor_b), so
        #   hL X_m - X_m hA = E_yy hC - hC e^(hA)   (48 x 48: A is the same 2 x 2 block on every leg),
        # (X_u, the command's column, is not needed: the step takes the motor sides' offset from rest).
        # All of it balanced (rates scaled by the highest natural frequency c), the squarings fixed here
        # from the lightest assembly at home (no workpiece: its highest frequencies) with one to spare.
        a_m = continuous[0]
        screw = np.zeros((12, 24))
        screw[np.arange(12), 2 * np.arange(12)], screw[np.arange(12), 2 * np.arange(12) + 1] = stiff, damp
        home = np.concatenate([geometries[0].home_pose, geometries[1].home_pose, np.zeros(12)])
        lin0 = np.array(parts(ca.DM(home), ca.DM(0.0))[0])
        speed = float(np.sqrt(np.abs(np.linalg.eigvals(-lin0[12:, :12])).max()))
        d_y, d_leg = np.concatenate([np.ones(12), np.full(12, 1 / speed)]), np.array([1.0, 1 / speed])
        d_m = np.tile(d_leg, 12)
        yy, ym = np.outer(d_y, 1 / d_y), np.outer(d_y, 1 / d_m)
        squarings = squarings_for(np.abs(h * lin0[:, :24] * yy).sum(axis=0).max())
        a_leg = h * a_m * np.outer(d_leg, 1 / d_leg)                       # balanced h A, one leg
        motor_exp = np.kron(np.eye(12), motor_a * np.outer(d_leg, 1 / d_leg))
        interleave = np.zeros((24, 24))
        interleave[np.arange(12), 2 * np.arange(12)], interleave[12 + np.arange(12), 2 * np.arange(12) + 1] = 1.0, 1.0
        xm, loadm = ca.MX.sym("x", 24), ca.MX.sym("load", 1)
        lin, inverse_mass = parts(xm, loadm)
        coupling = ca.mtimes(lin[:, 24:], ca.DM(screw))                       # C (24, 24), unbalanced
        l_b, c_b = h * lin[:, :24] * ca.DM(yy), h * coupling * ca.DM(ym)
        e_yy = expm_mx(l_b, squarings)
        eye = ca.DM.eye(24)
        rhs = ca.mtimes(e_yy, c_b) - ca.mtimes(c_b, ca.DM(motor_exp))
        sylvester = ca.vertcat(ca.horzcat(l_b - a_leg[0, 0] * eye, -a_leg[1, 0] * eye),
                               ca.horzcat(-a_leg[0, 1] * eye, l_b - a_leg[1, 1] * eye))
        z = ca.solve(sylvester, ca.vertcat(rhs[:, 0::2], rhs[:, 1::2]), "qr")
        x_m = ca.mtimes(ca.horzcat(z[:24, :], z[24:, :]), ca.DM(interleave))
        solved = ca.solve(l_b, e_yy - eye, "qr")
        p_op = h * solved * ca.DM(np.outer(1 / d_y, d_y))                  # P = L^-1 (e^(hL) - I), unbalanced
        q_op = x_m * ca.DM(np.outer(1 / d_y, d_m)) - ca.mtimes(p_op, coupling)
        operator = ca.vertcat(ca.DM.ones(1), xm[:12], ca.vec(p_op[:, :12]), ca.vec(ca.mtimes(p_op[:, 12:], inverse_mass)),
                              ca.vec(q_op))
        refresh = ca.Function("hx_assembly_operator", [xm, loadm], [operator])
        # one control period: the operator refreshed if the poses moved, the substeps as calls of one step
        inputs = [ca.MX.sym(n, k) for n, k in (("x", 24), ("m", 24), ("u", 12), ("free", 12), ("low", 1),
                                                ("high", 1), ("ff", 12), ("load", 1), ("op", OPERATOR_SIZE))]
        state, drive, _, _, _, _, ff, mass, op = inputs
        stale = ca.logic_or(op[0] < 0.5, ca.mmax(ca.fabs(state[:12] - op[1:13])) > tolerance)
        op = ca.if_else(stale, refresh(state, mass), op, True)
        at = 13
        pq_mat, pr_mat = ca.reshape(op[at:at + 288], 24, 12), ca.reshape(op[at + 288:at + 576], 24, 12)
        q_mat = ca.reshape(op[at + 576:], 24, 24)
        held_any, interior = ca.MX.zeros(12), []
        for j in range(substeps):
            state, drive, held_j = step(state, drive, *inputs[2:8], pq_mat, pr_mat, q_mat)
            held_any = ca.fmax(held_any, held_j)
            if j < substeps - 1:
                e, r, w, _, f = outputs(state, drive, ff, mass)
                interior.append(ca.vertcat(w, f, e, r))
        end = outputs(state, drive, ff, mass)
        period = ca.Function("hx_assembly_period", inputs,
                             [state, drive, held_any, ca.vertcat(*interior) if interior else ca.MX.zeros(1), *end, op])
        rate_fn = ca.Function("hx_assembly_rate", [x, motor, feedforward, load], [derivative])
        return (*BatchedFunction.build([period, outputs], backend), rate_fn)

    def advance(self, x: np.ndarray, motor: np.ndarray, command: np.ndarray, free: np.ndarray, low: np.ndarray,
                high: np.ndarray, feedforward: np.ndarray, load: np.ndarray,
                operator: np.ndarray | None = None) -> tuple[np.ndarray, ...]:
        """One control period for R runs (one compiled call).

        Parameters
        ----------
        x, motor : ndarray (R, 24)
        command : ndarray (R, 12)
            Servo commands held over the period, m.
        free : ndarray (R, 12)
            1 for a drive that moves, 0 for a jammed one.
        low, high : ndarray (R, 1)
            End stops of the motor sides, m (-inf, inf: none).
        feedforward : ndarray (R, 12)
        load : ndarray (R, 1)
        operator : ndarray (R, OPERATOR_SIZE), optional
            The step operator the last call returned (default: none yet, computed here).

        Returns
        -------
        x, motor : ndarray (R, 24)
            At the period's end.
        held : ndarray (R, 12)
            1 where a drive was on an end stop at some substep.
        interior : ndarray (R, 42 (substeps - 1))
            Per substep boundary inside the period: bushing wrench (6), servo forces, extensions
            and rates (12 each).
        ext, rate, wrench, workpiece_pose, servo : ndarray
            :meth:`outputs` at the period's end.
        operator : ndarray (R, OPERATOR_SIZE)
            The step operator this period used: pass it to the next call.
        """
        if operator is None:
            operator = np.zeros((np.atleast_2d(x).shape[0], OPERATOR_SIZE))
        return self._period(x, motor, command, free, low, high, feedforward, load, operator)

    def outputs(self, x: np.ndarray, motor: np.ndarray, feedforward: np.ndarray,
                load: np.ndarray) -> tuple[np.ndarray, ...]:
        """Extensions and rates (R, 12), the bushing wrench on the secondary in the bushing frame
        (R, 6), the workpiece pose in {W} (R, 6) and the servo forces (R, 12), N."""
        return self._outputs(x, motor, feedforward, load)
