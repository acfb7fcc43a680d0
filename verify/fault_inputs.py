"""What a run's sensor noise and injected faults feed the period map, sample by sample: drawn and
tabulated outside the map, from the same generators in the same order and by the same rules as the
reference loop applies them (:mod:`verify.leg_faults`, :mod:`verify.faults`), so that the compiled
engine reads exactly the readings the numpy loop reads.

:func:`noise_inputs` draws each channel's noise of a run (its own generator per channel, one draw of
the channel's readings a period, as :class:`verify.leg_faults.ChannelNoise` draws them);
:func:`fault_inputs` tabulates the faults (the design's, then the run's own): per period the bushing
channel's dropout and active stuck fault, and per leg the length channel's dropout, stuck fault and
drift bias and the force channel's dropout and stuck fault. :func:`overlap_refusal` says when two
faults of one channel (of one leg) overlap, which the map's one latch per channel (per leg) does not model.
"""

from __future__ import annotations

import numpy as np

from ..models.faults import LegChannelFault, SensorFault
from ..models.sensors import SensorSpec
from .leg_faults import noise_generator

__all__ = ["noise_inputs", "fault_inputs", "overlap_refusal"]


def _draws(seed: int, stds: np.ndarray, stream: int, n: int) -> np.ndarray:
    """(n, m): n periods of the channel's noise (zero where nothing is drawn: every std 0)."""
    stds = np.asarray(stds, float)
    if not np.any(stds > 0):
        return np.zeros((n, stds.size))
    return noise_generator(seed, stream).standard_normal((n, stds.size)) * stds


def noise_inputs(bushing: SensorSpec, legs: SensorSpec, seed: int, n: int, observed: bool) -> dict[str, np.ndarray]:
    """The noise of one run over ``n`` periods: ``bushing_noise`` (n, 6; forces N then torques N m),
    ``length_noise`` (n, 12, m) and, for a run the leg-force observer drives (``observed``),
    ``force_noise`` (n, 12, N); ``seed`` the run's ``sensor_seed``."""
    out = {"bushing_noise": _draws(seed, np.repeat([bushing.noise, bushing.second_noise], 3), 0, n),
           "length_noise": _draws(seed, np.full(12, legs.second_noise), 1, n)}
    if observed:
        out["force_noise"] = _draws(seed, np.full(12, legs.noise), 2, n)
    return out


def fault_inputs(faults: tuple[object, ...], time: np.ndarray) -> dict[str, np.ndarray]:
    """The faults' inputs at the sample ``time`` (n,), s: ``dropout``, ``stuck`` (n,: the bushing reading
    NaN; the index + 1 of the active stuck fault in ``faults``, 0 none), ``length_dropout``,
    ``length_stuck``, ``length_bias`` (n, 12; the bias m, a drift's ``rate (t - start)``),
    ``force_dropout``, ``force_stuck`` (n, 12). Where faults of a channel (of a leg) overlap, the last
    in ``faults`` wins (:func:`overlap_refusal` keeps such runs off the map)."""
    n = time.size
    out = {"dropout": np.zeros(n), "stuck": np.zeros(n)}
    for name in ("length_dropout", "length_stuck", "length_bias", "force_dropout", "force_stuck"):
        out[name] = np.zeros((n, 12))
    for i, fault in enumerate(faults):
        if not isinstance(fault, (SensorFault, LegChannelFault)):
            continue
        on = np.array([fault.active(t) for t in time])
        if isinstance(fault, SensorFault):
            dropout = fault.kind == "force_sensor_dropout"
            out["dropout"][on], out["stuck"][on] = float(dropout), 0.0 if dropout else i + 1.0
            continue
        leg, pre = fault.drive, f"{fault.channel}_"
        for name in ("dropout", "stuck", "bias"):
            if pre + name in out:
                out[pre + name][on, leg] = 0.0
        if fault.mode == "dropout":
            out[pre + "dropout"][on, leg] = 1.0
        elif fault.mode == "stuck":
            out[pre + "stuck"][on, leg] = i + 1.0
        else:
            out["length_bias"][on, leg] = fault.rate * (time[on] - fault.start)
    return out


def overlap_refusal(faults: tuple[object, ...]) -> str:
    """Why the map does not model ``faults`` ("" when it does): two faults of the bushing channel, or of
    one leg's channel, whose windows overlap."""
    groups: dict[object, list] = {}
    for f in faults:
        if isinstance(f, SensorFault):
            groups.setdefault("bushing", []).append(f)
        elif isinstance(f, LegChannelFault):
            groups.setdefault((f.channel, f.drive), []).append(f)
    for key, group in groups.items():
        group = sorted(group, key=lambda f: f.start)
        if any(b.start < a.start + a.duration for a, b in zip(group, group[1:])):
            where = "the bushing channel" if key == "bushing" else f"one leg's {key[0]} channel"
            return f"sensor faults whose windows overlap (of {where}: the map injects one at a time)"
    return ""
