"""Certificate report for changed admittance gains.

A user who wants a softer or stiffer secondary scales the design's M, D, K, asks hexalign for the
LMI certificates of the loop with those gains (nominal, robust to the design's drift, passivity, at
poses along every motion) and files a Markdown report that says what was proved and for which plant.

Run: ``python examples/certificate_report.py --damping 0.5 --out certificate.md``
Exit code 0 when certified, 1 when not (the report says why).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from pathlib import Path

import hexalign
from hexalign.synthesis.admittance import AdmittanceGains


def report(title: str, cert: "hexalign.CertificationResult") -> str:
    lines = [f"# {title}", "", f"**{'Certified' if cert.certified else 'NOT certified'}**"
             + (f": {cert.reason}" if cert.reason else ""), "", f"Plant covered: {cert.covers}.", "",
             "| certificate | verdict | decay rate | claim |", "|---|---|---|---|"]
    for c in (cert.nominal, cert.robust, cert.passivity):
        rate = f"{c.decay_rate:.6f}" if c.decay_rate else "-"
        lines.append(f"| {c.kind} | {'yes' if c.certified else 'no'} | {rate} | {c.claim} |")
    ok = sum(v.certified for v in cert.along_motion)
    lines += ["", f"Along the motions: {ok} of {len(cert.along_motion)} poses certified at drift {cert.drift:g}."]
    if cert.max_drift is not None:
        lines.append(f"Largest drift certified at home: {cert.max_drift:.3f}.")
    return "\n".join(lines) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--design", default=None, help="design file (default: the paper's)")
    for name in ("mass", "damping", "stiffness"):
        parser.add_argument(f"--{name}", type=float, default=1.0, help=f"factor on the design's {name}")
    parser.add_argument("--along", type=int, default=3, help="poses per motion")
    parser.add_argument("--out", default="certificate.md")
    args = parser.parse_args()

    design = hexalign.load_design(args.design)
    a = design.admittance
    gains = AdmittanceGains(a.mass * args.mass, a.damping * args.damping, a.stiffness * args.stiffness)
    controller = hexalign.synthesize(design).discrete
    cert = hexalign.certify(design, controller, gains=gains, along=args.along)
    text = report(f"Certificates of {design.name} with M x{args.mass:g}, D x{args.damping:g}, K x{args.stiffness:g}",
                  cert)
    out = Path(args.out)
    fd, tmp = tempfile.mkstemp(dir=out.parent if str(out.parent) else ".", suffix=".tmp")
    with os.fdopen(fd, "w", encoding="utf-8") as handle:   # written whole, then renamed
        handle.write(text)
    os.replace(tmp, out)
    print(f"{'certified' if cert.certified else 'NOT certified'}; report in {out}")
    return 0 if cert.certified else 1


if __name__ == "__main__":
    sys.exit(main())
