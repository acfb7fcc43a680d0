"""Design sweeps (hexalign sweep): key paths checked before anything runs, the grid and the Latin
hypercube, the Pareto front, and a 3 x 3 sweep (bushing stiffness x part mass) that gives the same
table on a Dask LocalCluster, on an external scheduler with two workers, and after a SIGKILL and a
resume (the finished variants not recomputed)."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from hexalign.cli import main
from hexalign.design.spec import BASELINE, load_design, read_design_file
from hexalign.design.variants import VaryError, parse_values, resolve_key, variant_design
from hexalign.sweep import SYNTHESIS_INPUTS, _synthesis_key, pareto_front
from hexalign.verify.sweep import Axis, grid, latin_hypercube

STIFFNESS = "bushing.stiffness_translation_N_per_mm"
MASS = "loads.medium.mass_kg"
# the cheap options: one condition, one seed, the rigid-drive plant in CasADi's VM (no compile per variant),
# the certificate at home and one sample per motion, delay search to 2
CHEAP = ["--conditions", "6", "--seeds", "1", "--fidelity", "rigid-drive", "--engine", "casadi", "--along", "1",
         "--delay-limit", "2"]


def small_design(path: Path) -> Path:
    """The paper's design reduced to its condition 6 (the medium load to the extensive target), the only
    load and target left (the certificate covers every load and target of a design), and runs of 1 s
    (0.5 s of motion, the leg step at 0.8 s) instead of 4 s: the cheap design of the sweeps below."""
    blocks: list[list[str]] = [[]]
    for line in BASELINE.read_text().splitlines():
        if line.startswith("["):
            blocks.append([])
        blocks[-1].append(line)
    drop = ("[loads.light]", "[loads.heavy]", "[targets.short]", "[targets.medium]", "[reference", "[[reference")
    kept = [b for b in blocks if not (b and (b[0].startswith(drop) or
                                             (b[0].startswith("[[conditions]]") and "id = 6" not in "\n".join(b))))]
    text = "\n".join(line for b in kept for line in b) + "\n"
    text = text.replace("\nduration_s = 4.0", "\nduration_s = 1.0").replace("\nmotion_time_s = 3.0", "\nmotion_time_s = 0.5").replace("\ntime_s = 2.0", "\ntime_s = 0.8")
    path.write_text(text)
    d = load_design(path)
    assert [c.id for c in d.conditions] == [6] and list(d.loads) == ["medium"] and d.simulation.duration == 1.0
    return path
VARY = ["--vary", f"{STIFFNESS}=2e4,3.5e4,5e4", "--vary", f"{MASS}=500,693.5706,900"]


# --------------------------------------------------------------------------- before anything runs

@pytest.mark.parametrize("vary, says", [
    ("bushing.stifness_translation_N_per_mm=1,2", "did you mean 'stiffness_translation_N_per_mm'"),
    ("bushing.stiffness_translation_N_per_mm=abc", "is not a number"),
    ("bushing.stiffness_translation_N_per_mm=3e4,-1", "must be > 0"),
    ("bushing.stiffness_translation_N_per_mm[3]=1", "the index must be 0 .. 2"),
    ("sensors.bushing.delay_samples=1.5", "is not an integer"),
    ("loads.huge.mass_kg=100", "has no table 'huge'"),
    ("admittance.mode=both", "must be one of"),
    ("bushing=1", "is a table"),
    ("conditions.load=light", "array of tables"),
])
def test_a_bad_vary_exits_2_naming_the_key_before_any_work(tmp_path, capsys, vary, says):
    out = tmp_path / "sweep"
    assert main(["sweep", "--vary", vary, "--out", str(out), *CHEAP]) == 2
    err = capsys.readouterr().err
    assert says in err and vary.split("=")[0].split("[")[0] in err and "Traceback" not in err
    assert not out.exists()                                    # nothing ran, nothing was written


def test_key_paths_set_a_list_key_or_one_element_in_file_units():
    source, raw, sha = read_design_file(None)
    every = resolve_key(STIFFNESS, raw)
    one = resolve_key(f"{STIFFNESS}[2]", raw)
    mass = resolve_key(MASS, raw)
    delay = resolve_key("sensors.bushing.delay_samples", raw)
    assert parse_values(every, ["2e4", "3.5e4"], raw, source) == (2e4, 3.5e4)
    assert parse_values(delay, ["0", "3"], raw, source) == (0, 3)
    d = variant_design(raw, source, sha, {every: 2e4, mass: 500.0, delay: 3})
    assert list(d.bushing.stiffness[:3]) == [2e7, 2e7, 2e7]          # 2e4 N/mm in N/m
    assert d.loads["medium"] == 500.0 and d.loads["heavy"] == raw["loads"]["heavy"]["mass_kg"]
    assert d.sensors.bushing.delay_samples == 3
    base = raw["bushing"]["stiffness_translation_N_per_mm"]
    z = variant_design(raw, source, sha, {one: 7e4})
    assert list(z.bushing.stiffness[:3]) == [base[0] * 1e3, base[1] * 1e3, 7e7]
    assert z.sha256 != d.sha256 != sha and raw["bushing"]["stiffness_translation_N_per_mm"] == base   # raw untouched
    with pytest.raises(VaryError, match="must be >= 0"):
        parse_values(delay, ["-1"], raw, source)


def test_the_synthesis_memo_key_changes_with_its_inputs_only():
    source, raw, sha = read_design_file(None)
    base = variant_design(raw, source, sha, {})
    stiffer = variant_design(raw, source, sha, {resolve_key(STIFFNESS, raw): 5e4})
    faster = variant_design(raw, source, sha, {resolve_key("actuator.a1_per_s", raw): raw["actuator"]["a1_per_s"] * 1.1})
    assert _synthesis_key(base) == _synthesis_key(stiffer) != _synthesis_key(faster)
    assert "actuator" in SYNTHESIS_INPUTS


def test_grid_is_every_combination_first_key_slowest():
    g = grid([Axis("a", (1, 2)), Axis("b", ("x", "y", "z"))])
    assert g == [{"a": a, "b": b} for a in (1, 2) for b in ("x", "y", "z")]


def test_latin_hypercube_uses_every_stratum_once_and_its_seed():
    axes = [Axis("k", (10.0, 20.0)), Axis("n", (0, 9), integer=True)]
    points = latin_hypercube(axes, 10, seed=3)
    k = np.array([p["k"] for p in points])
    assert np.all((k >= 10) & (k <= 20))
    assert sorted(np.floor((k - 10) / 1.0).astype(int)) == list(range(10))     # one point per stratum of width 1
    assert all(isinstance(p["n"], int) and 0 <= p["n"] <= 9 for p in points)
    assert latin_hypercube(axes, 10, seed=3) == points and latin_hypercube(axes, 10, seed=4) != points


def test_pareto_front_by_hand():
    # maximise both columns: (3, 1), (1, 3) and (2, 2) (twice: neither is better than the other) are not
    # dominated; (1, 1) is by all, (2, 1) by (3, 1); a row with a NaN is on no front
    values = np.array([[3, 1], [1, 3], [2, 2], [2, 2], [1, 1], [2, 1], [np.nan, 9]])
    assert pareto_front(values).tolist() == [True, True, True, True, False, False, False]
    # a difference in the last bits is a tie: both rows stay on the front
    assert pareto_front(np.array([[1.0, 2.0], [1.0 + 1e-13, 2.0]])).tolist() == [True, True]


def test_a_variant_the_check_refuses_is_a_row_with_the_step_and_the_reason(tmp_path):
    # a run of 0.5 s cannot hold the leg step at 2 s: the variant's check refuses it, the sweep goes on and
    # writes its table and report (here, in this process: workers=None)
    from hexalign.sweep import sweep

    res = sweep(None, ["simulation.duration_s=0.5"], tmp_path / "out", conditions=[6], workers=None)
    (row,) = res.table()
    assert row["status"] == "refused" and row["refused_by"] == "check"
    assert "duration_s" in row["reason"] and row["certified"] is None and row["suppression_worst_min_percent"] is None
    table = pq.read_table(tmp_path / "out" / "sweep.parquet").to_pylist()
    assert [r["status"] for r in table] == ["refused"] and (tmp_path / "out" / "report.html").exists()
    assert json.loads(res.to_json())["refused"] == 1


def test_a_latin_hypercube_sweep_samples_each_third_of_the_range_once(tmp_path):
    # three runs too short for the leg step (refused by the check, so nothing heavy runs): one in each third
    from hexalign.sweep import sweep

    res = sweep(None, ["simulation.duration_s=0.5,0.9"], tmp_path / "out", lhs=3, seed=1, conditions=[6],
                workers=None)
    durations = sorted(r["simulation.duration_s"] for r in res.table())
    assert res.sampling == "lhs" and len(durations) == 3
    assert [int((d - 0.5) / (0.4 / 3)) for d in durations] == [0, 1, 2]
    assert all(r["refused_by"] == "check" for r in res.table()) and (tmp_path / "out" / "report.html").exists()


# --------------------------------------------------------------------------- the 3 x 3 sweep

@pytest.fixture(scope="module")
def small(tmp_path_factory) -> Path:
    return small_design(tmp_path_factory.mktemp("design") / "small.toml")


def _cli(design: Path, *args: str, vary: list[str] = VARY) -> list[str]:
    return [sys.executable, "-m", "hexalign.cli", "sweep", str(design), *vary, *CHEAP, *args]


# a row of the 3 x 3 grid (its variants are named by their overrides: the same as the grid's, so the
# uninterrupted run to compare with is the local sweep's row): three variants on two workers are enough to
# spread work over both and to be killed between the first finished variant and the last
ROW_MASS = 693.5706
ROW = ["--vary", f"{STIFFNESS}=2e4,3.5e4,5e4", "--vary", f"{MASS}={ROW_MASS}"]


def _local_row(local_sweep) -> dict[str, dict]:
    row = {vid: r for vid, r in _rows(local_sweep[0]).items() if r[MASS] == ROW_MASS}
    assert len(row) == 3
    return row


def _env() -> dict[str, str]:
    return {**os.environ, "PYTHONUNBUFFERED": "1"}


def _rows(out: Path) -> dict[str, dict]:
    table = pq.read_table(out / "sweep.parquet").to_pylist()
    return {r["variant"]: r for r in table}


def _same_table(a: dict[str, dict], b: dict[str, dict]) -> None:
    """Equal by properties: the same variants and verdicts, integers equal, the iterative solvers' numbers
    within 1e-6 relative."""
    assert list(a) == list(b)
    for vid in a:
        ra, rb = a[vid], b[vid]
        for col in (STIFFNESS, MASS, "status", "certified", "verdict", "delay_margin_samples", "stable_delay_samples",
                    "end_stop_touches", "accepted"):
            assert ra[col] == rb[col], (vid, col)
        for col in ("decay_rate", "gamma", "suppression_worst_min_percent", "final_position_error_worst_mm",
                    "internal_force_peak_N", *(f"suppression_worst_{x}_percent" for x in ("Fx", "Fy", "Fz", "Mx"))):
            np.testing.assert_allclose(ra[col], rb[col], rtol=1e-6, err_msg=f"{vid} {col}")


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory, small):
    out = tmp_path_factory.mktemp("sweep") / "local"
    run = subprocess.run(_cli(small, "--workers", "2", "--out", str(out), "--json"), capture_output=True, text=True,
                         env=_env(), timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    return out, json.loads(run.stdout)


def test_the_local_sweep_writes_its_table_and_report(local_sweep):
    out, result = local_sweep
    assert result["schema"] == "hexalign.sweep/1" and result["variants"] == 9 and result["computed"] == 9
    rows = _rows(out)
    grid_order = [(r[STIFFNESS], r[MASS]) for r in rows.values()]
    assert grid_order == [(k, m) for k in (2e4, 3.5e4, 5e4) for m in (500.0, 693.5706, 900.0)]
    assert all(r["status"] == "ok" for r in rows.values())
    # the CSV holds the same numbers, exactly
    lines = (out / "sweep.csv").read_text().splitlines()
    assert lines[0].startswith("# ") and json.loads(lines[0][2:])["hexalign.schema"] == "hexalign.sweep-table/1"
    header = lines[1].split(",")
    first = dict(zip(header, lines[2].split(",")))
    row0 = next(iter(rows.values()))
    assert float(first["decay_rate"]) == row0["decay_rate"] and first["variant"] == row0["variant"]
    html = (out / "report.html").read_text()
    assert html.count("data:image/png;base64,") == 2 and "Pareto" in html and "certified" in html
    # a stiffer bushing moves the internal force: the sweep is not the same run nine times
    peaks = {r[STIFFNESS]: r["internal_force_peak_N"] for r in rows.values()}
    assert len({round(v, 6) for v in peaks.values()}) == 3
    # the Pareto column is the front of its own rows, by the definition written out here (better: by more
    # than 1e-6 of the column's largest value; last bits are ties)
    ok = [r for r in rows.values() if r["status"] == "ok"]
    cols = {"suppression_worst_min_percent": 1, "delay_margin_samples": 1, "final_position_error_worst_mm": -1}
    tol = {c: 1e-6 * max(abs(r[c]) for r in ok) for c in cols}

    def better(o, r, c):
        return cols[c] * (o[c] - r[c]) > tol[c]

    def no_worse(o, r, c):
        return cols[c] * (o[c] - r[c]) >= -tol[c]

    for r in ok:
        dominated = any(all(no_worse(o, r, c) for c in cols) and any(better(o, r, c) for c in cols) for o in ok)
        assert r["pareto"] == (not dominated)
    assert any(r["pareto"] for r in ok)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_an_external_scheduler_with_two_workers_gives_the_same_table(local_sweep, small, tmp_path):
    """A row of the grid on a scheduler and two workers started apart from the command: the same rows as
    the LocalCluster's (what the external scheduler changes is where the variants run, not how many)."""
    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = []
    try:
        procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler", "--host", "127.0.0.1",
                                       "--port", str(port), "--no-dashboard"], start_new_session=True,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=_env()))
        for _ in range(2):
            procs.append(subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads",
                                           "1", "--nworkers", "1", "--no-dashboard"], start_new_session=True,
                                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=_env()))
        out = tmp_path / "external"
        run = subprocess.run(_cli(small, "--scheduler", address, "--out", str(out), "--json", vary=ROW),
                             capture_output=True, text=True, env=_env(), timeout=600)
        assert run.returncode == 0, run.stderr[-3000:]
        assert json.loads(run.stdout)["computed"] == 3
        _same_table(_local_row(local_sweep), _rows(out))
    finally:
        for p in procs:
            if p.poll() is None:
                os.killpg(p.pid, signal.SIGTERM)
        for p in procs:
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


def test_sigkill_mid_sweep_then_the_same_command_resumes(local_sweep, small, tmp_path):
    out = tmp_path / "killed"
    cmd = _cli(small, "--workers", "2", "--out", str(out), "--json", vary=ROW)
    proc = subprocess.Popen(cmd, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env=_env())
    try:
        deadline = time.monotonic() + 300
        while not list(out.glob("variant_*.json")) and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.05)
        assert proc.poll() is None, "the sweep finished before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)                      # the command and its Dask workers
        proc.wait()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    finished = {p.name: (p.stat().st_mtime_ns, json.loads(p.read_text())["finished_unix_s"])
                for p in out.glob("variant_*.json")}
    assert 1 <= len(finished) < 3
    assert not (out / "sweep.parquet").exists()
    run = subprocess.run(cmd, capture_output=True, text=True, env=_env(), timeout=600)
    assert run.returncode == 0, run.stderr[-3000:]
    assert json.loads(run.stdout)["computed"] == 3 - len(finished)
    for name, (mtime, stamp) in finished.items():                 # the finished variants were not recomputed
        path = out / name
        assert path.stat().st_mtime_ns == mtime and json.loads(path.read_text())["finished_unix_s"] == stamp
    _same_table(_local_row(local_sweep), _rows(out))
