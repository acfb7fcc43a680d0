"""The faults a design can inject into a run, as data (declared in its ``[[faults]]`` tables): of the
bushing's force/torque channel (:class:`SensorFault`) and of a cylinder (:class:`LegJam`). What the
loop does with them (injection, the monitor that catches them, the protective stop) is in
:mod:`verify.faults` and :mod:`verify.protective`."""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["FAULT_KINDS", "SENSOR_FAULT_KINDS", "SensorFault", "LegJam"]

SENSOR_FAULT_KINDS = ("force_sensor_dropout", "force_sensor_stuck")
FAULT_KINDS = SENSOR_FAULT_KINDS + ("leg_jam",)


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
        if self.platform not in ("primary", "secondary") or not 1 <= self.leg <= 6:
            raise ValueError(f"a leg jam needs platform 'primary' or 'secondary' and leg 1-6, got "
                             f"{self.platform!r}, {self.leg}")
        self._check_window()

    @property
    def drive(self) -> int:
        """Index among the 12 drives (primary 0-5, secondary 6-11)."""
        return self.leg - 1 + (6 if self.platform == "secondary" else 0)
