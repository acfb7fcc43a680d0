"""The electric cylinder of eq. (16): ``G(s) = b0 / (a0 s^2 + a1 s + a2)``.

G maps the commanded cylinder extension to the actual extension (m/m, unit DC
gain for the paper's numbers); docs/readings.md §7: the loop acts on the extension, not on
the absolute leg length.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import HexalignError
from .zoh import zoh

if TYPE_CHECKING:
    import control as ct

__all__ = ["cylinder_coefficients", "cylinder_transfer_function", "cylinder_discrete", "natural_frequency_damping",
           "cylinder_physical_discrete", "cylinder_physical_zoh", "servo_force",
           "step_response", "identify_actuator", "IdentificationError"]


def cylinder_coefficients(actuator: Any) -> tuple[np.ndarray, np.ndarray]:
    """Numerator ``[b0]`` and denominator ``[a0, a1, a2]`` of G(s) (descending powers of s, s in rad/s)."""
    return (np.array([actuator.b0], dtype=float),
            np.array([actuator.a0, actuator.a1, actuator.a2], dtype=float))


def cylinder_transfer_function(actuator: Any) -> ct.TransferFunction:
    """G(s) of eq. (16) from an actuator spec with ``a0, a1, a2, b0`` (s in rad/s)."""
    import control as ct  # noqa: PLC0415  (python-control and matplotlib: only where an LTI object is asked for)

    return ct.tf(*cylinder_coefficients(actuator))


def cylinder_discrete(actuator: Any, period: float) -> ct.TransferFunction:
    """G(s) discretised exactly for a zero-order-hold input at ``period`` s."""
    import control as ct  # noqa: PLC0415

    return ct.c2d(cylinder_transfer_function(actuator), period, method="zoh")


def cylinder_physical_zoh(actuator: Any, period: float) -> tuple[np.ndarray, np.ndarray]:
    """(A_d (2, 2), B_d (2, 1)) of G(s) ZOH-sampled at ``period`` s in physical coordinates, state
    ``[extension (m), extension rate (m/s)]`` (numpy only: what the loop steps)."""
    a = np.array([[0.0, 1.0], [-actuator.a2 / actuator.a0, -actuator.a1 / actuator.a0]])
    b = np.array([[0.0], [actuator.b0 / actuator.a0]])
    return zoh(a, b, period)


def cylinder_physical_discrete(actuator: Any, period: float) -> ct.StateSpace:
    """ZOH G(s) in physical coordinates: state and outputs ``[extension, extension rate]``."""
    import control as ct  # noqa: PLC0415

    return ct.ss(*cylinder_physical_zoh(actuator, period), np.eye(2), np.zeros((2, 1)), period)


def servo_force(actuator: Any, motor: np.ndarray, leg: np.ndarray, leg_rate: np.ndarray) -> np.ndarray:
    """Axial force (…,) N of the servo on its leg for the multibody plant.

    The motor side follows G(s) (``motor`` = [position, rate] of the motor-side extension, the
    unloaded response to the command); the screw ties it to the leg with the design's
    ``servo_stiffness`` and ``servo_damping``, so an unloaded leg follows G(s) and a loaded one
    yields by force / stiffness until the position loop takes it back.
    """
    return (actuator.servo_stiffness * (motor[..., 0] - leg)
            + actuator.servo_damping * (motor[..., 1] - leg_rate))


def natural_frequency_damping(actuator: Any) -> tuple[float, float]:
    """Natural frequency (rad/s) and damping ratio of G(s)."""
    wn = float(np.sqrt(actuator.a2 / actuator.a0))
    return wn, float(actuator.a1 / (2.0 * actuator.a0 * wn))


class IdentificationError(HexalignError, ValueError):
    """Step-response data that cannot identify the cylinder model (the message says why)."""


def step_response(actuator: Any, time: np.ndarray, amplitude: float = 1.0) -> np.ndarray:
    """Exact step response (N,) of G(s) at the sample times, for a step of ``amplitude`` at t = 0."""
    import control as ct  # noqa: PLC0415

    _, y = ct.step_response(cylinder_transfer_function(actuator) * amplitude, T=np.asarray(time, dtype=float))
    return np.squeeze(y)


def identify_actuator(time: np.ndarray, command: np.ndarray, response: np.ndarray,
                      max_iter: int = 100) -> dict[str, float]:
    """Identify ``G(s) = b0 / (s^2 + a1 s + a2)`` (a0 = 1) from a recorded step response.

    The model's exact step response for a step of the recorded size is fitted to the data by
    nonlinear least squares in CasADi (IPOPT, Gauss-Newton Hessian via ``0.5 ||r||^2`` with the
    exact Jacobian), in the scaled parameters ``(wn, zeta, k)`` (``a1 = 2 zeta wn``,
    ``a2 = wn^2``, ``b0 = k wn^2``). The starting point comes from the data (DC gain, peak or
    10-90 % rise time).

    Parameters
    ----------
    time : ndarray (N,), s
        Uniform or not, starting at the step.
    command : ndarray (N,)
        The commanded step (constant after t = 0), m.
    response : ndarray (N,)
        Measured extension, m.

    Returns
    -------
    dict
        ``a0`` (= 1), ``a1`` (1/s), ``a2``, ``b0`` (1/s^2), ``rms_residual`` (m).

    Raises
    ------
    IdentificationError
        NaN/inf data, fewer than 20 samples, a flat response, a record too short to show the
        rise, or a fit that does not converge.
    """
    import casadi as ca

    t = np.asarray(time, dtype=float)
    u = np.asarray(command, dtype=float)
    y = np.asarray(response, dtype=float)
    if t.shape != u.shape or t.shape != y.shape or t.ndim != 1:
        raise IdentificationError(f"time, command and response must be 1-D of one length, got "
                                  f"{t.shape}, {u.shape}, {y.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(u)) and np.all(np.isfinite(y))):
        raise IdentificationError("the step-response data contain NaN or inf; clean the record")
    if t.size < 20:
        raise IdentificationError(f"only {t.size} samples: record at least 20 across the rise")
    step = float(np.median(u[t > t[0]])) if np.any(t > t[0]) else 0.0
    if step == 0:
        raise IdentificationError("the command has no step (it is zero): record a step response")
    final = float(np.mean(y[-max(3, t.size // 20):]))
    if abs(final) < 1e-3 * abs(step) or np.ptp(y) < 1e-3 * abs(step):
        raise IdentificationError("the response is flat: the cylinder did not move, nothing to identify")
    rise = t[np.argmax(np.abs(y) >= 0.9 * abs(final))] - t[np.argmax(np.abs(y) >= 0.1 * abs(final))]
    if not rise > 0 or t[-1] - t[0] < 3 * rise:
        raise IdentificationError(f"the record ({t[-1] - t[0]:.3g} s) is too short to show the settling "
                                  f"after the rise ({rise:.3g} s): record longer")
    k0 = final / step
    wn0 = 1.8 / rise
    overshoot = max(np.max(y / final) - 1.0, 1e-4)
    zeta0 = float(np.clip(-np.log(overshoot) / np.sqrt(np.pi**2 + np.log(overshoot) ** 2), 0.2, 1.5)) \
        if overshoot > 1e-3 else 1.0

    # the exact step response of b0/(s^2 + a1 s + a2), one smooth branch per damping regime
    p = ca.MX.sym("p", 3)
    wn, zeta, k = p[0] * wn0, p[1], p[2] * k0
    tau = ca.DM(t - t[0])
    decay = ca.exp(-zeta * wn * tau)
    w = wn * ca.sqrt(ca.fabs(1 - zeta**2))
    branches = {
        "under": (1 - decay * (ca.cos(w * tau) + zeta * wn / w * ca.sin(w * tau)), (0.02, 0.995)),
        "over": (1 - decay * (ca.cosh(w * tau) + zeta * wn / w * ca.sinh(w * tau)), (1.005, 5.0)),
    }
    best = None
    for shape, bounds in branches.values():
        r = (k * step * shape - ca.DM(y)) / abs(final)
        solver = ca.nlpsol("identify", "ipopt", {"x": p, "f": 0.5 * ca.dot(r, r)},
                           {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                            "ipopt.max_iter": max_iter, "ipopt.tol": 1e-12})
        start = float(np.clip(zeta0, *bounds))
        sol = solver(x0=[1.0, start, 1.0], lbx=[1e-3, bounds[0], 1e-3], ubx=[1e3, bounds[1], 1e3])
        status = solver.stats()["return_status"]
        # "search direction too small": converged to machine precision on exact data
        if status in ("Solve_Succeeded", "Solved_To_Acceptable_Level",
                      "Search_Direction_Becomes_Too_Small") and \
                (best is None or float(sol["f"]) < best[1]):
            best = (np.array(sol["x"]).ravel(), float(sol["f"]))
    if best is None or np.sqrt(2 * best[1] / t.size) > 0.1:
        raise IdentificationError("the least-squares fit did not converge to a second-order step "
                                  "response (or fits it badly); check the data")
    wn_f, zeta_f, k_f = best[0][0] * wn0, best[0][1], best[0][2] * k0
    return {"a0": 1.0, "a1": 2 * zeta_f * wn_f, "a2": wn_f**2, "b0": k_f * wn_f**2,
            "rms_residual": float(np.sqrt(2 * best[1] / t.size) * abs(final))}
