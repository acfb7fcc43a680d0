"""The cylinders' end stops: the stroke window as a physical limit, and the log of every touch.

With ``[simulation] stroke_overrun = "end-stop"`` (docs/readings.md §3) the cell behaves as a real one
does at the ends of its stroke:

- the loop limits each leg's commanded extension to the stroke window (the drive's software limit:
  a position controller is never asked for a place the cylinder cannot reach, so nothing winds up);
- each cylinder's drive-side position is held inside the window (the hard stop): a state that would
  leave it is put back on the stop with its outward rate removed, on both plants (rigid-drive: the
  cylinder bank's state; multibody: the motor side, the screw then ties the leg to the stop and
  carries the force it takes).

:class:`EndStopLog` keeps, per run and leg, when the command was limited or the drive held at a stop,
for how many periods, and how far beyond the window the loop asked for.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

__all__ = ["END_STOP", "hold_at_stops", "stroke_message", "EndStopLog"]

END_STOP = "end-stop"
"""The ``stroke_overrun`` policy under which the stroke window is a physical limit."""


def hold_at_stops(state: np.ndarray, low: float, high: float) -> tuple[np.ndarray, np.ndarray]:
    """Put drive states (..., legs, 2) = [extension m, rate m/s] that left [low, high] back on the stop.

    Returns
    -------
    state : ndarray (..., legs, 2)
        The extension clipped to the window; where it was clipped, the rate's outward part removed
        (an inelastic stop: the drive may leave the stop inwards at once).
    held : ndarray (..., legs) bool
        Which drives were on a stop.
    """
    ext, rate = state[..., 0], state[..., 1]
    below, above = ext < low, ext > high
    held = below | above
    if not np.any(held):
        return state, held
    out = state.copy()
    out[..., 0] = np.clip(ext, low, high)
    out[..., 1] = np.where(below, np.maximum(rate, 0.0), np.where(above, np.minimum(rate, 0.0), rate))
    return out, held


def stroke_message(geometry: Any, label: str, t: float, what: str, leg: int, value: float) -> str:
    """The report of a leg (0-11; primary first) whose ``what`` (a command or a measured extension) is
    ``value`` m, outside the stroke window, at ``t`` s of run ``label``."""
    platform = "primary" if leg < 6 else "secondary"
    return (f"run '{label}' at t = {t:.3f} s: {what} of the {platform} leg {leg % 6 + 1} "
            f"is {value * 1e3:.3f} mm, outside the stroke window "
            f"[{geometry.stroke_min * 1e3:g}, {geometry.stroke_max * 1e3:g}] mm")


@dataclass
class _Touch:
    side: str
    first: float
    last: float
    periods: int = 0
    beyond: float = 0.0       # m, the most the command asked beyond the window


class EndStopLog:
    """Every period a run's leg was at an end stop, aggregated per (run, leg, side).

    ``limit`` notes the loop's command limitation, ``held`` the plant's hard stop; both feed one entry
    per leg and side: first and last time (s), periods, and the largest command beyond the window (m).
    """

    def __init__(self, runs: int, low: float, high: float) -> None:
        self.low, self.high = low, high
        self._touches: list[dict[tuple[int, str], _Touch]] = [{} for _ in range(runs)]

    def _note(self, r: int, leg: int, side: str, t: float, beyond: float) -> None:
        touch = self._touches[r].setdefault((leg, side), _Touch(side, t, t))
        touch.last = t
        touch.periods += 1
        touch.beyond = max(touch.beyond, beyond)

    def limit(self, t: float, command: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """The commands (R, 12), m, limited to the window; the legs limited are noted at time ``t`` s.
        With ``rows`` (R,) bool, only those runs' commands are limited and noted (the others returned
        as they are: a second look at one sample must not count their touches twice)."""
        limited = np.clip(command, self.low, self.high)
        if rows is not None:
            limited = np.where(np.asarray(rows, bool)[:, None], limited, command)
        for r, leg in np.argwhere(limited != command):
            below = command[r, leg] < self.low
            self._note(int(r), int(leg), "retracted" if below else "extended", t,
                       float(self.low - command[r, leg] if below else command[r, leg] - self.high))
        return limited

    def held(self, t: float, held: np.ndarray, extension: np.ndarray) -> None:
        """Note the drives (R, 12) bool that the plant held on a stop in the period ending at ``t`` s,
        whose extensions (R, 12), m, tell the side; a period already noted by :meth:`limit` is not
        counted twice."""
        for r, leg in np.argwhere(held):
            side = "retracted" if extension[r, leg] <= 0.5 * (self.low + self.high) else "extended"
            touch = self._touches[r].get((int(leg), side))
            if touch is None or touch.last != t:
                self._note(int(r), int(leg), side, t, 0.0)

    def replay(self, r: int, time: np.ndarray, command: np.ndarray, held: np.ndarray) -> None:
        """Run ``r``'s whole record at once: what :meth:`limit` and :meth:`held` note period by period,
        from its commands before the limit (N, 12), m, and its held drives (N, 12) bool at ``time``
        (N,), s (for a loop that steps all periods in one call)."""
        limited = np.clip(command, self.low, self.high)
        below, above = command < self.low, command > self.high
        middle = 0.5 * (self.low + self.high)
        for leg in range(command.shape[1]):
            for side, beyond_side, held_side in (
                    ("retracted", below[:, leg], held[:, leg] & (limited[:, leg] <= middle)),
                    ("extended", above[:, leg], held[:, leg] & (limited[:, leg] > middle))):
                periods = np.flatnonzero(beyond_side | held_side)
                if periods.size == 0:
                    continue
                excess = (self.low - command[:, leg]) if side == "retracted" else (command[:, leg] - self.high)
                beyond = float(excess[beyond_side].max()) if np.any(beyond_side) else 0.0
                self._touches[r][(leg, side)] = _Touch(side, float(time[periods[0]]), float(time[periods[-1]]),
                                                       int(periods.size), beyond)

    def periods(self, r: int) -> int:
        """Leg-periods run ``r`` spent at an end stop."""
        return sum(t.periods for t in self._touches[r].values())

    def entries(self, r: int) -> list[dict[str, object]]:
        """Run ``r``'s touches, in the order they began: platform, leg (1-6), side, first and last
        time (s), periods and the largest command beyond the window (mm)."""
        out = []
        for (leg, _), t in sorted(self._touches[r].items(), key=lambda item: (item[1].first, item[0])):
            out.append({"platform": "primary" if leg < 6 else "secondary", "leg": leg % 6 + 1, "side": t.side,
                        "first_s": round(float(t.first), 6), "last_s": round(float(t.last), 6), "periods": t.periods,
                        "command_beyond_mm": t.beyond * 1e3})
        return out
