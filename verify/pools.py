"""The one way hexalign starts worker processes.

Every pool starts its workers by ``spawn``: a child forked from a process in which Clarabel's (or
a BLAS library's) threads have run inherits their locks in whatever state they were, and can
deadlock on its first solve or matrix product (it happened to the delay study). A spawned worker
imports hexalign afresh (about a second) and receives its arguments pickled, as a forked one of
:class:`concurrent.futures.ProcessPoolExecutor` does anyway.
"""

from __future__ import annotations

from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor
from multiprocessing import get_context
from typing import Any, Callable, Iterator, Sequence

__all__ = ["START_METHOD", "process_pool", "threads_after_first"]

START_METHOD = "spawn"


def process_pool(workers: int) -> ProcessPoolExecutor:
    """A pool of ``workers`` (>= 1) processes started by :data:`START_METHOD`."""
    return ProcessPoolExecutor(max_workers=workers, mp_context=get_context(START_METHOD))


def threads_after_first(fn: Callable[[Any], Any], jobs: Sequence[Any], threads: int) -> Iterator[Any]:
    """``fn(job)`` of every job, yielded in the jobs' order: the first in the calling thread, the others
    on ``threads`` threads once it has returned.

    For work whose heavy part runs in C without the GIL (the compiled chain) while its set-up keeps
    caches in plain dicts (period maps, FK functions): the first job builds them alone, so no two
    threads build one at once; the other jobs find them built.
    """
    if not jobs:
        return
    yield fn(jobs[0])
    if len(jobs) > 1:
        with ThreadPoolExecutor(max_workers=max(1, threads)) as pool:
            yield from pool.map(fn, jobs[1:])
