"""Faults of the legs' sensor channels and of sensor noise: injected into a run's readings, caught by
monitors that are not told what was injected (docs/readings.md §39).

Declared in ``[[faults]]`` tables with ``platform`` and ``leg`` (:class:`models.faults.LegChannelFault`):

- ``leg_length_dropout``: that leg's extension reading is NaN over ``[start, start + duration)``;
- ``leg_length_stuck``: it holds the value it had at ``start`` over the window;
- ``leg_length_drift`` (``rate_mm_per_s``): it gains a bias ``rate (t - start)`` over the window;
- ``leg_force_dropout``, ``leg_force_stuck``: the same of its axial-force reading (which only the
  leg-force observer reads).

:class:`LegLengthMonitor` judges each leg's extension reading from what it reads and from what the
loop commanded: a reading is invalid when it is not finite, when it has repeated bit for bit for
:data:`verify.faults.FROZEN_SAMPLES` samples while its leg's command moves, or when it departs from
the cylinder model's prediction (G(z) driven by the controller's own outputs, anchored to the reading
every :data:`ANCHOR_SAMPLES` samples) by more than the monitor's threshold: the plant's floor
(:data:`RESIDUAL_FLOOR`: what its legs depart from G(z) by themselves) plus :data:`NOISE_SIGMAS`
standard deviations of the difference of two noisy readings; a reading refused for departing is readmitted
after :data:`ANCHOR_SAMPLES` samples back within it. The departure is judged in the runs with
admittance (the cell as operated, which the protective stop guards too): without, the internal force
reaches several times the trip level and the multibody plant's legs depart from G(z) by 0.5 mm. While a reading is invalid the leg's controller
reads the model's prediction instead (held from the last good reading and moved on by the commands
sent since): the run goes on. A leg held on an end stop is not judged (G(z) knows no stop).
:class:`LegForceMonitor` judges the axial-force readings of the runs the observer drives (not
finite, or frozen while the leg moves); while one is invalid the admittance reads the bushing.
"""

from __future__ import annotations

import numpy as np

from ..models.faults import LegChannelFault, SensorFault
from ..synthesis.compensation import CylinderBank
from .faults import FROZEN_SAMPLES, MOTION_RESOLUTION

__all__ = ["BLIND_LIMIT", "ANCHOR_SAMPLES", "RESIDUAL_FLOOR", "NOISE_SIGMAS", "LENGTH_WHY", "ChannelNoise", "inject_legs",
           "LegLengthMonitor", "LegForceMonitor", "residual_threshold", "departure_watched", "noise_generator", "length_events"]

BLIND_LIMIT = 0.1
"""s: the longest a run with admittance goes on with its driving force reading refused (the
compensation held, the protective stop blind to the force); longer, and the protective stop trips."""
ANCHOR_SAMPLES = 100
"""Samples between two re-anchorings of the length monitor's model prediction to the reading (100 ms
at 1 kHz): a drift is caught once the bias it adds over this span passes the threshold."""
RESIDUAL_FLOOR = {"rigid-drive": 2e-6, "multibody": 1e-4, "multibody-pinocchio": 1e-4}
"""m, per plant: the least departure of a leg's reading from G(z)'s prediction over
:data:`ANCHOR_SAMPLES` that the monitor calls a fault without noise. The rigid-drive plant's legs are
G(z) (departure 0 to the last bit); the multibody plant's screws, servos and loads make its legs depart
by up to 20 um in the runs with admittance of the design, and by up to 69 um when the internal force
nears the trip level (a blind run, docs/readings.md §39): the floor covers that, up to the trip level."""
NOISE_SIGMAS = 7.0
"""Standard deviations of the difference of two noisy readings added to the threshold: at 7 a
Gaussian difference passes it with probability 3e-12 per leg and sample (about 1e-4 false alarms over
the 144-run study's 7e6 leg-samples)."""


def departure_watched(runs: list) -> np.ndarray:
    """The runs (R,) bool whose length readings' departure from G(z) the length monitor judges, in both
    engines: those with admittance whose ``length_watched`` is set (:class:`verify.model.RunSpec`)."""
    return np.array([bool(run.admittance and run.length_watched) for run in runs], dtype=bool)


