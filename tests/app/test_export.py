"""hexalign export: the controller and the plant leave the workbench as FMI 2.0 FMUs, a C99 library and
JSON, and connected together under an independent FMI master (fmpy) they are the simulated cell."""

from __future__ import annotations

import contextlib
import io
import json
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import fmpy  # noqa: F401  (a dependency: the FMI master these tests use)
import numpy as np
import pytest

import hexalign
from hexalign.certification import certify
from hexalign.cli import main
from hexalign.design.spec import load_design
from hexalign.export import ExportError, export
from hexalign.export.controller import CONTROLLER_OUTPUTS, controller_function, controller_map, controller_tables
from hexalign.export.cosimulate import MEASURED, POSES, cosimulate
from hexalign.design.cell import build_cell
from hexalign.verify.model import loop_model

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"
CONDITIONS, SEEDS = [6, 3], [0, 1]


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    """The command as a user types it (two conditions, two seeds), its JSON result."""
    out = tmp_path_factory.mktemp("export") / "out"
    text = io.StringIO()
    with contextlib.redirect_stdout(text):
        assert main(["export", "--out", str(out), "--conditions", "6,3", "--seeds", "2", "--json"]) == 0
    return out, json.loads(text.getvalue())


@pytest.fixture(scope="module")
def runs(exported):
    """The co-simulations of each condition and seed (the FMUs connected under fmpy)."""
    out, _ = exported
    return {(c, s): cosimulate(out / "ms17_657_controller.fmu", out / "ms17_657_plant.fmu", c, s)
            for c in CONDITIONS for s in SEEDS}


def test_export_writes_every_artifact_with_its_certificate(exported, design):
    out, res = exported
    assert res["schema"] == "hexalign.export/1" and res["built"] and res["certified"]
    assert sorted(res["files"]) == sorted(p.name for p in out.iterdir())
    assert {"ms17_657_controller.fmu", "ms17_657_plant.fmu", "ms17_657_controller.h", "ms17_657_controller.c",
            "hx_controller_map.c", "ms17_657_controller.json"} <= set(res["files"])
    margin = res["certificate"]["delay_margin_samples"]
    assert res["seeds"] == SEEDS and res["conditions"] == CONDITIONS and isinstance(margin, int) and margin >= 1
    assert not list(out.parent.glob(".hexalign-export-*"))          # the staging folder is gone
    header = (out / "ms17_657_controller.h").read_text()
    assert "certificate: certified on the multibody plant" in header and design.design_sha256 in header
    assert f"delay margin {margin} samples" in header
    doc = json.loads((out / "ms17_657_controller.json").read_text())
    assert doc["schema"] == "hexalign.controller/1" and doc["certificate"]["certified"] is True
    # the JSON's matrices are the controller's, its gains the design's (SI)
    a = np.asarray(hexalign.synthesize(design).discrete.A)
    np.testing.assert_allclose(np.array(doc["position_controller"]["A"]), a, rtol=0, atol=1e-9 * np.abs(a).max())
    np.testing.assert_allclose(doc["admittance"]["gains"]["mass_kg_or_kg_m2"], design.admittance.mass, rtol=1e-12)
    with zipfile.ZipFile(out / "ms17_657_controller.fmu") as z:
        names = set(z.namelist())
        md = z.read("modelDescription.xml").decode()
    assert {"binaries/linux64/ms17_657_controller.so", "resources/hx_tables.bin",
            "sources/hx_controller_map.c", "sources/fmi2Functions.h"} <= names
    assert 'certified="true"' in md and design.design_sha256 in md


def test_fmpy_validates_both_fmus(exported):
    from fmpy.validation import validate_fmu

    out, _ = exported
    for name in ("ms17_657_controller.fmu", "ms17_657_plant.fmu"):
        assert validate_fmu(str(out / name)) == [], name


# Two programs of the same blocks agree on the multibody plant to these fractions of each signal's range
# (the controller in the FMU solves the secondary's pose from its legs; the simulation reads the plant's),
# as the engines agree with each other (tests/verify/test_compiled_loop.py). The bar is 1e-9.
LENGTH_POSE_FRACTION, FORCE_FRACTION = 1e-9, 1e-9


