"""Where the jobs run: in-process, a local process pool, or a Dask cluster."""

from __future__ import annotations

from typing import Any, Callable, Mapping

from cvtinfer.errors import LibraryError

__all__ = ["run_jobs"]


def run_jobs(jobs: list[dict], workers: int, scheduler: str | None,
                   fn: Callable[[Mapping[str, Any]], dict]):
    """Yield job results as they finish, from a process pool, a Dask cluster or in-process."""
    if scheduler is not None:
        try:
            from distributed import Client, as_completed
        except ImportError:  # pragma: no cover - dask is a declared extra
            raise LibraryError("--scheduler needs dask[distributed]; install cvtinfer[dask]") from None
        if hasattr(scheduler, "submit"):
            client = scheduler
        else:
            try:
                client = Client(scheduler, timeout="20s")
            except (OSError, ValueError, TimeoutError) as exc:
                raise LibraryError(f"--scheduler {scheduler}: cannot connect to a Dask scheduler ({exc})") from None
        try:
            futures = [client.submit(fn, j, pure=False, key=f"cvtinfer-job-{i}-{j['protocol']}-{j['measure_seed']}")
                       for i, j in enumerate(jobs)]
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
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
        futures = [pool.submit(fn, j) for j in jobs]
        try:
            for fut in cf_completed(futures):
                yield fut.result()
        except BaseException:
            for f in futures:
                f.cancel()
            raise
