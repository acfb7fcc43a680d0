"""Every key the design schema accepts is live: perturbed in a copy of the paper's design file (alone,
or with the keys the file ties to it), it changes the output of the command that uses it; or its
perturbation is refused with a message that names it; or it is listed below as informational, with
the reason, and then changes none of those outputs (but the reference's provenance line, which
shows the design's fingerprint).

The outputs are the cheapest ones that read the key: the model objects the design layer hands the
lower layers (:func:`design.cell.build_cell`, :func:`design.cell.build_plan`,
:func:`design.cell.position_problem`), the cylinder's re-identification (``check``), the request the
synthesis makes of the H-infinity solver, the calibrated legs' readings (``ik``), the reference's
provenance line (the report) and the name a Monte-Carlo store records. A key that is parsed and then
never handed on (``[simulation] protective_stop_time_s`` always 0.02 s, say) changes none of them.
A key the schema gains without a row here fails the test until it is given one.
"""

from __future__ import annotations

import copy
import dataclasses
import json
import tomllib
from typing import Any, Callable
from unittest import mock

import numpy as np
import pytest

from hexalign import load_design
from hexalign.design.spec import BASELINE, SCHEMA, DesignError
from hexalign.design.schema import Field, NamedTables, Table, TableArray

# --------------------------------------------------------------------------- the outputs


def _plain(obj: Any) -> Any:
    """``obj`` as nested lists, dicts and scalars, compared with ``==`` (dataclasses field by field,
    arrays entry by entry, transfer functions by their coefficients)."""
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return {f.name: _plain(getattr(obj, f.name)) for f in dataclasses.fields(obj)}
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_plain(v) for v in obj]
    if hasattr(obj, "num") and hasattr(obj, "den"):                       # control.TransferFunction
        return [_plain(np.asarray(obj.num, dtype=object).tolist()), _plain(np.asarray(obj.den, dtype=object).tolist())]
    return obj


def _cell(design):
    from hexalign.design.cell import build_cell  # noqa: PLC0415

    out = _plain(build_cell(design))
    out.pop("source")                 # the file the cell came from (every copy is another file)
    return out


def _plan(design):
    from hexalign.plan import build_plan  # noqa: PLC0415

    return _plain(build_plan(design))


def _position_problem(design):
    from hexalign.problem import position_problem  # noqa: PLC0415

    return _plain(position_problem(design))


class _Asked(Exception):
    pass


def _synthesis_request(design):
    """What ``synthesize`` asks of the H-infinity solver first (its keyword arguments: ``dt`` on the
    at-control-rate route), stopped there."""
    from hexalign import position  # noqa: PLC0415

    asked = []

    def record(*args, **kwargs):
        asked.append(sorted(kwargs.items()))
        raise _Asked

    with mock.patch.object(position, "mixed_sensitivity", record), pytest.raises(_Asked):
        position.synthesize(design)
    return asked


def _identification(design):
    from hexalign.pipeline import actuator_identification  # noqa: PLC0415

    return _plain(actuator_identification(design).identified)


def _shared_twin(design):
    """The primary's gains of the design's shared twin (the report's mode comparison)."""
    from hexalign.design.cell import build_cell  # noqa: PLC0415
    from hexalign.modes import MODE_TWINS, mode_twin  # noqa: PLC0415

    return _plain(build_cell(mode_twin(design, *MODE_TWINS["shared"])).primary_gains)


def _readings(design):
    """Both platforms' leg readings at home and at a turned pose (``ik`` prints them)."""
    from hexalign.calibration import predicted_readings  # noqa: PLC0415
    from hexalign.design.spec import stewart_geometry  # noqa: PLC0415

    home = stewart_geometry(design).home_pose
    poses = np.array([home, home + [0.01, -0.01, 0.02, 0.03, -0.02, 0.01]])
    return [predicted_readings(design, p, poses).tolist() for p in ("primary", "secondary")]


def _provenance(design):
    from hexalign.report.summary import reference_provenance  # noqa: PLC0415

    return reference_provenance(design)


def _store_name(design):
    from hexalign.verify.store import store_key  # noqa: PLC0415

    return store_key(None, None, design.simulation.fidelity, design).design_name


OUTPUTS: dict[str, Callable[[Any], Any]] = {
    "cell": _cell, "plan": _plan, "position problem": _position_problem, "synthesis request": _synthesis_request,
    "identification": _identification, "shared twin": _shared_twin, "readings": _readings,
    "provenance": _provenance, "store name": _store_name,
}

# --------------------------------------------------------------------------- what reads each key

