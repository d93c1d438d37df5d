"""One process pool for every study (sweeps, robustness, Table 1, Table 2, ...).

Three calls; ``fn`` must be a module-level function (it is pickled by name), ``jobs`` any
iterable of picklable arguments, ``workers`` the processes (default: the cores this process
may use, at most one per job)::

    map_ordered(fn, jobs, workers=None, progress=None, threads=None)
        -> iterator of results, in job order
    map_unordered(fn, jobs, workers=None, progress=None, threads=None)
        -> iterator of (index, result), in completion order
    with process_pool(workers, threads=None) as pool: ...
        -> a ProcessPoolExecutor (submit, map; concurrent.futures.as_completed)

``progress(done, total, "")`` is called after each finished job. ``workers == 1`` runs the
jobs in this process, one after the other (no pool). Which worker runs a job never changes
its result, but the BLAS/PARDISO thread count can, at round-off (each thread count is
reproducible on its own). The map functions therefore run every job on one thread by
default (``threads=1``): bitwise the same results for any ``workers``; ``threads=None``
gives each worker cores // workers.
Example::

    from stitchsim.pool import map_ordered
    results = list(map_ordered(_run_sample, jobs, workers, progress))

What every worker process does (the initializer, before its first job):

* caps its threads at ``threads`` (default ``threads_per_worker(workers)`` =
  max(1, cores // workers)), so that two workers on two cores never run two MKL or
  OpenBLAS threads each (oversubscribed cores slow every run down): it sets
  ``OMP_NUM_THREADS``, ``MKL_NUM_THREADS`` and ``OPENBLAS_NUM_THREADS`` (read by the
  libraries it loads later, e.g. pypardiso's MKL) and limits those already loaded with
  ``threadpoolctl``;
* dies with its parent: ``prctl(PR_SET_PDEATHSIG, SIGKILL)`` on Linux (the kernel kills it
  when the thread that started it ends, so use a pool from the thread that created it),
  a thread polling ``os.getppid()`` elsewhere. A parent killed with SIGKILL leaves no
  worker holding its files or locks;
* ignores SIGINT: Ctrl-C reaches the whole process group, and the parent decides.

The parent: within ``process_pool`` and the map calls (and in every ``stitchsim`` command:
``cli.main``), SIGTERM raises ``KeyboardInterrupt``
(main thread only; the previous handler is restored afterwards). Leaving ``process_pool``
by any exception (Ctrl-C, SIGTERM, a job's error, closing a map iterator early) cancels the
pending jobs and kills the running workers at once, without waiting for their jobs; a
normal exit waits for the submitted jobs. A job's exception is raised by the map calls
(the pool is then torn down). Iterate the map calls to the end, or close them
(``contextlib.closing``), so that an exception outside them still stops the workers.
Linux starts workers with ``fork`` (cheap, the parent's imports are inherited), other
platforms with their default.
"""

from __future__ import annotations

import ctypes
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from concurrent.futures import Executor, Future, ProcessPoolExecutor, as_completed
from contextlib import closing, contextmanager
from typing import Any, TypeVar

from threadpoolctl import threadpool_limits

__all__ = ["THREAD_VARIABLES", "InlineExecutor", "WorkerPool", "available_cores",
           "map_ordered", "map_unordered", "pool_size", "process_pool", "sigterm_as_interrupt",
           "threads_per_worker"]

J = TypeVar("J")
R = TypeVar("R")
Progress = Callable[[int, int, str], None]

#: Environment variables that set the thread count of OpenMP, MKL and OpenBLAS.
THREAD_VARIABLES = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")
#: How often a worker without PR_SET_PDEATHSIG checks that its parent is alive (s).
PARENT_POLL_S = 0.5
#: How long to wait for killed workers to be reaped (s).
KILL_WAIT_S = 5.0
_PR_SET_PDEATHSIG = 1


