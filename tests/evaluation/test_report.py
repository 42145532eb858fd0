"""RESULTS.md and the figures from records (synthetic flights scored by the real trace runner)."""

from __future__ import annotations

import dataclasses
import re

import pytest
from eval_synthetic import make_flight, trace_job, write_csv

from squeeze_onboard.evaluation.jobs import FlightRecord
from squeeze_onboard.evaluation.params import load_evaluation_params
from squeeze_onboard.evaluation.report import render_markdown, write_figures
from squeeze_onboard.evaluation.runners import JobExecutor
from squeeze_onboard.evaluation.suite import build_suite, summarise

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"


def _score_as(execute: JobExecutor, csv_path, trial, syn) -> FlightRecord:
    """Score the synthetic flight with the real trace runner and file it under the trial's job."""
    rec = execute(trace_job(write_csv(csv_path, syn.trace), syn), str(csv_path.parent))
    return dataclasses.replace(rec, key=trial.job.key, job=trial.job)


@pytest.fixture(scope="module")
def suite(tmp_path_factory):
    params = load_evaluation_params()
    execute = JobExecutor(params)
    tmp = tmp_path_factory.mktemp("report")
    trials = build_suite(params, "quick", ["paper_flights", "rigid"])
    records = {}
    for i, t in enumerate(trials):
        if t.job.key in records:
            continue
        if t.job.rigid:
            syn = make_flight(end_north_m=0.45, crash_at_s=5.0)
        elif t.job.world == "gap":
            syn = make_flight(dip_m=0.27)
        else:
            syn = make_flight(dip_m=0.12, contact=(4.0, 5.1))
        records[t.job.key] = _score_as(execute, tmp / f"{i}.csv", t, syn)
    return params, trials, records, summarise(trials, records), tmp


def test_markdown_puts_the_paper_beside_our_numbers(suite) -> None:
    params, trials, records, summaries, _ = suite
    text = render_markdown(
        params,
        trials,
        records,
        summaries,
        mode="quick",
        figures=["x/trajectories_3d.png"],
        generated="2026-01-01 00:00 UTC",
    )
    assert "| height loss [m] | ~0.30 | 0.27 | ~0.15 | 0.12 |" in text
    gap, pas = (
        next(r.metrics for r in records.values() if r.job.world == w and not r.job.rigid)
        for w in ("gap", "passageway")
    )
    assert (
        f"| interaction time [s] | ~0.8 | {gap.interaction_time_s:.2f} | ~1.0 | "
        f"{pas.interaction_time_s:.2f} |"
    ) in text
    assert 1.05 < pas.interaction_time_s < 1.15
    assert "SQUEEZE vs the rigid variant" in text and "| rigid | 0/1 (0 %" in text
    assert "Nominal envelope: not run." in text  # what was not run says so
    assert "![trajectories_3d](figures/trajectories_3d.png)" in text


def test_figures_are_written_as_png(suite) -> None:
    params, trials, records, summaries, tmp = suite
    paths = write_figures(params, trials, records, summaries, tmp / "figures")
    names = sorted(p.rsplit("/", 1)[-1] for p in paths)
    assert names == ["arm_angles.png", "trajectories_3d.png", "yaw.png"]  # no heat-map data, no heat map
    for p in paths:
        with open(p, "rb") as fh:
            assert fh.read(8) == PNG_MAGIC


def test_heat_map_from_a_grid_of_flights(tmp_path) -> None:
    base = load_evaluation_params()
    params = dataclasses.replace(
        base, envelope=dataclasses.replace(base.envelope, heatmap_points=2, heatmap_flights=1)
    )
    trials = build_suite(params, "full", ["envelope_heatmap"])
    assert len(trials) == 4
    execute = JobExecutor(params)
    records = {}
    for i, t in enumerate(trials):
        offset = dict(t.point)["lateral_offset"]
        syn = make_flight(crash_at_s=5.0) if offset > 0.1 else make_flight()
        records[t.job.key] = _score_as(execute, tmp_path / f"{i}.csv", t, syn)
    summaries = summarise(trials, records)
    assert sorted(s.success.rate for s in summaries) == [0.0, 0.0, 1.0, 1.0]
    paths = write_figures(params, trials, records, summaries, tmp_path / "figures")
    assert [p.rsplit("/", 1)[-1] for p in paths] == ["envelope_heatmap.png"]


def test_lateral_boundary_is_set_beside_the_geometric_centring_limit(tmp_path) -> None:
    base = load_evaluation_params()
    params = dataclasses.replace(
        base,
        envelope=dataclasses.replace(base.envelope, sweep_only=("lateral_offset",), sweep_flights_full=1),
    )
    trials = build_suite(params, "full", ["envelope_sweep"])
    assert {dict(t.point)["lateral_offset"] for t in trials} >= {0.0, 0.01, 0.03}
    execute = JobExecutor(params)
    records = {}
    for i, t in enumerate(trials):
        offset = dict(t.point)["lateral_offset"]
        syn = make_flight(crash_at_s=5.0) if offset > 0.025 else make_flight()
        records[t.job.key] = _score_as(execute, tmp_path / f"{i}.csv", t, syn)
    text = render_markdown(
        params, trials, records, summarise(trials, records), mode="full", figures=[], generated="now"
    )
    # Passageway 0.29 m, l = 0.125 m: w/2 - l = 0.020 m; the sweep fails from 0.03 m on.
    assert "w/2 - l = **0.020 m**" in text
    assert "the measured `lateral_offset` boundary is 0.025 m" in text


