"""What the cell survives: faults injected into the headline run, end stops over the 144-run study, broken
design files, and a Monte-Carlo campaign killed with SIGKILL then resumed.

Run: ``.venv/bin/python benchmarks/faults.py``
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import signal
import subprocess
import sys
import tempfile
import time
import warnings
from pathlib import Path

from record import machine, record


def _fault_rows(design, model, specs) -> list[str]:
    import numpy as np  # noqa: PLC0415

    from hexalign.verify.faults import LegJam, SensorFault  # noqa: PLC0415
    from hexalign.verify.loop import LoopError, simulate  # noqa: PLC0415
    from hexalign.verify.metrics import final_pose_error, mean_abs_internal, suppression  # noqa: PLC0415

    limit = model.internal_force_limit
    cases = [("none", "rigid-drive", (), limit),
             ("force_sensor_dropout 100 ms", "rigid-drive", (SensorFault("force_sensor_dropout", 1.5, 0.1),), limit),
             ("force_sensor_stuck 100 ms", "rigid-drive", (SensorFault("force_sensor_stuck", 1.5, 0.1),), limit),
             ("force_sensor_dropout 100 ms", "multibody", (SensorFault("force_sensor_dropout", 1.5, 0.1),), limit)]
    cases += [(f"leg_jam secondary {leg}", "rigid-drive", (LegJam(1.5, "secondary", leg),), limit) for leg in range(1, 7)]
    cases += [("leg_jam secondary 3", "multibody", (LegJam(1.5, "secondary", 3),), limit),
              ("leg_jam secondary 3, no protective stop", "rigid-drive", (LegJam(1.5, "secondary", 3),), None),
              ("leg_jam primary 3", "rigid-drive", (LegJam(1.5, "primary", 3),), limit),
              ("leg_jam primary 3", "multibody", (LegJam(1.5, "primary", 3),), limit)]
    delayed = {"bushing_sensor": dataclasses.replace(model.bushing_sensor, delay_samples=30), "wrench_prediction": False}
    cases += [("none; bushing delay 30 samples, no prediction (unstable by itself)", "rigid-drive", (), limit, delayed)]
    rows = ["| fault at 1.5 s | plant | detected | protective stop (trip -> rest, s) | peak abs(F_in) (N; x limit) | "
            "lowest suppression (%) | final pose error max (mm / deg) | non-finite values |",
            "|---|---|---|---|---|---|---|---|"]
    for name, fidelity, faults, lim, *changes in cases:
        faulty = dataclasses.replace(model, faults=faults, internal_force_limit=lim, **(changes[0] if changes else {}))
        try:
            with_adm, without = simulate(faulty, specs, fidelity)
        except LoopError as exc:
            rows.append(f"| {name} | {fidelity} | - | - | run ended: {str(exc)[:90]} | - | - | - |")
            continue
        events = with_adm.info["faults_detected"]
        stop = with_adm.info["protective_stop"]
        sup = suppression(mean_abs_internal(with_adm), mean_abs_internal(without)) * 100
        err = final_pose_error(with_adm)
        finite = all(np.all(np.isfinite(s)) for s in (with_adm.compensation, with_adm.internal_force))
        peak = with_adm.info["internal_force_peak_N"]
        detected = ", ".join(f"{e['detected']} at {e['detected_at_s']:.3f} s, cleared "
                             + ("never" if e["cleared_at_s"] is None else f"{e['cleared_at_s']:.3f} s")
                             for e in events) or "-"
        stopped = "-" if stop is None else f"{stop['tripped_at_s']:.3f} -> {stop['at_rest_at_s']:.3f}"
        ratio = f"; {peak / limit:.2f}" if limit else ""
        rows.append(f"| {name} | {fidelity} | {detected} | {stopped} | {peak:.3g}{ratio} | {sup.min():.2f} | "
                    f"{np.abs(err[:3]).max() * 1e3:.4f} / {np.rad2deg(np.abs(err[3:]).max()):.4f} | "
                    f"{'none' if finite else 'YES'} |")
    return rows


def _end_stop_rows(design, model) -> list[str]:
    from hexalign.plan import build_plan  # noqa: PLC0415
    from hexalign.verify.campaign import run_campaign  # noqa: PLC0415

    camp = run_campaign(model, build_plan(design), None, design.simulation.seeds, 2)
    rows = ["| conditions | mode | runs touching a stop | leg-periods on a stop | legs | command beyond, max (mm) |",
            "|---|---|---|---|---|---|"]
    for mode, label in (("adm", "with admittance"), ("none", "without")):
        stats = [c.end_stops[mode] for c in camp.conditions]
        legs = sorted({leg for s in stats for leg in s["legs"]})
        rows.append(f"| 1-9 | {label} | {sum(s['runs_touching'] for s in stats)}/{sum(s['runs'] for s in stats)} | "
                    f"{sum(s['leg_periods'] for s in stats)} | {', '.join(legs) or '-'} | "
                    f"{max(s['command_beyond_max_mm'] for s in stats):.3f} |")
    return rows


def _kill_resume_row() -> str:
    from hexalign.verify.montecarlo import read_store  # noqa: PLC0415

    with tempfile.TemporaryDirectory() as tmp:
        def cmd(store: Path) -> list[str]:
            return [sys.executable, "-m", "hexalign.cli", "campaign", "--monte-carlo", "4", "--conditions", "6",
                    "--out", str(store), "--processes", "1", "--json"]

        reference, killed = Path(tmp) / "reference", Path(tmp) / "killed"
        subprocess.run(cmd(reference), check=True, capture_output=True)
        proc = subprocess.Popen(cmd(killed), stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        while len(list(killed.glob("seed*_c*.json"))) < 2 and proc.poll() is None:
            time.sleep(0.05)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
        done_before = len(list(killed.glob("seed*_c*.json")))
        resumed = subprocess.run(cmd(killed), capture_output=True, text=True)
        same = read_store(killed) == read_store(reference)
        return (f"| SIGKILL of `campaign --monte-carlo 4 --conditions 6` after {done_before} of 4 records, then "
                f"the same command again | exit {resumed.returncode}; records identical to an uninterrupted "
                f"run: {'yes' if same else 'NO'}; files {len(list(killed.glob('seed*_c*.json')))} |")


def _bad_input_row() -> str:
    """Every broken design of tests/design/test_check_refuses.py through ``hexalign check`` as a user runs it."""
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests" / "design"))
    from test_check_refuses import BASE_TEXT, CASES, _drop, _set  # noqa: PLC0415

    codes, tracebacks, named = [], 0, 0
    with tempfile.TemporaryDirectory() as tmp:
        for case, (changes, fragment) in sorted(CASES.items()):
            text = BASE_TEXT
            for change in changes:
                text = _drop(text, change[1:]) if isinstance(change, str) else _set(text, *change)
            path = Path(tmp) / "broken.toml"
            path.write_text(text)
            run = subprocess.run([sys.executable, "-m", "hexalign.cli", "check", str(path)], capture_output=True,
                                 text=True)
            codes.append(run.returncode)
            tracebacks += "Traceback" in run.stderr
            named += str(path) in run.stderr and fragment in run.stderr
    return (f"| {len(codes)} broken design files (weights, synthesis, cylinder, disturbance ranges, sensors, faults, "
            f"specs, unmodelled keys) | `hexalign check`: exit 2 in {codes.count(2)}/{len(codes)}, file and key "
            f"named in {named}, tracebacks {tracebacks} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    import hexalign  # noqa: PLC0415
    from hexalign.design.cell import build_cell  # noqa: PLC0415
    from hexalign.plan import build_plan  # noqa: PLC0415
    from hexalign.verify.campaign import run_specs  # noqa: PLC0415
    from hexalign.verify.model import loop_model  # noqa: PLC0415

    design = hexalign.load_design()
    model = loop_model(build_cell(design), hexalign.synthesize(design).discrete)
    specs = run_specs(build_plan(design), [6], 1)
    body = "\n".join([
        "## What the cell survives (benchmarks/faults.py)", "",
        f"`.venv/bin/python benchmarks/faults.py` on {machine()}.", "",
        "### Faults", "",
        "Condition 6, seed 0, with admittance (suppression against the same run without admittance); the "
        f"design's protective stop at abs(F_in) > {model.internal_force_limit:.3g} N, ramp "
        f"{model.protective_stop_time * 1e3:g} ms (docs/readings.md §21-22). The loop is not told what was "
        "injected: its monitor refuses a non-finite reading or one repeated bit for bit for 5 samples; the "
        "protective stop trips on the force it reads. A jammed run stops on its path, so its final pose is "
        "where it stopped, not the target, and its suppression is against a run that went on.", "",
        *_fault_rows(design, model, specs), "",
        "### End stops", "",
        "The 144-run study (9 conditions x with/without admittance x 8 seeds, rigid-drive) with "
        "`stroke_overrun = \"end-stop\"`:", "",
        *_end_stop_rows(design, model), "",
        "### Bad input, kill and resume", "",
        "| what | result |", "|---|---|", _bad_input_row(), _kill_resume_row(),
    ])
    print(body)
    if not args.no_record:
        record("faults", body)


if __name__ == "__main__":
    main()
