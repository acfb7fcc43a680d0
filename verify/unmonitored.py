"""When the compiled chain may leave the legs' length monitor out of the rigid-drive map, and the check
after the chain that the reference's monitor had nothing to refuse (docs/readings.md §43).

The length monitor (:class:`verify.leg_faults.LegLengthMonitor`, in the map
:class:`verify.blocks.LegLengthMonitorBlock`) refuses a reading that is not finite, frozen (repeated bit
for bit for :data:`verify.faults.FROZEN_SAMPLES` samples while the leg's command moves), or departed from
G(z)'s prediction by more than its threshold. On the rigid-drive plant, with no noise on any channel, no
fault of the legs' length channels, no jammed drive and no leg step in a run whose departure is judged,
the reading of each leg is the plant's own cylinder state ``l`` and the plant's legs are G(z) itself:
the same (A, B), driven by the same servo commands, from rest. By induction over the samples at which
nothing was refused and no leg was held on an end stop: the monitor's prediction starts at ``[l, 0]``,
the plant's state; each sample its extension is set to the reading (``l``) and its rate moves on by
``a21 l + a22 l' + b2 u``, the plant's own arithmetic, so it stays the plant's state, and so does the
anchored prediction; the departure is the rounding of one G(z) step (below 1e-15 m against the
threshold's 2e-6 m: :data:`verify.leg_faults.RESIDUAL_FLOOR`). So the departure never refuses; what is
left is:

- a non-finite reading: the run's states end non-finite and the reference redoes it anyway;
- a frozen reading (a G(z) output repeated bit for bit while its command moves: not seen, but not
  excluded by the argument) and a leg held on a hard stop (the plant then leaves G(z): the monitor's
  prediction restarts at rest, the plant's rate does not): :func:`premises_hold` checks both after the
  chain from what it exposes, and a run for which either fails is run again on the map with the monitor.

Nothing here is told about faults: it reads the model and the runs' specs only.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..models.faults import LegChannelFault
from .faults import FROZEN_SAMPLES, LegJam, MOTION_RESOLUTION
from .leg_faults import departure_watched

__all__ = ["monitor_idle", "premises_hold", "frozen_anywhere"]


def monitor_idle(model: Any, runs: list[Any], fidelity: str, legs: bool) -> bool:
    """Whether the rigid-drive map of ``runs`` may leave the length monitor out (module docstring): the
    bushing-driven runs (not ``legs``) on rigid drives, no noise on the bushing's or the legs' channels,
    no fault of the legs' length channels and no jam (the model's or a run's own), and no leg step in
    a run whose departure is judged (:func:`verify.leg_faults.departure_watched`)."""
    if fidelity != "rigid-drive" or legs:
        return False
    if model.bushing_sensor.noisy or model.leg_sensor.noisy:
        return False
    faults = list(model.faults) + [f for run in runs for f in run.faults]
    if any(isinstance(f, LegJam) or (isinstance(f, LegChannelFault) and f.channel == "length") for f in faults):
        return False
    stepped = np.array([run.leg_step is not None and bool(np.any(run.leg_step != 0)) for run in runs], dtype=bool)
    return not np.any(stepped & departure_watched(runs))


def frozen_anywhere(reading: np.ndarray, cmd: np.ndarray) -> bool:
    """Whether the length monitor would judge a reading frozen anywhere in a run: ``reading`` and the
    commands sent ``cmd`` (N, 12), m, period by period. At sample k a leg moves when its command changed
    by more than :data:`verify.faults.MOTION_RESOLUTION` between periods k-2 and k-1; it is frozen when
    its reading equalled the one before, bit for bit, at FROZEN_SAMPLES - 1 samples in a row at which
    it moved (:class:`verify.leg_faults.LegLengthMonitor`'s rule)."""
    n = reading.shape[0]
    run = FROZEN_SAMPLES - 1
    if n <= max(run, 2):
        return False
    moving = np.zeros(reading.shape, dtype=bool)
    moving[2:] = np.abs(cmd[1:-1] - cmd[:-2]) > MOTION_RESOLUTION
    same = np.zeros(reading.shape, dtype=bool)
    same[1:] = (reading[1:] == reading[:-1]) & np.isfinite(reading[1:])
    hit = (same & moving).astype(np.int64)
    # FROZEN_SAMPLES - 1 hits in a row: a window sum equal to its length
    windows = np.cumsum(np.vstack([np.zeros((1, 12), np.int64), hit]), axis=0)
    return bool(np.any(windows[run:] - windows[:-run] == run))


def premises_hold(held: np.ndarray, reading: np.ndarray, cmd: np.ndarray, watched: bool) -> bool:
    """Whether a run of the map without the monitor kept the premises of the module docstring: no reading
    frozen (:func:`frozen_anywhere`) and, if its departure is ``watched``, no leg ever ``held`` on an end
    stop (N, 12, > 0.5 held; a run not watched is judged on non-finite and frozen readings only, and
    not at all on a stop)."""
    return not (watched and np.any(held > 0.5)) and not frozen_anywhere(reading, cmd)
