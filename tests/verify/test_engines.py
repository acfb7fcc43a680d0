"""Every loop engine gives the same records for every feature of a design: ``simulate(engine="auto")``
(the compiled chain where it says it covers the runs, the numpy reference loop elsewhere) against
``engine="numpy"``, feature by feature, each feature switched on in the design itself.

A feature the chain does not model must not be run compiled: then the auto records would lose it
(a wrench prediction on a delayed channel dropped, a fault never injected) and differ from the
reference's. A feature it does model must give the reference's records to round-off. Neither
outcome depends on which engine ``auto`` picks, so the test survives the chain covering more.
End stops on rigid drives and the multibody plant are in tests/verify/test_compiled_loop.py
(4 s runs), the calibrated secondary in tests/verify/test_per_platform_geometry.py.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hexalign.design.cell import build_cell
from hexalign.plan import build_plan
from hexalign.design.spec import SensorsSpec
from hexalign.models.sensors import SensorSpec
from hexalign.verify.campaign import run_specs
from hexalign.verify.faults import LegJam, SensorFault
from hexalign.verify.loop import simulate
from hexalign.verify.record import RunRecord
from hexalign.verify.model import loop_model

# Round-off-level tolerances per record field: absolute for lengths and angles (1e-12 m, rad), relative
# to the run's largest value for wrenches (1e-10) and for the legs' servo forces (1e-9 and 1e-8 N: they
# are k (motor - leg) with k = 1e10 N/m, so a 1e-16 m round-off of a leg is 1e-6 N).
LENGTH, WRENCH, SERVO = (1e-12, 0.0), (0.0, 1e-10), (1e-8, 1e-9)
TOLERANCES = {"time": LENGTH, "workpiece_pose": LENGTH, "workpiece_target": LENGTH, "leg_error": LENGTH,
              "compensation": LENGTH, "secondary_pose": LENGTH, "bushing_wrench": WRENCH,
              "internal_force": WRENCH, "internal_force_estimate": WRENCH, "resultant_estimate": WRENCH,
              "leg_force": SERVO}
NOT_COMPARED = {"label", "wall_time", "info"}
"""``info`` is compared key by key below; the wall time differs by design."""
INFO_NOT_COMPARED = {"engine", "engine_reason", "batch"}
"""Which engine ran a record, why the numpy loop did, and with how many runs at once (a run the chain
hands back is redone alone)."""


def assert_same_records(auto: list[RunRecord], reference: list[RunRecord]) -> None:
    """Every field of every record within its round-off tolerance, every ``info`` entry equal (the
    force peak to 1e-10), and no field of the records without a tolerance here."""
    assert len(auto) == len(reference)
    fields = {f.name for f in dataclasses.fields(RunRecord)}
    assert fields - NOT_COMPARED == set(TOLERANCES), "a record field without a tolerance here"
    for a, b in zip(auto, reference):
        assert a.label == b.label
        for name, (atol, rtol_of_peak) in TOLERANCES.items():
            x, y = getattr(a, name), getattr(b, name)
            assert (x is None) == (y is None), name
            if y is not None:
                scale = float(np.abs(y).max()) if np.size(y) else 0.0
                np.testing.assert_allclose(x, y, rtol=0, atol=atol + rtol_of_peak * scale, err_msg=f"{b.label} {name}")
        assert set(a.info) - INFO_NOT_COMPARED == set(b.info) - INFO_NOT_COMPARED
        for key in set(b.info) - INFO_NOT_COMPARED:
            if key == "internal_force_peak_N":
                assert a.info[key] == pytest.approx(b.info[key], rel=1e-10), key
            else:
                assert a.info[key] == b.info[key], key


def _short(design):
    """The design's runs cut to 0.3 s (the motion in 0.25 s) with a fifth of its asynchrony, so that the
    shortened run's internal force stays below the protective stop's limit (which would hand the run
    to the reference loop) and its legs off their stops; every other key as the design has it."""
    dist = design.disturbances
    return dataclasses.replace(
        design, simulation=dataclasses.replace(design.simulation, duration=0.3, motion_time=0.25),
        disturbances=dataclasses.replace(dist, asynchrony=dataclasses.replace(
            dist.asynchrony, mean_abs=0.2 * dist.asynchrony.mean_abs)))


def _bushing(design, **channel):
    return dataclasses.replace(design, sensors=SensorsSpec(SensorSpec(**channel), design.sensors.legs))


def _admittance(design, **keys):
    return dataclasses.replace(design, admittance=dataclasses.replace(design.admittance, **keys))


FEATURES = {
    "drift schedule": lambda d: d,
    "delayed bushing channel": lambda d: _bushing(d, delay_samples=2),
    "wrench prediction on a delayed channel": lambda d: _admittance(
        _bushing(d, delay_samples=3), delay_compensation="wrench-prediction"),
    "wrench prediction over a fixed horizon": lambda d: _admittance(
        d, delay_compensation="wrench-prediction", prediction_horizon=2),
    "filtered bushing channel": lambda d: _bushing(d, filter_order=2, corner=250.0),
    "leg-force observer": lambda d: _admittance(d, force_source="legs"),
    "shared impedance": lambda d: _admittance(d, mode="shared"),
    "bushing channel dropout": lambda d: dataclasses.replace(d, faults=(SensorFault("force_sensor_dropout", 0.1, 0.05),)),
    "jammed secondary leg": lambda d: dataclasses.replace(d, faults=(LegJam(0.1, "secondary", 3),)),
    # with twice the design's asynchrony, so that the run without admittance passes the retracted end
    "stroke overrun recorded": lambda d: dataclasses.replace(
        d, simulation=dataclasses.replace(d.simulation, stroke_overrun="record"),
        disturbances=dataclasses.replace(d.disturbances, asynchrony=dataclasses.replace(
            d.disturbances.asynchrony, mean_abs=10 * d.disturbances.asynchrony.mean_abs))),
    "protective stop": lambda d: dataclasses.replace(
        d, acceptance=dataclasses.replace(d.acceptance, internal_force_limit=2.0e4)),
}


@pytest.fixture(scope="module")
def plain(design, controller):
    """The reference loop's records of the shortened design without any feature added."""
    short = _short(design)
    return simulate(loop_model(build_cell(short), controller), run_specs(build_plan(short), [6], 1), engine="numpy")


@pytest.mark.parametrize("feature", list(FEATURES))
def test_both_engines_give_the_same_records(design, controller, plain, feature):
    featured = FEATURES[feature](_short(design))
    model = loop_model(build_cell(featured), controller)
    specs = run_specs(build_plan(featured), [6], 1)
    auto = simulate(model, specs, engine="auto")
    reference = simulate(model, specs, engine="numpy")
    assert_same_records(auto, reference)
    moved = np.abs(reference[0].internal_force - plain[0].internal_force).max()
    if feature == "drift schedule":
        # the design's own loop runs compiled (so the comparison above reaches the chain), its
        # admittance under a drift schedule, and the protective stop is not what decides the engine
        assert specs[0].drift is not None and moved == 0
        assert [r.info["engine"] for r in auto] == ["compiled", "compiled"]
        assert all(r.info["protective_stop"] is None for r in auto)
    elif feature == "stroke overrun recorded":
        assert reference[1].info["stroke_events"] > 0            # legs beyond the window, not held
    else:
        # the feature is in the run: an engine that dropped it would differ from the reference
        assert moved > 1.0, f"the internal force moved by {moved:.3g} N only"
    if feature == "protective stop":
        assert auto[0].info["protective_stop"] is not None        # the stop is exercised
