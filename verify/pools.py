"""The one way hexalign starts worker processes.

Every pool starts its workers by ``spawn``: a child forked from a process in which Clarabel's (or
a BLAS library's) threads have run inherits their locks in whatever state they were, and can
deadlock on its first solve or matrix product (it happened to the delay study). A spawned worker
imports hexalign afresh (about a second) and receives its arguments pickled, as a forked one of
:class:`concurrent.futures.ProcessPoolExecutor` does anyway.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor
from multiprocessing import get_context

__all__ = ["START_METHOD", "process_pool"]

START_METHOD = "spawn"


def process_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` (>= 1) processes started by :data:`START_METHOD`."""
    return ProcessPoolExecutor(max_workers=workers, mp_context=get_context(START_METHOD))
