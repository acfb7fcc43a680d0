"""The files of the result caches (controllers, certificates): their folder, the library versions in their
keys, and the write under a temporary name that leaves nothing half-written."""

from __future__ import annotations

import os
import tempfile
from importlib import metadata
from pathlib import Path
from typing import IO, Callable, Sequence

__all__ = ["cache_folder", "library_versions", "write_atomically"]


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
