"""Start-up of the `hexalign` command and of `import hexalign`, against `python -c "import numpy"`.

Run: ``.venv/bin/python benchmarks/cli.py [--repeats 15]``. Each figure is the median wall time of
whole processes, the commands alternated so that a drift of the machine's speed hits both.
"""

from __future__ import annotations

import argparse
import shutil
import statistics
import subprocess
import sys
import time
from pathlib import Path

from record import machine, record

PEER = [sys.executable, "-c", "import numpy"]


def _wall(cmd: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=15)
    parser.add_argument("--no-record", action="store_true")
    args = parser.parse_args()
    exe = shutil.which("hexalign", path=str(Path(sys.executable).parent)) or "hexalign"
    commands = {"`hexalign --help`": [exe, "--help"],
                "`python -c \"import hexalign\"`": [sys.executable, "-c", "import hexalign"],
                "`hexalign ik 0 0 0 0 0 0` (loads CasADi: a command that needs it)": [exe, "ik", "0", "0", "0", "0",
                                                                                       "0", "0"]}
    for cmd in [*commands.values(), PEER]:
        _wall(cmd)  # warm-up: page cache, compiled-function cache
    times: dict[str, list[float]] = {name: [] for name in commands}
    peer: list[float] = []
    for _ in range(args.repeats):
        for name, cmd in commands.items():
            times[name].append(_wall(cmd))
            peer.append(_wall(PEER))
    base = statistics.median(peer)
    rows = "\n".join(f"| {name} | {statistics.median(t) * 1e3:.0f} ms | {statistics.median(t) / base:.2f} |"
                     for name, t in times.items())
    body = f"""## Command start-up (benchmarks/cli.py)

`.venv/bin/python benchmarks/cli.py --repeats {args.repeats}` — {machine()}; medians of {args.repeats} whole
processes each, alternated with the peer `python -c "import numpy"` ({base * 1e3:.0f} ms).

| command | median wall | / peer |
|---|---|---|
{rows}

Target: `hexalign --help` <= 0.5 s (it was 1.6 s when every command imported CasADi, Pinocchio and cvxpy
at start-up); the commands import their stack when they run.
"""
    print(body)
    if not args.no_record:
        record("cli", body)


if __name__ == "__main__":
    main()
