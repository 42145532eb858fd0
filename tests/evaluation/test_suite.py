"""Suite construction, summaries, headlines and the regression check."""

from __future__ import annotations

import dataclasses
import math

import pytest
from eval_synthetic import make_flight

from squeeze_onboard.errors import ConfigError
from squeeze_onboard.evaluation.jobs import FlightRecord
from squeeze_onboard.evaluation.metrics import MetricParams
from squeeze_onboard.evaluation.params import Dimension, EvaluationParams, load_evaluation_params
from squeeze_onboard.evaluation.suite import (
    EXPERIMENTS,
    SuiteError,
    Trial,
    build_suite,
    check_headlines,
    find,
    headlines,
    nominal_draws,
    summarise,
    sweep_boundaries,
)


@pytest.fixture(scope="module")
def params() -> EvaluationParams:
    return load_evaluation_params()


def test_the_shipped_config_loads_and_the_full_suite_has_the_issue_goal(params) -> None:
    trials = build_suite(params, "full")
    nominal = [t for t in trials if t.experiment == "envelope_nominal"]
    assert len(nominal) >= 200 and all(t.job.world == "passageway" for t in nominal)
    assert {t.experiment for t in trials} >= {
        "paper_flights",
        "rigid",
        "controller_sim",
        "modes",
        "calibration",
    }
    rigid = [t.job for t in trials if t.experiment == "rigid" and t.variant == "rigid"]
    assert rigid and all(j.rigid and j.world == "gap" for j in rigid)
    modes = {t.job.mode for t in trials if t.experiment == "modes"}
    assert modes == set(params.flights.modes)


def test_quick_suite_is_small_and_shares_jobs(params) -> None:
    trials = build_suite(params, "quick")
    flights = {t.job.key for t in trials if t.job.kind == "flight"}
    assert len(flights) <= 6  # a flight is ~25 s with two processes: the quick suite must stay under 3 min
    # the nominal gap flight is also the SQUEEZE side of the rigid comparison: run once
    gap = next(t.job for t in trials if t.experiment == "paper_flights" and t.variant == "gap")
    assert any(t.job == gap for t in trials if t.experiment == "rigid" and t.variant == "squeeze")


def test_unknown_experiment_is_named(params) -> None:
    with pytest.raises(SuiteError, match="unknown experiment 'nope'"):
        build_suite(params, "quick", ["nope"])
    assert set(EXPERIMENTS) >= {"improvement", "envelope_heatmap"}


def test_nominal_draws_are_reproducible_and_inside_the_envelope(params) -> None:
    a, b = nominal_draws(params, 50), nominal_draws(params, 50)
    assert a == b
    for d in params.envelope.dimensions:
        vals = [x[d.name] for x in a]
        assert all(d.nominal_low <= v <= d.nominal_high for v in vals)
        if d.nominal_high > d.nominal_low:
            assert len(set(vals)) == 50
    trials = build_suite(params, "full", ["envelope_nominal"])
    assert len({t.job.key for t in trials}) == len(trials)  # every draw is its own job


def test_dimension_templates_are_validated() -> None:
    with pytest.raises(ConfigError, match="template must be"):
        Dimension(name="x", app=("mission.speed",))
    with pytest.raises(ConfigError, match="at least one"):
        Dimension(name="x")
    d = Dimension(name="off", app=("a.b={value}",), sim=("w.start=[{value}, 0.0, 0.8]",))
    assert d.overrides(0.05) == (["a.b=0.05"], ["w.start=[0.05, 0.0, 0.8]"])


def _record_for(job, syn) -> FlightRecord:
    return FlightRecord(
        timestamp_s=0.0,
        key=job.key,
        job=job,
        status="ok",
        metrics=syn.trace.evaluate(syn.span, syn.goal_ned_m, MetricParams()),
    )


def test_summaries_and_headlines_from_records(params) -> None:
    trials = build_suite(params, "quick", ["paper_flights", "rigid"])
    records = {}
    for t in trials:
        if t.job.rigid:
            syn = make_flight(end_north_m=0.45, crash_at_s=5.0)  # stuck at the beams
        elif t.job.world == "gap":
            syn = make_flight(dip_m=0.30)
        else:
            syn = make_flight(dip_m=0.15, contact=(4.0, 5.0))
        records[t.job.key] = _record_for(t.job, syn)
    summaries = summarise(trials, records)
    gap = find(summaries, "paper_flights", "gap")
    assert gap is not None and gap.success.successes == gap.success.trials == 1
    h = headlines(params, summaries)
    assert h["gap_height_loss_m"] == pytest.approx(0.30, abs=3e-3)
    assert h["passageway_interaction_time_s"] == pytest.approx(1.0, abs=0.02)
    assert h["rigid_gap_success_rate"] == 0.0
    assert check_headlines(params, h) == []


def test_check_headlines_flags_each_regression(params) -> None:
    good = {
        "gap_success_rate": 1.0,
        "passageway_success_rate": 1.0,
        "rigid_gap_success_rate": 0.0,
        "gap_height_loss_m": 0.3,
        "passageway_height_loss_m": 0.15,
        "paper_sim_adaptive_position_error_max_after_settle_m": 0.04,
        "paper_sim_adaptive_beats_standard": 1.0,
    }
    assert check_headlines(params, good) == []
    for key, bad in [
        ("gap_success_rate", 0.0),
        ("rigid_gap_success_rate", 1.0),
        ("gap_height_loss_m", 0.9),
        ("passageway_height_loss_m", 0.5),
        ("paper_sim_adaptive_position_error_max_after_settle_m", 1.0),
        ("paper_sim_adaptive_beats_standard", 0.0),
    ]:
        problems = check_headlines(params, {**good, key: bad})
        assert len(problems) == 1 and key in problems[0]
    assert check_headlines(params, {"gap_height_loss_m": math.nan}) == []  # not run is not a regression


