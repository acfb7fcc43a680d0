"""Synthesis script: the paper's cell with another electric cylinder.

A user who fits a different cylinder writes its eq. (16) model into a copy of the design file, lets
hexalign validate it, synthesizes the per-leg H-infinity controller by LMI with the Riccati route as
cross-check, and keeps the discrete controller (python-control ``StateSpace``) for the drive.

Run: ``python examples/synthesis_other_actuator.py --wn 700 --zeta 0.8 --out my_cell.toml``
Exit code 1 when the two routes disagree or the sampled loop is not stable.
"""

from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

import numpy as np

import hexalign


def with_cylinder(text: str, wn: float, zeta: float) -> str:
    """The design text with G(s) = wn^2 / (s^2 + 2 zeta wn s + wn^2) in its [actuator] table."""
    values = {"a1_per_s": 2 * zeta * wn, "a2_per_s2": wn**2, "b0_per_s2": wn**2}
    for key, value in values.items():
        text, n = re.subn(rf"^{key} = .*$", f"{key} = {value:.6g}", text, count=1, flags=re.M)
        if n != 1:
            raise SystemExit(f"the design file has no '{key}' line to replace")
    return text


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--wn", type=float, default=700.0, help="cylinder natural frequency, rad/s")
    parser.add_argument("--zeta", type=float, default=0.8, help="cylinder damping ratio")
    parser.add_argument("--out", default="other_actuator.toml", help="design file to write")
    args = parser.parse_args()

    base = hexalign.load_design()
    path = Path(args.out)
    path.write_text(with_cylinder(Path(base.source).read_text(encoding="utf-8"), args.wn, args.zeta),
                    encoding="utf-8")
    design = hexalign.load_design(path)            # validated like any design file
    lmi = hexalign.synthesize(design, method="lmi")
    ric = hexalign.synthesize(design, method="riccati")
    gap = lmi.gamma_opt / ric.gamma_opt - 1
    poles = np.abs(np.linalg.eigvals(np.asarray(lmi.discrete.A)))
    print(f"cylinder wn {args.wn:g} rad/s, zeta {args.zeta:g}: gamma_opt LMI {lmi.gamma_opt:.6f}, "
          f"Riccati {ric.gamma_opt:.6f} (gap {gap:+.1e})")
    print(f"discrete controller: order {lmi.discrete.nstates}, dt {lmi.discrete.dt * 1e3:g} ms, "
          f"largest pole |z| {poles.max():.6f}; sampled loop: phase margin {lmi.sampled.phase_margin_deg:.1f} deg, "
          f"spectral radius {lmi.sampled.spectral_radius:.6f}; 10 mm step back in "
          f"{lmi.recovery_time * 1e3:.0f} ms")
    ok = abs(gap) < 1e-3 and lmi.sampled.spectral_radius < 1
    print("OK" if ok else "the routes disagree or the sampled loop is unstable")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
