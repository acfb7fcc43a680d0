"""Monte-Carlo campaigns: the resumable store survives SIGKILL, Dask gives the local numbers."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from hexalign.cli import main
from hexalign.verify.montecarlo import read_store, run_monte_carlo
from hexalign.design.cell import build_cell
from hexalign.plan import build_plan
from hexalign.verify.model import loop_model


@pytest.fixture(scope="module")
def reference(design, controller, tmp_path_factory):
    store = tmp_path_factory.mktemp("mc_ref")
    out = run_monte_carlo(build_plan(design), loop_model(build_cell(design), controller), 3, store, conditions=[6], processes=1,
                          design=design)
    return store, out


def test_statistics_cover_every_metric(reference):
    _, out = reference
    row = out["conditions"][0]
    assert row["seeds"] == 3 and out["records"] == 3
    assert out["schema"] == "hexalign.montecarlo/1"
    for key in ("suppression_percent", "final_position_error_mm", "internal_force_mean_abs_without_N_Nm"):
        for stats in row[key].values():
            assert stats["p5"] <= stats["mean"] <= stats["p95"] or abs(stats["p5"] - stats["p95"]) < 1e-12
    fx = row["suppression_percent"]["Fx"]
    assert fx["worst"] <= fx["p5"]  # worst suppression is the minimum


def test_the_statistics_are_those_of_the_stored_records(reference):
    """The round trip of every reported aggregate: mean, worst, 5th and 95th percentile recomputed
    from the per-seed records in the store (the worst final error the signed value of the largest
    magnitude, the worst suppression the least, the worst force the largest), and each record's
    suppression from its own mean forces."""
    store, out = reference
    rows = sorted((r for r in read_store(store) if r["condition"] == 6), key=lambda r: r["seed"])
    assert [r["seed"] for r in rows] == [0, 1, 2]
    stats = out["conditions"][0]
    for stored, shown, names, pick in (
            ("suppression_percent", "suppression_percent", ("Fx", "Fy", "Fz", "Mx", "My", "Mz"), "least"),
            ("final_error_mm", "final_position_error_mm", ("x", "y", "z"), "signed"),
            ("final_error_deg", "final_orientation_error_deg", ("phi", "theta", "psi"), "signed"),
            ("internal_force_mean_abs_with", "internal_force_mean_abs_with_N_Nm", ("Fx", "Fy", "Fz", "Mx", "My", "Mz"),
             "largest")):
        for i, name in enumerate(names):
            values = [r[stored][i] for r in rows]
            worst = {"least": min(values), "largest": max(values), "signed": max(values, key=abs)}[pick]
            got = stats[shown][name]
            assert got["worst"] == worst, (shown, name)                 # a value of one seed: exact
            assert got["mean"] == pytest.approx(sum(values) / 3, rel=1e-12, abs=1e-15)
            lo, hi = sorted(values)[:2], sorted(values)[1:]             # linear interpolation, 3 samples
            assert got["p5"] == pytest.approx(lo[0] + 0.1 * (lo[1] - lo[0]), rel=1e-12, abs=1e-15)
            assert got["p95"] == pytest.approx(hi[0] + 0.9 * (hi[1] - hi[0]), rel=1e-12, abs=1e-15)
    # a negative worst error among them: an unsigned worst (its magnitude) would be seen
    assert any(v["worst"] < 0 for key in ("final_position_error_mm", "final_orientation_error_deg")
               for v in stats[key].values())
    legs = [r["leg_error_final_max_mm"] for r in rows]
    assert stats["leg_error_final_max_mm"]["worst"] == max(legs)
    for r in rows:
        with_, without = (r[f"internal_force_mean_abs_{k}"] for k in ("with", "without"))
        assert r["suppression_percent"] == pytest.approx([100 * (1 - a / b) for a, b in zip(with_, without)], rel=1e-12)


def test_sigkill_then_resume_equals_uninterrupted(tmp_path, reference):
    store = tmp_path / "store"
    cmd = [sys.executable, "-m", "hexalign.cli", "campaign", "--monte-carlo", "3", "--conditions", "6",
           "--out", str(store), "--processes", "1", "--json"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.time() + 120
    while time.time() < deadline and len(list(store.glob("seed*_c*.json"))) < 1:
        time.sleep(0.05)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    partial = read_store(store)
    assert 1 <= len(partial) < 3  # killed midway, whole records only
    assert subprocess.run(cmd, capture_output=True).returncode == 0
    assert read_store(store) == read_store(reference[0])
    assert len(list(store.glob("seed*_c*.json"))) == 3  # nothing duplicated


def test_dask_local_cluster_matches_local(tmp_path, design, controller, reference):
    pytest.importorskip("dask.distributed")
    store = tmp_path / "dask"
    run_monte_carlo(build_plan(design), loop_model(build_cell(design), controller), 3, store, conditions=[6], workers=2,
                    design=design)
    assert read_store(store) == read_store(reference[0])


def test_local_threads_match_serial(tmp_path, design, controller, reference):
    """Two local workers on the compiled chain are threads of this process: the same records as one."""
    store, messages = tmp_path / "threads", []
    run_monte_carlo(build_plan(design), loop_model(build_cell(design), controller), 3, store, conditions=[6],
                    processes=2, design=design, progress=messages.append)
    got, want = read_store(store), read_store(reference[0])
    assert [(r["seed"], r["condition"]) for r in got] == [(r["seed"], r["condition"]) for r in want]
    for a, b in zip(got, want):
        for name in ("final_error_mm", "suppression_percent", "internal_force_mean_abs_with",
                     "internal_force_mean_abs_without", "leg_error_final_max_mm"):
            np.testing.assert_allclose(a[name], b[name], rtol=1e-9, atol=1e-12, err_msg=name)
    assert messages[-1] == "3/3 seeds"


def test_bad_requests(tmp_path, capsys):
    assert main(["campaign", "--monte-carlo", "2", "--scheduler", "tcp://127.0.0.1:9", "--out", str(tmp_path)]) == 2
    assert "no Dask scheduler answers" in capsys.readouterr().err
    blocker = tmp_path / "file"
    blocker.write_text("x")
    assert main(["campaign", "--monte-carlo", "2", "--out", str(blocker / "sub")]) == 2
    assert "cannot write there" in capsys.readouterr().err
    assert main(["campaign", "--workers", "2"]) == 2
    assert "go with --monte-carlo" in capsys.readouterr().err


def test_resume_skips_finished_seeds_and_never_rewrites_them(tmp_path, design, controller, reference):
    store = tmp_path / "resume"
    plan, model = build_plan(design), loop_model(build_cell(design), controller)
    # two seeds finished by an earlier run (copied from the reference store with its manifest, byte for byte)
    store.mkdir()
    for name in ("manifest.json", "seed000000_c06.json", "seed000001_c06.json"):
        (store / name).write_bytes((reference[0] / name).read_bytes())
    before = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in store.glob("seed*.json")}
    told = []
    run_monte_carlo(plan, model, 3, store, conditions=[6], processes=1, progress=told.append, design=design)
    assert told[0] == f"2/3 seeds already in {store}"
    after = {p.name: (p.stat().st_ino, p.stat().st_mtime_ns) for p in store.glob("seed*.json")}
    assert {k: after[k] for k in before} == before          # the finished seeds' files untouched
    assert sorted(after) == sorted(before) + ["seed000002_c06.json"]
    assert read_store(store) == read_store(reference[0])


def test_a_failed_write_leaves_no_partial_record(tmp_path, monkeypatch):
    from hexalign.verify import files

    target = tmp_path / "seed000000_c06.json"

    def broken(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(files.os, "replace", broken)
    with pytest.raises(OSError, match="disk full"):
        files.atomic_write_text(target, '{"seed": 0}\n' * 1000)
    assert list(tmp_path.iterdir()) == []                   # neither the record nor its temporary file