# the output of the command that uses a key: the longest matching prefix of its path (``*`` stands for
# a named table, ``#`` for an entry of an array of tables)
CONSUMERS = {
    "meta.name": "store name",
    "platform.": "cell", "placement.": "cell", "workpiece.": "cell",
    "loads.": "plan", "targets.": "plan", "conditions#.": "plan",
    "actuator.": "position problem",                      # G(s) of eq. (16)
    "actuator.servo_": "cell",                            # the multibody plant's screws
    "actuator.identification_": "identification",
    "weights.": "position problem",
    "synthesis.position_route": "synthesis request",
    "admittance.": "cell", "admittance.force_source": "plan", "admittance.leg_force_noise_": "plan",
    "admittance.shared.": "shared twin",
    "bushing.": "cell", "sensors.": "cell", "faults#.": "cell",
    "disturbances.": "plan", "disturbances.clearance.radial_clearance_mm": "cell",
    "simulation.": "plan", "simulation.control_period_s": "cell", "simulation.stroke_overrun": "cell",
    "simulation.multibody_substeps": "cell", "simulation.protective_stop_time_s": "cell",
    "acceptance.": "plan", "acceptance.internal_force_limit_N": "cell",
    "calibration.": "cell", "calibration.primary.length_offsets_mm": "readings",
    "calibration.secondary.length_offsets_mm": "readings",
    "reference.source": "provenance", "reference.design_sha256": "provenance",
}

# keys whose perturbation below must be refused, the message naming the key
REFUSED = {
    "platform.stroke_mm": (170.0, "an upper bound the stroke window (180 mm here) must fit in"),
    "platform.max_jacobian_condition": (5.0, "a bound every target's cond(J) must stay under"),
    "admittance.desired_force_N": ([1.0, 0.0, 0.0], "must be 0: the loop does not model a desired wrench"),
    "admittance.desired_moment_N_mm": ([1.0, 0.0, 0.0], "must be 0: the loop does not model a desired wrench"),
    "bushing.preload_force_N": ([1.0, 0.0, 0.0], "must be 0: the bushing model has no preload"),
    "bushing.preload_torque_N_mm": ([1.0, 0.0, 0.0], "must be 0: the bushing model has no preload"),
}

# keys that change nothing computed, and why
INFORMATIONAL = {
    "meta.description": "free text for the reader of the file",
    "meta.reference": "the paper's citation, for the reader of the file",
    "disturbances.clearance.seed": "draws nothing: the clearance model 2 c tanh(f / f0) has no random part "
                                   "(docs/readings.md §13.2); kept so that design files with it still load",
    "calibration.primary.measurements": "how many poses the calibration used (hexalign calibrate's record)",
    "calibration.secondary.measurements": "how many poses the calibration used (hexalign calibrate's record)",
    "calibration.primary.source": "where the measurements came from (hexalign calibrate's record)",
    "calibration.secondary.source": "where the measurements came from (hexalign calibrate's record)",
    "reference.step_recovery_s": "a published number, shown beside the computed one in the report",
    "reference.final_error.condition": "a published number, shown beside the computed one in the report",
    "reference.final_error.position_mm": "a published number, shown beside the computed one in the report",
    "reference.final_error.orientation_deg": "a published number, shown beside the computed one in the report",
    "reference.suppression#.condition": "a published number, shown beside the computed one in the report",
    "reference.suppression#.suppression_percent": "a published number, shown beside the computed one in the report",
}

# perturbations other than the default (numbers x 1.05, or + 1 where 0, integers + 1, the next choice,
# strings with an "x" appended); values in the file's units
VALUES = {
    "targets.*.position_mm": [652.0, 2.0, 376.4599],           # + 1 mm: x 1.05 leaves the workspace
    "platform.stroke_min_extension_mm": -0.5,                  # the window may not grow past stroke_mm
    "platform.stroke_max_extension_mm": 178.0,
    "conditions#.id": 10,
    "conditions#.load": "heavy",
    "conditions#.target": "extensive",
    "reference.design_sha256": "0" * 64,
    "reference.final_error.condition": 3,
    "reference.suppression#.condition": 2,
    "reference.suppression#.suppression_percent": [90.0] * 6,
    "faults#.duration_s": 0.5,
    "sensors.bushing.noise_N": 10.0, "sensors.bushing.noise_N_mm": 1000.0,
    "sensors.legs.noise_N": 10.0, "sensors.legs.noise_mm": 0.001,
    "admittance.prediction_horizon_samples": 2,
}