def test_sweep_boundary_from_summaries(params) -> None:
    two = dataclasses.replace(params, envelope=dataclasses.replace(params.envelope, sweep_flights_full=2))
    trials = [t for t in build_suite(two, "full", ["envelope_sweep"]) if t.variant == "lateral_offset"]
    records = {}
    for t in trials:
        offset = dict(t.point)["lateral_offset"]
        syn = make_flight(crash_at_s=5.0) if offset >= 0.15 else make_flight()
        records[t.job.key] = _record_for(t.job, syn)
    bounds = sweep_boundaries(params, summarise(trials, records))
    assert bounds["lateral_offset"] == pytest.approx(0.125)  # 100 % at 0.10, 0 % at 0.15: 50 % halfway


def test_envelope_variants_and_a_partial_sweep(params) -> None:
    # With no change under trial there is no candidate variant; with one it rides on the first draws.
    assert params.flights.candidate or all(
        t.variant != "candidate" for t in build_suite(params, "full", ["envelope_nominal"])
    )
    trial_flights = dataclasses.replace(params.flights, candidate=("mission:retry_max_depth_m=0.2",))
    params = dataclasses.replace(params, flights=trial_flights)
    trials = build_suite(params, "full", ["envelope_nominal", "envelope_sweep"])
    nominal = [t for t in trials if t.experiment == "envelope_nominal" and t.variant == "nominal"]
    paper = [t for t in trials if t.experiment == "envelope_nominal" and t.variant == "paper"]
    env = params.envelope
    assert len(nominal) == env.nominal_flights_full and len(paper) == env.nominal_paper_flights_full
    # The same draws: the app as shipped, and the paper's set-up on top of the same draw.
    paper_setup = set(params.flights.paper_setup)
    assert paper_setup and all(not paper_setup & set(t.job.app_overrides) for t in nominal)
    assert all(paper_setup <= set(t.job.app_overrides) for t in paper)
    assert [t.point for t in paper] == [t.point for t in nominal[: len(paper)]]
    assert [t.job.sim_overrides for t in paper] == [t.job.sim_overrides for t in nominal[: len(paper)]]
    # The candidate: the improvement plus flights.candidate, on the first draws, never beyond nominal.
    cand = [t for t in trials if t.experiment == "envelope_nominal" and t.variant == "candidate"]
    assert len(cand) == min(env.nominal_candidate_flights_full, env.nominal_flights_full) > 0
    extra = params.flights.candidate
    pairs = zip(cand, nominal[: len(cand)], strict=True)
    assert all(t.job.app_overrides == (*n.job.app_overrides, *extra) for t, n in pairs)
    # ... and a simulator change under trial rides on the same draws' simulator overrides
    model = ("physics.guard_band_height_m=0.02",)
    flights = dataclasses.replace(params.flights, candidate=(), candidate_sim=model)
    trial = dataclasses.replace(params, flights=flights)
    cand_sim = [t for t in build_suite(trial, "full", ["envelope_nominal"]) if t.variant == "candidate"]
    assert len(cand_sim) == len(cand)
    assert all(
        t.job.sim_overrides == (*n.job.sim_overrides, *model) and t.job.app_overrides == n.job.app_overrides
        for t, n in zip(cand_sim, nominal, strict=False)
    )
    # A revision label re-keys the candidate's jobs only (the same spec flown again after a code change);
    # without one the jobs carry no option, so the keys of records already stored still match.
    def labelled(label: str) -> list[Trial]:
        flights = dataclasses.replace(params.flights, candidate_revision=label)
        return build_suite(dataclasses.replace(params, flights=flights), "full", ["envelope_nominal"])

    plain, again = labelled(""), labelled("centring-fix")
    cand_plain = [t for t in plain if t.variant == "candidate"]
    cand_again = [t for t in again if t.variant == "candidate"]
    assert all(t.job.options == () for t in cand_plain)
    assert [t.job.options for t in cand_again] == [(("revision", "centring-fix"),)] * len(cand)
    assert not {t.job.key for t in cand_again} & {t.job.key for t in cand_plain}
    assert [t.job.app_overrides for t in cand_again] == [t.job.app_overrides for t in cand_plain]
    others = [[t.job.key for t in suite if t.variant != "candidate"] for suite in (plain, again)]
    assert others[0] == others[1]
    few = dataclasses.replace(params, envelope=dataclasses.replace(env, nominal_flights_full=3))
    variants = [t.variant for t in build_suite(few, "full", ["envelope_nominal"])]
    assert variants.count("nominal") == variants.count("paper") == variants.count("candidate") == 3
    # The approach yaw moves the start heading and the leg's heading offset together.
    yaw = next(d for d in env.dimensions if d.name == "yaw")
    app, sim = yaw.overrides(5.0)
    assert any("heading_offset_deg=5" in a for a in app) and any("start_yaw_deg=5" in s for s in sim)
    # sweep_only restricts the sweeps (a run the machine can afford) and names an unknown dimension.
    some = dataclasses.replace(params, envelope=dataclasses.replace(env, sweep_only=("speed",)))
    swept = {t.variant for t in build_suite(some, "full", ["envelope_sweep"])}
    assert swept == {"speed"}
    bad = dataclasses.replace(params, envelope=dataclasses.replace(env, sweep_only=("nope",)))
    with pytest.raises(SuiteError, match="'nope'"):
        build_suite(bad, "full", ["envelope_sweep"])