def residual_threshold(noise: float, fidelity: str = "rigid-drive") -> float:
    """The length monitor's threshold, m, for an extension reading with noise of std ``noise`` m on the
    ``fidelity`` plant: its floor plus :data:`NOISE_SIGMAS` standard deviations of the difference of two
    readings."""
    return RESIDUAL_FLOOR[fidelity] + NOISE_SIGMAS * np.sqrt(2.0) * noise


class ChannelNoise:
    """White Gaussian noise of the runs' sensor readings, one generator per run (from its seed, so a
    run's noise does not depend on the runs beside it); nothing is drawn where the std is 0.

    Parameters
    ----------
    seeds : list of int
        The runs' seeds (``RunSpec.sensor_seed``).
    stds : ndarray (m,)
        Std of each of the m readings (the channel's units, SI).
    stream : int
        Which channel (the generators of two channels of one run are independent).
    """

    def __init__(self, seeds: list[int], stds: np.ndarray, stream: int) -> None:
        self.stds = np.asarray(stds, dtype=float)
        self.on = bool(np.any(self.stds > 0))
        self._rngs = [noise_generator(s, stream) for s in seeds] if self.on else []

    def add(self, reading: np.ndarray, runs: list[int] | None = None) -> np.ndarray:
        """``reading`` (R', m) of the runs ``runs`` (default all) with this sample's noise (a copy)."""
        if not self.on:
            return reading
        idx = range(len(self._rngs)) if runs is None else runs
        draws = np.stack([self._rngs[r].standard_normal(self.stds.size) for r in idx])
        return reading + draws * self.stds


def noise_generator(seed: int, stream: int) -> np.random.Generator:
    """The generator of a run's noise on one channel (``stream``: 0 the bushing's, 1 the legs' lengths,
    2 the legs' forces), from the run's ``seed``."""
    return np.random.default_rng([int(seed), 39, stream])


def inject_legs(faults: list[tuple[object, ...]], channel: str, t: float, reading: np.ndarray,
                held: dict[tuple[int, int], float], runs: list[int] | None = None) -> np.ndarray:
    """The leg readings (R', 12) of ``channel`` (``"length"`` or ``"force"``) with the faults of each
    run (``faults[r]``) active at ``t`` s applied (a copy when any is); ``runs`` the run of each row
    (default: row i is run i). ``held`` keeps each stuck fault's value (keyed by run and fault index)."""
    out = reading
    for row, r in enumerate(range(reading.shape[0]) if runs is None else runs):
        for i, fault in enumerate(faults[r]):
            if not (isinstance(fault, LegChannelFault) and fault.channel == channel and fault.active(t)):
                continue
            if out is reading:
                out = reading.copy()
            leg = fault.drive
            if fault.mode == "dropout":
                out[row, leg] = np.nan
            elif fault.mode == "stuck":
                out[row, leg] = held.setdefault((r, i), float(reading[row, leg]))
            else:
                out[row, leg] = reading[row, leg] + fault.rate * (t - fault.start)
    return out


def inject_bushing(faults: list[tuple[object, ...]], t: float, reading: np.ndarray,
                   held: dict[tuple[int, int], np.ndarray]) -> np.ndarray:
    """The bushing readings (R, 6) with each run's own bushing-channel faults (``faults[r]``) active at
    ``t`` s applied (a copy when any is), as :func:`verify.faults.inject` does for the design's."""
    out = reading
    for r, own in enumerate(faults):
        for i, fault in enumerate(own):
            if not (isinstance(fault, SensorFault) and fault.active(t)):
                continue
            if out is reading:
                out = reading.copy()
            out[r] = np.nan if fault.kind == "force_sensor_dropout" else held.setdefault((r, i), reading[r].copy())
    return out


