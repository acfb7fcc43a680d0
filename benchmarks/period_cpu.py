"""CPU time of the compiled loop's condition 6 on rigid drives (the two 4 s runs of ``hexalign simulate
--condition 6``) in this process, the chain built beforehand: median and least CPU seconds of
``verify.loop.simulate`` and of the chain's C call inside it over ``--repeats`` runs, and the number of
instructions of the rigid period map the chain runs. CPU time of this process (``time.process_time``),
not wall: on a shared machine it moves far less with the other processes' load. Run it from any
checkout's interpreter to time that checkout's code against another's in the same session:

``.venv/bin/python benchmarks/period_cpu.py [--repeats 40]``
"""

from __future__ import annotations

import argparse
import statistics
import time


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=40)
    args = parser.parse_args()
    from hexalign import load_design, synthesize  # noqa: PLC0415
    from hexalign.design.cell import build_cell  # noqa: PLC0415
    from hexalign.models import batched  # noqa: PLC0415
    from hexalign.plan import build_plan  # noqa: PLC0415
    from hexalign.verify import compiled_loop  # noqa: PLC0415
    from hexalign.verify.campaign import run_specs  # noqa: PLC0415
    from hexalign.verify.loop import simulate  # noqa: PLC0415
    from hexalign.verify.model import loop_model  # noqa: PLC0415

    design = load_design()
    model = loop_model(build_cell(design), synthesize(design).discrete)
    specs = run_specs(build_plan(design), [6], 1)
    simulate(model, specs, engine="compiled")                      # the build is not the loop
    chain_cpu: list[float] = []
    call = batched.ChainedFunction.__call__

    def timed(self, *a):                                       # the chain's C call, timed where it is made
        start = time.process_time()
        out = call(self, *a)
        chain_cpu.append(time.process_time() - start)
        return out

    batched.ChainedFunction.__call__ = timed
    loop_cpu = []
    for _ in range(args.repeats):
        start = time.process_time()
        simulate(model, specs, engine="compiled")
        loop_cpu.append(time.process_time() - start)
    batched.ChainedFunction.__call__ = call
    instructions = compiled_loop._period_function(model, "rigid-drive").n_instructions()
    print(f"simulate cpu median {statistics.median(loop_cpu) * 1e3:.1f} ms (least {min(loop_cpu) * 1e3:.1f}); "
          f"chain cpu median {statistics.median(chain_cpu) * 1e3:.1f} ms (least {min(chain_cpu) * 1e3:.1f}); "
          f"{args.repeats} repeats; the rigid period map (the monitor in it where the code has one): {instructions} "
          "instructions")


if __name__ == "__main__":
    main()
