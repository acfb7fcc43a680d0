"""Rest-to-rest trajectories: the 7th-order polynomial continuous in position, velocity,
acceleration and jerk (zero velocity, acceleration and jerk at both ends)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["Trajectory", "rest_to_rest", "blend7"]


def blend7(tau: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The blend ``s(tau) = 35 tau^4 - 84 tau^5 + 70 tau^6 - 20 tau^7`` and its first three
    derivatives with respect to tau, for tau clipped to [0, 1]; each shaped like ``tau``."""
    t = np.clip(np.asarray(tau, dtype=float), 0.0, 1.0)
    s = t**4 * (35 - 84 * t + 70 * t**2 - 20 * t**3)
    ds = 140 * t**3 * (1 - t) ** 3
    dds = 420 * t**2 * (1 - t) ** 2 * (1 - 2 * t)
    ddds = 840 * t * (1 - t) * (1 - 5 * t + 5 * t**2)
    inside = (np.asarray(tau) >= 0) & (np.asarray(tau) <= 1)
    return s, ds * inside, dds * inside, ddds * inside


@dataclass(frozen=True)
class Trajectory:
    """Sampled trajectory: ``time`` (N,) s; ``position``, ``velocity``, ``acceleration``,
    ``jerk`` (N, 6) in m and rad (and their rates), poses component-wise."""

    time: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray


def rest_to_rest(start: np.ndarray, goal: np.ndarray, motion_time: float, duration: float,
                 period: float) -> Trajectory:
    """Component-wise blend from ``start`` to ``goal`` (6,) over ``motion_time`` s, then hold.

    Samples at ``k * period`` for ``k = 0 .. round(duration / period)``.
    """
    if motion_time <= 0 or period <= 0 or duration < 0:
        raise ValueError("motion_time and period must be > 0 and duration >= 0")
    steps = int(round(duration / period))
    time = np.arange(steps + 1) * period
    s, ds, dds, ddds = blend7(time / motion_time)
    delta = np.asarray(goal, dtype=float) - np.asarray(start, dtype=float)
    return Trajectory(
        time=time,
        position=start + s[:, None] * delta,
        velocity=(ds / motion_time)[:, None] * delta,
        acceleration=(dds / motion_time**2)[:, None] * delta,
        jerk=(ddds / motion_time**3)[:, None] * delta,
    )
