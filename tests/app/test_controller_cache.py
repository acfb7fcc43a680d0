"""The cache of synthesised controllers (hexalign.controller_cache): a hit is the synthesised
controller, any change to the problem misses, and what is read back is checked again."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from hexalign import controller_cache, position
from hexalign.problem import position_problem
from hexalign.synthesis.hinf import HinfError


def _no_synthesis(*args, **kwargs):
    raise HinfError("the test forbids a synthesis here")


def _key(design):
    G, W1, W2, W3 = position_problem(design)
    return controller_cache.cache_key(G, W1, W2, W3, design.simulation.control_period, design.position_route, "lmi")


def test_a_hit_is_the_synthesised_controller_without_a_solve(design, controller, monkeypatch):
    """The session's ``synthesize(design)`` kept its controller: asked again with every synthesis
    forbidden, ``discrete_controller`` returns it, matrix for matrix."""
    monkeypatch.setattr(position, "mixed_sensitivity", _no_synthesis)
    again = position.discrete_controller(design)
    for name in "ABCD":
        np.testing.assert_array_equal(np.asarray(getattr(again, name)), np.asarray(getattr(controller, name)))
    assert again.dt == controller.dt


@pytest.mark.parametrize("change", ["W1 gain", "control period", "route"])
def test_another_problem_misses(design, controller, monkeypatch, change):
    """A design that differs in what the synthesis reads is not served the stored controller: with
    synthesis forbidden, asking for it fails instead of returning the paper design's."""
    w1 = design.weights.W1
    other = {
        "W1 gain": dataclasses.replace(design, weights=dataclasses.replace(
            design.weights, W1=dataclasses.replace(w1, numerator=tuple(1.1 * c for c in w1.numerator)))),
        "control period": dataclasses.replace(design, simulation=dataclasses.replace(
            design.simulation, control_period=0.5 * design.simulation.control_period)),
        "route": dataclasses.replace(design, position_route="at-control-rate"
                                     if design.position_route != "at-control-rate" else "continuous-tustin"),
    }[change]
    assert _key(other) != _key(design)
    monkeypatch.setattr(position, "mixed_sensitivity", _no_synthesis)
    with pytest.raises(HinfError, match="forbids"):
        position.discrete_controller(other)


def _tampered(design, controller, tmp_path, monkeypatch, edit):
    """The stored file of ``design`` copied into an empty cache under ``tmp_path`` and edited."""
    source = controller_cache._folder() / f"{_key(design)}.json"
    payload = json.loads(source.read_text())
    monkeypatch.setenv("HEXALIGN_CACHE_DIR", str(tmp_path))
    edit(payload)
    (tmp_path / "controllers").mkdir()
    (tmp_path / "controllers" / source.name).write_text(json.dumps(payload))
    G, W1, W2, W3 = position_problem(design)
    return controller_cache.load(_key(design), G, W1, W2, W3, design.simulation.control_period)


def test_the_untouched_copy_is_read_back(design, controller, tmp_path, monkeypatch):
    got = _tampered(design, controller, tmp_path, monkeypatch, lambda p: None)
    assert got is not None and np.array_equal(np.asarray(got.C), np.asarray(controller.C))


def test_a_controller_changed_on_disk_is_refused(design, controller, tmp_path, monkeypatch):
    """A stored controller whose output gain was scaled by 1.3 (its loop may still be stable) fails the
    norm it was stored with, and is not served."""
    def scale(p):
        p["C"] = (1.3 * np.array(p["C"])).tolist()
    assert _tampered(design, controller, tmp_path, monkeypatch, scale) is None


def test_an_unstable_controller_on_disk_is_refused_whatever_norm_it_claims(design, controller, tmp_path, monkeypatch):
    """A stored controller with 300x its gain (the sampled loop is unstable; checked here with numpy)
    and a stored norm set to its own (infinite) value is refused."""
    from hexalign.synthesis.position_loop import sampled_loop
    big = controller * 300.0
    G = position_problem(design)[0]
    with pytest.raises(HinfError):
        sampled_loop(big, G, float("nan"))

    def unstable(p):
        p["C"] = (300.0 * np.array(p["C"])).tolist()
        p["D"] = (300.0 * np.array(p["D"])).tolist()
        p["norm"] = float("inf")
    assert _tampered(design, controller, tmp_path, monkeypatch, unstable) is None


def test_a_damaged_file_is_ignored_and_the_command_synthesises(design, controller, tmp_path, monkeypatch):
    monkeypatch.setenv("HEXALIGN_CACHE_DIR", str(tmp_path))
    (tmp_path / "controllers").mkdir()
    (tmp_path / "controllers" / f"{_key(design)}.json").write_text('{"schema": "hexalign.controller-cache/1", "A": [')
    G, W1, W2, W3 = position_problem(design)
    assert controller_cache.load(_key(design), G, W1, W2, W3, design.simulation.control_period) is None


def test_a_file_edited_to_another_period_is_refused(design, controller, tmp_path, monkeypatch):
    """The stored file with its ``dt`` halved and its norm made that of the loop sampled at the halved
    period (so the file passes its own re-check: a controller kept under the wrong key would) is not served
    for the design's period."""
    from hexalign.problem import position_coefficients
    from hexalign.synthesis.sampled_problem import sampled_closed_loop

    half = 0.5 * design.simulation.control_period
    matrices = [np.asarray(getattr(controller, name), float) for name in "ABCD"]
    rho, norm = sampled_closed_loop(position_coefficients(design), matrices, half)
    assert rho < 1.0 and np.isfinite(norm)           # the edit is one the re-check alone would let through

    def halve(p):
        p["dt"], p["norm"] = half, float(norm)
    assert _tampered(design, controller, tmp_path, monkeypatch, halve) is None
