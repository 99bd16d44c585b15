"""Local executors: one worker per core, each single-threaded."""

import os

from cvtinfer.calibration.executors import _dask_key, default_workers, run_jobs


def test_default_workers_is_every_core_we_may_use():
    n = default_workers()
    assert n >= 1
    if hasattr(os, "sched_getaffinity"):
        assert n == len(os.sched_getaffinity(0))


def test_pool_workers_run_numerical_libraries_single_threaded():
    # os.getenv is importable in any worker: each job asks the worker's environment
    got = sorted(run_jobs(["OMP_NUM_THREADS", "NUMBA_NUM_THREADS"], 2, None, os.getenv))
    assert got == ["1", "1"]


def test_in_process_jobs_keep_their_order():
    assert list(run_jobs([3, 1, 2], 1, None, lambda j: j * 10)) == [30, 10, 20]


def test_dask_keys_differ_between_jobs():
    jobs = [{"protocol": "abc", "measure_seed": s} for s in (1, 2)] + [{"protocol": "abc", "key": [4.0, 0]}]
    keys = {_dask_key(0, j) for j in jobs}
    assert len(keys) == 3