# keys the file ties together: at home each attachment frame sits at its platform's home pose in its
# base frame (home_centre + attachment - base = (0, 0, home_height)), so each of these is perturbed with
# the keys that keep that true (and is refused alone); mm
TOGETHER = {
    "platform.home_height_mm": (316.4599, {"workpiece.home_centre_mm": [650.0, 0.0, 366.4599]}),
    "placement.primary_base_mm": ([1.0, 0.0, 0.0], {"workpiece.home_centre_mm": [651.0, 0.0, 365.4599],
                                                    "placement.secondary_base_mm": [1301.0, 0.0, 0.0]}),
    "placement.secondary_base_mm": ([1301.0, 0.0, 0.0], {"workpiece.secondary_attachment_mm": [651.0, 0.0, -50.0]}),
    "workpiece.home_centre_mm": ([650.0, 0.0, 366.4599], {"workpiece.primary_attachment_mm": [-650.0, 0.0, -51.0],
                                                          "workpiece.secondary_attachment_mm": [650.0, 0.0, -51.0]}),
    "workpiece.primary_attachment_mm": ([-649.0, 0.0, -50.0], {"workpiece.home_centre_mm": [649.0, 0.0, 365.4599],
                                                               "workpiece.secondary_attachment_mm": [651.0, 0.0, -50.0]}),
    "workpiece.secondary_attachment_mm": ([651.0, 0.0, -50.0], {"placement.secondary_base_mm": [1301.0, 0.0, 0.0]}),
}


def _without_reference(raw):
    del raw["reference"]


def _jam(raw):
    raw["faults"] = [{"kind": "leg_jam", "start_s": 1.5, "platform": "secondary", "leg": 3}]


def _dropout(raw):
    raw["faults"] = [{"kind": "force_sensor_dropout", "start_s": 1.0, "duration_s": 0.1}]


def _drift(raw):
    raw["faults"] = [{"kind": "leg_length_drift", "start_s": 1.5, "platform": "secondary", "leg": 3,
                      "rate_mm_per_s": 1.0}]


def _calibrated(raw, platform):
    from hexalign.design.spec import stewart_geometry  # noqa: PLC0415

    g = stewart_geometry(load_design())
    raw.setdefault("calibration", {})[platform] = {
        "fixed_points_mm": (g.fixed_points * 1e3).tolist(), "moving_points_mm": (g.moving_points * 1e3).tolist(),
        "length_offsets_mm": [0.1] * 6, "measurements": 50, "source": "test"}


def _filtered_bushing(raw):
    raw["sensors"]["bushing"].update(filter_order=2, filter_corner_Hz=250.0)


def _predicting(raw):
    raw["admittance"]["delay_compensation"] = "wrench-prediction"


def _one_suppression_row(raw):
    raw["reference"]["suppression"] = raw["reference"]["suppression"][:1]


# the design a key is perturbed in, where the paper's file does not have it or it does nothing there
HOSTS = {
    "faults#.": _jam, "faults#.kind": _dropout, "faults#.rate_mm_per_s": _drift,
    "calibration.primary.": lambda raw: _calibrated(raw, "primary"),
    "calibration.secondary.": lambda raw: _calibrated(raw, "secondary"),
    "sensors.bushing.": _filtered_bushing,
    "admittance.prediction_horizon_samples": _predicting,
    "reference.suppression#.": _one_suppression_row,
    "conditions#.": _without_reference,            # its rows name the conditions
}

# --------------------------------------------------------------------------- the keys and the files


def _keys(schema: Table, prefix: str = "") -> list[tuple[str, Field]]:
    """Every key of the schema as a path (``*`` a named table, ``#`` an entry of an array of tables)."""
    out = []
    for entry in schema.fields:
        if isinstance(entry, Field):
            out.append((prefix + entry.key, entry))
            continue
        name, sub = entry
        if isinstance(sub, Table):
            out += _keys(sub, f"{prefix}{name}.")
        elif isinstance(sub, NamedTables):
            out += _keys(sub.schema, f"{prefix}{name}.*.")
        elif isinstance(sub, TableArray):
            out += _keys(sub.schema, f"{prefix}{name}#.")
    return out


def _longest(table: dict[str, Any], path: str) -> Any:
    """The entry of ``table`` whose key is the longest prefix of ``path`` (None when none is)."""
    matches = [p for p in table if path.startswith(p)]
    return table[max(matches, key=len)] if matches else None


def _locate(raw: dict[str, Any], path: str) -> tuple[dict[str, Any], str]:
    """The table holding the key ``path`` in ``raw`` (the first named table, the first array entry)."""
    *parts, key = path.split(".")
    table = raw
    for part in parts:
        if part == "*":
            table = next(iter(table.values()))
        elif part.endswith("#"):
            table = table[part[:-1]][0]
        else:
            table = table.setdefault(part, {})
    return table, key


def _perturbed(field: Field, value: Any) -> Any:
    """The default perturbation of a key's value (file units)."""
    def number(x):
        return x * 1.05 if x != 0 else x + 1.0
    if field.kind == "str":
        if field.choices:
            return field.choices[(field.choices.index(value) + 1) % len(field.choices)]
        return value + "x"
    if field.kind == "int":
        return value + 1
    if field.kind == "float":
        return number(value)
    if field.kind == "points":
        return [[p[0] + 1.0, *p[1:]] for p in value[:1]] + [list(p) for p in value[1:]]
    if field.kind == "coeffs":
        return [number(value[0]), *value[1:]]
    return [number(v) for v in value]


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (int, float)):
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    return "[" + ", ".join(_value(x) for x in v) + "]"


