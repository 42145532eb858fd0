"""The engines: serial, the local process pool and Dask distributed run the same jobs to the same records."""

from __future__ import annotations

import dataclasses

import pytest
from eval_synthetic import make_flight, trace_job, write_csv

from squeeze_onboard.evaluation.executor import EngineError, run_jobs
from squeeze_onboard.evaluation.jobs import FlightJob
from squeeze_onboard.evaluation.metrics import MetricParams
from squeeze_onboard.evaluation.params import EvaluationParams
from squeeze_onboard.evaluation.runners import JobExecutor
from squeeze_onboard.evaluation.store import ResultStore

EXECUTE = JobExecutor(EvaluationParams())
DASK_STARTUP_TIMEOUT_S = 30.0


def _trace_jobs(tmp_path, dips=(0.1, 0.2, 0.3)) -> list[tuple[FlightJob, float]]:
    out = []
    for i, dip in enumerate(dips):
        syn = make_flight(dip_m=dip)
        out.append((trace_job(write_csv(tmp_path / f"t{i}.csv", syn.trace), syn, seed=i), dip))
    return out


def _check(store: ResultStore, jobs: list[tuple[FlightJob, float]]) -> None:
    for job, dip in jobs:
        rec = store.get(job)
        assert rec is not None and rec.status == "ok", rec
        assert rec.metrics is not None and rec.metrics.height_loss_m == pytest.approx(dip, abs=2e-3)
        assert rec.series["time_s"][0] == 0.0 and len(rec.series["time_s"]) <= 401


def test_serial_run_stores_records_and_a_rerun_skips_them(tmp_path) -> None:
    jobs = _trace_jobs(tmp_path)
    store = ResultStore(tmp_path / "results")
    first = run_jobs([j for j, _ in jobs] * 2, store, EXECUTE, backend="serial", progress=False)
    assert (first.total, first.skipped, first.ran, first.errors) == (3, 0, 3, 0)  # duplicates run once
    _check(store, jobs)
    second = run_jobs([j for j, _ in jobs], store, EXECUTE, backend="serial", progress=False)
    assert (second.skipped, second.ran) == (3, 0)


def test_a_failing_job_is_recorded_as_an_error_and_retried_next_run(tmp_path) -> None:
    ((good, _),) = _trace_jobs(tmp_path, dips=(0.2,))
    syn = make_flight()
    missing = trace_job(tmp_path / "missing.csv", syn, seed=5)
    store = ResultStore(tmp_path / "results")
    summary = run_jobs([good, missing], store, EXECUTE, backend="serial", progress=False)
    assert (summary.ran, summary.errors) == (2, 1)
    rec = store.get(missing)
    assert rec is not None and rec.status == "error" and "missing.csv" in rec.error
    write_csv(tmp_path / "missing.csv", syn.trace)  # the cause is fixed: the rerun picks it up
    again = run_jobs([good, missing], store, EXECUTE, backend="serial", progress=False)
    assert (again.skipped, again.ran, again.errors) == (1, 1, 0)
    assert store.is_done(missing)


def test_process_pool_gives_the_same_records_as_serial(tmp_path) -> None:
    jobs = _trace_jobs(tmp_path)
    store = ResultStore(tmp_path / "results")
    summary = run_jobs([j for j, _ in jobs], store, EXECUTE, backend="process", workers=2, progress=False)
    assert (summary.ran, summary.errors) == (3, 0)
    _check(store, jobs)


def test_dask_local_cluster_runs_the_same_jobs(tmp_path) -> None:
    distributed = pytest.importorskip("distributed")
    jobs = _trace_jobs(tmp_path)
    store = ResultStore(tmp_path / "results")
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=2,
        processes=False,
        dashboard_address=":0",
        timeout=DASK_STARTUP_TIMEOUT_S,
    ) as cluster:
        summary = run_jobs(
            [j for j, _ in jobs],
            store,
            EXECUTE,
            backend="dask",
            scheduler=cluster.scheduler_address,
            progress=False,
        )
    assert (summary.ran, summary.errors) == (3, 0)
    _check(store, jobs)


def test_bad_engine_settings_are_refused(tmp_path) -> None:
    store = ResultStore(tmp_path)
    with pytest.raises(EngineError, match="needs a scheduler address"):
        run_jobs([], store, EXECUTE, backend="dask")
    with pytest.raises(EngineError, match="backend must be one of"):
        run_jobs([], store, EXECUTE, backend="threads")  # type: ignore[arg-type]
    with pytest.raises(EngineError, match="workers must be >= 1"):
        run_jobs([], store, EXECUTE, workers=0)


def test_rescore_recomputes_a_flight_from_its_logs_with_new_settings(tmp_path) -> None:
    syn = make_flight(bounce_gaps_s=(4.2, 4.5))  # the synthetic flight matches the gap world's geometry
    truth = write_csv(tmp_path / "ground_truth.csv", syn.trace)
    job = FlightJob(world="gap", mode="px4")
    stored = dataclasses.replace(
        EXECUTE(trace_job(truth, syn), str(tmp_path)), key=job.key, job=job, runner="demo", notes="kept"
    )
    assert stored.metrics is not None and stored.metrics.contact_episodes == 1
    strict = JobExecutor(dataclasses.replace(EvaluationParams(), metrics=MetricParams(merge_gap_s=0.01)))
    fresh = strict.rescore(stored)
    assert fresh.metrics is not None and fresh.metrics.contact_episodes == 3
    assert (fresh.key, fresh.notes, fresh.runner) == (job.key, "kept", "demo")
    assert fresh.metrics.height_loss_m == pytest.approx(stored.metrics.height_loss_m)
    gone = dataclasses.replace(stored, artifacts=(("ground_truth_csv", str(tmp_path / "elsewhere.csv")),))
    assert strict.rescore(gone) is gone  # logs on another machine: left as it was


def test_pool_workers_are_given_a_core_each_in_turn(monkeypatch) -> None:
    """_init_worker, as the process pool runs it in each new worker: the cores in order, then round again."""
    import multiprocessing

    from squeeze_onboard.evaluation import executor

    monkeypatch.setattr(executor, "_WORKER_CPUS", None)
    counter = multiprocessing.get_context("spawn").Value("i", 0)
    cores = (0, 3)
    got = []
    for _ in range(3):
        executor._init_worker(counter, cores)
        got.append(executor.worker_cpus())
    assert got == [frozenset({0}), frozenset({3}), frozenset({0})]
