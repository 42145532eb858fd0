"""Draw sets (tuning, held-out) and the wide envelope: bounds, seeds, the mission derived from a draw."""

from __future__ import annotations

import dataclasses
import json
import math

import pytest

from squeeze_onboard.errors import ConfigError
from squeeze_onboard.evaluation.cli import cli_main, run_suite
from squeeze_onboard.evaluation.envelopes import (
    DRAWS_OPTION,
    MIN_SEED_SEPARATION,
    DrawSet,
    DrawSets,
    VehicleWidths,
    WideEnvelope,
    draw_exit_north_m,
    draw_flight,
    narrow_draws,
    wide_draws,
)
from squeeze_onboard.evaluation.jobs import FlightRecord
from squeeze_onboard.evaluation.metrics import FlightMetrics
from squeeze_onboard.evaluation.params import load_evaluation_params, repo_root
from squeeze_onboard.evaluation.report import draws_header
from squeeze_onboard.evaluation.runners import job_world, obstacle_span_of, write_mission_variant
from squeeze_onboard.evaluation.suite import (
    DRAW_EXPERIMENTS,
    SuiteError,
    build_suite,
    correct,
    job_draw_set,
    job_expect,
    shipped_vehicle_widths,
)
from squeeze_onboard.runtime.mission import load_mission_file
from squeeze_onboard.settings.loader import load_yaml_mapping
from squeeze_onboard.sim_config import load_vehicle

DRAWS = 2000  # property-style: every bound over this many draws of each set
WIDE = ("envelope_wide", "envelope_narrow")


@pytest.fixture(scope="module")
def params():
    return load_evaluation_params()


@pytest.fixture(scope="module")
def widths() -> VehicleWidths:
    return VehicleWidths(*shipped_vehicle_widths())


def test_the_widths_come_from_the_vehicle_config(widths: VehicleWidths) -> None:
    vehicle = load_vehicle(repo_root() / "config" / "squeeze.yaml")
    assert (widths.folded_m, widths.unfolded_m) == (vehicle.folded_width_m, vehicle.full_width_m)


@pytest.mark.parametrize("seed", [DrawSets().tuning.seed, DrawSets().heldout.seed])
def test_every_wide_draw_is_inside_its_bounds(params, widths: VehicleWidths, seed: int) -> None:
    env = params.wide
    draws = wide_draws(env, seed, DRAWS, widths)
    assert [d.index for d in draws] == list(range(DRAWS))

    def within(name: str, bounds: tuple[float, float], values: list[float]) -> None:
        assert all(bounds[0] <= v <= bounds[1] for v in values), name
        # the draws fill the range: both ends are approached (uniform: within 2 % of the span here)
        span = bounds[1] - bounds[0]
        assert min(values) - bounds[0] < 0.02 * span and bounds[1] - max(values) < 0.02 * span, name

    width = (widths.folded_m + env.width_over_folded_m, widths.unfolded_m)
    within("width", width, [d.width_m for d in draws])
    passages = [d for d in draws if d.world == "passageway"]
    gaps = [d for d in draws if d.world == "gap"]
    within("length", env.length_m, [d.length_m for d in passages])
    depth = load_yaml_mapping(repo_root() / "config" / "worlds" / "gap.yaml")["gap"]["beam_depth_m"]
    assert {d.length_m for d in gaps} == {depth}  # a gap keeps its beams' depth
    for name in (
        "entrance_distance_m",
        "axis_yaw_deg",
        "lateral_offset_m",
        "approach_yaw_deg",
        "speed_m_s",
        "friction",
        "mocap_noise_m",
        "mocap_latency_s",
    ):
        within(name, getattr(env, name), [getattr(d, name) for d in draws])
    # the categorical quantities: every world kind and mode, each about evenly
    for name, options in (("world", env.worlds), ("mode", env.modes)):
        counts = {o: sum(getattr(d, name) == o for d in draws) for o in options}
        assert set(counts) == set(options) and min(counts.values()) > 0.8 * DRAWS / len(options), counts


def test_narrow_draws_are_all_narrower_than_the_folded_frame(params, widths: VehicleWidths) -> None:
    env = params.wide
    draws = narrow_draws(env, DrawSets().tuning.seed, DRAWS, widths)
    lo, hi = widths.folded_m - env.narrow_below_folded_m[1], widths.folded_m - env.narrow_below_folded_m[0]
    assert all(lo <= d.width_m <= hi < widths.folded_m for d in draws)


