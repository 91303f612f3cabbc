"""One executor interface for lab tests, calibration batches and pile runs.

Anything with ``submit(fn, *args) -> future`` and ``future.result()`` works: the local
process pool made here (the default), :class:`SerialExecutor` (in-process, for tests and
debugging), or a ``dask.distributed.Client`` for scale-out.
"""
from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import Future, ProcessPoolExecutor


class SerialExecutor:
    """Runs each task at once in this process; same interface as a pool."""

    def submit(self, fn, *args, **kwargs) -> Future:
        future: Future = Future()
        try:
            future.set_result(fn(*args, **kwargs))
        except BaseException as exc:  # handed to the caller through result()
            future.set_exception(exc)
        return future

    def shutdown(self, wait: bool = True) -> None:
        pass

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.shutdown()


#: processes a local pool has at least: one macro evaluation's tests (three biaxial, one
#: oedometer) then all start at once and the OS shares the cores between them. Three equal
#: silty-clay tests on two cores finish in 12.5 s this way, 15.4 s with two processes
#: (one process runs two tests back to back); see benchmarks/macro_evaluation.py.
MIN_POOL_WORKERS = 4


def default_workers() -> int:
    """Every core, and at least MIN_POOL_WORKERS processes."""
    return max(MIN_POOL_WORKERS, os.cpu_count() or 1)


def local_pool(workers: int | None = None) -> ProcessPoolExecutor:
    """A process pool of ``workers`` (default: :func:`default_workers`), each task on one
    numba thread.

    Uses the spawn start method: forking a process whose numba thread pool is running is
    not safe.
    """
    workers = default_workers() if workers is None else int(workers)
    if workers < 1:
        raise ValueError(f"workers = {workers} must be >= 1")
    return ProcessPoolExecutor(max_workers=workers,
                               mp_context=multiprocessing.get_context("spawn"))


def make_executor(workers: int | None = None, scheduler: str | None = None):
    """Serial for one worker, a Dask client when ``scheduler`` (address) is given, else a
    local process pool."""
    if scheduler:
        try:
            from dask.distributed import Client
        except ImportError as exc:  # pragma: no cover - depends on the install
            raise RuntimeError("a Dask scheduler was given but dask[distributed] is not "
                               "installed: pip install 'jackdem[dask]'") from exc
        return Client(scheduler)
    if workers == 1:
        return SerialExecutor()
    return local_pool(workers)