def test_the_connected_fmus_are_simulate_on_the_multibody_plant(design, controller, runs):
    """Leg lengths, wrench and both poses within a small fraction of each signal's range at every sample,
    two conditions and two seeds, against hexalign simulate (whose records are another engine's run of the
    same blocks; the session's controller is the design's, synthesized once)."""
    for (cond, seed), co in runs.items():
        sim = hexalign.simulate(design, cond, fidelity="multibody", seed=seed, controller=controller)
        rows = sim.traces.columns["run"] == f"c{cond}/adm/s{seed}"
        for names, got in ((MEASURED, co.measured), (POSES, co.poses)):
            for j, name in enumerate(names):
                want = sim.traces.columns[name][rows]
                span = max(np.ptp(want), 1e-12 * max(np.abs(want).max(), 1.0))
                fraction = FORCE_FRACTION if name.startswith("bushing_") else LENGTH_POSE_FRACTION
                assert np.max(np.abs(got[:, j] - want)) <= fraction * span, (cond, seed, name)
        f_in = sim.records[0].internal_force
        assert np.max(np.abs(co.internal_force - f_in)) <= FORCE_FRACTION * np.ptp(f_in, axis=0).max()
        assert not co.fault_detected.any() and not co.protective_stop.any()


def test_the_seed_and_the_condition_select_what_simulate_draws(runs):
    # the draws differ (else the comparison above could not tell seeds or conditions apart)
    assert np.max(np.abs(runs[(6, 0)].measured - runs[(6, 1)].measured)) > 1e-3
    assert np.max(np.abs(runs[(6, 0)].measured - runs[(3, 0)].measured)) > 1e-3


