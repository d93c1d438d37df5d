"""stitchsim.pool: job order, progress, in-process for one worker, errors, early stop."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from contextlib import closing

import pytest

from stitchsim.pool import (
    THREAD_VARIABLES,
    InlineExecutor,
    WorkerPool,
    available_cores,
    map_ordered,
    map_unordered,
    process_pool,
    threads_per_worker,
)
from tests.sweep_support import cli_env

psutil = pytest.importorskip("psutil")


def _square_after(job: tuple[int, float]) -> tuple[int, int]:
    value, sleep = job
    time.sleep(sleep)
    return value * value, os.getpid()


def _fail_on_two(value: int) -> int:
    if value == 2:
        raise ValueError("two")
    return value


def _threads(_: int) -> tuple[list[dict], dict[str, str | None]]:
    from threadpoolctl import threadpool_info

    from stitchsim.rkpm.linalg import available_backends

    available_backends()  # loads pypardiso's MKL, where installed

    return threadpool_info(), {k: os.environ.get(k) for k in THREAD_VARIABLES}


def _children() -> set[int]:
    return {p.pid for p in psutil.Process().children(recursive=True)
            if p.status() != psutil.STATUS_ZOMBIE}


def test_results_come_in_job_order_whatever_the_workers():
    jobs = [(i, 0.3 if i == 0 else 0.0) for i in range(5)]  # the first finishes last
    calls = []
    two = list(map_ordered(_square_after, jobs, workers=2,
                           progress=lambda *a: calls.append(a)))
    assert [r for r, _ in two] == [0, 1, 4, 9, 16]
    assert calls == [(k, 5, "") for k in range(1, 6)]
    assert os.getpid() not in {pid for _, pid in two}
    finished = [i for i, _ in map_unordered(_square_after, jobs, workers=2)]
    assert sorted(finished) == list(range(5)) and finished[-1] == 0
    one = list(map_ordered(_square_after, jobs, workers=1))
    assert [r for r, _ in one] == [r for r, _ in two]
    assert {pid for _, pid in one} == {os.getpid()}  # in this process, no pool
    assert list(map_ordered(_square_after, [], workers=2)) == []
    assert not _children()


def test_a_failing_job_raises_and_the_pool_is_gone():
    with pytest.raises(ValueError, match="two"):
        list(map_ordered(_fail_on_two, range(6), workers=2))
    assert not _children()
    with pytest.raises(ValueError, match="workers must be >= 1"):
        list(map_ordered(_fail_on_two, range(6), workers=0))


def test_closing_a_map_early_kills_the_running_workers():
    jobs = [(0, 0.0)] + [(i, 60.0) for i in range(1, 4)]
    start = time.monotonic()
    with closing(map_unordered(_square_after, jobs, workers=2)) as results:
        assert next(results)[0] == 0
        assert len(_children()) == 2
    assert time.monotonic() - start < 5 and not _children()


def test_process_pool_is_an_executor_that_caps_threads():
    with process_pool(2) as pool:
        assert isinstance(pool, WorkerPool) and pool.threads == threads_per_worker(2)
        reports = [f.result() for f in [pool.submit(_threads, i) for i in range(2)]]
    cap = max(1, available_cores() // 2)
    for threadpools, env in reports:
        assert threadpools and all(t["num_threads"] <= cap for t in threadpools), threadpools
        assert env == dict.fromkeys(THREAD_VARIABLES, str(cap))
    assert not _children()
    with process_pool(1) as pool:
        assert isinstance(pool, InlineExecutor)
        assert pool.submit(_square_after, (3, 0.0)).result() == (9, os.getpid())


def test_a_worker_without_pdeathsig_still_notices_its_parent_is_gone():
    # the fallback of other platforms: a thread watching os.getppid()
    code = ("import os, time; from stitchsim.pool import _watch_parent; "
            "_watch_parent(os.getppid() + 1, interval=0.05); time.sleep(30)")
    start = time.monotonic()
    done = subprocess.run([sys.executable, "-c", code], env=cli_env(), timeout=20)
    assert done.returncode == 1 and time.monotonic() - start < 10


def _mkl_threads(_: int) -> int:
    from threadpoolctl import threadpool_info

    return max(t["num_threads"] for t in threadpool_info() if t["user_api"] == "blas")


def test_threads_can_be_fixed_for_any_number_of_workers():
    # the same thread count per job whatever the workers: bitwise the same results
    here = _mkl_threads(0)
    assert list(map_ordered(_mkl_threads, range(2), workers=1, threads=1)) == [1, 1]
    assert list(map_ordered(_mkl_threads, range(2), workers=2, threads=1)) == [1, 1]
    with process_pool(1, threads=1) as pool:
        assert pool.submit(_mkl_threads, 0).result() == 1
    assert _mkl_threads(0) == here  # restored in this process
