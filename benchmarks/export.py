"""The exported controller and plant, timed as they run (issue 30's targets).

    .venv/bin/python benchmarks/export.py [--fmus DIR] [--repeats 5]

- the C library's step (examples/controller_driver.c over a recorded 4 s run of condition 6, 4001
  steps): median and largest step, ns (target: median <= 10 us);
- the plant FMU alone under fmpy, driven by the recorded commands over the 4 s (target: >= 10x real
  time), and the two FMUs co-simulated under fmpy (fmpy's Python loop included);
- without ``--fmus`` the paper's design is exported first into a temporary folder.
Prints a Markdown table (medians over ``--repeats``).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]


def plant_alone(path: Path, condition: int, commands: np.ndarray, period: float) -> float:
    """Wall time (s) of the plant FMU under fmpy over the recorded ``commands`` (N, 12), mm."""
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    folder = extract(str(path))
    slave = FMU2Slave(guid=md.guid, unzipDirectory=folder, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName="plant")
    refs = {v.name: v.valueReference for v in md.modelVariables}
    slave.instantiate()
    slave.setupExperiment(startTime=0.0)
    slave.setInteger([refs["condition"]], [condition])
    slave.enterInitializationMode()
    slave.exitInitializationMode()
    inputs = [refs[f"{s}_leg_command_mm_{i}"] for s in ("primary", "secondary") for i in range(1, 7)]
    outputs = [refs[f"{s}_leg_length_mm_{i}"] for s in ("primary", "secondary") for i in range(1, 7)]
    start = time.perf_counter()
    for k, row in enumerate(commands):
        slave.getReal(outputs)
        slave.setReal(inputs, list(row))
        slave.doStep(k * period, period)
    wall = time.perf_counter() - start
    slave.terminate()
    slave.freeInstance()
    return wall


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--fmus", default=None, help="a folder hexalign export wrote (default: export now)")
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    import hexalign
    from hexalign.design.cell import build_cell
    from hexalign.export import export
    from hexalign.export.controller import controller_map, controller_tables
    from hexalign.export.cosimulate import cosimulate
    from hexalign.position import discrete_controller
    from hexalign.verify.model import loop_model

    design = hexalign.load_design()
    tmp = Path(tempfile.mkdtemp(prefix="hexalign-bench-export-"))
    folder = Path(args.fmus) if args.fmus else tmp / "fmus"
    if args.fmus is None:
        start = time.perf_counter()
        export(design, folder, conditions=[6], seeds=[0])
        print(f"export (API, conditions 6, seed 0): {time.perf_counter() - start:.1f} s", file=sys.stderr)
    controller_fmu, plant_fmu = sorted(folder.glob("*_controller.fmu"))[0], sorted(folder.glob("*_plant.fmu"))[0]
    prefix = controller_fmu.name[:-len("_controller.fmu")]
    period = design.simulation.control_period
    cosim = []
    for _ in range(args.repeats):
        start = time.perf_counter()
        co = cosimulate(controller_fmu, plant_fmu, 6, 0)
        cosim.append(time.perf_counter() - start)
    plant = [plant_alone(plant_fmu, 6, co.commands, period) for _ in range(args.repeats)]
    # the C library over the recorded run
    model = loop_model(build_cell(design), discrete_controller(design))
    pmap = controller_map(model)
    tables = controller_tables(design, model, [6], [0])
    n = co.measured.shape[0]
    inputs = tables.run_inputs(pmap, 6, 0, co.measured)
    (tmp / "in.bin").write_bytes(np.int32(n).tobytes() + tables.p2_start[0].tobytes() + inputs.tobytes())
    lib = folder                            # the C library sits beside the FMUs (export --format c)
    exe = tmp / "driver"
    subprocess.run(["cc", "-O2", "-std=c99", f'-DHX_HEADER="{prefix}_controller.h"', f"-DHX_PREFIX={prefix}",
                    f"-I{lib}", str(ROOT / "examples" / "controller_driver.c"), str(lib / f"{prefix}_controller.c"),
                    str(lib / "hx_controller_map.c"), "-lm", "-o", str(exe)], check=True)
    medians, largest = [], []
    for _ in range(args.repeats):
        done = subprocess.run([str(exe), str(tmp / "in.bin"), str(tmp / "out.bin")], capture_output=True, text=True,
                              check=True)
        words = done.stdout.split()
        medians.append(float(words[1]))
        largest.append(float(words[3]))
    duration = (n - 1) * period
    print("| what | median | target |")
    print("|---|---|---|")
    print(f"| C library step (condition 6, {n} steps), median / largest step | "
          f"{statistics.median(medians) / 1e3:.2f} us / {statistics.median(largest) / 1e3:.1f} us | median <= 10 us |")
    print(f"| plant FMU alone under fmpy, {duration:g} s | {statistics.median(plant):.3f} s "
          f"({duration / statistics.median(plant):.1f}x real time) | >= 10x real time |")
    print(f"| both FMUs co-simulated under fmpy, {duration:g} s | {statistics.median(cosim):.3f} s "
          f"({duration / statistics.median(cosim):.1f}x real time) | |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
