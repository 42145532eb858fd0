"""How a flight job becomes launcher arguments, a mission variant and the world's obstacle span."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from squeeze_onboard.errors import ConfigError
from squeeze_onboard.evaluation.jobs import FlightJob
from squeeze_onboard.evaluation.params import load_evaluation_params
from squeeze_onboard.evaluation.runners import (
    RunnerError,
    edit_mapping,
    mission_overrides,
    sim_arguments,
    validate_flight_job,
    world_geometry,
    write_mission_variant,
)
from squeeze_onboard.evaluation.suite import build_suite


def test_sim_arguments_carry_seed_rigid_and_overrides() -> None:
    job = FlightJob(
        world="gap", mode="px4", seed=7, rigid=True, sim_overrides=("physics.contact_friction=0.6",)
    )
    assert sim_arguments(job) == ["--seed", "7", "--rigid", "--set", "physics.contact_friction=0.6"]


def test_mission_edits_reach_into_lists() -> None:
    data = {"segments": [{"speed_m_s": 0.5}, {"speed_m_s": 0.2}], "start_enu_m": [0.0, 0.0, 0.8]}
    out = edit_mapping(data, ["segments.*.speed_m_s=0.9", "start_enu_m.0=0.05"])
    assert out == {"segments": [{"speed_m_s": 0.9}, {"speed_m_s": 0.9}], "start_enu_m": [0.05, 0.0, 0.8]}
    assert data["segments"][0]["speed_m_s"] == 0.5  # the input is not modified
    with pytest.raises(RunnerError, match="does not index a 2-list"):
        edit_mapping(data, ["segments.5.speed_m_s=1"])
    with pytest.raises(RunnerError, match="no key 'legs'"):
        edit_mapping(data, ["legs.0.speed_m_s=1"])


def test_mission_variant_is_written_from_the_worlds_mission(tmp_path) -> None:
    job = FlightJob(
        world="passageway", app_overrides=("mission:segments.*.speed_m_s=0.8", "control.adaptive=false")
    )
    edits, plain = mission_overrides(job)
    assert (edits, plain) == (["segments.*.speed_m_s=0.8"], ["control.adaptive=false"])
    path = write_mission_variant(job.world, edits, tmp_path)
    mission = yaml.safe_load(path.read_text(encoding="utf-8"))
    assert mission["world"] == "passageway"
    assert mission["segments"] and all(s["speed_m_s"] == 0.8 for s in mission["segments"])


def test_world_geometry_follows_world_overrides() -> None:
    span, goal = world_geometry(FlightJob(world="passageway"))
    assert (span.north_start_m, span.north_end_m) == pytest.approx((0.8, 1.8))  # paper V-C: 1 m from 0.8 m
    assert goal == pytest.approx((3.0, 0.0, -0.8))
    moved, _ = world_geometry(
        FlightJob(world="passageway", sim_overrides=("world.passageway.start_y_m=1.0",))
    )
    assert moved.north_start_m == pytest.approx(1.0)
    gap, _ = world_geometry(FlightJob(world="gap"))
    assert (gap.north_start_m, gap.north_end_m) == pytest.approx((0.48, 0.52))  # 4 cm beams at y = 0.5 m
    assert (gap.top_up_m, span.top_up_m) == pytest.approx((0.9, 1.5))  # beams 90 cm; walls 1.5 m
    # The opening across the flight: between the inner faces, moving with the passage.
    assert (span.east_min_m, span.east_max_m) == pytest.approx((-0.145, 0.145))
    assert (gap.east_min_m, gap.east_max_m) == pytest.approx((-0.15, 0.15))
    aside, _ = world_geometry(
        FlightJob(world="passageway", sim_overrides=("world.passageway.center_x_m=0.2",))
    )
    assert (aside.east_min_m, aside.east_max_m) == pytest.approx((0.055, 0.345))


def _representative_flights():
    """Every non-envelope flight of the full suite, and each envelope dimension at its extremes."""
    params = load_evaluation_params()
    trials = build_suite(params, "full")
    seen = {}
    for t in trials:
        if t.job.kind != "flight":
            continue
        if t.experiment.startswith("envelope") and t.experiment != "envelope_sweep":
            continue
        seen.setdefault((t.job.world, t.job.app_overrides, t.job.sim_overrides, t.job.rigid), t.job)
    for d in params.envelope.dimensions:
        for v in (d.nominal_low, d.nominal_high):
            app, sim = d.overrides(v)
            job = FlightJob(world=params.envelope.world, app_overrides=tuple(app), sim_overrides=tuple(sim))
            seen.setdefault((job.world, job.app_overrides, job.sim_overrides, False), job)
    return list(seen.values())


def test_every_override_the_suite_uses_is_accepted_by_the_real_schemas(tmp_path) -> None:
    jobs = _representative_flights()
    assert len(jobs) > 20
    for i, job in enumerate(jobs):
        validate_flight_job(job, tmp_path / str(i))


def test_a_bad_override_is_refused_before_flying(tmp_path) -> None:
    with pytest.raises(ConfigError, match="contact_frictoin"):
        validate_flight_job(FlightJob(world="gap", sim_overrides=("physics.contact_frictoin=0.3",)), tmp_path)
    with pytest.raises(ConfigError, match="admittance"):
        validate_flight_job(FlightJob(world="gap", app_overrides=("mission:admittance=false",)), tmp_path)


def _fake_run_demo(calls: list[dict]):
    """A stand-in for the demo launcher: records how it was called, leaves a ground truth."""
    from eval_synthetic import make_flight, write_csv

    def fake(
        world,
        mode,
        config_path,
        out_dir,
        overrides,
        timeout_s,
        plots,
        sim_extra=None,
        *,
        autopilot="mock",
        px4_dir=None,
        lockstep=False,
        cpus=None,
    ):
        calls.append({"world": world, "autopilot": autopilot, "lockstep": lockstep, "cpus": cpus})
        truth = write_csv(out_dir / "ground_truth.csv", make_flight().trace)
        (out_dir / "app.log").write_text("ERROR control loop stalled for 0.70 s\n", encoding="utf-8")
        return {"ground_truth_csv": str(truth), "app_exit_status": 0}

    return fake


@pytest.mark.parametrize(("autopilot", "lockstep"), [("mock", True), ("px4-sitl", False)])
def test_mock_flights_fly_in_lockstep_once_and_px4_sitl_on_the_wall_clock(
    tmp_path, monkeypatch, autopilot, lockstep
) -> None:
    """A busy host cannot change a lockstep flight, so none is flown again, whatever its log says."""
    import squeeze_onboard.demo.launcher as launcher
    import squeeze_onboard.evaluation.executor as executor
    import squeeze_onboard.evaluation.runners as runners

    calls: list[dict] = []
    monkeypatch.setattr(launcher, "run_demo", _fake_run_demo(calls))
    monkeypatch.setattr(executor, "_WORKER_CPUS", frozenset({1}))  # as in a pool worker given core 1
    job = FlightJob(world="gap", options=((runners.AUTOPILOT_OPTION, autopilot),))
    record = runners.JobExecutor(load_evaluation_params())(job, str(tmp_path))
    assert [c["lockstep"] for c in calls] == [lockstep]
    assert [c["autopilot"] for c in calls] == [autopilot]
    # a lockstep flight runs on the worker's core; a wall-clock one (PX4 SITL beside the app) anywhere
    assert [c["cpus"] for c in calls] == [frozenset({1}) if lockstep else None]
    assert record.status == "ok" and "re-flown" not in record.notes


def test_a_mission_variant_in_a_relative_results_folder_is_named_absolutely(tmp_path, monkeypatch) -> None:
    """The app reads a relative mission.file from its config's folder: a variant written under a relative
    results folder (tools/px4_missions.py --results evaluation-results/px4) must be named absolutely."""
    monkeypatch.chdir(tmp_path)
    path = write_mission_variant("passageway", ["hover_s=2.0"], Path("results/work/k"))
    assert path.is_absolute() and path.is_file() and path.parent == (tmp_path / "results/work/k")
