"""Force channels (models.sensors) against the closed forms of Butterworth filters."""

from __future__ import annotations

import numpy as np
import pytest

from hexalign.models.sensors import SensorChannels, SensorError, SensorSpec, analog_filter


def _ramp_response(order: int, wc: float, t: np.ndarray) -> np.ndarray:
    """Response to the unit ramp y = t, in closed form: 1st order t - (1 - e^(-wc t)) / wc; 2nd order
    (zeta = 1/sqrt 2) t - 2 zeta / wc + e^(-zeta wc t) (2 zeta cos(wd t) + (2 zeta^2 - 1) / sqrt(1 - zeta^2)
    sin(wd t)) / wc."""
    if order == 1:
        return t - (1 - np.exp(-wc * t)) / wc
    z = 1 / np.sqrt(2)
    wd = wc * np.sqrt(1 - z * z)
    return t - 2 * z / wc + np.exp(-z * wc * t) * (2 * z * np.cos(wd * t)
                                                   + (2 * z * z - 1) / np.sqrt(1 - z * z) * np.sin(wd * t)) / wc


@pytest.mark.parametrize("order", [1, 2])
def test_channel_follows_the_closed_form_on_a_ramp(order):
    """The first-order hold is exact for a signal linear over each substep: a ramp fed at 4 kHz."""
    corner, step = 200.0, 2.5e-4
    channel = SensorChannels(SensorSpec(order, corner, 0), np.zeros((1, 1)), step)
    t = np.arange(80) * step
    out = []
    for tk in t:
        channel.feed(np.array([[tk]]))
        out.append(channel.sample()[0, 0])
    ref = _ramp_response(order, 2 * np.pi * corner, t)
    np.testing.assert_allclose(out, ref, atol=1e-12 * np.abs(ref).max())


@pytest.mark.parametrize("order", [1, 2, 3, 5])
def test_butterworth_gain_at_dc_and_at_the_corner(order):
    a, b, c = analog_filter(SensorSpec(order, 250.0))
    w = 2 * np.pi * 250.0
    gain = lambda s: (c @ np.linalg.solve(s * np.eye(order) - a, b))[0, 0]   # noqa: E731
    assert gain(0.0) == pytest.approx(1.0, abs=1e-12)
    assert abs(gain(1j * w)) == pytest.approx(1 / np.sqrt(2), abs=1e-12)            # -3 dB at the corner
    assert abs(gain(4j * w)) == pytest.approx(1 / np.sqrt(1 + 4 ** (2 * order)), rel=1e-9)


def test_delay_and_rest_start():
    """The channel starts at rest at its first value and hands each sample over d periods late."""
    rest = np.array([[5.0, -2.0]])
    channel = SensorChannels(SensorSpec(0, float("inf"), 2), rest, 1e-3)
    seen = []
    for k in range(5):
        channel.feed(rest + k + 1)
        seen.append(channel.sample()[0, 0])
    assert seen == [5.0, 5.0, 6.0, 7.0, 8.0]
    filtered = SensorChannels(SensorSpec(2, 100.0, 0), rest, 1e-3)
    for _ in range(50):
        filtered.feed(rest)
        np.testing.assert_allclose(filtered.sample(), rest, rtol=1e-12)


def test_bad_channels_are_refused():
    with pytest.raises(SensorError, match="filter_corner_Hz"):
        SensorSpec(2, float("inf"), 0)
    with pytest.raises(SensorError, match="delay_samples must be >= 0"):
        SensorSpec(0, float("inf"), -1)
    assert SensorSpec().ideal and SensorSpec().describe().startswith("ideal")
    assert SensorSpec(2, 250.0, 1).describe() == "2nd-order Butterworth at 250 Hz, 1 sample of delay"
