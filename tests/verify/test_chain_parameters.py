"""Models that differ only in the chain's parameters (verify.chain_parameters) share one compiled chain,
and each still runs as the numpy reference loop runs it with its own values: the test that makes the
sharing safe (a value baked into the shared code would give the second model the first one's physics)."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexalign.design.cell import build_cell
from hexalign.modes import mode_twin
from hexalign.plan import build_plan
from hexalign.verify import compiled_loop, plants
from hexalign.verify.campaign import run_specs
from hexalign.verify.loop import simulate
from hexalign.verify.model import loop_model

PERIODS = 400
"""0.4 s of condition 1 (the run without admittance reaches the secondary's retracted stops at once)."""


@pytest.fixture(scope="module")
def model(design, controller):
    return loop_model(build_cell(design), controller)


LEG_STEP = 4e-4
"""m read on every leg above its extension: the controllers drive the legs that much below their
commands, so that the retracted ones are held by the drives' hard stops, not only by the commands' limit."""


@pytest.fixture(scope="module")
def specs(design):
    return [dataclasses.replace(s, workpiece_path=s.workpiece_path[:PERIODS], asynchrony=s.asynchrony[:PERIODS],
                                leg_step=np.full((PERIODS, 12), LEG_STEP))
            for s in run_specs(build_plan(design), [1], 1)]


def _variant(model, fidelity):
    """``model`` with other values of the parameters ``fidelity``'s chain reads: a narrower stroke window
    (both platforms: the commands' limit and the drives' hard stops), a protective-stop limit no run
    reaches, and on rigid drives a stiffer, more damped bushing and a wider U-joint clearance."""
    g = model.geometry
    narrow = dataclasses.replace(g, stroke_min=0.5 * g.stroke_min, stroke_max=0.9 * g.stroke_max)
    changes = {"geometry": narrow, "internal_force_limit": 5.0e5}
    if model.secondary_geometry is not None:
        changes["secondary_geometry"] = dataclasses.replace(model.secondary_geometry, stroke_min=narrow.stroke_min,
                                                            stroke_max=narrow.stroke_max)
    if fidelity == "rigid-drive":
        changes.update(bushing_stiffness=2.0 * model.bushing_stiffness, bushing_damping=1.5 * model.bushing_damping,
                       clearance=3.0 * model.clearance)
    return dataclasses.replace(model, **changes)


def _same(compiled, reference, force_rtol):
    """The records of the compiled chain and of the numpy loop, to round-off (as test_compiled_loop's)."""
    for a, b in zip(compiled, reference):
        np.testing.assert_allclose(a.workpiece_pose, b.workpiece_pose, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.compensation, b.compensation, rtol=0, atol=1e-12)
        np.testing.assert_allclose(a.leg_error, b.leg_error, rtol=0, atol=1e-12)
        scale = np.abs(b.internal_force).max()
        np.testing.assert_allclose(a.internal_force, b.internal_force, rtol=0, atol=force_rtol * scale)
        assert a.info["end_stops"] == b.info["end_stops"]
        assert a.info["stroke_events"] == b.info["stroke_events"]


@pytest.mark.parametrize("fidelity", ["rigid-drive", "multibody"])
def test_models_differing_in_parameters_share_one_chain_and_each_runs_as_the_reference(model, specs, fidelity,
                                                                                        monkeypatch):
    variant = _variant(model, fidelity)
    assert compiled_loop.chain_key(variant, fidelity) == compiled_loop.chain_key(model, fidelity)
    built: list[str] = []
    build = compiled_loop._build_chain

    def counted(m, fid, key, *args):
        built.append(key)
        return build(m, fid, key, *args)

    monkeypatch.setattr(compiled_loop, "_CACHE", {})       # this process's chains asked afresh
    monkeypatch.setattr(compiled_loop, "_build_chain", counted)
    # the rigid-drive reference observes in numpy (no code shared with the chain's observation)
    monkeypatch.setattr(plants.RigidDrivePlant, "observe", plants.RigidDrivePlant.observe_reference)
    records = {}
    for name, m in (("paper", model), ("variant", variant)):
        compiled = simulate(m, specs, fidelity, engine="compiled")
        assert [r.info["engine"] for r in compiled] == ["compiled", "compiled"], name   # none handed back
        # multibody: the bushing's damping reads the twist the stiff screws leave with round-off (test_compiled_loop)
        _same(compiled, simulate(m, specs, fidelity, engine="numpy"), 1e-9 if fidelity == "multibody" else 1e-10)
        records[name] = compiled
    assert len(built) == 1, built                                # one chain for both
    # the parameters matter: the narrower window holds the run without admittance elsewhere
    without = [records[name][1] for name in ("paper", "variant")]
    assert without[0].info["end_stops"] != without[1].info["end_stops"]
    assert np.abs(without[0].leg_error - without[1].leg_error).max() > 1e-5
    if fidelity == "rigid-drive":           # and the stiffer bushing carries another internal force
        with_adm = [records[name][0] for name in ("paper", "variant")]
        assert np.abs(with_adm[0].internal_force - with_adm[1].internal_force).max() > 1.0


def test_shared_impedance_with_other_primary_gains_and_bushing_shares_the_chain(design, controller, specs,
                                                                               monkeypatch):
    """The shared twin with the wrench prediction over a channel delayed by 2 samples: the primary's gains
    (inputs already, as admittance blocks) and the bushing (the rigid plant's and the prediction's
    stiffness) changed; one build, each as the numpy loop."""
    shared = loop_model(build_cell(mode_twin(design, "shared", "wrench-prediction")), controller)
    shared = dataclasses.replace(shared, bushing_sensor=dataclasses.replace(shared.bushing_sensor, delay_samples=2))
    other = dataclasses.replace(shared, primary_gains=shared.primary_gains.scaled(0.5, 2.0, 1.5),
                                bushing_stiffness=1.5 * shared.bushing_stiffness)
    built: list[str] = []
    build = compiled_loop._build_chain
    monkeypatch.setattr(compiled_loop, "_CACHE", {})
    monkeypatch.setattr(compiled_loop, "_build_chain", lambda m, fid, key, *a: built.append(key) or build(m, fid, key, *a))
    monkeypatch.setattr(plants.RigidDrivePlant, "observe", plants.RigidDrivePlant.observe_reference)
    runs = specs[:1]                                                # the run with admittance
    compiled = [simulate(m, runs, engine="compiled")[0] for m in (shared, other)]
    assert [r.info["engine"] for r in compiled] == ["compiled", "compiled"]
    for m, record in zip((shared, other), compiled):
        _same([record], simulate(m, runs, engine="numpy"), 1e-10)
    assert len(built) == 1, built
    assert np.abs(compiled[0].compensation - compiled[1].compensation).max() > 1e-7


def test_tripping_models_differing_in_parameters_share_both_chains_and_each_trips_as_the_reference(
        design, model, monkeypatch):
    """Two guarded models on rigid drives that differ in the force limit, the bushing, the U-joints' clearance
    and the stop's time, both tripping in condition 6: one chain of the first pass and one of the stop's map
    serve both (two builds in all), and each run trips where the reference trips it and is its record, every
    channel (a force limit, stroke window or bushing baked into the stop's map would give the second model the
    first one's trip or follower)."""
    runs = [dataclasses.replace(s, workpiece_path=s.workpiece_path[:900], asynchrony=s.asynchrony[:900])
            for s in run_specs(build_plan(design), [6], 1)][:1]
    first = dataclasses.replace(model, internal_force_limit=1.1e4, bushing_stiffness=1.5 * model.bushing_stiffness,
                                bushing_damping=1.3 * model.bushing_damping, clearance=2.0 * model.clearance,
                                protective_stop_time=0.05)
    second = dataclasses.replace(model, internal_force_limit=1.3e4)
    for stop in (False, True):
        assert compiled_loop.chain_key(first, "rigid-drive", stop=stop) == \
            compiled_loop.chain_key(second, "rigid-drive", stop=stop)
    built: list[str] = []
    build = compiled_loop._build_chain
    monkeypatch.setattr(compiled_loop, "_CACHE", {})
    monkeypatch.setattr(compiled_loop, "_build_chain", lambda m, fid, key, *a: built.append(key) or build(m, fid, key, *a))
    monkeypatch.setattr(plants.RigidDrivePlant, "observe", plants.RigidDrivePlant.observe_reference)
    trips = []
    for m in (first, second):
        compiled = simulate(m, runs, engine="compiled")
        reference = simulate(m, runs, engine="numpy")
        assert compiled[0].info["engine"] == "compiled"
        stop = reference[0].info["protective_stop"]
        assert stop is not None and compiled[0].info["protective_stop"] == stop
        _same(compiled, reference, 1e-10)
        trips.append(stop["tripped_at_s"])
    assert len(built) == 2, built                       # the first pass's chain and the stop's map, once each
    assert trips[0] != trips[1]                          # the limits matter
