"""A Monte-Carlo store belongs to one design: another design's run is refused (exit 2, both named),
the same design resumes and extends, --overwrite starts again, records without a manifest are refused."""

from __future__ import annotations

import dataclasses
import hashlib
import json
import shutil

import pytest

from hexalign.cli import main
from hexalign.design.cell import build_cell
from hexalign.plan import build_plan
from hexalign.design.spec import BASELINE
from hexalign.verify.montecarlo import read_store, run_monte_carlo
from hexalign.verify.store import StoreError, StoreMismatch
from hexalign.verify.model import loop_model

STIFFNESS = "stiffness_translation_N_per_mm = [3.5e4, 3.5e4, 3.5e4]"


def _campaign(design, store, seeds=1, *extra):
    return main(["campaign", str(design), "--monte-carlo", str(seeds), "--conditions", "6", "--out", str(store),
                 "--processes", "1", "--json", *extra])


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The paper's design file and a copy with a softer bushing (another design), with their sha256."""
    folder = tmp_path_factory.mktemp("designs")
    paper = folder / "paper.toml"
    shutil.copyfile(BASELINE, paper)
    text = paper.read_text()
    assert text.count(STIFFNESS) == 1
    other = folder / "mycell.toml"
    other.write_text(text.replace(STIFFNESS, "stiffness_translation_N_per_mm = [3.0e4, 3.0e4, 3.0e4]"))
    return {p: hashlib.sha256(p.read_bytes()).hexdigest() for p in (paper, other)}


@pytest.fixture(scope="module")
def store_a(files, tmp_path_factory):
    """A store written by the paper's design (one seed, condition 6)."""
    store = tmp_path_factory.mktemp("store") / "mc"
    paper = next(iter(files))
    assert _campaign(paper, store) == 0
    return store


def test_a_store_of_another_design_is_refused(files, store_a, tmp_path, capsys):
    store = tmp_path / "mc"
    shutil.copytree(store_a, store)
    before = {p.name: p.read_bytes() for p in store.iterdir()}
    capsys.readouterr()
    paper, other = files
    assert _campaign(other, store, 2) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.startswith("hexalign: error: ")
    assert files[paper][:12] in err and files[other][:12] in err          # both designs, by their files' hashes
    assert str(paper) in err and str(other) in err
    assert "--out" in err and "--overwrite" in err
    assert {p.name: p.read_bytes() for p in store.iterdir()} == before    # nothing written


def test_the_same_design_resumes_and_extends(files, store_a, tmp_path, capsys):
    store = tmp_path / "mc"
    shutil.copytree(store_a, store)
    first = (store / "seed000000_c06.json").stat().st_mtime_ns
    capsys.readouterr()
    paper = next(iter(files))
    assert _campaign(paper, store, 2) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["records"] == 2 and out["design"]["sha256"] == files[paper]
    assert (store / "seed000000_c06.json").stat().st_mtime_ns == first    # the stored seed kept
    records = read_store(store)
    assert [r["seed"] for r in records] == [0, 1]
    assert {r["key"] for r in records} == {json.loads((store / "manifest.json").read_text())["key"]}


def test_overwrite_clears_the_store_and_recomputes(files, store_a, tmp_path, capsys):
    store = tmp_path / "mc"
    shutil.copytree(store_a, store)
    (store / "notes.txt").write_text("mine\n")                            # not the store's: kept
    old = read_store(store)
    paper, other = files
    assert _campaign(other, store, 1, "--overwrite") == 0
    manifest = json.loads((store / "manifest.json").read_text())
    assert manifest["design"]["sha256"] == files[other]
    new = read_store(store)
    assert len(new) == 1 and new[0]["key"] == manifest["key"] != old[0]["key"]
    # a softer bushing gives other numbers: recomputed, not copied
    assert new[0]["internal_force_mean_abs_without"] != old[0]["internal_force_mean_abs_without"]
    assert (store / "notes.txt").read_text() == "mine\n"
    capsys.readouterr()
    assert _campaign(paper, store) == 2                                   # and now the paper's is refused
    assert files[other][:12] in capsys.readouterr().err


def test_records_without_a_manifest_are_refused(files, store_a, tmp_path, capsys):
    store = tmp_path / "old"
    store.mkdir()
    shutil.copyfile(store_a / "seed000000_c06.json", store / "seed000000_c06.json")   # as an old store is
    capsys.readouterr()
    assert _campaign(next(iter(files)), store) == 2
    err = capsys.readouterr().err
    assert "no manifest.json" in err and "older hexalign" in err and "--overwrite" in err
    assert not (store / "manifest.json").exists()


def test_another_controller_or_a_foreign_record_is_refused(design, controller, store_a, tmp_path):
    """Library use: the model passed in is part of the key (its controller's matrices)."""
    store = tmp_path / "mc"
    shutil.copytree(store_a, store)
    plan, model = build_plan(design), loop_model(build_cell(design), controller)
    retuned = dataclasses.replace(model, controller=tuple(m * 1.01 for m in model.controller))
    with pytest.raises(StoreMismatch, match="the loop model"):
        run_monte_carlo(plan, retuned, 1, store, conditions=[6], design=design)
    record = store / "seed000000_c06.json"
    record.write_text(json.dumps(json.loads(record.read_text()) | {"key": "0" * 64}))
    with pytest.raises(StoreError, match="seed000000_c06.json carries another key"):
        run_monte_carlo(plan, model, 1, store, conditions=[6], design=design)
