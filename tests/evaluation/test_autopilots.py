"""The PX4-beside-mock table: jobs per autopilot, cells from records, the RESULTS.md block kept."""

from __future__ import annotations

import math

import pytest

from squeeze_onboard.evaluation.autopilots import (
    SECTION_BEGIN,
    SECTION_END,
    cells,
    keep_section,
    mission_jobs,
    render_section,
    replace_section,
)
from squeeze_onboard.evaluation.jobs import FlightJob, FlightRecord, JobSpecError
from squeeze_onboard.evaluation.metrics import FlightMetrics
from squeeze_onboard.evaluation.params import EvaluationParams
from squeeze_onboard.evaluation.runners import AUTOPILOT_OPTION, job_autopilot


def _metrics(success: bool, crashed: bool = False, height_loss_m: float = 0.1) -> FlightMetrics:
    nan = math.nan
    return FlightMetrics(
        success=success, crashed=crashed, passed_obstacle=success, flew_over=False, stall_time_s=0.0,
        height_loss_m=height_loss_m, interaction_time_s=1.0, contact_time_s=0.5, contact_episodes=1,
        peak_contact_force_n=1.0, peak_fold_rad=math.radians(40.0), yaw_change_rad=math.radians(-10.0),
        peak_yaw_deviation_rad=0.1, final_desired_yaw_rad=nan, final_yaw_error_rad=nan,
        final_position_error_m=0.05, duration_s=20.0,
    )  # fmt: skip


def test_every_mission_is_flown_on_both_autopilots_with_the_same_seeds() -> None:
    params = EvaluationParams()
    jobs = mission_jobs(params, ["gap", "passageway"], [0, 1])
    assert len(jobs) == 2 * 2 * 2 * 2
    assert {job_autopilot(j) for j in jobs} == {"mock", "px4-sitl"}
    mock = {(j.world, j.seed, j.app_overrides) for j in jobs if job_autopilot(j) == "mock"}
    px4 = {(j.world, j.seed, j.app_overrides) for j in jobs if job_autopilot(j) == "px4-sitl"}
    assert mock == px4
    assert len({j.key for j in jobs}) == len(jobs)  # the autopilot is part of each record's name
    some = mission_jobs(params, ["passageway"], [0, 1], setups=["improvement"], autopilots=["px4-sitl"])
    assert [(j.seed, job_autopilot(j), dict(j.options)["setup"]) for j in some] == [
        (0, "px4-sitl", "improvement"),
        (1, "px4-sitl", "improvement"),
    ]
    assert {j.key for j in some} <= {j.key for j in jobs}  # the same records as a whole run's


def test_an_unknown_autopilot_is_refused_with_its_name() -> None:
    job = FlightJob(world="gap", options=((AUTOPILOT_OPTION, "ardupilot"),))
    with pytest.raises(JobSpecError, match="ardupilot"):
        job_autopilot(job)
    assert job_autopilot(FlightJob(world="gap")) == "mock"


def test_cells_count_successes_crashes_and_errors_per_autopilot() -> None:
    def record(autopilot: str, seed: int, metrics: FlightMetrics | None) -> FlightRecord:
        job = FlightJob(world="gap", seed=seed, options=((AUTOPILOT_OPTION, autopilot), ("setup", "paper")))
        status = "ok" if metrics is not None else "error"
        return FlightRecord(0.0, job.key, job, status, error="" if metrics else "boom", metrics=metrics)

    records = [
        record("mock", 0, _metrics(True, height_loss_m=0.1)),
        record("mock", 1, _metrics(True, height_loss_m=0.3)),
        record("px4-sitl", 0, _metrics(False, crashed=True)),
        record("px4-sitl", 1, None),
    ]
    table = {c.autopilot: c for c in cells(records)}
    assert (table["mock"].successes, table["mock"].flights, table["mock"].height_loss_m) == (2, 2, 0.2)
    px4 = table["px4-sitl"]
    assert (px4.successes, px4.crashes, px4.errors) == (0, 1, 1)
    assert px4.yaw_change_deg == pytest.approx(10.0) and "boom" in px4.notes[0]
    text = render_section(list(table.values()), "tools/px4_missions.py", [0, 1])
    assert "| gap | paper | px4-sitl | 0/2 | 1 | 1 |" in text


def test_the_block_is_replaced_in_place_and_kept_when_the_suite_rewrites_the_file() -> None:
    section = f"{SECTION_BEGIN}\nnew table\n{SECTION_END}\n"
    doc = f"# Results\n\nintro\n\n{SECTION_BEGIN}\nold table\n{SECTION_END}\n\n## After\n"
    replaced = replace_section(doc, section)
    assert "new table" in replaced and "old table" not in replaced and replaced.endswith("## After\n")
    assert replace_section("# Results\n", section).endswith(section)
    regenerated = keep_section(replaced, "# Results, regenerated\n")
    assert "new table" in regenerated and regenerated.startswith("# Results, regenerated")
    assert keep_section("# no block\n", "# fresh\n") == "# fresh\n"
