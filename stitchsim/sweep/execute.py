"""Running a sweep: variants to workers, rows to the results file as they finish.

Two backends run the same module-level worker function (``worker.run_variant``) on the
same picklable task dicts:

* local: ``stitchsim.pool.map_unordered`` (``workers`` processes, threads capped per worker,
  workers that die with the sweep; one worker runs the variants in this process);
* Dask: ``distributed.Client(address)`` for a running cluster, or a ``LocalCluster``
  (``n_workers=workers``, ``threads_per_worker=1``, worker processes) for ``"local"``.
  Scheduling, worker management and the re-running of tasks whose worker died are Dask's
  (a task that kills ``distributed.scheduler.allowed-failures`` workers, 3 by default,
  comes back as ``KilledWorker``, which is recorded as that variant's failed row).

Variants are submitted longest first by planner (``PLANNER_COST``; the spec's order
otherwise) and rows are appended in completion order. A variant that fails inside the
worker is a row with ``status = "failed"``. If the backend itself breaks (a local worker
process dies, the Dask scheduler goes away, or a task raises outside the worker function,
e.g. stitchsim missing on a Dask worker), the sweep stops with ``SweepAborted``: the rows
written so far stay, and ``--resume`` continues. SIGTERM is handled like Ctrl-C
(``KeyboardInterrupt``): the pending variants are cancelled and the local workers killed at
once (the variants they were running write no row, so ``--resume`` runs them again).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from contextlib import closing, contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from stitchsim.errors import InputError, StitchsimError
from stitchsim.insertion.result import END_REASONS, count_ends
from stitchsim.pool import available_cores, map_unordered, sigterm_as_interrupt
from stitchsim.sweep.spec import SweepSpec, Variant
from stitchsim.sweep.table import ResultsFile
from stitchsim.sweep.worker import FEASIBILITY_COLUMNS, RESULT_COLUMNS, make_task, run_variant

#: Rough relative cost of a variant per planner, for the submission order (longest first).
PLANNER_COST = {"none": 1, "closed-loop": 3, "open-loop": 4, "iterative": 8}

#: How long to wait for a Dask scheduler before giving up (s).
DASK_CONNECT_TIMEOUT_S = 10


class SweepAborted(StitchsimError):
    """The execution backend broke; finished rows are kept (CLI exit 1, --resume continues)."""


def columns(spec: SweepSpec) -> tuple[str, ...]:
    """The results file's header for ``spec``.

    Args:
        spec: the sweep spec.

    Returns:
        "variant_id", the swept fields, "planner", ``RESULT_COLUMNS``, with feasibility
        ``FEASIBILITY_COLUMNS``, then "error".
    """
    extra = FEASIBILITY_COLUMNS if spec.feasibility else ()
    return ("variant_id", *spec.fields, "planner", *RESULT_COLUMNS, *extra, "error")


@dataclass
class SweepSummary:
    """What a sweep call did.

    Attributes:
        total: variants in the spec.
        skipped: variants already in the results file (resume).
        ok, failed: variants run now, by outcome.
        elapsed_s: wall time of the run, from starting the workers to the last row (s).
        insertion_time_s: sum of the insertions' own ``wall_time_s`` of the rows run now (s).
        task_time_s: sum of the worker calls' ``task_time_s`` of the rows run now (s).
        workers: worker processes used (0 if nothing ran; None: a remote Dask cluster).
        failures: (variant, error message) of the variants that failed now.
        ends: how the insertions run now ended (``count_ends``: exits, tears, left-tissue
            ends, exits not reached and numerical failures apart; a row that failed before
            its insertion, with no ``end_reason``, is in none of them).
        foreign_rows: rows in the file that are not variants of this spec (resume).
        dropped_partial: a partial last line was cut off the file before resuming.
    """

    total: int
    skipped: int = 0
    ok: int = 0
    failed: int = 0
    elapsed_s: float = 0.0
    insertion_time_s: float = 0.0
    task_time_s: float = 0.0
    workers: int | None = 0
    failures: list[tuple[Variant, str]] = field(default_factory=list)
    ends: dict[str, int] = field(default_factory=lambda: count_ends(()))
    foreign_rows: int = 0
    dropped_partial: bool = False

    @property
    def ran(self) -> int:
        """Variants run now (ok + failed)."""
        return self.ok + self.failed

    @property
    def rate_per_min(self) -> float:
        """Variants finished per minute of this run."""
        return 60.0 * self.ran / self.elapsed_s if self.elapsed_s > 0 else 0.0


def default_workers() -> int:
    """Worker processes by default: the cores this process may use."""
    return available_cores()


# ------------------------------------------------------------------ backends
# A backend turns the tasks into ``(task index, row)`` pairs as the variants finish; any
# exception it raises means the backend broke (the sweep stops with SweepAborted).
Rows = Iterator[tuple[int, dict[str, Any]]]


def _local_rows(tasks: list[dict[str, Any]], workers: int) -> Rows:
    """The local backend: ``stitchsim.pool`` (in this process for one worker)."""
    return map_unordered(run_variant, tasks, workers)


def _dask_rows(client, tasks: list[dict[str, Any]]) -> Rows:
    """The Dask backend; a ``KilledWorker`` is that variant's failed row."""
    from distributed import KilledWorker, as_completed

    # The key names the variant; run_variant is deterministic, so a scheduler that already
    # holds this key (another client, same variant) may hand back its result.
    futures = {client.submit(run_variant, task, key=f"stitchsim-sweep-{task['variant_id']}"):
               index for index, task in enumerate(tasks)}
    try:
        for future in as_completed(futures):
            try:
                row = future.result()
            except KilledWorker as exc:
                row = {"status": "failed", "error": f"{type(exc).__name__}: {exc}"}
            yield futures[future], row
    finally:
        client.cancel(list(futures))


