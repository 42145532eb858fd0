"""How a flight job becomes launcher arguments, a mission variant and the world's obstacle span."""

from __future__ import annotations

import pytest
import yaml

from squeeze_onboard.evaluation.jobs import FlightJob
from squeeze_onboard.evaluation.runners import (
    RunnerError,
    edit_mapping,
    mission_overrides,
    sim_arguments,
    world_geometry,
    write_mission_variant,
)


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