def _driver(tmp: Path, out: Path) -> Path:
    exe = tmp / "driver"
    cmd = ["cc", "-O2", "-std=c99", '-DHX_HEADER="ms17_657_controller.h"', "-DHX_PREFIX=ms17_657", f"-I{out}",
           str(EXAMPLES / "controller_driver.c"), str(out / "ms17_657_controller.c"), str(out / "hx_controller_map.c"),
           "-lm", "-o", str(exe)]
    done = subprocess.run(cmd, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    return exe


@pytest.mark.skipif(shutil.which("cc") is None, reason="no C compiler")
def test_the_c_library_reproduces_the_recorded_run(tmp_path, exported, runs, design, controller):
    """A program compiled against the plain library, fed the recorded run's readings and the planner's
    inputs built in Python (ControllerTables, not the FMU's C), gives the FMU's commands bit for bit,
    and CasADi's virtual machine's evaluation of the same map to 1e-12."""
    out, _ = exported
    model = loop_model(build_cell(design), controller)
    pmap = controller_map(model)
    tables = controller_tables(design, model, [6], [0])
    co = runs[(6, 0)]
    n = co.measured.shape[0]
    home = np.concatenate([model.geometry.home_lengths, model.secondary_geometry.home_lengths])
    inputs = tables.run_inputs(pmap, 6, 0, co.measured)
    (tmp_path / "in.bin").write_bytes(np.int32(n).tobytes() + tables.p2_start[0].tobytes() + inputs.tobytes())
    done = subprocess.run([str(_driver(tmp_path, out)), str(tmp_path / "in.bin"), str(tmp_path / "out.bin")],
                          capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    outputs = np.fromfile(tmp_path / "out.bin").reshape(n, -1)
    u = outputs[:, pmap.output_layout(CONTROLLER_OUTPUTS)["controllers.u"]]
    # the same generated C on both sides, fed inputs whose only arithmetic is correctly rounded (one sum, one
    # product): equal to the bit on any IEEE machine (C99 mode compiles without contracting into FMAs)
    np.testing.assert_array_equal((home + u) * 1e3, co.commands)
    f = controller_function(pmap)
    x = np.zeros(pmap.state_size)
    x[pmap.layout["plant.guess"]] = tables.p2_start[0]
    vm = np.empty_like(outputs)
    for k in range(n):
        x_next, y = f(x, inputs[k])
        x, vm[k] = np.asarray(x_next).ravel(), np.asarray(y).ravel()
    scale = np.maximum(np.abs(vm).max(axis=0), 1e-300)
    assert np.all(np.abs(outputs - vm).max(axis=0) <= 1e-12 * scale)


def test_an_uncertified_design_is_refused_unless_asked_and_then_marked(tmp_path, design):
    soft = tmp_path / "soft.toml"
    text = design.source.read_text().replace("servo_stiffness_N_per_mm = 1.0e7", "servo_stiffness_N_per_mm = 2.0e5")
    soft.write_text("\n".join(l for l in text.splitlines() if not l.startswith("design_sha256")))
    weak = load_design(soft)
    cert = certify(weak, along=1, max_drift=False)
    assert not cert.certified
    with pytest.raises(ExportError, match="certificate does not hold.*--uncertified"):
        export(weak, tmp_path / "out", what=["controller"], formats=["json"], certificate=cert)
    assert not (tmp_path / "out").exists()
    res = export(weak, tmp_path / "out", what=["controller"], formats=["json", "c"], certificate=cert,
                 uncertified=True, conditions=[6], seeds=[0])
    assert not res.certified
    assert "UNCERTIFIED" in (tmp_path / "out" / "ms17_657_controller.h").read_text()
    assert json.loads((tmp_path / "out" / "ms17_657_controller.json").read_text())["uncertified"] is True


def test_without_a_compiler_the_sources_and_json_are_written_and_the_exit_code_is_1(tmp_path, monkeypatch, capsys,
                                                                                      exported):
    # (the certificate is the one this process computed for the export above: not certified again)
    monkeypatch.setenv("CC", str(tmp_path / "no-such-compiler"))
    assert main(["export", "--out", str(tmp_path / "out"), "--what", "controller", "--conditions", "6",
                 "--seeds", "1"]) == 1
    assert "the binaries were not built (no C compiler" in capsys.readouterr().out
    with zipfile.ZipFile(tmp_path / "out" / "ms17_657_controller.fmu") as z:
        names = z.namelist()
    assert "sources/hx_controller_map.c" in names and not any(n.startswith("binaries/") for n in names)
    assert (tmp_path / "out" / "ms17_657_controller.json").is_file()


@pytest.mark.parametrize("args, message", [
    (["--what", "controller,gearbox"], "--what: unknown 'gearbox'"),
    (["--format", "fmu,pdf"], "--format: unknown 'pdf'"),
    (["--what", "plant", "--format", "c"], "the plant is exported as an FMU only"),
    (["--conditions", "6,12"], "--conditions: [12] not in the design"),
    (["--conditions", "six"], "--conditions: give condition ids"),
])
def test_bad_options_exit_2_before_anything_is_written(tmp_path, capsys, args, message):
    code = main(["export", "--out", str(tmp_path / "out"), *args])
    err = capsys.readouterr().err
    assert code == 2 and message in err and "Traceback" not in err
    assert not (tmp_path / "out").exists() and list(tmp_path.iterdir()) == []


def test_an_unwritable_out_and_a_refused_design_exit_2(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["export", "--out", str(blocker)]) == 2
    assert "exists and is not a folder" in capsys.readouterr().err
    assert main(["export", "--out", str(blocker / "sub")]) == 2
    assert "cannot write there" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("[admittance]\nmass_kg = -1\n")
    assert main(["export", str(bad), "--out", str(tmp_path / "out")]) == 2
    assert str(bad) in capsys.readouterr().err and not (tmp_path / "out").exists()


def test_the_cosimulation_example_runs_as_a_user_runs_it(tmp_path, exported):
    out, _ = exported
    done = subprocess.run([sys.executable, str(EXAMPLES / "cosimulate_fmus.py"), "--fmus", str(out),
                           "--condition", "6", "--out", "fin.png"], capture_output=True, text=True, cwd=tmp_path,
                          timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    worst = [float(w.split()[1]) for w in done.stdout.splitlines()[0].split(": ", 1)[1].split(", ")]
    assert len(worst) == 6 and max(worst) <= FORCE_FRACTION
    assert (tmp_path / "fin.png").stat().st_size > 10_000 and not list(tmp_path.glob("*.part.png"))


def test_a_filtered_bushing_channel_is_refused_before_the_certificate(tmp_path, capsys, design):
    """The map runs a filtered channel, but the plant FMU shows the wrench itself: such a design is
    refused (exit 2, saying so), nothing written."""
    text = Path(design.source).read_text()
    assert text.count("filter_order = 0 ") == 1            # the bushing's channel
    variant = tmp_path / "filtered.toml"
    variant.write_text(text.replace("filter_order = 0 ", "filter_corner_Hz = 250.0\nfilter_order = 2 "))
    assert main(["export", str(variant), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "filtered bushing channel" in err and "Traceback" not in err and not (tmp_path / "out").exists()


def test_an_observer_driven_design_is_refused_before_the_certificate(tmp_path, capsys, design):
    """The map runs the leg-force observer, but the exported controller reads the bushing wrench: such a
    design is refused (exit 2, saying so), nothing written."""
    text = Path(design.source).read_text()
    assert text.count('force_source = "bushing"') == 1
    variant = tmp_path / "observed.toml"
    variant.write_text(text.replace('force_source = "bushing"', 'force_source = "legs"'))
    assert main(["export", str(variant), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "leg-force observer drives the admittance" in err and "Traceback" not in err
    assert not (tmp_path / "out").exists()
