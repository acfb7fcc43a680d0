"""Disturbances of the co-simulation (Sect. 4.1, 4.3), all seeded and reproducible.

- asynchrony: Delta q(t) added to the secondary's command, a clamped cubic spline through
  uniform random knots (zero at t = 0), each component scaled to the design's mean absolute
  value, plus Gaussian noise of ``noise_fraction`` of it (docs/readings.md §13.1);
- U-joint clearance: each joint's radial clearance taken up along the leg by its axial load,
  a leg-length offset of ``2 c tanh(f / f0)`` (two joints per leg, smooth in the sign of the load);
- the leg step of Fig. 7b, d;
- admittance parameter drift: the run cut into segments, at a random instant in each the factors
  of M, D and K jump to ``1 + U(-fraction, fraction)`` and stay until the next jump.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import CubicSpline

from ..synthesis.switching import SwitchingRate

__all__ = ["asynchrony", "clearance_offset", "leg_step", "DriftSchedule", "drift_schedule", "drift_rate"]


def asynchrony(mean_abs: np.ndarray, knot_interval: float, noise_fraction: float, time: np.ndarray,
               seed: int) -> np.ndarray:
    """Delta q(t) (N, 6) in m and rad at the sample times ``time`` (N,).

    Parameters
    ----------
    mean_abs : ndarray (6,)
        Mean absolute value of each component over the run (m, rad).
    knot_interval : float
        Spacing of the spline knots, s.
    noise_fraction : float
        Standard deviation of the added white noise, as a fraction of ``mean_abs``.
    seed : int
    """
    rng = np.random.default_rng(seed)
    mean_abs = np.asarray(mean_abs, dtype=float)
    n_knots = int(np.ceil(time[-1] / knot_interval)) + 1
    knots_t = np.arange(n_knots + 1) * knot_interval
    values = rng.uniform(-1.0, 1.0, (knots_t.size, 6))
    values[0] = 0.0
    smooth = CubicSpline(knots_t, values, bc_type="clamped", axis=0)(time)
    level = np.mean(np.abs(smooth), axis=0)
    smooth *= np.where(level > 0, mean_abs / np.where(level > 0, level, 1.0), 0.0)
    noise = rng.normal(size=smooth.shape) * noise_fraction * mean_abs
    noise[0] = 0.0
    return smooth + noise


def clearance_offset(axial_force: np.ndarray, clearance: float, force_scale: float = 10.0) -> np.ndarray:
    """Leg-length offset (…, 6) in m from the U-joint clearances under axial forces (…, 6) in N."""
    return 2.0 * clearance * np.tanh(np.asarray(axial_force) / force_scale)


def leg_step(time: np.ndarray, leg: int, size: float, at: float) -> np.ndarray:
    """Output step (N, 6) in m on one leg (1-based) from time ``at`` on."""
    out = np.zeros((time.size, 6))
    out[time >= at - 1e-12, leg - 1] = size
    return out


@dataclass(frozen=True)
class DriftSchedule:
    """Drift of the admittance gains: at ``steps[i]`` the factors become ``factors[i]`` (M, D, K)."""

    steps: np.ndarray
    factors: np.ndarray

    def factors_at(self, step: int) -> np.ndarray:
        i = np.searchsorted(self.steps, step, side="right") - 1
        return np.ones(3) if i < 0 else self.factors[i]


def _edges(n_steps: int, segments: int) -> np.ndarray:
    """The segments' first samples (segments + 1,), the last one ``n_steps``."""
    return np.linspace(0, n_steps, segments + 1)


def drift_schedule(n_steps: int, segments: int, fraction: float, seed: int) -> DriftSchedule:
    """Random jump instants, one per segment, and uniform factors in [1 - fraction, 1 + fraction]."""
    rng = np.random.default_rng(seed)
    edges = _edges(n_steps, segments)
    steps = np.array([rng.integers(int(edges[i]), max(int(edges[i]) + 1, int(edges[i + 1])))
                      for i in range(segments)])
    factors = 1.0 + rng.uniform(-fraction, fraction, (segments, 3))
    return DriftSchedule(steps, factors)


def drift_rate(n_steps: int, segments: int, fraction: float) -> SwitchingRate:
    """How fast :func:`drift_schedule` switches the gains, for every seed.

    A jump goes anywhere in the box, so a factor changes by up to ``2 fraction`` in one sample. The jumps
    fall one in each segment: a window of k samples meets at most ``k / L + 2`` segments (L the shortest
    segment, samples), hence at most ``2 + k / L`` jumps (two jumps can be one sample apart, at the edge
    between their segments): an average dwell time of L samples with N0 = 2.
    """
    shortest = int(np.min(np.diff(_edges(n_steps, segments).astype(int))))
    return SwitchingRate(2 * fraction, float(max(shortest, 1)), 2)
