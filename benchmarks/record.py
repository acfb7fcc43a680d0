"""Write one benchmark's section of BENCHMARKS.md (between its markers), leaving the others."""

from __future__ import annotations

import platform
import re
import sys
from datetime import datetime, timezone
from pathlib import Path

BENCHMARKS = Path(__file__).resolve().parent.parent / "BENCHMARKS.md"


def commit() -> str:
    """The checkout's short commit, with "+ uncommitted changes" when tracked files other than
    BENCHMARKS.md differ from it ("unknown commit" outside a git checkout)."""
    import subprocess

    root = BENCHMARKS.parent
    try:
        head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=root, capture_output=True,
                              text=True, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no", "--", ".",
                                ":!BENCHMARKS.md"], cwd=root, capture_output=True, text=True,
                               check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown commit"
    return f"commit {head}" + (" + uncommitted changes" if dirty else "")


def machine() -> str:
    import numpy as np

    return (f"{platform.machine()}, Python {sys.version.split()[0]}, numpy {np.__version__}, "
            f"{commit()}, {datetime.now(timezone.utc):%Y-%m-%d}")


def median_time(fn, repeats: int):
    """Median wall time (s) of ``repeats`` calls of ``fn`` and the last result."""
    import statistics
    import time

    times, out = [], None
    for _ in range(max(1, repeats)):
        start = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), out


def cli_json(*args: str) -> tuple[float, dict]:
    """Run ``hexalign <args> --json`` as a user does (a fresh process): its wall time (s) and its JSON."""
    import json
    import subprocess
    import time

    start = time.perf_counter()
    out = subprocess.run([sys.executable, "-m", "hexalign.cli", *args, "--json"], capture_output=True, text=True,
                         check=True)
    return time.perf_counter() - start, json.loads(out.stdout)


def record(section: str, body: str) -> None:
    """Replace (or append) the section ``section`` of BENCHMARKS.md with ``body``."""
    begin, end = f"<!-- {section}:begin -->", f"<!-- {section}:end -->"
    text = BENCHMARKS.read_text() if BENCHMARKS.exists() else "# Benchmarks\n\n"
    block = f"{begin}\n{body.strip()}\n{end}"
    pattern = re.compile(re.escape(begin) + ".*?" + re.escape(end), re.S)
    text = pattern.sub(lambda _: block, text) if pattern.search(text) else text.rstrip() + "\n\n" + block + "\n"
    tmp = BENCHMARKS.with_suffix(".md.tmp")
    tmp.write_text(text)
    tmp.replace(BENCHMARKS)
