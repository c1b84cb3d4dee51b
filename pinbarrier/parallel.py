"""Running many independent jobs (campaign trials) over local cores or a Dask cluster.

:func:`map_jobs` keeps the order of its inputs and never shares state between jobs, so a job that
derives everything (its random generator included) from its own item gives the same result
however the work is split: the same table on 1 worker, 2 workers or a cluster.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor
from typing import TypeVar

from .errors import ConfigError

T = TypeVar("T")
R = TypeVar("R")


def default_workers() -> int:
    """Local cores available to this process."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not on Linux
        return max(1, os.cpu_count() or 1)


def map_jobs(fn: Callable[[T], R], items: Iterable[T], workers: int | None = None, chunksize: int = 1) -> list[R]:
    """``[fn(x) for x in items]``, over ``workers`` local processes (default: all cores).

    ``fn`` must be picklable (a module-level function). ``workers=1`` runs in this process.
    """
    jobs: Sequence[T] = list(items)
    n = default_workers() if workers is None else int(workers)
    if n < 1:
        raise ConfigError(f"workers must be >= 1, got {workers}")
    if n == 1 or len(jobs) <= 1:
        return [fn(x) for x in jobs]
    with ProcessPoolExecutor(max_workers=n) as pool:
        return list(pool.map(fn, jobs, chunksize=max(1, chunksize)))


__all__ = ["default_workers", "map_jobs"]
