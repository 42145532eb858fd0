"""Run many jobs on an engine, saving each record as it lands.

Engines: ``serial`` (in this process; debugging and tiny sets), ``process`` (a local
``concurrent.futures.ProcessPoolExecutor``, the default) and ``dask`` (an existing Dask distributed
scheduler at ``--scheduler ADDRESS``: the same jobs on many machines). Whatever the engine, records are
written by this (the submitting) process only, so workers need no access to the results directory and
a run interrupted at any point resumes by skipping the keys already stored.
"""

from __future__ import annotations

import concurrent.futures
import multiprocessing
import os
import sys
import time
import traceback
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from squeeze_onboard.errors import SqueezeError
from squeeze_onboard.evaluation.jobs import FlightJob, FlightRecord
from squeeze_onboard.evaluation.store import ResultStore

Backend = Literal["serial", "process", "dask"]
BACKENDS: tuple[str, ...] = ("serial", "process", "dask")
ExecuteFn = Callable[[FlightJob, str], FlightRecord]
# Dask's own default: long enough for a scheduler across a LAN, short enough to fail fast on a typo.
DASK_CONNECT_TIMEOUT_S = 10.0


class EngineError(SqueezeError, RuntimeError):
    """The execution engine could not be started (bad scheduler address, no workers...)."""


@dataclass(frozen=True, slots=True)
class RunSummary:
    """What one call of ``run_jobs`` did."""

    timestamp_s: float  # wall-clock end of the run
    total: int  # distinct jobs asked for
    skipped: int  # already stored as ok
    ran: int
    errors: int  # jobs that produced an error record in this run
    wall_time_s: float


def run_one(execute: ExecuteFn, job: FlightJob, work_dir: str) -> FlightRecord:
    """Run one job, turning any exception into an ``error`` record (so one broken job cannot stop a sweep)."""
    start = time.monotonic()
    try:
        Path(work_dir).mkdir(parents=True, exist_ok=True)
        return execute(job, work_dir)
    except Exception as exc:
        detail = "".join(traceback.format_exception_only(type(exc), exc)).strip()
        tb = traceback.format_exc(limit=6)
        return FlightRecord(
            timestamp_s=time.time(),
            key=job.key,
            job=job,
            status="error",
            error=f"{detail}\n{tb}",
            wall_time_s=time.monotonic() - start,
            runner=getattr(execute, "__name__", "execute"),
        )


# This process-pool worker's core (set by _init_worker when the pool has no more workers than cores):
# its lockstep flights run there, the simulator and the app taking turns on it (runners.fly).
_WORKER_CPUS: frozenset[int] | None = None


def worker_cpus() -> frozenset[int] | None:
    """The core this pool worker was given, or None (serial and Dask runs, more workers than cores)."""
    return _WORKER_CPUS


def _init_worker(counter: Any, cores: tuple[int, ...]) -> None:
    global _WORKER_CPUS
    with counter.get_lock():
        slot = int(counter.value)
        counter.value += 1
    _WORKER_CPUS = frozenset({cores[slot % len(cores)]})


