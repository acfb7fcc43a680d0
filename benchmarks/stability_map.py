"""The stability map against the multibody time domain: certificate verdict vs the extensive run.

For each servo-screw stiffness (1e5 to 1e7 N/mm) and each load, the nominal multibody certificate
(:func:`hexalign.stability.stability_map`, home and the three target poses) and the 4 s multibody
run of that load's extensive condition (3, 6, 9; with admittance, seed 0): bounded (finished, finite)
or diverging (stopped on a non-finite state). A certified point that diverges would be a false
certificate; a refused point that stays bounded is the certificate's conservatism (or a growth too
slow to show in 4 s: the growth of the refused mode over the run is printed beside it).

Run: ``.venv/bin/python benchmarks/stability_map.py [--processes 2]``
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import multiprocessing as mp
import time
import warnings
from pathlib import Path

from record import machine, record


def _run(args: tuple[float, int]) -> tuple[float, int, str, float]:
    warnings.simplefilter("ignore")
    import hexalign  # noqa: PLC0415
    from hexalign.design.cell import build_cell  # noqa: PLC0415
    from hexalign.verify.model import loop_model  # noqa: PLC0415
    from hexalign.plan import build_plan  # noqa: PLC0415
    from hexalign.models.errors import HexalignError  # noqa: PLC0415
    from hexalign.verify.campaign import run_specs  # noqa: PLC0415
    from hexalign.verify.loop import simulate  # noqa: PLC0415

    stiffness, condition = args
    design = hexalign.load_design()
    design = dataclasses.replace(design, actuator=dataclasses.replace(design.actuator, servo_stiffness=stiffness))
    model = loop_model(build_cell(design), hexalign.synthesize(design).discrete)
    start = time.perf_counter()
    try:
        simulate(model, run_specs(build_plan(design), [condition], 1, admittance=(True,)), "multibody")
        outcome = "bounded"
    except HexalignError as exc:
        outcome = "diverging" if "not finite" in str(exc) else f"stopped: {exc}"
    return stiffness, condition, outcome, time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--processes", type=int, default=2)
    parser.add_argument("--no-record", action="store_true")
    parser.add_argument("--cache", default=str(Path(__file__).resolve().parent.parent / "out" / "stability_map_runs.json"),
                        help="finished runs are kept here and not run again (delete it to start over)")
    args = parser.parse_args()
    warnings.simplefilter("ignore")
    import hexalign  # noqa: PLC0415
    from hexalign.stability import DEFAULT_STIFFNESSES, stability_map  # noqa: PLC0415

    design = hexalign.load_design()
    start = time.perf_counter()
    smap = stability_map(design)
    t_map = time.perf_counter() - start
    extensive = {c.load: c.id for c in design.conditions if c.target.name == "extensive"}
    jobs = [(k, extensive[p.load]) for k in DEFAULT_STIFFNESSES for p in smap.points if p.stiffness == k]
    jobs = list(dict.fromkeys(jobs))
    cache = Path(args.cache)
    kept = json.loads(cache.read_text()) if cache.exists() else []
    runs = {(float(k), int(c)): (o, float(w)) for k, c, o, w in kept}
    todo = [j for j in jobs if j not in runs]
    with mp.get_context("spawn").Pool(args.processes) as pool:
        for k, c, o, w in pool.imap_unordered(_run, todo):
            runs[(k, c)] = (o, w)
            print(f"  {k * 1e-3:.0e} N/mm, condition {c}: {o} ({w:.0f} s)", flush=True)
            cache.parent.mkdir(parents=True, exist_ok=True)
            tmp = cache.with_suffix(".tmp")
            tmp.write_text(json.dumps([[k, c, o, w] for (k, c), (o, w) in runs.items()]))
            tmp.replace(cache)
    rows = ["| screw N/mm | load | certificate | largest spectral radius | multibody run (condition) | run wall s |",
            "|---|---|---|---|---|---|"]
    false_cert = conservative = 0
    for p in smap.points:
        outcome, wall = runs[(p.stiffness, extensive[p.load])]
        false_cert += p.certified and outcome != "bounded"
        conservative += (not p.certified) and outcome == "bounded"
        rows.append(f"| {p.stiffness * 1e-3:.0e} | {p.load} | {'certified' if p.certified else 'refused'} | "
                    f"{p.spectral_radius:.6f} | {outcome} ({extensive[p.load]}) | {wall:.0f} |")
    body = "\n".join([
        "## Stability map: multibody certificate vs multibody time domain",
        "",
        f"`.venv/bin/python benchmarks/stability_map.py --processes {args.processes}` on {machine()}.",
        "",
        f"Certificates: nominal multibody certificate at home and the three target poses per load "
        f"({smap.poses_per_point} poses), all {len(smap.points)} points in {t_map:.1f} s. Time domain: the "
        "load's extensive condition, 4 s, with admittance (seed 0), exponential multibody steps (4 per period).",
        "",
        *rows,
        "",
        f"False certificates (certified but diverging): **{false_cert}**. Refused but bounded over 4 s: "
        f"{conservative} of {sum(not p.certified for p in smap.points)} refused points. A refused point "
        "whose unstable pose is only the target one is reached at 3 s of the 4 s run: one second of growth "
        "from rounding stays invisible, so 'bounded over 4 s' is not 'stable' there.",
    ])
    print(body)
    if not args.no_record:
        record("stability-map", body)


if __name__ == "__main__":
    main()
