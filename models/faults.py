"""The faults a design can inject into a run, as data (declared in its ``[[faults]]`` tables): of the
bushing's force/torque channel (:class:`SensorFault`), of one leg's length or axial-force channel
(:class:`LegChannelFault`) and of a cylinder (:class:`LegJam`). What the loop does with them
(injection, the monitors that catch them, the protective stop) is in :mod:`verify.faults`,
:mod:`verify.leg_faults` and :mod:`verify.protective`."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FAULT_KINDS", "SENSOR_FAULT_KINDS", "LEG_CHANNEL_FAULT_KINDS", "CHANNEL_FAULT_KINDS", "SensorFault",
           "LegChannelFault", "LegJam"]

SENSOR_FAULT_KINDS = ("force_sensor_dropout", "force_sensor_stuck")
LEG_CHANNEL_FAULT_KINDS = ("leg_length_dropout", "leg_length_stuck", "leg_length_drift", "leg_force_dropout",
                           "leg_force_stuck")
CHANNEL_FAULT_KINDS = SENSOR_FAULT_KINDS + LEG_CHANNEL_FAULT_KINDS
"""Every fault of a reading (the bushing's and the legs'): what a fault campaign draws from."""
FAULT_KINDS = SENSOR_FAULT_KINDS + ("leg_jam",) + LEG_CHANNEL_FAULT_KINDS


class _Timed:
    """What every fault shares: it acts from ``start`` s for ``duration`` s (inf: for ever)."""

    start: float
    duration: float

    def _check_window(self) -> None:
        if not (self.start >= 0 and self.duration > 0):
            raise ValueError(f"a fault needs start >= 0 s and duration > 0 s, got {self.start}, {self.duration}")

    def active(self, t: float) -> bool:
        return self.start <= t < self.start + self.duration


@dataclass(frozen=True)
class SensorFault(_Timed):
    """One injected fault of the bushing channel: ``kind`` of :data:`SENSOR_FAULT_KINDS`, ``start`` and
    ``duration`` in s."""

    kind: str
    start: float
    duration: float

    def __post_init__(self) -> None:
        if self.kind not in SENSOR_FAULT_KINDS:
            raise ValueError(f"sensor fault kind must be one of {SENSOR_FAULT_KINDS}, got {self.kind!r}")
        self._check_window()


def _check_leg(platform: str, leg: int, what: str) -> None:
    if platform not in ("primary", "secondary") or not 1 <= leg <= 6:
        raise ValueError(f"{what} needs platform 'primary' or 'secondary' and leg 1-6, got {platform!r}, {leg}")


def _drive(platform: str, leg: int) -> int:
    return leg - 1 + (6 if platform == "secondary" else 0)


@dataclass(frozen=True)
class LegChannelFault(_Timed):
    """One injected fault of a leg's sensor channel: ``kind`` of :data:`LEG_CHANNEL_FAULT_KINDS`, from
    ``start`` s for ``duration`` s (inf: for ever), of ``platform`` ``"primary"`` or ``"secondary"``, leg
    ``leg`` 1-6. ``rate``, m/s: the bias ramp of a ``leg_length_drift`` (the reading gains
    ``rate (t - start)``); 0 for the other kinds.

    The length channel is the cylinder's extension reading (what the leg's position controller, the
    protective stop's follower and the leg-force observer read); the force channel is its axial force
    reading (read by the leg-force observer only)."""

    kind: str
    start: float
    platform: str
    leg: int
    duration: float = float("inf")
    rate: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in LEG_CHANNEL_FAULT_KINDS:
            raise ValueError(f"leg channel fault kind must be one of {LEG_CHANNEL_FAULT_KINDS}, got {self.kind!r}")
        _check_leg(self.platform, self.leg, f"a {self.kind} fault")
        self._check_window()
        if self.kind == "leg_length_drift" and not (self.rate != 0 and abs(self.rate) < float("inf")):
            raise ValueError(f"a leg_length_drift needs a finite rate != 0 m/s, got {self.rate}")
        if self.kind != "leg_length_drift" and self.rate != 0:
            raise ValueError(f"a {self.kind} fault has no rate, got {self.rate}")

    @property
    def channel(self) -> str:
        """``"length"`` or ``"force"``."""
        return self.kind.split("_")[1]

    @property
    def mode(self) -> str:
        """``"dropout"``, ``"stuck"`` or ``"drift"``."""
        return self.kind.split("_")[2]

    @property
    def drive(self) -> int:
        """Index among the 12 legs (primary 0-5, secondary 6-11)."""
        return _drive(self.platform, self.leg)


@dataclass(frozen=True)
class LegJam(_Timed):
    """A cylinder whose drive stops moving at ``start`` s (for ``duration`` s; inf: for ever):
    ``platform`` ``"primary"`` or ``"secondary"``, ``leg`` 1-6."""

    start: float
    platform: str
    leg: int
    duration: float = float("inf")
    kind: str = "leg_jam"

    def __post_init__(self) -> None:
        _check_leg(self.platform, self.leg, "a leg jam")
        self._check_window()

    @property
    def drive(self) -> int:
        """Index among the 12 drives (primary 0-5, secondary 6-11)."""
        return _drive(self.platform, self.leg)
