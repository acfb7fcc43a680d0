"""``hexalign replay``: logged commands drive the model; the misfit shows where the model is not the cell.

A trace the project wrote is replayed on the design that wrote it (it must come back to rounding), and
one written by a cell whose bushing is 30 % stiffer than the design says: the rigid drives do not feel
the bushing, so the leg lengths still agree and only the wrench channels show the misfit.
"""

from __future__ import annotations

import json
import re

import numpy as np
import pytest

import hexalign
from hexalign.cli import main
from hexalign.replay_log import LENGTH_COLUMNS, WRENCH_COLUMNS, replay


def test_replay_reproduces_a_trace_the_project_wrote(tmp_path, capsys, design, controller):
    log = hexalign.simulate(design, 1, fidelity="rigid-drive", controller=controller).to_csv(tmp_path / "run.csv")
    assert main(["replay", "--log", str(log), "--fidelity", "rigid-drive", "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert [r["label"] for r in report["runs"]] == ["c1/adm/s0", "c1/none/s0"]
    for run in report["runs"]:
        assert set(run["channels"]) == set(LENGTH_COLUMNS) | set(WRENCH_COLUMNS)
        worst = max(c["nrmse_percent"] for c in run["channels"].values())
        assert worst < 1e-7, run           # 1e-9 of each channel's range
    assert report["warnings"] == []


def _stiffer_bushing(design, factor: float, path):
    """The design file with the bushing's stiffness (translation and rotation) times ``factor``."""
    text = open(design.source).read()
    start = text.index("\n[bushing]")
    end = text.index("\n[", start + 1)
    section = text[start:end]

    def scale(match: re.Match) -> str:
        return match.group(1) + "[" + ", ".join(repr(float(v) * factor) for v in match.group(2).split(",")) + "]"

    for key in ("stiffness_translation_N_per_mm", "stiffness_rotation_N_mm_per_deg"):
        section, n = re.subn(rf"^({key} = )\[([^\]]*)\]", scale, section, flags=re.M)
        assert n == 1, key
    path.write_text(text[:start] + section + text[end:])
    return hexalign.load_design(path)


def test_a_stiffer_bushing_shows_on_the_wrench_and_not_on_the_legs(tmp_path, design, controller):
    cell = _stiffer_bushing(design, 1.3, tmp_path / "stiffer.toml")
    log = hexalign.simulate(cell, 3, fidelity="rigid-drive", admittance=False,
                            controller=controller).to_parquet(tmp_path / "cell.parquet")
    res = replay(design, log, "rigid-drive", controller=controller)
    assert res.worst(LENGTH_COLUMNS) < 1e-9
    wrench = res.runs[0]["channels"]
    assert min(wrench[c]["nrmse"] for c in WRENCH_COLUMNS) > 0.03
    # the same poses, a bushing 1.3 times stiffer (its damping not): the cell's wrench is up to 1.3 times the model's
    measured = hexalign.traces.read_trace(log)
    for c in WRENCH_COLUMNS:
        ratio = np.sqrt(np.mean(measured[c] ** 2)) / np.sqrt(np.mean(res.simulated["c3/none/s0"][c] ** 2))
        assert 1.28 < ratio <= 1.3 + 1e-9, (c, ratio)


@pytest.mark.parametrize("case", ["no commands", "another rate", "no load"])
def test_replay_refuses_a_log_it_cannot_replay(tmp_path, capsys, case):
    names = ["t_s", *(f"{p}_leg_command_mm_{i}" for p in ("primary", "secondary") for i in range(1, 7)),
             "primary_leg_length_mm_1"]
    period = 2e-3 if case == "another rate" else 1e-3
    rows = [",".join(repr(v) for v in [k * period] + [400.0] * 13) for k in range(20)]
    if case == "no commands":
        names[1] = "primary_leg_cmd_1"
    log = tmp_path / "log.csv"
    log.write_text(",".join(names) + "\n" + "\n".join(rows) + "\n")
    assert main(["replay", "--log", str(log), "--fidelity", "rigid-drive"]) == 2
    err = capsys.readouterr().err
    assert {"no commands": "missing column(s) primary_leg_command_mm_1", "another rate": "column t_s",
            "no load": "--condition N"}[case] in err
