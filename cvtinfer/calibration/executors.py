"""Where the jobs run: in-process, a local process pool, or a Dask cluster.

A library job is single-threaded (numba kernels, Qhull, segmentation), so a machine is used by
one worker process per core (:func:`default_workers`); each worker caps the thread pools of the
numerical libraries to one thread (:func:`limit_threads`), so that workers never oversubscribe the
cores (2 batch workers on 2 cores ran at 0.48x the speed of one without it, 1.84x with it,
``benchmarks/bench_batch.py``; ``benchmarks/sim_parallel.py`` measured a process pool against numba ``prange`` over an
ensemble of tissues: see ``benchmarks/results/sim/parallel.md``).
"""

from __future__ import annotations

import os
from typing import Any, Callable, Mapping

from cvtinfer.errors import LibraryError

__all__ = ["run_jobs", "default_workers", "limit_threads"]

#: environment of a worker: one thread for every numerical library that reads these
_ONE_THREAD = {name: "1" for name in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                                      "NUMBA_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")}


def default_workers() -> int:
    """Worker processes for a local build: one per core this process may run on (its CPU
    affinity, which a batch scheduler or ``taskset`` restricts), at least one."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)


def limit_threads() -> None:
    """Worker initialiser: single-threaded numerical libraries (the pool gives the parallelism)."""
    os.environ.update(_ONE_THREAD)
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn
        return
    threadpool_limits(1)


def run_jobs(jobs: list, workers: int, scheduler: Any, fn: Callable[[Any], Any], *,
             error: type[Exception] = LibraryError, key: Callable[[int, Any], str] | None = None):
    """Yield job results as they finish, from a process pool, a Dask cluster or in-process.

    Parameters
    ----------
    jobs : list
        Picklable job specs; ``fn(job)`` runs one.
    workers : int
        Local worker processes (1: in this process).
    scheduler : str or distributed.Client, optional
        A Dask scheduler address or client; overrides ``workers``.
    error : exception class
        Raised, in one line, when the scheduler cannot be reached or dask is missing
        (:class:`~cvtinfer.errors.LibraryError` for library builds, ``InputError`` for batches).
    key : callable, optional
        ``key(i, job)``: the job's Dask key (default: from its protocol and seeds).
    """
    if scheduler is not None:
        try:
            from distributed import Client, as_completed
        except ImportError:  # pragma: no cover - dask is a declared extra
            raise error("--scheduler needs dask[distributed]; install cvtinfer[dask]") from None
        if hasattr(scheduler, "submit"):
            client = scheduler
        else:
            try:
                client = Client(scheduler, timeout="20s")
            except (OSError, ValueError, TimeoutError) as exc:
                raise error(f"--scheduler {scheduler}: cannot connect to a Dask scheduler ({exc})") from None
        key = key or _dask_key
        try:
            client.run(limit_threads)  # the cluster's workers, like the pool's, run one thread each
            futures = [client.submit(fn, j, pure=False, key=key(i, j)) for i, j in enumerate(jobs)]
            for fut in as_completed(futures):
                yield fut.result()
        finally:
            if client is not scheduler:
                client.close()
        return
    if workers <= 1:
        for j in jobs:
            yield fn(j)
        return
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor, as_completed as cf_completed

    ctx = mp.get_context("forkserver" if "forkserver" in mp.get_all_start_methods() else "spawn")
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=limit_threads) as pool:
        futures = [pool.submit(fn, j) for j in jobs]
        try:
            for fut in cf_completed(futures):
                yield fut.result()
        except BaseException:
            for f in futures:
                f.cancel()
            raise


def _dask_key(i: int, job: Mapping[str, Any]) -> str:
    """A key unique to the job (its protocol and what its seeds derive from), for the cluster."""
    import hashlib
    import json

    what = {k: job[k] for k in ("protocol", "measure_seed", "key") if k in job}
    digest = hashlib.sha256(json.dumps(what, sort_keys=True, default=str).encode()).hexdigest()[:16]
    return f"cvtinfer-job-{i}-{digest}"