def test_the_sets_seeds_differ_and_their_draws_are_stable(params, widths: VehicleWidths) -> None:
    sets = params.draws
    assert sets.tuning.seed == 20201  # the old nominal seed: tuning only
    assert abs(sets.tuning.seed - sets.heldout.seed) >= MIN_SEED_SEPARATION
    tuning = wide_draws(params.wide, sets.tuning.seed, 50, widths)
    assert tuning == wide_draws(params.wide, sets.tuning.seed, 50, widths)  # the same on every call
    assert tuning[:10] == wide_draws(params.wide, sets.tuning.seed, 10, widths)  # a prefix: resumable
    heldout = wide_draws(params.wide, sets.heldout.seed, 50, widths)
    assert not {d.width_m for d in tuning} & {d.width_m for d in heldout}
    with pytest.raises(ConfigError, match="at least 100000 apart"):
        DrawSets(DrawSet(20201), DrawSet(20301))
    with pytest.raises(ConfigError, match=r"draws\.heldout\.seed"):
        load_evaluation_params(overrides=("draws.heldout.seed=-1",))


def test_one_quantity_narrowed_leaves_the_others_of_every_draw(params, widths: VehicleWidths) -> None:
    """Each quantity has its own random stream: a per-mode set (modes: [px4]) or a narrower range of one
    quantity flies the same draws of every other quantity."""
    seed = params.draws.tuning.seed
    base = wide_draws(params.wide, seed, 100, widths)
    px4 = wide_draws(dataclasses.replace(params.wide, modes=("px4",)), seed, 100, widths)
    slow = wide_draws(dataclasses.replace(params.wide, speed_m_s=(0.3, 0.5)), seed, 100, widths)
    assert {d.mode for d in px4} == {"px4"}
    assert [dataclasses.replace(d, mode="px4") for d in base] == px4
    assert all(0.3 <= d.speed_m_s <= 0.5 for d in slow)
    assert [dataclasses.replace(d, speed_m_s=0.0) for d in base] == [
        dataclasses.replace(d, speed_m_s=0.0) for d in slow
    ]


def test_bad_wide_settings_are_named() -> None:
    with pytest.raises(ConfigError, match=r"wide\.speed_m_s"):
        WideEnvelope(speed_m_s=(1.0, 0.3))
    with pytest.raises(ConfigError, match=r"wide\.worlds"):
        WideEnvelope(worlds=("forest",))
    with pytest.raises(ConfigError, match=r"wide\.width_over_folded_m"):
        wide_draws(WideEnvelope(width_over_folded_m=0.2), 1, 1, VehicleWidths(0.28, 0.41))


