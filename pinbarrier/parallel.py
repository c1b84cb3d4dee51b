"""Running many independent jobs (campaign trials) over local cores or a Dask cluster.

:func:`map_jobs` keeps the order of its inputs and never shares state between jobs, so a job that
derives everything (its random generator included) from its own item gives the same result
however the work is split: the same table on 1 worker, 2 workers or a cluster. :func:`trial_seeds`
gives such per-item seeds: the seed of item ``i`` depends on the campaign seed and ``i`` only
(``numpy.random.SeedSequence(seed).spawn``), never on which worker runs it or in what order.

Backends:

* ``"processes"`` (default): a :class:`concurrent.futures.ProcessPoolExecutor` over ``workers``
  local processes (default: every core this process may use); ``workers=1`` runs in this process.
* ``"dask"``: a ``dask.distributed`` cluster. ``scheduler=None`` starts a ``LocalCluster`` of
  ``workers`` single-threaded worker processes for this call and closes it after;
  ``scheduler="tcp://host:8786"`` uses a running cluster (to go past one machine; the workers need
  pinbarrier installed); a ready ``distributed.Client`` is used as it is. Jobs are sent in chunks of
  ``chunksize`` items (one task each), which amortises the scheduler's per-task cost for short jobs.
* ``"serial"``: ``[fn(x) for x in items]`` in this process (debugging, profiling).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import Any, TypeVar

import numpy as np

from .errors import ConfigError

T = TypeVar("T")
R = TypeVar("R")

BACKENDS = ("processes", "dask", "serial")


def default_workers() -> int:
    """Local cores available to this process."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def trial_seeds(seed: int, n: int) -> list[int]:
    """``n`` independent 64-bit seeds from a campaign ``seed``; item ``i``'s depends on ``(seed, i)`` only."""
    if n < 0:
        raise ConfigError(f"number of seeds must be >= 0, got {n}")
    return [int(s.generate_state(1, np.uint64)[0]) for s in np.random.SeedSequence(seed).spawn(n)]


def map_jobs(
    fn: Callable[[T], R],
    items: Iterable[T],
    workers: int | None = None,
    chunksize: int = 1,
    *,
    backend: str | None = None,
    scheduler: Any = None,
    timeout: float = 30.0,
) -> list[R]:
    """``[fn(x) for x in items]``, in that order, over ``workers`` processes or a Dask cluster.

    Args:
        fn: the job; for ``"processes"`` a module-level (picklable) function, for Dask anything
            cloudpickle can send.
        items: one per job.
        workers: processes (``"processes"``) or LocalCluster workers (``"dask"`` without a
            scheduler); default every core available. Ignored for a given scheduler.
        chunksize: items per task sent to a worker (values below 1 mean 1).
        backend: ``"processes"``, ``"dask"`` or ``"serial"``; default ``"dask"`` when a scheduler
            is given, else ``"processes"``.
        scheduler: a scheduler address, a ``distributed.Client``, or None (see the module docstring).
        timeout: seconds to wait for a scheduler given by address.
    """
    jobs: Sequence[T] = list(items)
    chosen = backend if backend is not None else ("dask" if scheduler is not None else "processes")
    if chosen not in BACKENDS:
        raise ConfigError(f"backend must be one of {BACKENDS}, got {backend!r}")
    if scheduler is not None and chosen != "dask":
        raise ConfigError(f"a scheduler is for the 'dask' backend, not {chosen!r}")
    n = default_workers() if workers is None else int(workers)
    if n < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    chunk = max(1, int(chunksize))
    if chosen == "serial" or not jobs:
        return [fn(x) for x in jobs]
    if chosen == "dask":
        return _map_dask(fn, jobs, n, chunk, scheduler, timeout)
    if n == 1 or len(jobs) == 1:
        return [fn(x) for x in jobs]
    with ProcessPoolExecutor(max_workers=min(n, len(jobs))) as pool:
        return list(pool.map(fn, jobs, chunksize=chunk))


def _run_chunk(fn: Callable[[T], R], chunk: Sequence[T]) -> list[R]:
    return [fn(x) for x in chunk]


def _map_dask(
    fn: Callable[[T], R], jobs: Sequence[T], workers: int, chunksize: int, scheduler: Any, timeout: float
) -> list[R]:
    try:
        from distributed import Client, LocalCluster
    except ImportError as exc:  # an optional dependency: pinbarrier[campaign]
        raise ConfigError("the 'dask' backend needs dask[distributed]: pip install 'pinbarrier[campaign]'") from exc
    chunks = [jobs[i : i + chunksize] for i in range(0, len(jobs), chunksize)]

    def run(client: Any) -> list[R]:
        # pure=False: equal items are still separate jobs (no result sharing by hash).
        futures = client.map(_run_chunk, [fn] * len(chunks), chunks, pure=False)
        return [r for chunk in client.gather(futures) for r in chunk]

    if isinstance(scheduler, Client):
        return run(scheduler)
    if scheduler is not None:
        try:
            client = Client(scheduler, timeout=timeout)
        except OSError as exc:
            raise ConfigError(f"cannot reach the Dask scheduler at {scheduler!r}: {exc}") from exc
        with client:
            return run(client)
    with (
        LocalCluster(
            n_workers=min(workers, len(chunks)),
            threads_per_worker=1,  # jobs hold the GIL: one process per core
            processes=True,
            dashboard_address=":0",  # a free port: never collide with another cluster's 8787
        ) as cluster,
        Client(cluster) as client,
    ):
        return run(client)


__all__ = ["BACKENDS", "default_workers", "map_jobs", "trial_seeds"]
