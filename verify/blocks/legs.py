"""The legs' length channels as blocks of the loop (docs/readings.md §39): what each leg's extension
reading is (the sensor's noise and the injected faults, both drawn or tabulated outside the map as
input sequences, as :func:`verify.leg_faults.inject_legs` applies them), and the length monitor of
:class:`verify.leg_faults.LegLengthMonitor`, which is not told what was injected and hands the
controllers the cylinder model's prediction where it refuses a reading.

- :class:`LegReadings`: reading = extension + leg step + noise, then per leg the fault active this
  period: NaN (a dropout), the value latched at its first active sample (stuck), or a bias (drift);
- :class:`LegLengthMonitorBlock`: frozen (:data:`verify.faults.FROZEN_SAMPLES` equal samples while the
  leg's command moves), non-finite, or departed from G(z)'s prediction anchored to the reading every
  :data:`verify.leg_faults.ANCHOR_SAMPLES` samples, with the suspect/calm readmission; its output
  ``seen`` is what the position controllers read.
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from ..faults import FROZEN_SAMPLES, MOTION_RESOLUTION
from ..leg_faults import ANCHOR_SAMPLES
from .base import Block, with_parameters

__all__ = ["LegReadings", "LegLengthMonitorBlock", "latched_faults"]


def latched_faults(reading: Any, held: Any, held_id: Any, dropout: Any, stuck: Any, bias: Any) -> tuple[Any, Any, Any]:
    """Per leg (12), the ``reading`` with this period's fault applied: ``dropout`` 1 -> NaN, ``stuck`` the
    fault's id (> 0) -> the value latched at its first active sample (``held`` where ``held_id`` is that
    id), else ``reading + bias``. Returns (injected, held+, held_id+)."""
    latched = ca.if_else(stuck == held_id, held, reading)
    hold = stuck > 0
    value = ca.if_else(hold, latched, reading + bias)
    injected = ca.if_else(dropout, ca.DM.nan(12, 1), value)
    return injected, ca.if_else(hold, latched, held), ca.if_else(hold, stuck, held_id)


class LegReadings(Block):
    """The twelve extension readings of a period (m). Inputs: the drives' ``actual`` extensions and the
    output disturbance ``leg_step`` (12 each), the sensor's ``noise`` this period (12, m: drawn outside
    the map, :class:`verify.leg_faults.ChannelNoise`), and per leg the injected faults: ``dropout``
    (1/0), ``stuck`` (the index + 1 of the run's active stuck fault, 0: none) and ``bias`` (m, a drift's
    ``rate (t - start)``). Output ``reading`` (12). States: the latched values ``held`` (12) and which
    fault latched each ``held_id`` (12)."""

    name = "lengths_read"
    inputs = (("actual", 12), ("leg_step", 12), ("noise", 12), ("dropout", 12), ("stuck", 12), ("bias", 12))
    outputs = (("reading", 12),)
    states = (("held", 12), ("held_id", 12))
    feedthrough = frozenset(n for n, _ in inputs)

    def _inject(self, x: dict[str, Any], u: dict[str, Any]) -> tuple[Any, Any, Any]:
        noisy = (u["actual"] + u["leg_step"]) + u["noise"]
        return latched_faults(noisy, x["held"], x["held_id"], u["dropout"], u["stuck"], u["bias"])

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        return {"reading": self._inject(x, u)[0]}

    def update(self, x: dict[str, Any], u: dict[str, Any], y: dict[str, Any]) -> dict[str, Any]:
        _, held, held_id = self._inject(x, u)
        return {"held": held, "held_id": held_id}


def _bits(flags: Any) -> Any:
    """12 flags (0/1) as one number, leg j's flag worth 2**j (exact in a double)."""
    return ca.mtimes(ca.DM(2.0 ** np.arange(12)).T, flags)