@pytest.mark.parametrize("world", ["passageway", "gap"])
def test_the_flight_of_a_draw_is_its_world_and_a_users_mission(params, widths, tmp_path, world: str) -> None:
    env = dataclasses.replace(params.wide, worlds=(world,))
    for draw in wide_draws(env, params.draws.tuning.seed, 8, widths):
        app, sim = draw_flight(draw, env)
        job = build_suite(params, "full", ["envelope_wide"])[0].job  # any job: replaced below
        job = dataclasses.replace(job, world=world, app_overrides=tuple(app), sim_overrides=tuple(sim))
        w = job_world(job)
        span = obstacle_span_of(w)
        # the opening as drawn: width between the inner faces, its centre moved, its axis turned
        yaw = math.radians(draw.axis_yaw_deg)
        assert all(o.yaw_rad == pytest.approx(yaw, abs=1e-7) for o in w.obstacles)
        # the opening's centre (between the two obstacles' centres): a passage's is half its length along
        # the turned axis from the entrance's centre, a gap's (turned about it) its beams' centre; the
        # entrance's centre is the entrance's distance up the flight line and the lateral offset across
        mid_n = sum(o.center_ne_m[0] for o in w.obstacles) / 2
        mid_e = sum(o.center_ne_m[1] for o in w.obstacles) / 2
        half = draw.length_m / 2
        along = (math.cos(yaw) * half, math.sin(yaw) * half) if world == "passageway" else (half, 0.0)
        assert mid_n == pytest.approx(draw.entrance_distance_m + along[0], abs=2e-5)
        assert mid_e == pytest.approx(draw.lateral_offset_m + along[1], abs=2e-5)
        # the width between the inner faces, across the turned axis
        assert span.axis_north_m == pytest.approx(mid_n, abs=1e-9) or yaw == 0.0
        assert (span.east_max_m - span.east_min_m) * math.cos(yaw) == pytest.approx(draw.width_m, abs=1e-5)
        assert 0.5 * (span.east_max_m + span.east_min_m) == pytest.approx(mid_e, abs=1e-5)
        # the goal on the flight line past the exit, the same in the world and the mission
        assert w.goal_ned_m[1] == 0.0
        assert w.goal_ned_m[0] == pytest.approx(draw_exit_north_m(draw) + env.goal_beyond_exit_m, abs=1e-5)
        edits = [a.removeprefix("mission:") for a in app if a.startswith("mission:")]
        mission = load_mission_file(write_mission_variant(world, edits, tmp_path / str(draw.index)))
        (leg,) = mission.segments
        assert leg.to_enu_m == pytest.approx((0.0, w.goal_ned_m[0], -w.goal_ned_m[2]), abs=1e-5)
        assert leg.entry_enu_m == pytest.approx((0.0, draw.entrance_distance_m, -w.goal_ned_m[2]), abs=1e-5)
        assert leg.speed_m_s == pytest.approx(draw.speed_m_s, rel=1e-5)
        assert math.degrees(leg.heading_offset_rad) == pytest.approx(draw.approach_yaw_deg, abs=1e-4)
        assert math.degrees(w.start_yaw_rad) == pytest.approx(draw.approach_yaw_deg, abs=1e-4)
        for key, value in (
            ("physics.contact_friction", draw.friction),
            ("sensors.natnet.position_noise_std_m", draw.mocap_noise_m),
            ("sensors.natnet.latency_s", draw.mocap_latency_s),
        ):
            assert float(next(s for s in sim if s.startswith(key + "=")).split("=")[1]) == pytest.approx(
                value, rel=1e-5
            )


def test_wide_and_narrow_jobs_name_their_set_and_what_they_expect(params) -> None:
    for draws in ("tuning", "heldout"):
        trials = build_suite(params, "full", WIDE, draws)
        seed = params.draws.get(draws).seed
        assert {t.experiment for t in trials} == set(WIDE)
        for t in trials:
            assert job_draw_set(t.job) == draws and t.job.option(DRAWS_OPTION) == draws
            assert seed <= t.job.seed < seed + MIN_SEED_SEPARATION
            assert job_expect(t.job) == ("abort" if t.experiment == "envelope_narrow" else "through")
            assert f"draws={draws}" in t.job.describe()
    tuning = {t.job.key for t in build_suite(params, "full", DRAW_EXPERIMENTS, "tuning")}
    heldout = {t.job.key for t in build_suite(params, "full", DRAW_EXPERIMENTS, "heldout")}
    assert not tuning & heldout
    # the old suite's jobs are tuning jobs (and keep their keys: no option on the nominal tuning draws)
    nominal = build_suite(params, "full", ["envelope_nominal"])
    assert all(t.job.options == () and job_draw_set(t.job) == "tuning" for t in nominal)
    held = build_suite(params, "full", ["envelope_nominal"], "heldout")
    assert held and all(job_draw_set(t.job) == "heldout" for t in held)


def test_the_heldout_set_flies_only_the_randomised_experiments(params) -> None:
    assert {t.experiment for t in build_suite(params, "full", draws="heldout")} <= set(DRAW_EXPERIMENTS)
    with pytest.raises(SuiteError, match="'envelope_sweep' is not drawn from a draw set"):
        build_suite(params, "full", ["envelope_sweep"], "heldout")
    with pytest.raises(SuiteError, match="unknown draw set"):
        build_suite(params, "full", ["envelope_wide"], "test")