class _LegEvents:
    """Per run and leg, whether the reading is invalid now, and the record of detections."""

    def __init__(self, runs: int, period: float, channel: str, reaction: str) -> None:
        self.period, self.channel, self.reaction = period, channel, reaction
        self.invalid = np.zeros((runs, 12), dtype=bool)
        self.events: list[list[dict[str, object]]] = [[] for _ in range(runs)]

    def record(self, k: int, invalid: np.ndarray, why: np.ndarray) -> None:
        t = k * self.period
        for r, leg in np.argwhere(invalid & ~self.invalid):
            self.events[r].append({"detected": f"{self.channel} reading of the {_leg_name(leg)}: {why[r, leg]}",
                                   "channel": f"leg_{self.channel}", "platform": "primary" if leg < 6 else "secondary",
                                   "leg": int(leg % 6 + 1), "detected_at_s": t, "cleared_at_s": None,
                                   "reaction": self.reaction})
        for r, leg in np.argwhere(~invalid & self.invalid):
            for event in reversed(self.events[r]):
                if event["leg"] == leg % 6 + 1 and event["platform"] == ("primary" if leg < 6 else "secondary"):
                    event["cleared_at_s"] = t
                    break
        self.invalid = invalid


LENGTH_WHY = ("non-finite (dropout)", f"frozen ({FROZEN_SAMPLES} equal samples while it moves)",
              "departs from the cylinder model's prediction")
"""Why the length monitor refuses a reading, as its detections word it: not finite, frozen, departed."""


def length_events(runs: int, period: float) -> _LegEvents:
    """The record of the length monitor's detections of ``runs`` runs (``record`` it sample by sample)."""
    return _LegEvents(runs, period, "length", "the leg's controller reads the cylinder model's prediction from "
                                              "the last good reading")


def _leg_name(leg: int) -> str:
    return f"{'primary' if leg < 6 else 'secondary'} leg {leg % 6 + 1}"


class _Frozen:
    """Counts, per run and leg, the samples a finite reading repeated bit for bit while the leg moved."""

    def __init__(self, runs: int) -> None:
        self.last: np.ndarray | None = None
        self.repeats = np.zeros((runs, 12), dtype=int)

    def update(self, reading: np.ndarray, moving: np.ndarray) -> np.ndarray:
        """The legs (R, 12) judged frozen now."""
        same = np.zeros(reading.shape, bool) if self.last is None else (reading == self.last) & np.isfinite(reading)
        self.repeats = np.where(same & moving, self.repeats + 1, 0)
        self.last = reading.copy()
        return moving & (self.repeats >= FROZEN_SAMPLES - 1)