class LegLengthMonitorBlock(Block):
    """The legs' length monitor (:class:`verify.leg_faults.LegLengthMonitor`, written separately there
    as the reference) as a block.

    Inputs: the ``reading`` (12, m), the servo commands ``u`` (12, m: the predictions move on under
    them), the commands sent ``cmd`` (12, m: a leg moves when its command changed between the last
    two periods), ``stopped`` (12: the drive ended the last period on an end stop: not judged, its
    prediction at rest) and ``watched`` (1: the departure is judged, :func:`verify.leg_faults.departure_watched`:
    the run has admittance and is not a physics probe).
    Outputs: ``seen`` (12, m: the reading where valid, else the prediction: what the controllers read),
    ``flags`` (3: the legs invalid, of those the non-finite and the frozen, each as 12 bits, leg j
    worth 2**j) and ``estimate`` (24: the prediction from the last good reading after this sample's
    judgement, [l, l'] leg by leg: where the protective stop's follower anchors G(z), docs/readings.md §48). States: the prediction from the last good reading ``estimate`` and from the last
    anchoring ``anchor`` (24 each, [l, l'] leg by leg), the samples since the last anchoring ``age``
    (1), the frozen check's ``last`` reading, ``repeats`` and ``started`` (12, 12, 1), the readmission's
    ``suspect`` and ``calm`` (12 each), and the commands of the last two periods ``sent`` (24) with how
    many were sent ``count`` (1, up to 2).

    Parameters
    ----------
    cylinder : tuple of ndarray
        G(z), (A (2, 2), B (2, 1)) with state [l, l'].
    threshold : float
        m: the departure beyond which a reading is refused (:func:`verify.leg_faults.residual_threshold`).
    """

    name = "lengths"
    inputs = (("reading", 12), ("u", 12), ("cmd", 12), ("stopped", 12), ("watched", 1))
    outputs = (("seen", 12), ("flags", 3), ("estimate", 24))
    states = (("estimate", 24), ("anchor", 24), ("age", 1), ("last", 12), ("repeats", 12), ("started", 1),
              ("suspect", 12), ("calm", 12), ("sent", 24), ("count", 1))
    feedthrough = frozenset({"reading", "stopped", "watched"})

    def __init__(self, cylinder: tuple[np.ndarray, ...], threshold: float, parametric: bool = False) -> None:
        self.a, self.b = (np.asarray(m, float) for m in cylinder[:2])
        self.threshold = float(threshold)
        if parametric:            # the threshold an input ``length_threshold`` (1, m), not ``threshold``
            with_parameters(self, (("length_threshold", 1),))

    def _judge(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        reading, started = u["reading"], x["started"]
        finite = ca.fabs(reading) < np.inf             # false for NaN and inf alike
        start = ca.if_else(finite, reading, ca.DM.zeros(12, 1))
        first = ca.vertcat(start.T, ca.DM.zeros(1, 12))                  # (2, 12): column j [l, l'] of leg j
        estimate = ca.if_else(started, ca.reshape(x["estimate"], 2, 12), first)
        anchor = ca.if_else(started, ca.reshape(x["anchor"], 2, 12), first)
        # frozen: repeated bit for bit while the leg's command moved between the last two periods
        moving = (x["count"] >= 2) * (ca.fabs(x["sent"][:12] - x["sent"][12:]) > MOTION_RESOLUTION)
        same = started * finite * (reading == x["last"])
        repeats = ca.if_else(same * moving, x["repeats"] + 1, 0)
        frozen = moving * (repeats >= FROZEN_SAMPLES - 1)
        judged = 1 - u["stopped"]
        departure = ca.if_else(judged * finite, ca.fabs(reading - anchor[0, :].T), ca.DM.zeros(12, 1))
        threshold = u["length_threshold"] if self.parameters else self.threshold
        departed = u["watched"] * (departure > threshold)
        # a reading refused for departing is readmitted after ANCHOR_SAMPLES samples within the threshold
        suspect = ca.fmax(x["suspect"], judged * departed)
        calm = ca.if_else(suspect * finite * (1 - frozen) * (1 - departed), x["calm"] + 1, 0)
        suspect = suspect * (calm < ANCHOR_SAMPLES)
        invalid = judged * ca.fmax(ca.fmax(1 - finite, frozen), ca.fmax(departed, suspect))
        # a valid reading that changed re-anchors the prediction (a repeat of a frozen one must not)
        fresh = (1 - invalid) * finite * (repeats <= 0)
        estimate = ca.vertcat(ca.if_else(fresh, reading, estimate[0, :].T).T,
                              ca.if_else(fresh * (1 - judged), ca.DM.zeros(12, 1), estimate[1, :].T).T)
        age = x["age"] + 1
        due = age >= ANCHOR_SAMPLES
        again = ca.fmax(fresh * ca.fmax(due, 1 - judged), invalid).T                 # (1, 12)
        anchor = ca.if_else(ca.repmat(again, 2, 1), estimate, anchor)
        seen = ca.if_else(invalid, estimate[0, :].T, reading)
        flags = ca.vertcat(_bits(invalid), _bits(invalid * (1 - finite)), _bits(invalid * finite * frozen))
        return {"seen": seen, "flags": flags, "estimate": ca.reshape(estimate, 24, 1), "_estimate": estimate, "_anchor": anchor,
                "_age": ca.if_else(due, 0, age), "_repeats": repeats, "_suspect": suspect, "_calm": calm}

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        return self._judge(x, u)

    def _advance(self, state: Any, u: Any) -> Any:
        """G(z) over one period, (2, 12) under the commands ``u`` (12)."""
        return ca.mtimes(ca.DM(self.a), state) + ca.mtimes(ca.DM(self.b), u.T)

    def update(self, x: dict[str, Any], u: dict[str, Any], y: dict[str, Any]) -> dict[str, Any]:
        return {"estimate": ca.reshape(self._advance(y["_estimate"], u["u"]), 24, 1),
                "anchor": ca.reshape(self._advance(y["_anchor"], u["u"]), 24, 1), "age": y["_age"],
                "last": u["reading"], "repeats": y["_repeats"], "started": ca.DM.ones(1),
                "suspect": y["_suspect"], "calm": y["_calm"], "sent": ca.vertcat(u["cmd"], x["sent"][:12]),
                "count": ca.fmin(x["count"] + 1, 2)}
