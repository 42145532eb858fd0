"""CI's guard on the headline results: the quick suite, flown for real, must stay within its tolerances.

Four flights (gap, passageway, rigid gap, passageway without admittance; ~20 s each, one at a time on two
cores) and the paper's simulation, on the default local process pool; then one flight through a Dask
cluster on loopback. Tolerances: ``tolerances`` in config/evaluation.yaml.
"""

from __future__ import annotations

import pytest

from squeeze_onboard.evaluation.cli import run_suite
from squeeze_onboard.evaluation.executor import run_jobs
from squeeze_onboard.evaluation.params import load_evaluation_params
from squeeze_onboard.evaluation.runners import JobExecutor
from squeeze_onboard.evaluation.store import ResultStore
from squeeze_onboard.evaluation.suite import build_suite

pytestmark = [pytest.mark.integration, pytest.mark.slow]
DASK_STARTUP_TIMEOUT_S = 30.0

HEADLINES = (
    "gap_success_rate",
    "passageway_success_rate",
    "rigid_gap_success_rate",
    "gap_height_loss_m",
    "passageway_height_loss_m",
    "paper_sim_adaptive_position_error_max_after_settle_m",
    "paper_sim_adaptive_beats_standard",
)


def test_quick_suite_holds_its_headline_results(tmp_path) -> None:
    pytest.importorskip(
        "squeeze_onboard.demo.launcher", reason="the flight stack (demo launcher) is not built"
    )
    out = run_suite(load_evaluation_params(), "quick", tmp_path / "results", progress=False)
    assert out["job_errors"] == {}, out["job_errors"]
    assert out["records"] == out["jobs"]
    missing = [h for h in HEADLINES if out["headlines"].get(h) is None]
    assert not missing, f"headlines not produced: {missing}"
    assert out["regressions"] == [], out["regressions"]


def test_one_real_flight_through_a_dask_cluster(tmp_path) -> None:
    pytest.importorskip(
        "squeeze_onboard.demo.launcher", reason="the flight stack (demo launcher) is not built"
    )
    distributed = pytest.importorskip("distributed")
    params = load_evaluation_params()
    job = next(t.job for t in build_suite(params, "quick", ["paper_flights"]) if t.variant == "passageway")
    store = ResultStore(tmp_path)
    # One worker thread: the flight's two processes already need both cores.
    with distributed.LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        protocol="tcp",
        host="127.0.0.1",
        dashboard_address=":0",
        timeout=DASK_STARTUP_TIMEOUT_S,
    ) as cluster:
        summary = run_jobs(
            [job],
            store,
            JobExecutor(params),
            backend="dask",
            scheduler=cluster.scheduler_address,
            progress=False,
        )
    assert (summary.ran, summary.errors) == (1, 0)
    record = store.get(job)
    assert record is not None and record.metrics is not None
    assert record.metrics.success, record.notes
    assert record.metrics.contact_episodes >= 1 and record.metrics.peak_fold_rad > 0.0