def available_cores() -> int:
    """The cores this process may use (its CPU affinity where the platform has one), >= 1."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return max(1, os.cpu_count() or 1)  # pragma: no cover


def threads_per_worker(workers: int) -> int:
    """BLAS/OpenMP threads each of ``workers`` processes may run: max(1, cores // workers)."""
    return max(1, available_cores() // max(1, workers))


def pool_size(workers: int | None, jobs: int) -> int:
    """Worker processes for ``jobs`` jobs: ``workers`` (default: the cores), at most ``jobs``.

    Args:
        workers: the processes asked for (None: the cores).
        jobs: the number of jobs.

    Returns:
        The pool size, >= 1.

    Raises:
        ValueError: ``workers`` < 1.
    """
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    return max(1, min(workers or available_cores(), jobs))


# ---------------------------------------------------------------- the worker side
def _watch_parent(parent_pid: int, interval: float = PARENT_POLL_S) -> threading.Thread:
    """Start a daemon thread that ends this process once its parent is no longer
    ``parent_pid`` (an orphan is re-parented, so ``os.getppid()`` changes)."""

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(interval)
        os._exit(1)

    thread = threading.Thread(target=watch, name="stitchsim-parent-watch", daemon=True)
    thread.start()
    return thread


def _die_with_parent(parent_pid: int) -> None:
    """Make the kernel SIGKILL this process when its parent ends (Linux), else poll."""
    if sys.platform.startswith("linux"):
        try:
            libc = ctypes.CDLL(None, use_errno=True)
            if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0) == 0:
                if os.getppid() != parent_pid:  # the parent died before prctl
                    os._exit(1)
                return
        except (OSError, AttributeError):  # pragma: no cover - no prctl in this libc
            pass
    _watch_parent(parent_pid)  # pragma: no cover - other platforms


def _init_worker(parent_pid: int, threads: int) -> None:
    """The pool's initializer: signals, parent death, thread caps."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # fork copies the parent's handler
    _die_with_parent(parent_pid)
    for name in THREAD_VARIABLES:
        os.environ[name] = str(threads)
    threadpool_limits(limits=threads)


# ---------------------------------------------------------------- the parent side
class WorkerPool(ProcessPoolExecutor):
    """A ``ProcessPoolExecutor`` of ``workers`` processes initialised as described in the
    module docstring (``threads`` each, default cores // workers), with ``kill_workers()``.

    Args:
        workers: the worker processes.
        threads: BLAS/OpenMP threads per worker (None: ``threads_per_worker(workers)``).
    """

    def __init__(self, workers: int, threads: int | None = None):
        self.workers = workers
        self.threads = threads or threads_per_worker(workers)
        method = "fork" if sys.platform.startswith("linux") else None
        super().__init__(max_workers=workers, mp_context=multiprocessing.get_context(method),
                         initializer=_init_worker, initargs=(os.getpid(), self.threads))

    def kill_workers(self) -> None:
        """Cancel the pending jobs and SIGKILL the workers now; their running jobs are
        abandoned (their futures fail with ``BrokenProcessPool``)."""
        processes = list((self._processes or {}).values())
        manager = self._executor_manager_thread
        self.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            try:
                process.kill()
            except (ProcessLookupError, ValueError):  # already gone, or closed
                pass
        deadline = time.monotonic() + KILL_WAIT_S
        for process in processes:
            process.join(max(0.0, deadline - time.monotonic()))
        if manager is not None:
            manager.join(max(0.0, deadline - time.monotonic()))


class InlineExecutor(Executor):
    """An executor without processes: ``submit`` runs the job at once, in this process
    (within ``threadpool_limits(threads)`` if ``threads`` is given).

    Args:
        threads: BLAS/OpenMP threads for the jobs (None: no limit).
    """

    workers = 1

    def __init__(self, threads: int | None = None):
        self.threads = threads

    def submit(self, fn: Callable[..., R], /, *args: Any, **kwargs: Any) -> Future[R]:
        """Run ``fn(*args, **kwargs)`` now; a done ``Future`` holds its result or exception."""
        future: Future[R] = Future()
        try:
            with _limited(self.threads):
                future.set_result(fn(*args, **kwargs))
        except Exception as exc:
            future.set_exception(exc)
        return future

    def kill_workers(self) -> None:
        """Nothing to kill."""


@contextmanager
def _limited(threads: int | None) -> Iterator[None]:
    """BLAS/OpenMP threads limited to ``threads`` within the block (no limit for None)."""
    if threads is None:
        yield
        return
    with threadpool_limits(limits=threads):
        yield


@contextmanager
def sigterm_as_interrupt() -> Iterator[None]:
    """Within the block, SIGTERM raises KeyboardInterrupt (main thread only)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum, frame):
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def process_pool(workers: int | None = None, threads: int | None = None
                 ) -> Iterator[WorkerPool | InlineExecutor]:
    """A pool of ``workers`` processes (default: the cores) of ``threads`` threads each, or
    an ``InlineExecutor`` for one; an exception out of the block kills the workers at once
    (see the module docstring).

    Args:
        workers: the processes (None: the cores).
        threads: BLAS/OpenMP threads per worker (None: cores // workers; with one worker
            no limit).

    Yields:
        The ``WorkerPool`` or ``InlineExecutor``.

    Raises:
        ValueError: ``workers`` < 1.
    """
    if workers is not None and workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    n = workers or available_cores()
    pool: WorkerPool | InlineExecutor = (InlineExecutor(threads) if n == 1
                                         else WorkerPool(n, threads))
    try:
        with sigterm_as_interrupt():
            yield pool
    except BaseException:
        pool.kill_workers()
        raise
    pool.shutdown(wait=True)


def map_unordered(fn: Callable[[J], R], jobs: Iterable[J], workers: int | None = None,
                  progress: Progress | None = None, threads: int | None = 1
                  ) -> Iterator[tuple[int, R]]:
    """``(index, fn(job))`` for every job, as they finish (in job order with one worker);
    ``threads`` per job: default one, whatever the workers and the jobs, so that a study's
    results are bitwise the same for any ``workers`` (MKL's PARDISO rounds differently on
    one thread and on two); None: cores // workers (all cores, uncapped, with one worker).

    Args:
        fn: a module-level function of one job (pickled by name).
        jobs: the jobs, picklable.
        workers: the processes (None: the cores; at most one per job).
        progress: called as ``progress(done, total, "")`` after each finished job.
        threads: BLAS/OpenMP threads per job, as above.

    Yields:
        (job index, result), in completion order.

    Raises:
        ValueError: ``workers`` < 1.
        Exception: a job's own exception, re-raised (the pool is then torn down).
    """
    jobs = list(jobs)
    total = len(jobs)
    if not jobs:
        return
    n = pool_size(workers, total)
    with sigterm_as_interrupt():
        if n == 1:
            for index, job in enumerate(jobs):
                with _limited(threads):
                    result = fn(job)
                if progress is not None:
                    progress(index + 1, total, "")
                yield index, result
            return
        with process_pool(n, threads) as pool:
            futures = {pool.submit(fn, job): index for index, job in enumerate(jobs)}
            for done, future in enumerate(as_completed(futures), start=1):
                result = future.result()
                if progress is not None:
                    progress(done, total, "")
                yield futures[future], result


def map_ordered(fn: Callable[[J], R], jobs: Iterable[J], workers: int | None = None,
                progress: Progress | None = None, threads: int | None = 1) -> Iterator[R]:
    """``fn(job)`` for every job, in job order (each as soon as it and those before it are
    done); ``progress`` counts finished jobs.

    Args:
        fn: a module-level function of one job (pickled by name).
        jobs: the jobs, picklable.
        workers: the processes (None: the cores; at most one per job).
        progress: called as ``progress(done, total, "")`` after each finished job.
        threads: BLAS/OpenMP threads per job (``map_unordered``).

    Yields:
        The results, in job order.

    Raises:
        ValueError: ``workers`` < 1.
        Exception: a job's own exception, re-raised (the pool is then torn down).
    """
    ready: dict[int, R] = {}
    following = 0
    with closing(map_unordered(fn, jobs, workers, progress, threads)) as results:
        for index, result in results:
            ready[index] = result
            while following in ready:
                yield ready.pop(following)
                following += 1