def _toml(data: dict[str, Any], prefix: tuple[str, ...] = ()) -> list[str]:
    """TOML lines of a parsed design (scalars and lists, then tables, then arrays of tables)."""
    def is_array_of_tables(v):
        return isinstance(v, list) and bool(v) and all(isinstance(x, dict) for x in v)
    lines = [f"{k} = {_value(v)}" for k, v in data.items() if not isinstance(v, dict) and not is_array_of_tables(v)]
    for k, v in data.items():
        if isinstance(v, dict):
            lines += ["", f"[{'.'.join((*prefix, k))}]", *_toml(v, (*prefix, k))]
    for k, v in data.items():
        if is_array_of_tables(v):
            for item in v:
                lines += ["", f"[[{'.'.join((*prefix, k))}]]", *_toml(item, (*prefix, k))]
    return lines


@pytest.fixture(scope="module")
def raw():
    return tomllib.loads(BASELINE.read_text())


def _write(tmp_path, raw: dict[str, Any], name: str):
    path = tmp_path / f"{name}.toml"
    path.write_text("\n".join(_toml(raw)) + "\n")
    return path


def test_the_file_writer_round_trips_the_design(raw, tmp_path):
    """The TOML this test writes is the paper's design: the same outputs, the same fingerprint."""
    base, copied = load_design(), load_design(_write(tmp_path, copy.deepcopy(raw), "copy"))
    assert copied.design_sha256 == base.design_sha256
    for name, output in OUTPUTS.items():
        assert output(copied) == output(base), name


def _perturbation(path: str, field: Field, hosted: dict[str, Any]) -> tuple[Any, dict[str, Any]] | None:
    """The key's new value and the keys perturbed with it (path -> value), or None when the test has
    no value for a key its host lacks."""
    if path in TOGETHER:
        return TOGETHER[path]
    table, key = _locate(copy.deepcopy(hosted), path)
    for values in (REFUSED, VALUES):
        if path in values:
            return (values[path][0] if values is REFUSED else values[path]), {}
    return (_perturbed(field, table[key]), {}) if key in table else None


def test_every_design_key_is_live(raw, tmp_path):
    keys = _keys(SCHEMA)
    assert len(keys) > 100
    paths = {p for p, _ in keys}
    rows = [*REFUSED, *INFORMATIONAL, *VALUES, *HOSTS, *CONSUMERS, *TOGETHER]
    stale = [p for p in rows if not any(q.startswith(p) for q in paths)]
    assert not stale, f"rows for keys the schema does not have: {stale}"
    bases: dict[tuple[str, Any], Any] = {}
    problems = []
    for i, (path, field) in enumerate(keys):
        host = _longest(HOSTS, path)
        hosted = copy.deepcopy(raw)
        if host is not None:
            host(hosted)
        change = _perturbation(path, field, hosted)
        if change is None:
            problems.append(f"{path}: not in the paper's design or its host: give it a value in VALUES")
            continue
        new, partners = change
        perturbed = copy.deepcopy(hosted)
        for where, value in {path: new, **partners}.items():
            table, key = _locate(perturbed, where)
            table[key] = value
        try:
            design = load_design(_write(tmp_path, perturbed, f"key{i}"))
        except DesignError as exc:
            if path not in REFUSED:
                problems.append(f"{path} = {new!r} refused: {exc}")
            elif path.rsplit(".", 1)[-1] not in str(exc):
                problems.append(f"{path} refused without naming the key: {exc}")
            continue
        if path in REFUSED:
            problems.append(f"{path} = {new!r} accepted; it is listed as refused ({REFUSED[path][1]})")
            continue

        def base(name, hosted=hosted, host=host, i=i):
            """The output of the unperturbed host design (each computed once)."""
            if (name, host) not in bases:
                bases[name, host] = OUTPUTS[name](load_design(_write(tmp_path, hosted, f"host{i}")))
            return bases[name, host]

        if path in INFORMATIONAL:
            moved = [n for n in OUTPUTS if n != "provenance" and OUTPUTS[n](design) != base(n)]
            if moved:
                problems.append(f"{path} is listed as informational but changes {moved}")
            continue
        consumer = _longest(CONSUMERS, path)
        if consumer is None:
            problems.append(f"{path}: no consumer in CONSUMERS (or list it as informational, with the reason)")
        elif OUTPUTS[consumer](design) == base(consumer):
            problems.append(f"{path} = {new!r} changes nothing in the {consumer} output")
    assert not problems, "\n".join(problems)
