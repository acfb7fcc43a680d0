"""Where independent tasks run: in this process, on local processes, on a Dask cluster.

The Monte-Carlo campaign (:mod:`verify.montecarlo`) and the design sweep (:mod:`verify.sweep`) hand
:func:`run_tasks` a pure task function and its argument tuples; each result is given to ``on_result``
in this process as soon as its task finishes (in finishing order on Dask, in submission order
locally), which is where the callers write it to their store. A killed run has therefore written
every result that finished before it died, and nothing else.

Three places: ``processes`` local processes (:func:`verify.pools.process_pool`, 1: this process), a
Dask ``LocalCluster`` of ``workers`` single-threaded worker processes, or the running Dask scheduler
at ``scheduler``.
"""

from __future__ import annotations

from typing import Any, Callable, Sequence

from ..models.errors import HexalignError
from .pools import process_pool

__all__ = ["SchedulingError", "run_tasks"]


class SchedulingError(HexalignError):
    """Tasks that cannot be placed: Dask missing, a scheduler that does not answer, bad counts."""


def _star(packed: tuple[Callable[..., Any], tuple[Any, ...]]) -> Any:
    fn, args = packed
    return fn(*args)


def run_tasks(fn: Callable[..., Any], jobs: Sequence[tuple[Any, ...]], on_result: Callable[[Any], None],
              processes: int = 1, workers: int | None = None, scheduler: str | None = None,
              error: type[HexalignError] = SchedulingError) -> None:
    """Run ``fn(*job)`` for every job and hand each result to ``on_result`` as it finishes.

    Parameters
    ----------
    fn : callable
        A module-level function (it is pickled to the workers), pure in its arguments.
    jobs : sequence of tuple
        The arguments of each task.
    on_result : callable
        Called in this process with each task's result.
    processes : int
        Local processes when neither ``workers`` nor ``scheduler`` is given (1: in this process).
    workers : int, optional
        Start a Dask ``LocalCluster`` of this many single-threaded worker processes (closed at the end).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:port``).
    error : type
        The error class raised for a missing Dask or a scheduler that does not answer (the caller's own).

    Raises
    ------
    error
        Dask is not installed, or no scheduler answers at ``scheduler``.
    """
    if not jobs:
        return
    if workers is not None and workers < 1:
        raise error(f"--workers must be >= 1, got {workers}")
    if workers or scheduler:
        try:
            from dask.distributed import Client, LocalCluster, as_completed  # noqa: PLC0415
        except ImportError:
            raise error("Dask is not installed: pip install 'hexalign[cluster]'") from None
        cluster = None
        try:
            if scheduler:
                try:
                    client = Client(scheduler, timeout="5s")
                except (OSError, TimeoutError) as exc:
                    raise error(f"--scheduler {scheduler}: no Dask scheduler answers there ({exc}); "
                                "check the address or start one") from None
            else:
                cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                       dashboard_address=None)
                client = Client(cluster)
            with client:
                futures = [client.submit(fn, *job, pure=False) for job in jobs]
                for future in as_completed(futures):
                    on_result(future.result())
        finally:
            if cluster is not None:
                cluster.close()
    elif processes <= 1:
        for job in jobs:
            on_result(fn(*job))
    else:
        with process_pool(processes) as pool:
            for result in pool.map(_star, [(fn, tuple(job)) for job in jobs]):
                on_result(result)
