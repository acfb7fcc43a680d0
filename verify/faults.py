"""Faults injected into a run: of the bushing's force/torque channel, caught by the loop, and of a
cylinder, which the protective stop (:mod:`verify.protective`) answers.

Declared in a design's ``[[faults]]`` tables (``kind``, ``start_s`` and per kind):

- ``force_sensor_dropout`` (``duration_s``): the reading is NaN over ``[start, start + duration)``;
- ``force_sensor_stuck`` (``duration_s``): the reading holds the value it had at ``start`` over
  the same window;
- ``leg_jam`` (``platform``, ``leg``; ``duration_s`` optional, default for ever): that cylinder's
  drive stops moving at ``start``, whatever it is commanded (:class:`LegJam`).

The loop does not know what was injected: a :class:`ChannelMonitor` judges each sample. A reading
that is not finite is invalid; so is one that repeats bit for bit for :data:`FROZEN_SAMPLES` samples
while the cell moves: a live channel of a moving cell never does. The cell moves when a leg command
changes, or the admittance's compensation moves, by more than :data:`MOTION_RESOLUTION` in one
sample; a settled loop's commands may stay put to the last bit on one machine and dither in it on
another, and neither is motion. A cell at rest is not judged frozen: its force can be constant to
the last bit in simulation, and a stale reading of a resting cell is the value it would read. While the
reading is invalid the admittance's compensation is held (its position kept, its velocity zeroed)
and the run goes on; each detection is reported with when it started and cleared.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..models.faults import FAULT_KINDS, SENSOR_FAULT_KINDS, LegChannelFault, LegJam, SensorFault

__all__ = ["FAULT_KINDS", "SENSOR_FAULT_KINDS", "FROZEN_SAMPLES", "MOTION_RESOLUTION", "SensorFault", "LegJam",
           "LegChannelFault",
           "jammed_drives", "inject", "ChannelMonitor", "fault_entry"]

FROZEN_SAMPLES = 5
# least change per sample (m of a leg command, m or rad of the compensation) that counts as motion:
# a nanometre, far below any drive's resolution and far above a settled loop's rounding
MOTION_RESOLUTION = 1e-9


def fault_entry(fault: SensorFault | LegChannelFault | LegJam) -> dict[str, object]:
    """An injected fault as JSON-safe data (times in s; a permanent fault's duration None)."""
    units = {"start": "start_s", "duration": "duration_s", "rate": "rate_m_per_s"}
    entry = {units.get(k, k): v for k, v in dataclasses.asdict(fault).items()}
    if entry.get("duration_s") == float("inf"):
        entry["duration_s"] = None
    return entry


def jammed_drives(faults: tuple[object, ...], t: float) -> np.ndarray | None:
    """The drives (12,) bool jammed at ``t`` s (None when none is)."""
    jams = [f.drive for f in faults if isinstance(f, LegJam) and f.active(t)]
    if not jams:
        return None
    out = np.zeros(12, dtype=bool)
    out[jams] = True
    return out


def inject(faults: tuple[object, ...], t: float, reading: np.ndarray, held: dict[int, np.ndarray]) -> np.ndarray:
    """The reading (R, 6) with the sensor faults active at ``t`` s applied (a copy); ``held`` keeps each
    stuck fault's value (keyed by its index) from its first active sample on."""
    out = reading
    for i, fault in enumerate(faults):
        if not isinstance(fault, SensorFault) or not fault.active(t):
            continue
        out = out.copy()
        if fault.kind == "force_sensor_dropout":
            out[:] = np.nan
        else:
            out[:] = held.setdefault(i, reading.copy())
    return out


class ChannelMonitor:
    """Per-run validity of a sampled channel (see the module docstring) and the record of detections.

    Parameters
    ----------
    runs : int
    period : float
        s (for the reported times).
    """

    def __init__(self, runs: int, period: float) -> None:
        self.period = period
        self._last: np.ndarray | None = None
        self._repeats = np.zeros(runs, dtype=int)
        self._invalid = np.zeros(runs, dtype=bool)
        self.events: list[list[dict[str, object]]] = [[] for _ in range(runs)]

    def update(self, k: int, reading: np.ndarray, watched: np.ndarray | None = None,
               moving: np.ndarray | None = None) -> np.ndarray:
        """Judge sample ``k`` (R, 6); returns the runs (R,) whose reading is valid now. Only the
        ``watched`` runs (R,) bool (default all: those whose admittance reads this channel) are judged;
        the others are valid and get no events. ``moving`` (R,) bool, default all: the runs whose
        cell moved since the last sample (only those can be judged frozen)."""
        finite = np.all(np.isfinite(reading), axis=1)
        if self._last is None:
            same = np.zeros(reading.shape[0], dtype=bool)
        else:
            same = np.all(reading == self._last, axis=1) & finite
        moving = np.ones(reading.shape[0], dtype=bool) if moving is None else moving
        self._repeats = np.where(same & moving, self._repeats + 1, 0)     # counted while the cell moves
        self._last = reading.copy()
        invalid = ~finite | (moving & (self._repeats >= FROZEN_SAMPLES - 1))
        if watched is not None:
            invalid &= watched
        t = k * self.period
        for r in np.flatnonzero(invalid & ~self._invalid):
            what = "non-finite reading (dropout)" if not finite[r] else f"frozen reading ({FROZEN_SAMPLES} equal samples)"
            self.events[r].append({"detected": what, "detected_at_s": t, "cleared_at_s": None,
                                   "reaction": "admittance compensation held"})
        for r in np.flatnonzero(~invalid & self._invalid):
            self.events[r][-1]["cleared_at_s"] = t
        self._invalid = invalid
        return ~invalid
