"""The files of the result caches (controllers, certificates): their folder, the library versions in their
keys, and the write under a temporary name that leaves nothing half-written."""

from __future__ import annotations

import math
import os
import tempfile
from importlib import metadata
from pathlib import Path
from typing import IO, Callable, Sequence

__all__ = ["cache_folder", "library_versions", "prune_oldest", "size_limit", "write_atomically"]


def cache_folder(name: str) -> Path:
    """``$HEXALIGN_CACHE_DIR/name`` (default ``~/.cache/hexalign/name``)."""
    root = os.environ.get("HEXALIGN_CACHE_DIR") or Path.home() / ".cache" / "hexalign"
    return Path(root) / name


def library_versions(names: Sequence[str]) -> list[str]:
    """``name=version`` of each installed distribution (``name=absent`` when it is not installed)."""
    out = []
    for name in names:
        try:
            out.append(f"{name}={metadata.version(name)}")
        except metadata.PackageNotFoundError:
            out.append(f"{name}=absent")
    return out


def write_atomically(folder: Path, name: str, write: Callable[[IO[bytes]], None]) -> None:
    """``write(handle)`` into ``folder / name``, through a temporary file renamed when complete. A folder that
    cannot be written, or a ``write`` that fails with OSError, TypeError or ValueError, leaves nothing behind
    and raises nothing (a cache is an optimisation)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
        descriptor, part = tempfile.mkstemp(dir=folder, prefix=f".{name[:16]}.", suffix=".part")
    except OSError:
        return
    try:
        with os.fdopen(descriptor, "wb") as handle:
            write(handle)
        os.replace(part, folder / name)
    except (OSError, TypeError, ValueError):
        Path(part).unlink(missing_ok=True)


def size_limit(variable: str, default_mib: float) -> int:
    """The byte limit of a cache folder: ``$variable`` in MiB (a number > 0), else ``default_mib``. A value
    that is not a positive number is ignored (the default holds): a cache's size is not worth failing a
    command over."""
    try:
        mib = float(os.environ.get(variable, ""))
    except ValueError:
        mib = default_mib
    return int((mib if math.isfinite(mib) and mib > 0 else default_mib) * 2 ** 20)


def prune_oldest(folder: Path, limit: int, pattern: str = "*") -> None:
    """Delete the least recently used files matching ``pattern`` in ``folder`` (by modification time: a read
    that serves a file touches it) until their total size is at most ``limit`` bytes. Files that vanish or
    cannot be removed meanwhile (another process pruning) are skipped."""
    entries = []
    for path in folder.glob(pattern):
        try:
            stat = path.stat()
        except OSError:
            continue
        entries.append((stat.st_mtime, stat.st_size, path))
    total = sum(size for _, size, _ in entries)
    for _, size, path in sorted(entries, key=lambda e: e[0]):
        if total <= limit:
            break
        try:
            path.unlink()
        except OSError:
            continue
        total -= size
