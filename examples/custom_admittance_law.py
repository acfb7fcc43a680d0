"""A new admittance law as one block: a first-order force filter in front of the admittance.

The loop of hexalign is written once, as blocks wired by port name (hexalign.verify.blocks,
hexalign.verify.period); a block of one's own goes between the wrench the admittances read and the
admittances themselves (``drive_blocks``). With no other change it runs on both engines (the period
map compiled to C, and the same map in CasADi's virtual machine) on both plants, and it is certified
on both plants: the certificates' loop matrix is the Jacobian of the same map.

Run: ``python examples/custom_admittance_law.py --corner-hz 40`` (``--samples 300 --drift 0`` for a
quick look: a short run and the nominal certificates only).
Exit code 0 when both engines agree and both certificates hold, 1 otherwise.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from typing import Any

import numpy as np

import hexalign
from hexalign.design.cell import build_cell
from hexalign.plan import build_plan
from hexalign.verify.blocks import Block
from hexalign.verify.campaign import run_specs
from hexalign.verify.loop import simulate
from hexalign.verify.metrics import mean_abs_internal, suppression
from hexalign.verify.model import loop_model


@dataclasses.dataclass(frozen=True)
class ForceLowPass(Block):
    """y_k = a y_(k-1) + (1 - a) F_k per wrench component, a = exp(-2 pi f_c T): the discrete
    first-order low-pass (corner ``corner_hz``, Hz; period ``period``, s) the admittance reads."""

    corner_hz: float
    period: float
    name = "lowpass"
    inputs = (("wrench", 6),)
    outputs = (("wrench", 6),)
    states = (("y", 6),)
    feedthrough = frozenset({"wrench"})

    @property
    def pole(self) -> float:
        return float(np.exp(-2.0 * np.pi * self.corner_hz * self.period))

    def output(self, x: dict[str, Any], u: dict[str, Any]) -> dict[str, Any]:
        return {"wrench": self.pole * x["y"] + (1.0 - self.pole) * u["wrench"]}

    def update(self, x: dict[str, Any], u: dict[str, Any], y: dict[str, Any]) -> dict[str, Any]:
        return {"y": y["wrench"]}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--design", default=None, help="design file (default: the paper's)")
    parser.add_argument("--corner-hz", type=float, default=40.0, help="the filter's corner, Hz")
    parser.add_argument("--condition", type=int, default=6, help="the working condition simulated")
    parser.add_argument("--samples", type=int, default=None, help="control periods simulated (default: the whole run)")
    parser.add_argument("--drift", type=float, default=None,
                        help="drift of M, D, K certified (default: the design's; 0: the nominal loop only)")
    args = parser.parse_args()
    if args.corner_hz <= 0:
        print(f"--corner-hz must be > 0, got {args.corner_hz}", file=sys.stderr)
        return 2

    design = hexalign.load_design(args.design)
    controller = hexalign.synthesize(design).discrete
    lowpass = ForceLowPass(args.corner_hz, design.simulation.control_period)
    plain = loop_model(build_cell(design), controller)
    model = dataclasses.replace(plain, drive_blocks=(lowpass,))
    specs = run_specs(build_plan(design), [args.condition], 1)
    if args.samples is not None:
        specs = [dataclasses.replace(s, workpiece_path=s.workpiece_path[:args.samples],
                                     asynchrony=s.asynchrony[:args.samples]) for s in specs]
    ok = True
    for fidelity in ("rigid-drive", "multibody"):
        compiled = simulate(model, specs, fidelity, engine="compiled")
        virtual = simulate(model, specs, fidelity, engine="casadi")
        gap = max(float(np.abs(a.compensation - b.compensation).max()) for a, b in zip(compiled, virtual))
        with_filter = suppression(mean_abs_internal(compiled[0]), mean_abs_internal(compiled[1]))
        without = simulate(plain, specs, fidelity)
        bare = suppression(mean_abs_internal(without[0]), mean_abs_internal(without[1]))
        agree = gap <= 1e-12
        ok &= agree
        print(f"{fidelity}: engines {compiled[0].info['engine']} and {virtual[0].info['engine']} differ by "
              f"{gap:.1e} m in q_c ({'agree' if agree else 'DISAGREE'}); suppression of |F_in| per axis "
              f"with the {args.corner_hz:g} Hz filter {np.round(100 * with_filter, 1).tolist()} %, without "
              f"{np.round(100 * bare, 1).tolist()} %")
    for fidelity in ("multibody", "rigid-drive"):
        cert = hexalign.certify(design, controller, drift=args.drift, fidelity=fidelity, along=1, max_drift=False,
                                drive_blocks=(lowpass,))
        ok &= cert.certified
        print(f"certificate on {fidelity}: {cert.verdict}, decay rate {cert.decay_rate:.6f}"
              + (f" ({cert.reason})" if cert.reason else ""))
    print("OK" if ok else "NOT OK")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