def test_a_narrow_flight_is_correct_only_as_a_safe_abort(params) -> None:
    job = next(t.job for t in build_suite(params, "full", ["envelope_narrow"]))
    metrics = FlightMetrics(
        success=False, crashed=False, passed_obstacle=False, flew_over=False, stall_time_s=0.0,
        height_loss_m=0.1, interaction_time_s=16.0, contact_time_s=15.0, contact_episodes=2,
        peak_contact_force_n=3.0, peak_fold_rad=0.7, yaw_change_rad=0.0, peak_yaw_deviation_rad=0.1,
        final_desired_yaw_rad=math.nan, final_yaw_error_rad=math.nan, final_position_error_m=2.0,
        duration_s=40.0,
    )  # fmt: skip
    through = dataclasses.replace(metrics, success=True, passed_obstacle=True, reached_goal=True)
    stopped = metrics  # not through, no crash

    def record(m, exit_status: float, on_ground: float) -> FlightRecord:
        values = (("app_exit_status", exit_status), ("ended_on_ground", on_ground))
        return FlightRecord(0.0, job.key, job, "ok", metrics=m, values=values)

    assert correct(record(stopped, 3.0, 1.0))  # aborted, backed out, landed
    assert not correct(record(through, 0.0, 1.0))  # squeezed through a frame narrower than itself?
    assert not correct(record(stopped, 1.0, 1.0))  # mission failed without an abort
    assert not correct(record(stopped, 3.0, 0.0))  # still in the air at the end
    assert not correct(record(dataclasses.replace(stopped, crashed=True), 3.0, 1.0))
    wide = next(t.job for t in build_suite(params, "full", ["envelope_wide"]))
    assert correct(dataclasses.replace(record(through, 0.0, 1.0), job=wide))


def test_a_results_directory_holds_one_draw_set(params, tmp_path, capsys) -> None:
    quick = dataclasses.replace(params, wide=dataclasses.replace(params.wide, flights_quick=0))
    out = run_suite(quick, "quick", tmp_path, draws="heldout", only=["envelope_wide"], run=False)
    assert out["draws"] == {"name": "heldout", "seed": params.draws.heldout.seed, "heldout": True}
    assert json.loads((tmp_path / "draws.json").read_text()) == {
        "draws": "heldout",
        "seed": params.draws.heldout.seed,
    }
    # the same directory refuses the tuning draws: a held-out number is never summed with tuning flights
    assert cli_main(["--results", str(tmp_path), "--only", "envelope_wide", "--report-only"]) == 2
    assert "holds the 'heldout' draws" in capsys.readouterr().err
    args = ["--results", str(tmp_path), "--draws", "heldout", "--only", "envelope_wide", "--report-only"]
    assert cli_main(args) == 0
    assert "draws: heldout (seed 640517): HELD-OUT" in capsys.readouterr().out


def test_the_report_header_names_the_set(params) -> None:
    assert "held-out (seed 640517)" in draws_header(params, "heldout")
    assert "no decision may be taken on them" in draws_header(params, "heldout")
    assert "tuning (seed 20201)" in draws_header(params, "tuning")


def test_a_record_names_its_draw_set_and_seed(params) -> None:
    job = next(t.job for t in build_suite(params, "full", ["envelope_wide"], "heldout"))
    text = FlightRecord(0.0, job.key, job, "error", error="not flown").to_json()
    back = FlightRecord.from_json(text)
    assert job_draw_set(back.job) == "heldout" and back.job.seed == params.draws.heldout.seed
    assert json.loads(text)["job"]["options"] == [["draws", "heldout"], ["envelope", "wide"]]


def test_the_calibrated_simulators_comparison_flies_held_out_seeds_when_asked(params) -> None:
    from squeeze_onboard.evaluation.suite import draw_seed

    tuning = build_suite(params, "full", ["improvement"])
    heldout = build_suite(params, "full", ["improvement"], "heldout")
    assert len(tuning) == len(heldout) > 0
    # on the tuning set the seeds 0, 1, 2 and no option (the stored records keep their keys); on the
    # held-out set that set's seeds, each job naming it
    assert {t.job.seed for t in tuning} == set(range(params.flights.seeds_full))
    assert all(t.job.options == () for t in tuning)
    base = draw_seed(params, "heldout")
    assert {t.job.seed for t in heldout} == {base + s for s in range(params.flights.seeds_full)}
    assert all(job_draw_set(t.job) == "heldout" for t in heldout)
    assert not {t.job.key for t in tuning} & {t.job.key for t in heldout}
    # the same worlds, set-ups and calibrated simulator, only the seeds differ
    strip = lambda t: (t.variant, t.job.world, t.job.app_overrides, t.job.sim_overrides)  # noqa: E731
    assert sorted(map(strip, tuning)) == sorted(map(strip, heldout))
    assert all(t.job.sim_overrides == tuple(params.flights.improvement_sim) for t in heldout)