def default_workers() -> int:
    """Cores available to this process (affinity-aware)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - non-Linux
        return max(1, os.cpu_count() or 1)


def _dedupe(jobs: Iterable[FlightJob]) -> list[FlightJob]:
    seen: dict[str, FlightJob] = {}
    for job in jobs:
        seen.setdefault(job.key, job)
    return list(seen.values())


def _progress(total: int, enabled: bool, desc: str) -> Any:
    from squeeze_onboard.extras import require

    tqdm = require("tqdm", "eval", "the evaluation's progress bar").tqdm
    return tqdm(total=total, disable=not enabled, desc=desc, unit="job", dynamic_ncols=True, leave=True)


def run_jobs(
    jobs: Sequence[FlightJob],
    store: ResultStore,
    execute: ExecuteFn,
    *,
    backend: Backend = "process",
    workers: int | None = None,
    scheduler: str | None = None,
    progress: bool = True,
    desc: str = "evaluate",
    connect_timeout_s: float = DASK_CONNECT_TIMEOUT_S,
) -> RunSummary:
    """Run every job of ``jobs`` without an ``ok`` record in ``store``; store each record as it finishes.

    ``execute(job, work_dir) -> FlightRecord`` must be a module-level function (it is pickled to the
    workers). ``workers`` caps the local pool (default: the available cores).
    """
    if backend not in BACKENDS:
        raise EngineError(f"backend must be one of {', '.join(BACKENDS)}, got {backend!r}")
    if backend == "dask" and not scheduler:
        raise EngineError("the dask backend needs a scheduler address (--scheduler tcp://HOST:PORT)")
    if workers is not None and workers < 1:
        raise EngineError(f"workers must be >= 1, got {workers}")
    start = time.monotonic()
    unique = _dedupe(jobs)
    todo = [job for job in unique if not store.is_done(job)]
    ran = errors = 0
    bar = _progress(len(todo), progress, desc)
    try:
        for record in _engine(backend, todo, store, execute, workers, scheduler, connect_timeout_s):
            store.put(record)
            ran += 1
            if record.status != "ok":
                errors += 1
                bar.write(f"error: {record.job.describe()}: {record.error.splitlines()[0]}", file=sys.stderr)
            bar.update(1)
    finally:
        bar.close()
    return RunSummary(
        timestamp_s=time.time(),
        total=len(unique),
        skipped=len(unique) - len(todo),
        ran=ran,
        errors=errors,
        wall_time_s=time.monotonic() - start,
    )


def _engine(
    backend: Backend,
    jobs: list[FlightJob],
    store: ResultStore,
    execute: ExecuteFn,
    workers: int | None,
    scheduler: str | None,
    connect_timeout_s: float,
) -> Iterator[FlightRecord]:
    if not jobs:
        return
    if backend == "serial":
        for job in jobs:
            yield run_one(execute, job, str(store.work_dir(job)))
    elif backend == "process":
        yield from _run_process_pool(jobs, store, execute, workers or default_workers())
    else:
        assert scheduler is not None
        yield from _run_dask(jobs, store, execute, scheduler, connect_timeout_s)


def _run_process_pool(
    jobs: list[FlightJob], store: ResultStore, execute: ExecuteFn, workers: int
) -> Iterator[FlightRecord]:
    # spawn, not fork: a flight job starts subprocesses and asyncio loops, which do not survive fork
    # from a parent that already has threads (tqdm's monitor, Dask).
    ctx = multiprocessing.get_context("spawn")
    n = min(workers, len(jobs))
    try:
        cores = tuple(sorted(os.sched_getaffinity(0)))
    except AttributeError:  # pragma: no cover - non-Linux: no pinning
        cores = ()
    pin: dict[str, Any] = {}
    if 0 < n <= len(cores):  # a core each; more workers than cores are left to the OS
        pin = {"initializer": _init_worker, "initargs": (ctx.Value("i", 0), cores)}
    with concurrent.futures.ProcessPoolExecutor(max_workers=n, mp_context=ctx, **pin) as pool:
        futures = {pool.submit(run_one, execute, job, str(store.work_dir(job))): job for job in jobs}
        try:
            for fut in concurrent.futures.as_completed(futures):
                yield _result_or_error(fut, futures[fut], execute)
        except BaseException:
            for fut in futures:
                fut.cancel()
            raise


def _result_or_error(
    fut: concurrent.futures.Future[FlightRecord], job: FlightJob, execute: ExecuteFn
) -> FlightRecord:
    try:
        return fut.result()
    except Exception as exc:
        return FlightRecord(
            timestamp_s=time.time(),
            key=job.key,
            job=job,
            status="error",
            error=f"worker failed: {type(exc).__name__}: {exc}",
            runner=getattr(execute, "__name__", ""),
        )


def _run_dask(
    jobs: list[FlightJob], store: ResultStore, execute: ExecuteFn, scheduler: str, connect_timeout_s: float
) -> Iterator[FlightRecord]:
    try:
        from distributed import Client, as_completed
    except ImportError as exc:  # pragma: no cover - installed with the test extra
        raise EngineError("the dask backend needs the 'distributed' package: "
                          "pip install 'squeeze-onboard[eval]'") from exc
    try:
        client = Client(scheduler, timeout=connect_timeout_s, set_as_default=False)
    except (OSError, TimeoutError, ValueError) as exc:
        raise EngineError(f"cannot connect to the Dask scheduler at {scheduler!r}: {exc}") from exc
    try:
        futures = {}
        for job in jobs:
            # pure=False: a flight is not a pure function of its arguments in Dask's caching sense
            # (it writes files); the key keeps Dask's task names readable in its dashboard.
            fut = client.submit(
                run_one, execute, job, str(store.work_dir(job)), key=f"job-{job.key}", pure=False
            )
            futures[fut.key] = (fut, job)
        try:
            for fut in as_completed([f for f, _ in futures.values()], loop=client.loop):
                job = futures[fut.key][1]
                try:
                    yield fut.result()
                except Exception as exc:
                    yield FlightRecord(
                        timestamp_s=time.time(),
                        key=job.key,
                        job=job,
                        status="error",
                        error=f"dask worker failed: {type(exc).__name__}: {exc}",
                        runner=getattr(execute, "__name__", ""),
                    )
        except BaseException:
            client.cancel([f for f, _ in futures.values()])
            raise
    finally:
        client.close()
