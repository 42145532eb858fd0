"""The section V metrics on synthetic flights whose answers are known by construction."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from eval_synthetic import SAMPLE_RATE_HZ, make_flight
from hypothesis import given, settings
from hypothesis import strategies as st

from squeeze_onboard.evaluation import metrics as metrics_mod
from squeeze_onboard.evaluation.metrics import MetricParams, ObstacleSpan, final_position_error_m

PARAMS = MetricParams()
DT = 1.0 / SAMPLE_RATE_HZ


def evaluate(syn, **kw):
    return syn.trace.evaluate(syn.span, syn.goal_ned_m, kw.get("params", PARAMS))


def test_paper_gap_like_flight_gives_the_constructed_numbers(synthetic) -> None:
    m = evaluate(synthetic)
    assert m.success and m.reached_goal and not m.crashed and m.passed_obstacle
    assert m.height_loss_m == pytest.approx(synthetic.height_loss_m, abs=1e-3)
    assert m.interaction_time_s == pytest.approx(
        synthetic.contact_end_s - synthetic.contact_start_s, abs=1e-9
    )
    assert m.interaction_time_s == pytest.approx(0.8, abs=DT)
    assert m.contact_episodes == 1
    assert m.peak_contact_force_n == pytest.approx(synthetic.peak_force_n)
    assert m.peak_fold_rad == pytest.approx(synthetic.fold_rad, abs=1e-3)
    assert m.yaw_change_rad == pytest.approx(synthetic.yaw_change_rad, abs=1e-9)
    assert m.final_position_error_m == pytest.approx(0.0, abs=1e-9)
    assert math.isnan(m.final_desired_yaw_rad)


def test_bounces_shorter_than_merge_gap_are_one_episode_longer_ones_are_not() -> None:
    syn = make_flight(bounce_gaps_s=(4.2, 4.5))
    assert evaluate(syn).contact_episodes == 1  # 30 ms gaps < 50 ms merge gap
    strict = MetricParams(merge_gap_s=0.01)
    m = evaluate(syn, params=strict)
    assert m.contact_episodes == 3
    # The span from first contact to last does not depend on merging; the summed contact time does.
    assert m.interaction_time_s == pytest.approx(evaluate(syn).interaction_time_s)
    assert m.contact_time_s < m.interaction_time_s


def test_episodes_of_an_explicit_pattern() -> None:
    t = np.arange(10) * 0.1
    active = np.array([0, 1, 1, 0, 0, 0, 1, 0, 1, 1], dtype=bool)
    # Gaps are measured from the last active sample to the next active one: 0.4 s and 0.2 s here.
    np.testing.assert_allclose(
        metrics_mod.episodes(t, active, merge_gap_s=0.1), [[0.1, 0.2], [0.6, 0.6], [0.8, 0.9]]
    )
    np.testing.assert_allclose(metrics_mod.episodes(t, active, merge_gap_s=0.25), [[0.1, 0.2], [0.6, 0.9]])
    np.testing.assert_allclose(metrics_mod.episodes(t, active, merge_gap_s=0.5), [[0.1, 0.9]])
    assert metrics_mod.episodes(t, np.zeros(10, dtype=bool), 0.1).shape == (0, 2)


def test_no_contact_and_no_dip_is_zero_loss_and_zero_interaction() -> None:
    syn = make_flight(dip_m=0.0, peak_force_n=0.0, fold_deg=0.0, yaw_step_deg=0.0)
    m = evaluate(syn)
    assert m.contact_episodes == 0
    assert m.interaction_time_s == 0.0
    assert m.height_loss_m == pytest.approx(0.0, abs=1e-12)
    assert m.peak_fold_rad == pytest.approx(0.0, abs=1e-12)
    assert m.success


def test_height_loss_without_contact_is_found_from_the_obstacle_span() -> None:
    # Near-wall thrust loss: the vehicle sinks inside the span without touching anything.
    syn = make_flight(contact=(1.7, 2.3), peak_force_n=0.0)  # north 0.43-0.58 m at 0.25 m/s
    m = evaluate(syn)
    assert m.contact_episodes == 0
    assert m.height_loss_m > 0.25


def test_a_crash_or_stopping_short_is_a_failure() -> None:
    crash = evaluate(make_flight(crash_at_s=5.0))
    assert not crash.success and not crash.reached_goal
    short = make_flight(end_north_m=0.6)  # never clears the obstacle exit + half the vehicle
    m = evaluate(short)
    assert not m.passed_obstacle and not m.success and not m.reached_goal
    assert m.final_position_error_m == pytest.approx(0.9, abs=1e-9)


def test_flying_over_the_beams_is_not_flying_through_them() -> None:
    over = make_flight(altitude_m=0.95, dip_m=0.0, peak_force_n=0.0)  # the gap's beams are 0.9 m tall
    m = evaluate(over)
    assert m.flew_over and not m.passed_obstacle and not m.success
    assert not evaluate(make_flight()).flew_over


def _wedged(hold_s: float):
    """The synthetic gap flight, but stuck at the beams for ``hold_s`` (in contact, not moving) first."""
    syn = make_flight(contact=(2.0, 2.0 + hold_s + 0.2))
    t = syn.trace.time_s
    north = np.interp(t, [0.0, 2.0, 2.0 + hold_s, 6.0 + hold_s], [0.0, 0.45, 0.45, 1.5])
    pos = syn.trace.position_ned_m.copy()
    pos[:, 0] = north
    return dataclasses.replace(syn, trace=dataclasses.replace(syn.trace, position_ned_m=pos))


def test_a_vehicle_wedged_in_the_obstacle_is_stuck_not_through() -> None:
    strict = MetricParams(max_stall_s=2.0)
    stuck = evaluate(_wedged(3.0), params=strict)
    assert stuck.stall_time_s == pytest.approx(3.0, abs=0.15)
    assert stuck.passed_obstacle and not stuck.success  # it got through in the end, after being stuck
    assert stuck.reached_goal  # ... and reached the goal: "reached" ignores the wedged time
    brief = evaluate(_wedged(1.0), params=strict)
    assert brief.stall_time_s == pytest.approx(1.0, abs=0.15) and brief.success
    assert evaluate(_wedged(3.0)).success  # the default limit (5 s) lets a 3 s pause pass
    assert evaluate(make_flight()).stall_time_s == 0.0  # 0.25 m/s through the contact: never wedged


def test_yaw_change_wraps_across_pi() -> None:
    syn = make_flight(initial_yaw_deg=175.0, yaw_step_deg=20.0)  # ends at 195 = -165 deg
    m = evaluate(syn)
    assert m.yaw_change_rad == pytest.approx(math.radians(20.0), abs=1e-9)
    assert m.peak_yaw_deviation_rad == pytest.approx(math.radians(20.0), abs=1e-9)


def test_headings_are_read_before_touch_down() -> None:
    syn = make_flight()
    yaw = syn.trace.yaw_rad.copy()
    landed = syn.trace.time_s >= 9.0
    yaw[landed] += math.radians(30.0)  # the feet twist the vehicle after landing
    on_ground = landed.copy()
    on_ground[syn.trace.time_s < 0.5] = True  # and it starts on the floor
    kw = dict(
        time_s=syn.trace.time_s,
        position_ned_m=syn.trace.position_ned_m,
        beta_rad=syn.trace.beta_rad,
        contact_force_n=syn.trace.contact_force_n,
        crashed=syn.trace.crashed,
        span=syn.span,
        goal_ned_m=np.array(syn.goal_ned_m),
        params=PARAMS,
        desired_yaw_rad=syn.trace.yaw_rad,
    )
    m = metrics_mod.evaluate_flight(yaw_rad=yaw, on_ground=on_ground, **kw)
    assert m.yaw_change_rad == pytest.approx(syn.yaw_change_rad, abs=1e-9)
    assert m.final_yaw_error_rad == pytest.approx(0.0, abs=1e-9)
    naive = metrics_mod.evaluate_flight(yaw_rad=yaw, **kw)
    assert naive.yaw_change_rad == pytest.approx(syn.yaw_change_rad + math.radians(30.0), abs=1e-9)


def test_desired_yaw_is_reported_and_compared() -> None:
    syn = make_flight()
    desired = syn.trace.yaw_rad - math.radians(2.0)
    m = metrics_mod.evaluate_flight(
        time_s=syn.trace.time_s,
        position_ned_m=syn.trace.position_ned_m,
        yaw_rad=syn.trace.yaw_rad,
        beta_rad=syn.trace.beta_rad,
        contact_force_n=syn.trace.contact_force_n,
        crashed=syn.trace.crashed,
        span=syn.span,
        goal_ned_m=np.array(syn.goal_ned_m),
        params=PARAMS,
        desired_yaw_rad=desired,
    )
    assert m.final_desired_yaw_rad == pytest.approx(desired[-1])
    assert m.final_yaw_error_rad == pytest.approx(math.radians(2.0))


def test_bad_input_is_named() -> None:
    t = np.array([0.0, 0.1, 0.1])
    with pytest.raises(ValueError, match="time_s: must be strictly increasing"):
        metrics_mod.episodes(t, np.zeros(3, dtype=bool), 0.1)
    with pytest.raises(ValueError, match="active: expected 4 samples"):
        metrics_mod.episodes(np.arange(4.0), np.zeros(3, dtype=bool), 0.1)
    with pytest.raises(ValueError, match=r"beta_rad: expected shape \(N, 2\)"):
        metrics_mod.peak_fold_rad(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="north_end_m"):
        ObstacleSpan(1.0, 0.5)


@settings(max_examples=40, deadline=None)
@given(
    dip=st.floats(0.0, 0.5),
    start=st.floats(3.0, 5.0),
    length=st.floats(0.2, 1.5),
    offset=st.floats(-1.0, 2.0),
)
def test_height_loss_and_interaction_time_track_the_construction(dip, start, length, offset) -> None:
    syn = make_flight(dip_m=dip, contact=(start, start + length), altitude_m=0.8 + offset)
    m = evaluate(syn)
    assert m.height_loss_m == pytest.approx(dip, abs=2e-3 + 0.02 * dip)
    assert m.interaction_time_s == pytest.approx(length, abs=2 * DT + 1e-9)  # both ends quantised
    assert m.contact_episodes == 1


def test_the_settle_window_is_found_on_the_recorder_s_float_clock() -> None:
    """125 Hz samples summed from 0.008 s steps: t_i + 1.0 s rarely equals a sample time exactly, and the
    hover at the goal must still count (it once scored 0.40 m for a vehicle holding 0.03 m)."""
    t = np.cumsum(np.full(4000, 0.008))
    goal = np.array([3.0, 0.0, -0.8])
    pos = np.tile(goal + np.array([0.0, 0.5, 0.0]), (t.size, 1))  # 0.5 m off ...
    hover = (t > 25.0) & (t < 26.5)
    pos[hover] = goal + np.array([0.0, 0.03, 0.0])  # ... except 1.5 s holding 3 cm from the goal
    err = final_position_error_m(t, pos, goal, after_s=19.8, settle_window_s=1.0)
    assert err == pytest.approx(0.03, abs=1e-3)
    assert final_position_error_m(t, pos, goal, after_s=19.8, settle_window_s=0.0) == pytest.approx(0.03)


def test_flying_beside_the_opening_is_going_around_not_through() -> None:
    """A CG outside the opening (between the obstacles' inner faces) inside their north extent went
    around them: the passageway moved 0.2 m aside once let a vehicle pass beside its west wall."""
    syn = make_flight()
    pos = syn.trace.position_ned_m.copy()
    span = dataclasses.replace(syn.span, east_min_m=-0.15, east_max_m=0.15)
    through = metrics_mod.went_around(pos[:, 0], pos[:, 1], span)
    pos[:, 1] = -0.2  # the whole flight 0.2 m west of the path: beside the west beam
    around = metrics_mod.went_around(pos[:, 0], pos[:, 1], span)
    assert not through and around
    traced = dataclasses.replace(syn.trace, position_ned_m=pos)
    m = traced.evaluate(span, syn.goal_ned_m + np.array([0.0, -0.2, 0.0]), PARAMS)
    assert not m.passed_obstacle and not m.success and not m.reached_goal
    assert evaluate(dataclasses.replace(syn, trace=traced)).passed_obstacle  # unbounded span: no check


def test_a_turned_opening_is_judged_along_its_own_axis() -> None:
    """A passage turned 10 deg: a CG following its axis stays inside the opening; a CG flying straight
    north leaves it through the side (it went around the east wall's end, not through the passage)."""
    from squeeze_onboard.evaluation.runners import obstacle_span_of
    from squeeze_onboard.sim.world import load_world

    world = load_world("passageway", ["passageway.axis_yaw_deg=10", "passageway.length_m=1.5"])
    span = obstacle_span_of(world)
    yaw = math.radians(10.0)
    assert span.axis_yaw_rad == pytest.approx(yaw)
    along = np.linspace(0.0, 1.5, 50)
    north = 0.8 + along * math.cos(yaw)
    assert not metrics_mod.went_around(north, along * math.sin(yaw), span)
    assert metrics_mod.went_around(north, np.zeros_like(north), span)  # 0.26 m off the axis at the exit
    # the same numbers with the opening unturned are the other way round
    straight = obstacle_span_of(load_world("passageway", ["passageway.length_m=1.5"]))
    assert metrics_mod.went_around(north, along * math.sin(yaw), straight)
    assert not metrics_mod.went_around(north, np.zeros_like(north), straight)
