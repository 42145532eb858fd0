"""Job specs, their keys, record round-trips and the resumable store."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from squeeze_onboard.evaluation.jobs import FlightJob, FlightRecord, JobSpecError
from squeeze_onboard.evaluation.metrics import MetricParams
from squeeze_onboard.evaluation.store import ResultStore


def _job(**kw) -> FlightJob:
    base = dict(
        kind="flight", world="gap", mode="attitude", seed=3, app_overrides=("control.adaptive=false",)
    )
    base.update(kw)
    return FlightJob(**base)


def test_key_is_a_function_of_the_spec_only() -> None:
    a = _job()
    assert a.key == _job().key
    assert len(a.key) == 20
    distinct = {
        a.key,
        _job(seed=4).key,
        _job(rigid=True).key,
        _job(world="passageway").key,
        _job(app_overrides=()).key,
        _job(sim_overrides=("physics.contact_friction=0.3",)).key,
        _job(app_overrides=(), sim_overrides=("control.adaptive=false",)).key,
    }
    assert len(distinct) == 7
    o1 = FlightJob.make("paper_sim", options={"controller": "adaptive", "beta_deg": 30.0})
    o2 = FlightJob.make("paper_sim", options={"beta_deg": 30.0, "controller": "adaptive"})
    assert o1 == o2 and o1.key == o2.key


def test_key_survives_the_round_trip_a_record_makes() -> None:
    job = _job(options=(("a", 1), ("b", "x")), sim_overrides=("physics.contact_friction=0.3",))
    back = FlightJob.from_dict(json.loads(json.dumps(job.to_dict())))
    assert back == job and back.key == job.key


@pytest.mark.parametrize(
    ("kw", "message"),
    [
        ({"kind": "fly"}, "FlightJob.kind"),
        ({"seed": -1}, "FlightJob.seed"),
        ({"world": ""}, "FlightJob.world"),
        ({"app_overrides": ("noequals",)}, "FlightJob.app_overrides"),
        ({"sim_overrides": ["a=1"]}, "FlightJob.sim_overrides: must be a tuple"),
        ({"options": (("b", 1), ("a", 2))}, "FlightJob.options: names must be unique and sorted"),
        ({"options": (("a", float("nan")),)}, "must be finite"),
    ],
)
def test_bad_specs_are_rejected_with_the_field_named(kw, message) -> None:
    with pytest.raises(JobSpecError, match=message):
        _job(**kw)


def _record(job: FlightJob, **kw) -> FlightRecord:
    return FlightRecord(timestamp_s=1.0, key=job.key, job=job, status="ok", **kw)


def test_record_round_trips_through_json_including_nan(synthetic) -> None:
    metrics = synthetic.trace.evaluate(synthetic.span, synthetic.goal_ned_m, MetricParams())
    assert math.isnan(metrics.final_desired_yaw_rad)
    job = _job()
    rec = _record(
        job,
        metrics=metrics,
        values=(("x", 1.5), ("y", math.nan)),
        artifacts=(("csv", "/tmp/a.csv"),),
        series={"t": [0.0, 0.1]},
    )
    back = FlightRecord.from_json(rec.to_json())
    assert back.job == job
    assert back.metrics is not None
    for f in dataclasses.fields(metrics):
        a, b = getattr(metrics, f.name), getattr(back.metrics, f.name)
        assert (math.isnan(a) and math.isnan(b)) if isinstance(a, float) and math.isnan(a) else a == b
    assert back.value("x") == 1.5 and math.isnan(back.value("y"))
    assert back.artifact("csv") == "/tmp/a.csv" and back.artifact("nope") is None


def test_store_skips_ok_records_retries_errors_and_refuses_mismatches(tmp_path) -> None:
    store = ResultStore(tmp_path)
    job = _job()
    assert store.get(job) is None and not store.is_done(job)
    store.put(FlightRecord(timestamp_s=1.0, key=job.key, job=job, status="error", error="boom"))
    assert store.get(job) is not None and not store.is_done(job)
    store.put(_record(job))
    assert store.is_done(job)
    assert [p.name for p in (tmp_path / "records").iterdir()] == [f"{job.key}.json"]  # no temp files left
    other = _job(seed=9)
    store.path_for(other.key).write_text(_record(job).to_json(), encoding="utf-8")
    with pytest.raises(JobSpecError, match="different job"):
        store.get(other)
    with pytest.raises(JobSpecError, match="does not match"):
        store.put(FlightRecord(timestamp_s=1.0, key="0" * 20, job=job, status="ok"))


def test_a_corrupt_record_is_a_clear_error(tmp_path) -> None:
    store = ResultStore(tmp_path)
    job = _job()
    store.path_for(job.key).write_text("{not json", encoding="utf-8")
    with pytest.raises(JobSpecError, match="not a valid record"):
        store.get(job)