@contextmanager
def _dask_client(address: str, workers: int | None) -> Iterator[tuple[Any, int | None]]:
    """``(client, workers)`` for a LocalCluster (``address == "local"``) or a scheduler."""
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise InputError("run_sweep", "dask",
                         "needs dask.distributed: pip install 'stitchsim[dask]'") from None
    import logging

    if address == "local":
        n = workers or default_workers()
        with LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                          dashboard_address=None, silence_logs=logging.ERROR) as cluster, \
                Client(cluster) as client:
            yield client, n
        return
    _probe_scheduler(address)
    try:
        client = Client(address, timeout=DASK_CONNECT_TIMEOUT_S)
    except (OSError, TimeoutError, ValueError) as exc:
        raise InputError("run_sweep", "dask", f"cannot connect to {address}: "
                         f"{_one_line(exc)}") from None
    try:
        with _quiet_dask_logs():
            yield client, None
    finally:
        with _quiet_dask_logs():
            client.close()


def _one_line(exc: BaseException) -> str:
    """``exc``'s message on one line (Dask's span several)."""
    return " ".join(str(exc).split()) or type(exc).__name__


def _probe_scheduler(address: str) -> None:
    """InputError unless a Dask scheduler at ``address`` answers an identity call within
    ``DASK_CONNECT_TIMEOUT_S``: the client's connect timeout does not bound distributed's
    handshake, so a port that accepts but never answers would hang the sweep."""
    import asyncio

    from distributed.core import rpc

    async def identity() -> Any:
        remote = rpc(address, timeout=DASK_CONNECT_TIMEOUT_S)
        try:
            return await remote.identity()
        finally:
            await remote.close_rpc()

    try:
        with _quiet_dask_logs():
            asyncio.run(asyncio.wait_for(identity(), DASK_CONNECT_TIMEOUT_S))
    except TimeoutError:
        raise InputError("run_sweep", "dask", f"no answer from a Dask scheduler at {address} "
                         f"within {DASK_CONNECT_TIMEOUT_S} s (something accepts connections "
                         "there but does not answer)") from None
    except (OSError, ValueError, TypeError) as exc:
        raise InputError("run_sweep", "dask", f"cannot connect to {address}: "
                         f"{_one_line(exc)}") from None


#: Loggers that print Dask's reconnection attempts and tracebacks when a scheduler goes
#: away; the sweep says what happened in one line instead.
DASK_LOGGERS = ("distributed", "tornado", "asyncio")


@contextmanager
def _quiet_dask_logs() -> Iterator[None]:
    """Within the block, Dask's (and its event loop's) log messages below CRITICAL are
    dropped; the levels are restored afterwards."""
    import logging

    names = set(DASK_LOGGERS) | {  # Dask sets the levels of its modules' loggers itself
        name for name in logging.root.manager.loggerDict
        if any(name.startswith(prefix + ".") for prefix in DASK_LOGGERS)}
    loggers = [logging.getLogger(name) for name in sorted(names)]
    levels = [logger.level for logger in loggers]
    for logger in loggers:
        logger.setLevel(logging.CRITICAL)
    try:
        yield
    finally:
        for logger, level in zip(loggers, levels, strict=True):
            logger.setLevel(level)


