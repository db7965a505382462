"""The sharded Monte Carlo study from Python: shards merged equal the single-process run
exactly (all but the wall-clock keys), also when Dask runs the shards on a LocalCluster of two
worker processes."""

import pytest

from steer import needle

TOTAL, SEED, SHARDS = 60, 1, 3


def without_timing(summary):
    return {k: v for k, v in summary.items() if k not in needle.TIMING_KEYS}


@pytest.fixture(scope="module")
def single():
    return needle.montecarlo(TOTAL, seed=SEED)


def test_shards_merged_in_process_equal_the_single_run(single):
    parts = [needle.montecarlo(TOTAL, seed=SEED, shard=(k, SHARDS)) for k in range(SHARDS)]
    merged = needle.merge(parts[::-1])
    assert merged["shards_merged"] == SHARDS and merged["shard"] is None
    expected = dict(without_timing(single), shards_merged=SHARDS)
    assert without_timing(merged) == expected


def test_dask_local_cluster_with_two_workers_reproduces_the_single_run(single):
    import dask.distributed as distributed  # installed by .ci/python: a missing peer fails
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        with distributed.Client(cluster) as client:
            futures = [client.submit(needle.montecarlo, TOTAL, SEED, (k, SHARDS), pure=False) for k in range(SHARDS)]
            parts = client.gather(futures)
            workers = {w for w in client.has_what().keys()}
    assert len(workers) == 2
    merged = needle.merge(parts)
    assert without_timing(merged) == dict(without_timing(single), shards_merged=SHARDS)