class LegLengthMonitor:
    """Per-run, per-leg validity of the extension readings and what the controllers read instead
    (module docstring).

    Parameters
    ----------
    runs : int
    period : float
        s.
    cylinder : tuple of ndarray
        The discrete cylinder G(z), (A (2, 2), B (2, 1)) with state [l, l'].
    noise : float
        Std of the extension readings' noise, m.
    fidelity : str
        The plant (its :data:`RESIDUAL_FLOOR`).
    watched : ndarray (R,) bool
        The runs whose departure from G(z) is judged (the others': only non-finite and frozen readings).
    """

    def __init__(self, runs: int, period: float, cylinder: tuple[np.ndarray, ...], noise: float,
                 fidelity: str, watched: np.ndarray) -> None:
        self.bank = CylinderBank.of(cylinder, 12)
        self.threshold = np.where(watched, residual_threshold(noise, fidelity), np.inf)[:, None]
        self._frozen = _Frozen(runs)
        self._log = length_events(runs, period)
        self.estimate: np.ndarray | None = None      # (R, 12, 2) G(z) from the last good reading
        self._anchor: np.ndarray | None = None       # (R, 12, 2) G(z) from the last anchoring
        self._age = 0
        self.largest_departure = np.zeros(runs)      # m, per run: of the valid readings from the prediction
        self._suspect = np.zeros((runs, 12), dtype=bool)
        self._calm = np.zeros((runs, 12), dtype=int)

    @property
    def events(self) -> list[list[dict[str, object]]]:
        return self._log.events

    def update(self, k: int, reading: np.ndarray, moving: np.ndarray, judged: np.ndarray) -> np.ndarray:
        """Judge sample ``k``: the readings (R, 12), m, the legs whose command moved since the last
        sample ``moving`` (R, 12) and those that may be judged at all ``judged`` (R, 12: not on an end
        stop); returns what the controllers read (R, 12): the reading where valid, else the prediction."""
        if self.estimate is None:
            start = np.where(np.isfinite(reading), reading, 0.0)
            self.estimate = np.stack([start, np.zeros_like(start)], axis=-1)
            self._anchor = self.estimate.copy()
        finite = np.isfinite(reading)
        frozen = self._frozen.update(reading, moving)
        departure = np.where(judged & finite, np.abs(reading - self._anchor[..., 0]), 0.0)
        departed = departure > self.threshold
        # a reading refused for departing is readmitted after ANCHOR_SAMPLES samples within the threshold
        # (else a drift would re-anchor the prediction and slip its bias in, a threshold at a time)
        self._suspect |= judged & departed
        self._calm = np.where(self._suspect & finite & ~frozen & ~departed, self._calm + 1, 0)
        self._suspect &= self._calm < ANCHOR_SAMPLES
        invalid = judged & (~finite | frozen | departed | self._suspect)
        why = np.where(~finite, LENGTH_WHY[0], np.where(frozen, LENGTH_WHY[1], LENGTH_WHY[2]))
        self._log.record(k, invalid, why)
        self.largest_departure = np.maximum(self.largest_departure, np.where(invalid, 0.0, departure).max(axis=1))
        # a valid reading that changed re-anchors the prediction's extension (a repeat of a frozen one
        # must not: the prediction of a stuck reading runs on from its first sample)
        fresh = ~invalid & finite & ~(self._frozen.repeats > 0)
        self.estimate[..., 0] = np.where(fresh, reading, self.estimate[..., 0])
        self.estimate[..., 1] = np.where(fresh & ~judged, 0.0, self.estimate[..., 1])   # held on a stop: at rest
        self._age += 1
        anchor = fresh & ((self._age >= ANCHOR_SAMPLES) | ~judged)
        if self._age >= ANCHOR_SAMPLES:
            self._age = 0
        self._anchor = np.where((anchor | invalid)[..., None], self.estimate, self._anchor)
        return np.where(invalid, self.estimate[..., 0], reading)

    def advance(self, u: np.ndarray) -> None:
        """Move the predictions on by one period under the commands ``u`` (R, 12), m."""
        self.estimate = self.bank.step(self.estimate, u)
        self._anchor = self.bank.step(self._anchor, u)


class LegForceMonitor:
    """Per-run, per-leg validity of the axial-force readings of the runs the observer drives (module
    docstring): ``events`` per run (of all the loop's runs), detections as :class:`LegLengthMonitor`'s."""

    def __init__(self, runs: int, period: float, rows: list[int]) -> None:
        self.rows = rows
        self._frozen = _Frozen(len(rows))
        self._log = _LegEvents(len(rows), period, "force", "the admittance reads the bushing instead of the "
                                                          "leg-force observer")

    @property
    def events(self) -> dict[int, list[dict[str, object]]]:
        """The detections of each observer-driven run (by its index among the loop's runs)."""
        return {r: self._log.events[i] for i, r in enumerate(self.rows)}

    def update(self, k: int, reading: np.ndarray, moving: np.ndarray) -> np.ndarray:
        """Judge sample ``k`` of the rows' readings (L, 12), N, ``moving`` (L, 12) as for the lengths;
        returns the rows (L,) whose 12 readings are all valid."""
        invalid = ~np.isfinite(reading) | self._frozen.update(reading, moving)
        why = np.where(~np.isfinite(reading), "non-finite (dropout)",
                       f"frozen ({FROZEN_SAMPLES} equal samples while it moves)")
        self._log.record(k, invalid, why)
        return ~np.any(invalid, axis=1)


def moving_legs(cmd: np.ndarray, before: np.ndarray | None) -> np.ndarray:
    """The legs (R, 12) whose command changed by more than :data:`verify.faults.MOTION_RESOLUTION`."""
    if before is None:
        return np.zeros(cmd.shape, dtype=bool)
    return np.abs(cmd - before) > MOTION_RESOLUTION
