"""How many times one ``reproduce`` builds the design's cell and synthesises a controller.

Run: ``.venv/bin/python benchmarks/cell_builds.py [--seeds 1] [--delay-limit 6] [--out DIR]`` (minutes: the
whole pipeline on the shipped design, one process). Counts every call of ``design.cell.build_cell``
(wherever it was imported), of ``position.discrete_controller`` and of the H-infinity synthesis
(``synthesis.hinf.mixed_sensitivity``), and prints them with the lines that called them.
"""

from __future__ import annotations

import argparse
import collections
import sys
import tempfile
import traceback


def _count(counts: collections.Counter, where: collections.Counter, module, name: str) -> None:
    original = getattr(module, name)

    def counted(*args, **kwargs):
        counts[name] += 1
        caller = traceback.extract_stack(limit=2)[0]
        where[f"{name} <- {caller.filename.rsplit('/', 1)[-1]}:{caller.lineno}"] += 1
        return original(*args, **kwargs)

    # the module itself and every module loaded so far that imported the name
    for mod in [m for n, m in list(sys.modules.items()) if n.startswith("hexalign")]:
        if getattr(mod, name, None) is original:
            setattr(mod, name, counted)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--delay-limit", type=int, default=6)
    parser.add_argument("--out", default=None, help="where reproduce writes (default: a temporary folder)")
    args = parser.parse_args()

    import hexalign.cli  # noqa: F401  (the modules a command loads, before the names are counted)
    import hexalign.design.cell as cell
    import hexalign.pipeline  # noqa: F401
    import hexalign.position as position
    import hexalign.synthesis.hinf as hinf
    from hexalign.design.spec import load_design

    counts: collections.Counter = collections.Counter()
    where: collections.Counter = collections.Counter()
    for module, name in ((cell, "build_cell"), (position, "discrete_controller"), (hinf, "mixed_sensitivity")):
        _count(counts, where, module, name)
    with tempfile.TemporaryDirectory() as tmp:
        hexalign.pipeline.reproduce(load_design(), args.out or tmp, seeds=args.seeds, workers=1,
                                    delay_limit=args.delay_limit)
    for name in ("build_cell", "discrete_controller", "mixed_sensitivity"):
        print(f"{name}: {counts[name]}")
    for line, n in sorted(where.items()):
        print(f"  {n:4d}  {line}")


if __name__ == "__main__":
    main()
