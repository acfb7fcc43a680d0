"""The protective stop: both platforms brought to rest on their paths when the internal force passes
the design's limit (``[acceptance] internal_force_limit_N``, docs/readings.md §22).

The loop reads its plans (the primary's leg commands, the secondary's planned poses with their
asynchrony, F_sync) at a path time :class:`PathClock` keeps per run, in samples. Normally it is the
sample index. When a run's internal-force reading (what the admittance reads, minus F_sync: the
controller's own knowledge, not the simulation's truth) has a force magnitude above the limit, its
clock's rate ramps linearly from 1 to 0 over ``stop_time`` s: the commands decelerate along the
planned path and hold where it ends (a category-2 stop: drives stay powered). From the trip on the
secondary no longer reads its plan: it follows the primary's measured pose (:mod:`verify.follow`,
docs/readings.md §38). The run goes on to its end at rest.
"""

from __future__ import annotations

import numpy as np

__all__ = ["PathClock", "at_path_time", "force_reason", "blind_reason", "REACTION"]

REACTION = "the primary stopped on its path, the secondary following its measured pose"
"""What a protective stop's record says was done."""


def force_reason(magnitude: float, limit: float) -> str:
    """Why a run tripped on its internal force of ``magnitude`` N above ``limit`` N."""
    return f"internal force |F_in| {magnitude:.4g} N above the limit {limit:.4g} N"


def blind_reason(seconds: float) -> str:
    """Why a run tripped with its force reading refused for ``seconds`` s (docs/readings.md §39)."""
    return f"the force reading refused for {seconds * 1e3:.0f} ms: the internal force is not seen"


def at_path_time(plan: np.ndarray, tau: np.ndarray) -> np.ndarray:
    """The plan (N, R, d) at path times ``tau`` (R,) in samples, linear between samples."""
    n, runs = plan.shape[0], plan.shape[1]
    low = np.clip(np.floor(tau).astype(int), 0, n - 1)
    high = np.minimum(low + 1, n - 1)
    frac = (np.clip(tau, 0, n - 1) - low)[:, None]
    idx = np.arange(runs)
    return plan[low, idx] + frac * (plan[high, idx] - plan[low, idx])


class PathClock:
    """Per-run path time (samples) and the protective stops it made.

    Parameters
    ----------
    runs : int
    period : float
        Control period, s.
    limit : float or None
        Force magnitude, N, above which a run stops (None: no protective stop).
    stop_time : float
        s from the trip to rest on the path.
    watched : ndarray (R,) bool
        The runs the function protects (the others' clocks are never stopped).
    """

    def __init__(self, runs: int, period: float, limit: float | None, stop_time: float, watched: np.ndarray) -> None:
        self.period, self.limit, self.watched = period, limit, np.asarray(watched, dtype=bool)
        self.tau = np.zeros(runs)
        self.rate = np.ones(runs)
        self._ramp = period / stop_time if stop_time > 0 else np.inf
        self.stops: list[dict[str, object] | None] = [None] * runs
        self.stopping = np.zeros(runs, dtype=bool)      # runs (R,) whose protective stop has tripped

    def judge(self, k: int, internal_force: np.ndarray, valid: np.ndarray) -> None:
        """Trip the runs whose valid reading ``internal_force`` (R, 6; N, N m) at sample ``k`` has a
        force magnitude above the limit."""
        if self.limit is None:
            return
        magnitude = np.linalg.norm(internal_force[:, :3], axis=1)
        self._trip(k, valid & (magnitude > self.limit), lambda r: force_reason(magnitude[r], self.limit))

    def blind(self, k: int, runs: np.ndarray, seconds: np.ndarray) -> None:
        """Trip the ``runs`` (R,) bool whose force reading has been refused for ``seconds`` (R,) s: the
        stop cannot see the force they carry (docs/readings.md §39)."""
        if self.limit is None:
            return
        self._trip(k, runs, lambda r: blind_reason(seconds[r]))

    def _trip(self, k: int, which: np.ndarray, reason) -> None:
        trip = self.watched & ~self.stopping & which
        for r in np.flatnonzero(trip):
            self.stops[r] = {"tripped_at_s": k * self.period, "reason": reason(r),
                             "path_time_s": float(self.tau[r] * self.period), "at_rest_at_s": None,
                             "reaction": REACTION}
        self.stopping |= trip

    def advance(self, k: int) -> None:
        """Move every clock on by one period (sample ``k`` ended)."""
        self.tau += self.rate
        was_moving = self.rate > 0
        self.rate = np.where(self.stopping, np.maximum(self.rate - self._ramp, 0.0), self.rate)
        for r in np.flatnonzero(self.stopping & was_moving & (self.rate == 0)):
            self.stops[r]["at_rest_at_s"] = (k + 1) * self.period
