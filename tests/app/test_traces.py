"""``hexalign simulate --trace/--plot`` and the traces of the API: what a user plots or compares.

Each check reads the file with its own parser (the csv module, pyarrow) and holds the numbers against
something the trace is not made from: the JSON summary the loop's records give (mean |F_in|, the end
stops' log), the leg lengths of the planned poses by the test's own vector algebra, the figure's
pixels.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
from matplotlib import image
from scipy import ndimage
from scipy.spatial.transform import Rotation

import hexalign
from hexalign.cli import main
from hexalign.design.cell import build_cell
from hexalign.traces import TRACE_SCHEMA, TraceWriter, trace_columns

WRENCH = ("Fx", "Fy", "Fz", "Mx", "My", "Mz")
F_IN = [f"F_in_{w}_{'N' if w[0] == 'F' else 'Nm'}" for w in WRENCH]


def _read_csv(path):
    """(first line, header, rows as lists of str) of a trace CSV, by the csv module."""
    with open(path, newline="") as handle:
        first = handle.readline()
        reader = csv.reader(handle)
        header = next(reader)
        return first, header, list(reader)


def _leg_lengths(geometry, pose_mm_deg: np.ndarray) -> np.ndarray:
    """|p + R a_i - b_i| (N, 6), mm, of poses (N, 6) in mm and deg: R = Rz(psi) Ry(theta) Rx(phi) (eq. 1)."""
    p = pose_mm_deg[:, :3]
    rot = Rotation.from_euler("ZYX", pose_mm_deg[:, [5, 4, 3]], degrees=True).as_matrix()
    a, b = np.asarray(geometry.moving_points) * 1e3, np.asarray(geometry.fixed_points) * 1e3
    legs = p[:, None, :] + np.einsum("nij,lj->nli", rot, a) - b[None]
    return np.linalg.norm(legs, axis=-1)


def _axes_in_png(path) -> int:
    """Axes boxes in a PNG: closed dark frames larger than a tenth of the image each way."""
    img = image.imread(path)
    dark = np.all(img[..., :3] < 0.35, axis=-1)
    labels, _ = ndimage.label(dark, structure=np.ones((3, 3)))
    h, w = dark.shape
    return sum(1 for rows, cols in ndimage.find_objects(labels)
               if rows.stop - rows.start > 0.1 * h and cols.stop - cols.start > 0.1 * w)


def test_simulate_trace_csv_agrees_with_its_json_the_plan_and_the_end_stop_log(tmp_path, capsys, design):
    trace, png = tmp_path / "run.csv", tmp_path / "run.png"
    assert main(["simulate", "--condition", "1", "--fidelity", "rigid-drive", "--trace", str(trace),
                 "--plot", str(png), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    first, header, rows = _read_csv(trace)
    assert first.startswith(f"# {TRACE_SCHEMA};") and design.design_sha256 in first
    assert header == [n for n, _, _ in trace_columns()]
    samples = int(round(design.simulation.duration / design.simulation.control_period)) + 1
    runs = out["runs"]
    assert len(rows) == samples * len(runs) == samples * 2
    col = {n: i for i, n in enumerate(header)}
    labels = np.array([r[col["run"]] for r in rows])
    numbers = np.array([[float(v) for v in r[1:]] for r in rows])      # every column but the label

    def column(name, mine):
        return numbers[mine, col[name] - 1]

    for run in runs:
        mine = labels == run["label"]
        assert mine.sum() == samples
        f_in = np.column_stack([column(c, mine) for c in F_IN])
        want = np.array([run["internal_force_mean_abs_N_Nm"][w] for w in WRENCH])
        np.testing.assert_allclose(np.mean(np.abs(f_in), axis=0), want, rtol=1e-9, atol=0)
        # the primary is commanded its planned pose's legs (no end stop on it in condition 1)
        planned = np.column_stack([column(f"primary_planned_{a}", mine) for a in
                                   ("x_mm", "y_mm", "z_mm", "phi_deg", "theta_deg", "psi_deg")])
        commands = np.column_stack([column(f"primary_leg_command_mm_{i}", mine) for i in range(1, 7)])
        np.testing.assert_allclose(commands, _leg_lengths(build_cell(design).geometry, planned), atol=1e-8, rtol=0)
        # the measured lengths are the actual poses' legs, less the U-joints' clearance (at most twice the
        # radial clearance per leg)
        slack = 2 * design.disturbances.clearance.radial_clearance * 1e3 + 1e-9
        for platform, geometry in zip(("primary", "secondary"), build_cell(design).geometries):
            actual = np.column_stack([column(f"{platform}_{a}", mine) for a in
                                      ("x_mm", "y_mm", "z_mm", "phi_deg", "theta_deg", "psi_deg")])
            measured = np.column_stack([column(f"{platform}_leg_length_mm_{i}", mine) for i in range(1, 7)])
            gap = np.abs(_leg_lengths(geometry, actual) - measured)
            assert gap.max() <= slack and gap.max() > 0.1 * slack
        # every end-stop touch of the run's log is flagged, over its span, period by period
        flagged = {(p, i): column(f"{p}_end_stop_{i}", mine) == 1 for p in ("primary", "secondary")
                   for i in range(1, 7)}
        touches = {(e["platform"], e["leg"]): e for e in run["end_stops"]}
        assert {k for k, v in flagged.items() if v.any()} == set(touches)
        t = column("t_s", mine)
        for key, e in touches.items():
            assert flagged[key].sum() == e["periods"]
            assert t[flagged[key]].min() == pytest.approx(e["first_s"]) and t[flagged[key]].max() == pytest.approx(e["last_s"])
    assert any(run["end_stops"] for run in runs), "condition 1 without admittance touches a stop (README)"
    assert _axes_in_png(png) == 8           # six force components, the two platforms' leg commands


def test_parquet_of_the_api_holds_the_records_and_its_schema(tmp_path, design, controller):
    import pyarrow.parquet as pq

    res = hexalign.simulate(design, 3, fidelity="rigid-drive", admittance=False, controller=controller)
    path = res.to_parquet(tmp_path / "c3.parquet")
    table = pq.read_table(path)
    meta = {k.decode(): v.decode() for k, v in table.schema.metadata.items()}
    assert meta["hexalign.schema"] == TRACE_SCHEMA and meta["hexalign.design_sha256"] == design.design_sha256
    described = json.loads(meta["hexalign.columns"])
    assert [c["name"] for c in described] == table.column_names
    rec = res.records[0]
    assert table.num_rows == rec.time.size == res.traces.rows
    np.testing.assert_array_equal(np.column_stack([table.column(c).to_numpy() for c in F_IN]), rec.internal_force)
    np.testing.assert_array_equal(res.traces.stack(F_IN, rec.label), rec.internal_force)
    f_sync = np.column_stack([table.column(f"F_sync_{w}_{'N' if w[0] == 'F' else 'Nm'}").to_numpy() for w in WRENCH])
    mea = np.column_stack([table.column(f"bushing_{w}_{'N' if w[0] == 'F' else 'Nm'}").to_numpy() for w in WRENCH])
    np.testing.assert_allclose(mea - f_sync, rec.internal_force, rtol=0, atol=1e-9 * np.abs(mea).max())
    q_c = np.column_stack([table.column(c).to_numpy() for c in ("q_c_x_mm", "q_c_psi_deg")])
    assert np.all(q_c == 0)                 # no admittance: no compensation
    assert not any(table.column(c).to_numpy().any() for c in ("fault_detected", "protective_stop"))


@pytest.mark.parametrize("option, value, reason", [
    ("--trace", "run.txt", "the extension must be one of .csv, .parquet"),
    ("--trace", "missing/run.csv", "does not exist"),
    ("--plot", "run.jpg", "the extension must be one of .png"),
])
def test_bad_trace_paths_are_refused_before_anything_runs(tmp_path, capsys, monkeypatch, option, value, reason):
    monkeypatch.chdir(tmp_path)
    assert main(["simulate", "--condition", "1", option, value]) == 2
    err = capsys.readouterr().err
    assert reason in err and value in err
    assert list(tmp_path.iterdir()) == []


def test_a_failed_write_leaves_nothing(tmp_path, design, controller):
    """The writer renames only a whole file: an error while writing leaves neither file nor temporary."""
    res = hexalign.simulate(design, 2, fidelity="rigid-drive", admittance=False, controller=controller)
    target = tmp_path / "t.parquet"
    with pytest.raises(RuntimeError):
        with TraceWriter(target, {}) as writer:
            writer.write(res.traces)
            raise RuntimeError("interrupted")
    assert list(tmp_path.iterdir()) == []
    res.to_csv(tmp_path / "t.csv")
    assert [p.name for p in tmp_path.iterdir()] == ["t.csv"]


def test_campaign_trace_writes_every_run_and_is_refused_with_monte_carlo(tmp_path, capsys, design, controller):
    import pyarrow.parquet as pq

    path = tmp_path / "campaign.parquet"
    camp = hexalign.campaign(design, conditions=[2], seeds=1, fidelity="rigid-drive", controller=controller,
                             trace=path)
    table = pq.read_table(path)
    samples = int(round(design.simulation.duration / design.simulation.control_period)) + 1
    assert table.num_rows == camp.runs * samples
    runs = np.array(table.column("run").to_pylist())
    f_in = np.column_stack([table.column(c).to_numpy() for c in F_IN])
    np.testing.assert_allclose(np.mean(np.abs(f_in[runs == "c2/adm/s0"]), axis=0),
                               camp.condition(2).internal_force_with, rtol=1e-9)
    assert main(["campaign", "--monte-carlo", "4", "--trace", str(tmp_path / "x.csv")]) == 2
    assert "--trace" in capsys.readouterr().err and not (tmp_path / "x.csv").exists()


def test_fault_and_stop_flags_mark_where_the_cell_behaves_so(tmp_path, design, controller):
    """A jammed secondary leg 3 from 1.5 s and a 0.1 s bushing dropout from 0.5 s: the flags are where the
    columns show them, by the physics, not by the flags' own source: the jammed leg's measured length does
    not move, the admittance's compensation is held while the reading is invalid, and the commands stand
    still once the protective stop has brought the platforms to rest."""
    faults = ('\n[[faults]]\nkind = "leg_jam"\nstart_s = 1.5\nplatform = "secondary"\nleg = 3\n'
              '\n[[faults]]\nkind = "force_sensor_dropout"\nstart_s = 0.5\nduration_s = 0.1\n')
    path = tmp_path / "faulty.toml"
    path.write_text(open(design.source).read() + faults)
    res = hexalign.simulate(hexalign.load_design(path), 6, fidelity="rigid-drive", controller=controller)
    run = res.traces.run("c6/adm/s0")
    t, period = run["t_s"], design.simulation.control_period
    injected = ((t >= 0.5 - 1e-9) & (t < 0.6 - 1e-9)) | (t >= 1.5 - 1e-9)
    np.testing.assert_array_equal(run["fault_injected"], injected)
    jammed = run["secondary_leg_length_mm_3"][t >= 1.5 + period - 1e-9]
    assert np.ptp(jammed) < 1e-9 and np.ptp(run["secondary_leg_length_mm_4"][t >= 1.5]) > 1e-3
    detected = run["fault_detected"]
    # the dropout: the bushing reading refused for its 100 samples, the compensation held meanwhile
    held = detected & (t < 1.5 - 1e-9)
    assert held.sum() == 100 and t[held].min() == pytest.approx(0.5)
    for axis in ("x_mm", "y_mm", "z_mm", "phi_deg", "theta_deg", "psi_deg"):
        assert np.ptp(run[f"q_c_{axis}"][held]) == 0
    # the jam: the leg's length reading stands still while its command moves, refused within 10 ms and from
    # then on (docs/readings.md §39: a jammed drive reads as a stuck length reading)
    jam = detected & (t >= 1.5 - 1e-9)
    assert t[jam].min() <= 1.5 + 0.010 and np.all(jam[t >= t[jam].min() - 1e-9])
    stop = res.runs[0].protective_stop
    assert np.all(run["protective_stop"] == (t >= stop["tripped_at_s"] - 1e-9))
    resting = t >= stop["at_rest_at_s"] - 1e-9
    commands = np.column_stack([run[f"primary_leg_command_mm_{i}"] for i in range(1, 7)])
    assert np.ptp(commands[resting], axis=0).max() < 1e-9 < np.ptp(commands[~resting], axis=0).min()