# --------------------------------------------------------------------- sweep
def run_sweep(spec: SweepSpec, out: str | Path, workers: int | None = None,
              dask: str | None = None, resume: bool = False,
              progress: Callable[[int, int, str], None] | None = None) -> SweepSummary:
    """Run every variant of ``spec`` not yet in ``out``, appending one row per variant.

    Args:
        spec: a validated sweep spec.
        out: the results CSV; it must not exist unless ``resume``.
        workers: worker processes (local pool or ``dask="local"``); default: the cores.
        dask: None for the local process pool, ``"local"`` for a Dask LocalCluster, or a
            scheduler address such as ``"tcp://host:8786"``.
        resume: continue ``out``: skip variants whose ``variant_id`` is in it.
        progress: ``progress(done, total, message)`` after each finished variant.

    Returns:
        The ``SweepSummary`` of this call (a failing variant is a failed row, not an
        exception).

    Raises:
        InputError: bad arguments, an unusable ``out``, an unreachable scheduler.
        SweepAborted: the backend broke (the rows so far are kept).
        KeyboardInterrupt: Ctrl-C or SIGTERM (pending variants cancelled, local workers
            killed; the rows so far are kept).
    """
    if workers is not None and workers < 1:
        raise InputError("run_sweep", "workers", f"must be >= 1, got {workers}")
    if dask not in (None, "local") and workers is not None:
        raise InputError("run_sweep", "workers", "not used with a Dask scheduler address (the "
                         "cluster has its own workers)")
    summary = SweepSummary(total=len(spec.variants))
    with ResultsFile.open(out, columns(spec), resume) as results:
        ids = {v.variant_id for v in spec.variants}
        summary.foreign_rows = len(results.finished - ids)
        summary.dropped_partial = results.dropped_partial
        todo = [v for v in spec.variants if v.variant_id not in results.finished]
        # Planned variants first (stable otherwise): they take several times longer than unplanned
        # ones, and starting the long tasks first keeps workers from idling at the end.
        todo.sort(key=lambda v: PLANNER_COST.get(v.planner, 1), reverse=True)
        summary.skipped = summary.total - len(todo)
        if not todo:
            return summary
        n = min(workers or default_workers(), len(todo))
        tasks = [make_task(v.variant_id, v.scenario, v.planner, spec.feasibility, spec.source)
                 for v in todo]
        start = time.perf_counter()
        try:
            with sigterm_as_interrupt():
                if dask is None:
                    summary.workers = n
                    _run(todo, _local_rows(tasks, n), results, summary, start, progress)
                else:
                    with _dask_client(dask, n if dask == "local" else None) as (client, w):
                        summary.workers = w
                        _run(todo, _dask_rows(client, tasks), results, summary, start,
                             progress)
        except BaseException:
            results.discard_if_unused()  # e.g. an unreachable scheduler: no empty file left
            raise
    return summary


def _run(todo: list[Variant], rows: Rows, results: ResultsFile, summary: SweepSummary,
         start: float, progress: Callable[[int, int, str], None] | None) -> None:
    """Append each finished variant's row; a broken backend raises SweepAborted."""
    with closing(rows):  # however this ends, the backend stops its workers
        while True:
            try:
                index, row = next(rows)
            except StopIteration:
                return
            except Exception as exc:
                left = len(todo) - summary.ran
                raise SweepAborted(f"the workers stopped ({type(exc).__name__}: "
                                   f"{_one_line(exc)}); "
                                   f"{left} variants not run; the {summary.ran} finished "
                                   f"ones are in {results.path}: rerun with --resume"
                                   ) from None
            variant = todo[index]
            row.update(variant_id=variant.variant_id, planner=variant.planner,
                       **variant.axis_values)
            results.append(row)
            if row.get("end_reason") in END_REASONS:
                summary.ends[row["end_reason"]] += 1
            if row["status"] == "ok":
                summary.ok += 1
            else:
                summary.failed += 1
                summary.failures.append((variant, row.get("error") or ""))
            summary.insertion_time_s += row.get("wall_time_s") or 0.0
            summary.task_time_s += row.get("task_time_s") or 0.0
            summary.elapsed_s = time.perf_counter() - start
            if progress is not None:
                left = len(todo) - summary.ran
                progress(summary.ran, len(todo), f"ok {summary.ok}, failed {summary.failed}, "
                         f"left {left}, {summary.rate_per_min:.1f} variants/min")
