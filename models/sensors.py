"""Force sensors with the dynamics real ones have: an anti-aliasing filter and a sample delay.

A channel sees a continuous signal y(t) (the bushing wrench, or a leg's axial force), low-passes
it by an analog Butterworth filter of order n and corner f_c (unity gain at DC; order 0: none),
samples it at the control period and hands the sample over d periods late:

    y(t) -> H(s) -> sampled at t_k -> z^-d -> the controller

The filter acts on the continuous signal, before the sampler: that is what keeps a leg's fast
screw mode (kHz) out of a 1 kHz channel. The certificate (:mod:`synthesis.multibody_certificate`)
appends the filter's states to the continuous plant before sampling it exactly. The simulation
(:class:`SensorChannels`) steps the filter at the plant's own substeps with a first-order hold
(exact for an input that is linear over each substep), and samples it at the control period.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from .errors import HexalignError

__all__ = ["SensorError", "SensorSpec", "analog_filter", "filter_bank", "sampled_filter", "SensorChannels"]

MAX_ORDER = 8


class SensorError(HexalignError):
    """A sensor that cannot be built (order, corner or delay out of range)."""


@dataclass(frozen=True)
class SensorSpec:
    """One kind of force channel.

    Attributes
    ----------
    filter_order : int
        Order of the analog Butterworth anti-aliasing filter (0: no filter).
    corner : float
        Its -3 dB corner, Hz (unused for order 0).
    delay_samples : int
        Whole control periods between the sample and its use.
    noise : float
        Standard deviation of the white Gaussian noise on each force reading, N (the bushing's
        forces, the legs' axial forces); 0: none.
    second_noise : float
        Of the channel's other readings: the bushing's moments, N m; the legs' extensions, m.
    """

    filter_order: int = 0
    corner: float = float("inf")
    delay_samples: int = 0
    noise: float = 0.0
    second_noise: float = 0.0

    def __post_init__(self) -> None:
        if not 0 <= self.filter_order <= MAX_ORDER:
            raise SensorError(f"filter_order must be 0 .. {MAX_ORDER}, got {self.filter_order}")
        if self.filter_order > 0 and not (np.isfinite(self.corner) and self.corner > 0):
            raise SensorError(f"a filter of order {self.filter_order} needs its corner frequency > 0 Hz "
                              f"(filter_corner_Hz), got {self.corner}")
        if self.delay_samples < 0:
            raise SensorError(f"delay_samples must be >= 0, got {self.delay_samples}")
        for name, value in (("noise", self.noise), ("second_noise", self.second_noise)):
            if not (np.isfinite(value) and value >= 0):
                raise SensorError(f"{name} must be a finite standard deviation >= 0, got {value}")

    @property
    def noisy(self) -> bool:
        """Whether any reading of the channel carries noise."""
        return self.noise > 0 or self.second_noise > 0

    @property
    def ideal(self) -> bool:
        """No filter and no delay: the channel reads the signal at the sample."""
        return self.filter_order == 0 and self.delay_samples == 0

    def describe(self) -> str:
        """A short text: ``"2nd-order Butterworth at 250 Hz, 1 sample of delay"``."""
        if self.ideal:
            return "ideal (no filter, no delay)"
        order = {1: "1st", 2: "2nd", 3: "3rd"}.get(self.filter_order, f"{self.filter_order}th")
        filt = f"{order}-order Butterworth at {self.corner:g} Hz" if self.filter_order else "no filter"
        return f"{filt}, {self.delay_samples} sample{'s' if self.delay_samples != 1 else ''} of delay"


def analog_filter(spec: SensorSpec) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The continuous filter of one channel, ``x' = A x + B y``, output ``C x`` (no feedthrough).

    Returns (A (n, n) in 1/s, B (n, 1), C (1, n)); n = 0 for no filter (then the output is the
    input: the caller passes it through).
    """
    n = spec.filter_order
    if n == 0:
        return np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((1, 0))
    import scipy.signal as sig  # noqa: PLC0415  (1.4 s of imports: only where a filter is built)

    z, p, k = sig.butter(n, 2 * np.pi * spec.corner, analog=True, output="zpk")
    a, b, c, d = sig.zpk2ss(z, p, k)
    # scale the states to the corner so that A is O(w_c) entrywise (zpk2ss leaves w_c^n in B or C)
    t = np.diag((2 * np.pi * spec.corner) ** np.arange(n, dtype=float)[::-1])
    a, b, c = np.linalg.solve(t, a @ t), np.linalg.solve(t, b), c @ t
    g = np.sqrt(np.abs(c).max() / np.abs(b).max())             # then B and C of one size
    b, c = b * g, c / g
    if np.abs(d).max() > 0:
        raise SensorError("internal: a Butterworth low-pass has no feedthrough")
    return a, b, c


def filter_bank(spec: SensorSpec, channels: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``channels`` copies of :func:`analog_filter`, block-diagonal (state channel by channel)."""
    a, b, c = analog_filter(spec)
    eye = np.eye(channels)
    return np.kron(eye, a), np.kron(eye, b), np.kron(eye, c)


def sampled_filter(spec: SensorSpec, substep: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
    """:func:`analog_filter` fed values ``substep`` s apart with a first-order hold (one channel):
    ``out = cd x + dd y``, ``x+ = Ad x + bd y``. Returns Ad (n, n), bd (n,), cd (n,), dd and the steady
    state per unit input (n,), ``(I - Ad)^-1 bd`` (the output is the input at DC). n = ``filter_order`` > 0."""
    import scipy.signal as sig  # noqa: PLC0415

    a, b, c = analog_filter(spec)
    ad, bd, cd, dd, _ = sig.cont2discrete((a, b, c, np.zeros((1, 1))), substep, method="foh")
    return ad, bd[:, 0], cd[0], float(dd[0, 0]), np.linalg.solve(np.eye(a.shape[0]) - ad, bd[:, 0])


class SensorChannels:
    """R runs x m channels of one sensor kind, for the simulation.

    Feed the signal at every substep boundary (:meth:`feed`); at a sample, :meth:`sample` takes
    the filter's output there and returns the one ``delay_samples`` periods old.

    Parameters
    ----------
    spec : SensorSpec
    rest : ndarray (R, m)
        The signal at t = 0; the filter and the delay line start in steady state at it.
    substep : float
        s between two fed values.
    """

    def __init__(self, spec: SensorSpec, rest: np.ndarray, substep: float) -> None:
        self.spec = spec
        rest = np.asarray(rest, dtype=float)
        self.shape = rest.shape
        self.order = spec.filter_order
        if self.order:
            self._ad, self._bd, self._cd, self._dd, x_unit = sampled_filter(spec, substep)
            self._x = rest[..., None] * x_unit
        self._output = rest.copy()
        self._line: deque[np.ndarray] = deque([rest.copy() for _ in range(spec.delay_samples)])

    def feed(self, value: np.ndarray) -> None:
        """The signal (R, m) at the next substep boundary."""
        value = np.asarray(value, dtype=float)
        if not self.order:
            self._output = value
            return
        self._output = self._x @ self._cd + self._dd * value
        self._x = self._x @ self._ad.T + value[..., None] * self._bd

    def sample(self) -> np.ndarray:
        """The reading (R, m) handed over now: the filter output at the last fed boundary,
        ``delay_samples`` periods ago."""
        if not self._line:
            return self._output.copy()
        self._line.append(self._output.copy())
        return self._line.popleft()