def test_no_sweep_gives_the_centring_limit_alone(suite) -> None:
    params, trials, records, summaries, _ = suite
    text = render_markdown(params, trials, records, summaries, mode="quick", figures=[], generated="now")
    assert "w/2 - l = **0.020 m**" in text and "measured" not in text.split("w/2 - l")[1].split("\n")[0]


def test_nominal_draws_are_binned_by_lateral_offset(tmp_path) -> None:
    base = load_evaluation_params()
    params = dataclasses.replace(
        base,
        flights=dataclasses.replace(base.flights, candidate=(), candidate_sim=()),
        envelope=dataclasses.replace(base.envelope, nominal_flights_full=12, nominal_paper_flights_full=4),
    )
    trials = build_suite(params, "full", ["envelope_nominal"])
    execute = JobExecutor(params)
    records = {}
    expected = {"nominal": [[0, 0] for _ in range(5)], "paper": [[0, 0] for _ in range(5)]}
    for i, t in enumerate(trials):
        offset = abs(dict(t.point)["lateral_offset"])
        ok = offset < 0.02
        syn = make_flight() if ok else make_flight(crash_at_s=5.0)
        records[t.job.key] = _score_as(execute, tmp_path / f"{i}.csv", t, syn)
        cell = expected[t.variant][min(int(offset / 0.01), 4)]
        cell[0] += ok
        cell[1] += 1
    text = render_markdown(
        params, trials, records, summarise(trials, records), mode="full", figures=[], generated="now"
    )
    assert "The nominal draws by |lateral_offset| [m]" in text
    assert "The nominal draws by |yaw| [deg]" in text and "The nominal draws by speed [m/s]" in text
    lateral = text.split("The nominal draws by |lateral_offset| [m]")[1].split("The nominal draws by")[0]
    rows = [line for line in lateral.splitlines() if re.match(r"\| [0-9.]+ to [0-9.]+ \|", line)]
    assert [r.split(" | ")[0] for r in rows] == [
        "| 0 to 0.01", "| 0.01 to 0.02", "| 0.02 to 0.03", "| 0.03 to 0.04", "| 0.04 to 0.05"
    ]
    for b, line in enumerate(rows):
        for variant in ("nominal", "paper"):
            k, n = expected[variant][b]
            if n:
                assert f"{k}/{n} (" in line
    assert sum(n for _, n in expected["nominal"]) == 12 and sum(n for _, n in expected["paper"]) == 4


def test_a_candidate_is_reported_beside_the_improvement_on_the_same_draws(tmp_path) -> None:
    base = load_evaluation_params()
    params = dataclasses.replace(
        base,
        flights=dataclasses.replace(
            base.flights,
            candidate=("mission:retry_max_depth_m=0.2",),
            candidate_sim=("physics.guard_band_height_m=0.02",),
            candidate_name="retry depth",
        ),
        envelope=dataclasses.replace(
            base.envelope,
            nominal_flights_full=6,
            nominal_paper_flights_full=0,
            nominal_candidate_flights_full=4,
        ),
    )
    trials = build_suite(params, "full", ["envelope_nominal"])
    cands = [t for t in trials if t.variant == "candidate"]
    assert len(cands) == 4 and all("mission:retry_max_depth_m=0.2" in t.job.app_overrides for t in cands)
    assert all(set(params.flights.improvement) <= set(t.job.app_overrides) for t in cands)
    execute = JobExecutor(params)
    records = {}
    first_nominal_seed = min(t.job.seed for t in trials)
    for i, t in enumerate(trials):
        # the candidate succeeds everywhere; the improvement fails its first draw
        ok = t.variant == "candidate" or t.job.seed != first_nominal_seed
        syn = make_flight() if ok else make_flight(crash_at_s=5.0)
        records[t.job.key] = _score_as(execute, tmp_path / f"{i}.csv", t, syn)
    text = render_markdown(
        params, trials, records, summarise(trials, records), mode="full", figures=[], generated="now"
    )
    assert (
        "Candidate under trial (retry depth), `mission:retry_max_depth_m=0.2` on top of the improvement "
        "in the simulator with `physics.guard_band_height_m=0.02`," in text
    )
    assert all(t.job.sim_overrides[-1] == "physics.guard_band_height_m=0.02" for t in cands)
    assert "on the 4 draws both flew: **4/4 (100 %" in text and "against the improvement's 3/4 (75 %" in text
    assert "(draws: 1 gained, 0 lost)" in text
    assert "| the app (improvement) | candidate |" in text
