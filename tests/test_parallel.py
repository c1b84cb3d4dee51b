"""map_jobs: order kept, same results however the work is split, on processes and on Dask."""

from __future__ import annotations

import numpy as np
import pytest

from pinbarrier.errors import ConfigError
from pinbarrier.parallel import default_workers, map_jobs, trial_seeds


def _seeded_job(item: tuple[int, int]) -> tuple[int, float]:
    """A campaign-like job: everything random comes from the item's own seed."""
    index, seed = item
    return index, float(np.random.default_rng(seed).standard_normal(1000).sum())


def _square(x: int) -> int:
    return x * x


def _fails(x: int) -> int:
    if x == 3:
        raise ValueError(f"job {x} failed")
    return x


def _items(n: int = 13, seed: int = 42) -> list[tuple[int, int]]:
    return list(enumerate(trial_seeds(seed, n)))


def test_trial_seeds_depend_on_campaign_seed_and_index_only() -> None:
    a = trial_seeds(7, 10)
    assert a == trial_seeds(7, 10)
    assert trial_seeds(7, 4) == a[:4]  # a longer campaign extends, never reshuffles
    assert len(set(a)) == 10
    assert trial_seeds(8, 10) != a
    assert trial_seeds(7, 0) == []
    with pytest.raises(ConfigError):
        trial_seeds(7, -1)


@pytest.mark.parametrize(("workers", "chunksize"), [(1, 1), (2, 1), (2, 4), (2, 100)])
def test_processes_keep_order_and_results(workers: int, chunksize: int) -> None:
    expected = [_seeded_job(x) for x in _items()]
    assert map_jobs(_seeded_job, _items(), workers=workers, chunksize=chunksize) == expected


def test_serial_backend_and_empty_input() -> None:
    assert map_jobs(_square, range(5), backend="serial") == [0, 1, 4, 9, 16]
    assert map_jobs(_square, [], workers=2) == []
    assert map_jobs(_square, [], backend="dask") == []
    assert default_workers() >= 1


def test_bad_arguments_are_config_errors() -> None:
    with pytest.raises(ConfigError, match="backend"):
        map_jobs(_square, [1], backend="threads")
    with pytest.raises(ConfigError, match="workers"):
        map_jobs(_square, [1], workers=0)
    with pytest.raises(ConfigError, match="scheduler"):
        map_jobs(_square, [1], backend="processes", scheduler="tcp://127.0.0.1:1")


def test_job_errors_propagate() -> None:
    with pytest.raises(ValueError, match="job 3"):
        map_jobs(_fails, range(6), workers=2)


@pytest.mark.slow
def test_dask_local_cluster_gives_the_same_table_however_split() -> None:
    expected = [_seeded_job(x) for x in _items()]
    assert map_jobs(_seeded_job, _items(), workers=2, backend="dask") == expected
    assert map_jobs(_seeded_job, _items(), workers=1, chunksize=5, backend="dask") == expected


@pytest.mark.slow
def test_dask_scheduler_address_and_client() -> None:
    from distributed import Client, LocalCluster

    expected = [_seeded_job(x) for x in _items()]
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster:
        # an address, as for a cluster on other machines: backend "dask" is implied
        assert map_jobs(_seeded_job, _items(), scheduler=cluster.scheduler_address, chunksize=3) == expected
        with Client(cluster) as client:
            assert map_jobs(_seeded_job, _items(), scheduler=client) == expected
            assert map_jobs(lambda x: x + 1, [1, 2, 3], scheduler=client) == [2, 3, 4]  # cloudpickle: closures too
            with pytest.raises(ValueError, match="job 3"):
                map_jobs(_fails, range(6), scheduler=client)


def test_unreachable_scheduler_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="scheduler"):
        map_jobs(_square, [1, 2], scheduler="tcp://127.0.0.1:9", backend="dask", timeout=1.0)
