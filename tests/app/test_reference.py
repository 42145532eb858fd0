"""The mission's reference generator: gated trapezoidal legs (runtime/mission.py).

The vehicle is modelled just well enough to exercise the contract: a point that follows the reference
exactly, one that is held back (a passage slowing it down), and a first-order position loop.
"""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from squeeze_onboard.model import VehicleParams, entrance_geometry
from squeeze_onboard.runtime.mission import MissionReference, Reference
from squeeze_onboard.runtime.params import MissionSegment, MissionSpec

DT_S = 1.0 / 120.0  # the app's control rate
START_NED_M = np.array([0.0, 0.0, -0.8])


def _spec(
    length_m: float = 3.0, speed_m_s: float = 0.5, accel_m_s2: float = 0.5, lead_m: float = 0.25
) -> MissionSpec:
    return MissionSpec(
        start_enu_m=(0.0, 0.0, 0.8),
        segments=(MissionSegment(to_enu_m=(0.0, length_m, 0.8), speed_m_s=speed_m_s),),
        hover_s=1.0,
        accel_limit_m_s2=accel_m_s2,
        max_lead_m=lead_m,
        goal_tolerance_m=0.05,
    )


def _fly_following(ref: MissionReference, t_end_s: float) -> list[Reference]:
    """The vehicle sits exactly on the reference (perfect tracking)."""
    ref.begin_legs(0.0, START_NED_M)
    out: list[Reference] = []
    pos = START_NED_M.copy()
    for k in range(1, round(t_end_s / DT_S) + 1):
        r = ref.update(k * DT_S, pos)
        pos = np.asarray(r.position_ned_m)
        out.append(r)
    return out


def test_a_leg_is_a_trapezoid_that_stops_exactly_at_its_end_point() -> None:
    spec = _spec()
    refs = [r for r in _fly_following(MissionReference(spec), 9.0) if r.phase == "leg"]
    north = np.array([r.position_ned_m[0] for r in refs])
    speed = np.array([r.velocity_ned_m_s[0] for r in refs])
    accel = np.diff(speed) / DT_S
    a_max = spec.accel_limit_m_s2
    assert accel.max() <= a_max + 1e-6 and accel.min() >= -a_max - 1e-6
    assert speed.max() == pytest.approx(0.5, abs=1e-9)  # it cruises at the leg speed
    # Speeding up: v = a t (the first steps), slowing down: v^2 = 2 a (L - s) near the end.
    assert speed[59] == pytest.approx(a_max * 60 * DT_S, rel=1e-6)
    tail = (north > 2.8) & (north < 2.99)
    assert np.allclose(speed[tail], np.sqrt(2 * a_max * (3.0 - north[tail])), atol=a_max * DT_S + 1e-6)
    assert north.max() <= 3.0 + 1e-12  # never past the end point
    arrive = next(r for r in _fly_following(MissionReference(spec), 9.0) if r.position_ned_m[0] >= 3.0)
    # Ungated trapezoid: L / v + v / a = 6 s + 1 s.
    assert arrive.timestamp_s == pytest.approx(MissionReference(spec).leg_duration_s(3.0, 0.5), abs=6 * DT_S)
    assert MissionReference(spec).leg_duration_s(3.0, 0.5) == pytest.approx(7.0)
    assert MissionReference(spec).leg_duration_s(0.25, 0.5) == pytest.approx(2 * math.sqrt(0.25 / 0.5))


@settings(max_examples=25, deadline=None)
@given(
    length_m=st.floats(0.05, 4.0),
    speed_m_s=st.floats(0.05, 2.0),
    accel_m_s2=st.floats(0.1, 3.0),
)
def test_the_velocity_feed_forward_is_the_derivative_of_the_position_reference(
    length_m: float, speed_m_s: float, accel_m_s2: float
) -> None:
    spec = _spec(length_m, speed_m_s, accel_m_s2)
    ref = MissionReference(spec)
    # Twice the profile's time (a slow acceleration makes it a long triangle), plus the approach.
    refs = _fly_following(ref, 2.0 * ref.leg_duration_s(length_m, speed_m_s) + 4.0)
    legs = [r for r in refs if r.phase == "leg"]
    assert len(legs) > 2
    for prev, cur in itertools.pairwise(legs):
        derivative = (np.asarray(cur.position_ned_m) - np.asarray(prev.position_ned_m)) / DT_S
        assert np.allclose(derivative, cur.velocity_ned_m_s, atol=1e-9)
        assert np.linalg.norm(cur.velocity_ned_m_s) <= speed_m_s + 1e-9
    assert refs[-1].position_ned_m == pytest.approx((length_m, 0.0, -0.8))


def test_the_reference_never_leads_a_held_back_vehicle_by_more_than_the_limit() -> None:
    spec = _spec(lead_m=0.25)
    ref = MissionReference(spec)
    ref.begin_legs(0.0, START_NED_M)
    pos = START_NED_M.copy()
    leads = []
    refs = []
    for k in range(1, round(20.0 / DT_S)):
        r = ref.update(k * DT_S, pos)
        refs.append(r)
        leads.append(r.position_ned_m[0] - pos[0])
        # A passage from 0.8 m to 1.8 m lets the vehicle creep at 0.1 m/s only; elsewhere it keeps up.
        wanted = (r.position_ned_m[0] - pos[0]) / 0.2  # a position loop with a 0.2 s time constant
        limit = 0.1 if 0.8 <= pos[0] <= 1.8 else 1.0
        pos[0] += min(wanted, limit) * DT_S
    assert max(leads) <= spec.max_lead_m + 1e-9
    # Held back, the reference waits near the limit instead of running ahead at the leg speed...
    inside = [r for r in refs if 1.2 <= r.position_ned_m[0] <= 1.7]
    assert all(r.velocity_ned_m_s[0] < 0.2 for r in inside)
    # ...and once the vehicle is out it carries on to the goal without ever passing it.
    assert max(r.position_ned_m[0] for r in refs) <= 3.0 + 1e-12
    assert refs[-1].phase in ("hover", "done") and abs(pos[0] - 3.0) < spec.goal_tolerance_m


def test_a_vehicle_pushed_back_stops_the_reference_which_never_moves_backwards() -> None:
    ref = MissionReference(_spec())
    ref.begin_legs(0.0, START_NED_M)
    pos = START_NED_M.copy()
    last = -math.inf
    for k in range(1, 400):
        pos[0] = 0.3 - 0.001 * k  # pushed backwards past the start of the leg
        r = ref.update(k * DT_S, pos)
        assert r.position_ned_m[0] >= last
        last = r.position_ned_m[0]
    assert r.velocity_ned_m_s == pytest.approx((0.0, 0.0, 0.0))


def test_folded_arms_on_the_ground_do_not_step_the_take_off_climb() -> None:
    """The contact push's speed floor is for the legs: a climb whose arms read folded still ramps."""
    spec = dataclasses.replace(
        _spec(), contact_speed_m_s=0.8, takeoff_speed_m_s=0.4, start_enu_m=(0.0, 0.0, 1.0)
    )
    ref = MissionReference(spec)
    ref.start(0.0, np.zeros(3), 0.0)
    climb = [ref.update(k * DT_S, np.zeros(3), (0.6, 0.6)).velocity_ned_m_s[2] for k in range(1, 31)]
    assert climb[0] == pytest.approx(-spec.accel_limit_m_s2 * DT_S)
    assert np.diff(climb).min() >= -spec.accel_limit_m_s2 * DT_S - 1e-9  # never faster than the ramp


def test_the_take_off_climb_ramps_too_and_waits_for_the_vehicle() -> None:
    spec = MissionSpec(
        start_enu_m=(0.0, 0.0, 1.0),
        takeoff_speed_m_s=0.5,
        segments=(MissionSegment(to_enu_m=(1.0, 0.0, 1.0), speed_m_s=0.25),),
        accel_limit_m_s2=1.0,
        max_lead_m=0.3,
    )
    ref = MissionReference(spec)
    ref.start(0.0, np.zeros(3), 0.3)
    r = ref.update(DT_S, np.zeros(3))
    assert r.phase == "takeoff" and r.heading_rad == 0.3
    assert r.velocity_ned_m_s[2] == pytest.approx(-1.0 * DT_S)  # speeding up from rest, upwards
    for k in range(2, 600):  # still on the ground: the climb reference stops 0.3 m above it
        r = ref.update(k * DT_S, np.zeros(3))
    assert r.position_ned_m[2] == pytest.approx(-0.3, abs=1e-6) and r.phase == "takeoff"
    t, pos = 600 * DT_S, np.zeros(3)
    while r.phase == "takeoff":
        t += DT_S
        r = ref.update(t, pos)
        pos = np.asarray(r.position_ned_m)
    assert r.phase == "leg" and r.heading_rad == pytest.approx(math.pi / 2)  # first leg: east


def test_a_heading_offset_yaws_the_nose_but_not_the_line() -> None:
    spec = dataclasses.replace(
        _spec(), segments=(MissionSegment(to_enu_m=(0.0, 3.0, 0.8), heading_offset_rad=math.radians(-10.0)),)
    )
    refs = _fly_following(MissionReference(spec), 12.0)
    legs = [r for r in refs if r.phase == "leg"]
    assert all(r.heading_rad == pytest.approx(math.radians(-10.0)) for r in legs)
    assert all(r.position_ned_m[1] == pytest.approx(0.0) for r in legs)  # still straight north
    assert refs[-1].position_ned_m == pytest.approx((3.0, 0.0, -0.8))


def test_when_the_arms_open_the_held_back_reference_comes_back_to_the_exit_lead() -> None:
    spec = dataclasses.replace(_spec(speed_m_s=0.5, lead_m=1.0), exit_lead_m=0.2)
    ref = MissionReference(spec)
    ref.begin_legs(0.0, START_NED_M)
    pos = START_NED_M.copy()
    leads = []
    for k in range(1, round(20.0 / DT_S) + 1):  # ~2 s to the passage, 10 s through it at 10 cm/s
        in_passage = 0.8 <= pos[0] < 1.8
        r = ref.update(k * DT_S, pos, (1.0, 1.0) if in_passage else (0.0, 0.0))
        leads.append(r.position_ned_m[0] - pos[0])
        target = np.asarray(r.position_ned_m, dtype=float)
        # Held back in the passage (10 cm/s), free outside it.
        pos = np.array([min(target[0], pos[0] + 0.1 * DT_S), 0.0, -0.8]) if in_passage else target
    assert max(leads) > 0.8  # the lead built up in the passage (the gate approaches max_lead_m) ...
    exit_k = next(i for i, lead in enumerate(leads) if i > 0 and leads[i - 1] > 0.8 and lead < 0.5)
    assert leads[exit_k] <= 0.2 + 0.5 * DT_S  # ... is cut to the exit lead as the arms open


def test_without_the_exit_lead_the_reference_keeps_its_lead() -> None:
    spec = dataclasses.replace(_spec(speed_m_s=0.5, lead_m=1.0), exit_lead_m=0.0)
    ref = MissionReference(spec)
    ref.begin_legs(0.0, START_NED_M)
    pos = np.array([1.8, 0.0, -0.8])  # a vehicle that just left the passage, the reference far ahead
    ref._progress_m = 2.8  # the test sets the state a held-back leg leaves behind
    ref.update(DT_S, pos, (1.0, 1.0))
    r = ref.update(2 * DT_S, pos, (0.0, 0.0))
    assert r.position_ned_m[0] >= 2.8


def test_a_settled_hover_waits_for_the_vehicle_to_reach_the_goal_before_the_landing() -> None:
    spec = dataclasses.replace(_spec(length_m=1.0), hover_settled=True, hover_s=1.0)
    ref = MissionReference(spec)
    ref.begin_legs(0.0, START_NED_M)
    goal = np.array([1.0, 0.0, -0.8])
    pos = START_NED_M.copy()
    t = 0.0
    while ref.phase != "hover":
        t += DT_S
        r = ref.update(t, pos)
        pos = np.asarray(r.position_ned_m, dtype=float)
    t_hover = t
    far = goal + np.array([0.4, 0.0, 0.0])  # surged 0.4 m past the goal ...
    while t < t_hover + 3.0:
        t += DT_S
        ref.update(t, far)
    assert ref.phase == "hover"  # ... so no landing yet
    while ref.phase == "hover":
        t += DT_S
        ref.update(t, goal)
    assert t - (t_hover + 3.0) == pytest.approx(1.0, abs=2 * DT_S)  # hover_s once it is there


def _held_at_an_entrance(spec: MissionSpec, hold_s: float = 6.0) -> list[tuple[Reference, float, bool]]:
    """The vehicle tracks the reference up to an entrance at 0.8 m, then sits there with its arms folded
    for ``hold_s`` and goes on: (reference, vehicle north, folded) per step."""
    ref = MissionReference(spec)
    ref.begin_legs(0.0, START_NED_M)
    pos = START_NED_M.copy()
    out = []
    held_since = None
    for k in range(1, round(20.0 / DT_S)):
        t = k * DT_S
        folded = pos[0] >= 0.8 and (held_since is None or t - held_since < hold_s)
        r = ref.update(t, pos, (math.radians(40.0), math.radians(40.0)) if folded else (0.0, 0.0))
        out.append((r, float(pos[0]), folded))
        if pos[0] >= 0.8 and held_since is None:
            held_since = t
        if not folded:
            pos[0] += min((r.position_ned_m[0] - pos[0]) / 0.2, 1.0) * DT_S
    return out


def test_at_an_entrance_the_contact_push_comes_at_once_and_never_winds_up() -> None:
    slow = dataclasses.replace(
        _spec(speed_m_s=0.3, lead_m=0.4), contact_fold_rad=math.radians(8.0), contact_speed_m_s=0.0,
        release_hold_s=0.0,
    )
    pushed = dataclasses.replace(slow, contact_speed_m_s=0.8)
    plain, firm = _held_at_an_entrance(slow), _held_at_an_entrance(pushed)

    def lead_after(run: list[tuple[Reference, float, bool]], s: float) -> float:
        first = next(i for i, (_, _, folded) in enumerate(run) if folded)
        r, north, _ = run[first + round(s / DT_S)]
        return r.position_ned_m[0] - north

    # from the touch the pushed reference runs at the floor at once: 0.15 s later (before the gate slows
    # it at half the cap) it leads by the floor's extra 0.5 m/s worth more than the plain one
    assert lead_after(firm, 0.15) - lead_after(plain, 0.15) == pytest.approx((0.8 - 0.3) * 0.15, abs=0.005)
    # held for seconds, both leads stay at the one cap, max_lead_m
    assert lead_after(plain, 5.0) == pytest.approx(0.4, abs=0.02)
    assert max(r.position_ned_m[0] - north for r, north, folded in firm if folded) <= 0.4 + 1e-9
    assert lead_after(firm, 5.0) == pytest.approx(0.4, abs=0.02)
    # folded, the feed-forward is the floor while the lead builds, then the reference waits
    speeds = [r.velocity_ned_m_s[0] for r, _, folded in firm if folded]
    assert max(speeds) == pytest.approx(0.8, abs=1e-9)
    assert speeds[-1] < 0.05
    # released, the leg goes on at its own speed to the goal
    after = [r for r, _, folded in firm[-round(3.0 / DT_S) :] if not folded]
    assert after and max(r.velocity_ned_m_s[0] for r in after) <= 0.3 + 1e-9
    assert firm[-1][0].phase in ("hover", "done")


def _popped_in(spec: MissionSpec) -> list[tuple[Reference, float, bool]]:
    """Held 2 s at an entrance at 0.8 m with the arms folded, the vehicle then slides into the passage
    at 0.6 m/s whatever the reference asks (the walls let go of it), is held again 0.4 m in for 2 s, and
    slides out of the passage at 1.8 m: (reference, vehicle north, folded) per step."""
    ref = MissionReference(spec)
    ref.begin_legs(0.0, START_NED_M)
    pos = START_NED_M.copy()
    out = []
    holds_at_m = [0.8, 1.2]
    held_since: float | None = None
    for k in range(1, round(20.0 / DT_S)):
        t = k * DT_S
        folded = 0.8 <= pos[0] < 1.8
        r = ref.update(t, pos, (math.radians(40.0), math.radians(40.0)) if folded else (0.0, 0.0))
        out.append((r, float(pos[0]), folded))
        if held_since is None and holds_at_m and pos[0] >= holds_at_m[0]:
            held_since = t
            holds_at_m.pop(0)
        if held_since is not None and t - held_since < 2.0:
            continue
        held_since = None
        if folded:
            pos[0] += 0.6 * DT_S
        else:
            pos[0] += min((r.position_ned_m[0] - pos[0]) / 0.2, 1.0) * DT_S
    return out


def _pushed_spec() -> MissionSpec:
    """A 0.3 m/s leg with the contact push (0.8 m/s floor, 0.4 m lead cap), the release off."""
    slow = _spec(speed_m_s=0.3, lead_m=0.4)
    return dataclasses.replace(slow, contact_speed_m_s=0.8, release_hold_s=0.0)


def test_a_held_frame_that_pops_in_is_followed_at_the_release_lead_and_speed() -> None:
    pushed = _pushed_spec()
    braked = dataclasses.replace(pushed, release_hold_s=1.0, release_speed_m_s=0.3, release_lead_m=0.1)

    def sliding(
        run: list[tuple[Reference, float, bool]], lo_m: float, hi_m: float
    ) -> list[tuple[float, float]]:
        """(lead, reference speed) while the vehicle slides folded from lo_m to hi_m."""
        return [
            (r.position_ned_m[0] - north, r.velocity_ned_m_s[0])
            for r, north, folded in run
            if folded and lo_m + 0.06 <= north < hi_m
        ]

    # without the brake the reference keeps the lead it built and runs on with the popped-in frame
    free = sliding(_popped_in(pushed), 0.8, 1.2)
    assert min(lead for lead, _ in free) > 0.25 and max(v for _, v in free) > 0.5
    # with it: at most the release lead ahead once the frame has gained release_progress_m, at the release
    # speed
    run = _popped_in(braked)
    braked_slide = sliding(run, 0.8, 1.2)
    assert max(lead for lead, _ in braked_slide) <= 0.1 + 1e-9
    assert max(v for _, v in braked_slide) <= 0.3 + 1e-9
    # held again inside, the contact push presses on (its lead, not the release's) ...
    held_inside = [r.position_ned_m[0] - north for r, north, folded in run if folded and 1.2 <= north < 1.21]
    assert max(held_inside) == pytest.approx(0.4, abs=0.02)
    # ... and is braked again when the frame moves on; through, the leg reaches its goal
    assert max(lead for lead, _ in sliding(run, 1.2, 1.8)) <= 0.1 + 1e-9
    assert run[-1][0].phase in ("hover", "done")


def test_without_a_hold_the_release_brake_leaves_the_contact_push_alone() -> None:
    """A frame that slides straight in (never held release_hold_s) keeps the contact push."""
    pushed = _pushed_spec()
    braked = dataclasses.replace(pushed, release_hold_s=3.0)
    speeds = [r.velocity_ned_m_s[0] for r, _, folded in _popped_in(braked) if folded]
    plain = [r.velocity_ned_m_s[0] for r, _, folded in _popped_in(pushed) if folded]
    assert speeds == plain


def test_a_stale_arm_imu_while_held_is_unknown_not_no_contact_and_starts_nothing() -> None:
    """Held at an entrance with the arms folded, the reference leads by up to max_lead_m; the folds then
    go unknown (a stale IMU): that is not the arms opening, so the exit re-anchoring does not pull the
    reference back to exit_lead_m, and the release does not start."""
    spec = dataclasses.replace(_spec(speed_m_s=0.3, lead_m=1.0), exit_lead_m=0.2)
    ref = MissionReference(spec)
    ref.begin_legs(0.0, START_NED_M)
    pos = START_NED_M.copy()
    unknown_from: float | None = None
    leads: list[float] = []
    for k in range(1, round(20.0 / DT_S) + 1):
        t = k * DT_S
        at_wedge = pos[0] >= 0.8
        if at_wedge and unknown_from is None:
            unknown_from = t + 3.0
        unknown = unknown_from is not None and t >= unknown_from
        r = ref.update(t, pos, None if unknown else ((1.0, 1.0) if at_wedge else (0.0, 0.0)),
                       fold_unknown=unknown)
        pos = np.asarray(r.position_ned_m, dtype=float)
        pos[0] = min(pos[0], 0.8)
        if unknown:
            leads.append(r.position_ned_m[0] - pos[0])
    assert leads and min(leads) > 0.5  # still the contact's lead, not cut to the exit lead


def _held_off_centre(spec: MissionSpec, folds: tuple[float, float], t_end_s: float = 6.0,
                     moves: bool = False) -> list[tuple[Reference, np.ndarray]]:
    """The vehicle tracks the reference to an entrance at 0.8 m and stands there with ``folds`` (left,
    right); with ``moves`` it follows the reference sideways (the walk), never along the leg."""
    ref = MissionReference(spec, VehicleParams())
    ref.begin_legs(0.0, START_NED_M)
    pos = START_NED_M.copy()
    out = []
    for k in range(1, round(t_end_s / DT_S) + 1):
        at = pos[0] >= 0.8
        r = ref.update(k * DT_S, pos, folds if at else (0.0, 0.0))
        out.append((r, pos.copy()))
        target = np.asarray(r.position_ned_m, dtype=float)
        if not at:
            pos = target.copy()
            pos[0] = min(pos[0], 0.8)
        elif moves:
            pos[1] = target[1]
    return out


def test_an_off_centre_entrance_walks_the_line_away_from_the_more_folded_arm_without_pressing() -> None:
    spec = dataclasses.replace(_spec(speed_m_s=0.3, lead_m=1.0), release_hold_s=0.0)
    geo = entrance_geometry(VehicleParams())
    run = _held_off_centre(spec, (math.radians(60), math.radians(10)))
    at = [(r, p) for r, p in run if p[0] >= 0.8]
    shifts = [r.position_ned_m[1] for r, _ in at]
    # left arm folded more: the vehicle is left of the opening, the line walks right (+east), at most
    # the vehicle's side lead beside a vehicle that does not move
    assert shifts[-1] == pytest.approx(geo.side_lead_m, abs=1e-9)
    assert all(b >= a - 1e-12 for a, b in itertools.pairwise(shifts))
    walking = [(r, p) for (r, p), s0, s1 in zip(at[1:], shifts, shifts[1:], strict=False) if s1 > s0]
    assert walking and all(r.position_ned_m[0] - p[0] <= spec.centring_max_lead_m + 1e-9 for r, p in walking)
    # walked as far as it may with the folds still lopsided, it still does not press: the frame stands
    # (and the app's no-progress abort ends it safely), where a push tips a frame that cannot go in
    last_leads = [r.position_ned_m[0] - p[0] for r, p in at[-60:]]
    assert max(last_leads) <= spec.centring_max_lead_m + 1e-9
    # the other way round, the other side; arms folded alike leave the line alone
    mirrored = _held_off_centre(spec, (math.radians(10), math.radians(60)))
    assert mirrored[-1][0].position_ned_m[1] == pytest.approx(-geo.side_lead_m, abs=1e-9)
    alike = _held_off_centre(spec, (math.radians(40), math.radians(35)))
    assert all(r.position_ned_m[1] == 0.0 for r, _ in alike)


def test_the_centring_walks_at_most_a_guard_radius_beside_the_leg_and_only_at_an_entrance() -> None:
    spec = dataclasses.replace(_spec(speed_m_s=0.3, lead_m=1.0), release_hold_s=0.0)
    geo = entrance_geometry(VehicleParams())
    followed = _held_off_centre(spec, (math.radians(60), math.radians(10)), t_end_s=10.0, moves=True)
    assert max(r.position_ned_m[1] for r, _ in followed) == pytest.approx(geo.max_shift_m, abs=1e-9)
    # deeper than geometry.depth_m past the first fold the walls guide the frame: no walk starts there
    ref = MissionReference(spec, VehicleParams())
    ref.begin_legs(0.0, START_NED_M)
    ref.update(DT_S, np.array([0.8, 0.0, -0.8]), (math.radians(40), math.radians(40)))  # the first fold
    deep = np.array([0.8 + geo.depth_m + 0.01, 0.0, -0.8])
    r = ref.update(2 * DT_S, deep, (math.radians(60), math.radians(10)))
    assert r.position_ned_m[1] == 0.0


def test_the_centrings_lengths_come_from_the_vehicle() -> None:
    v = VehicleParams()
    geo = entrance_geometry(v)
    assert geo.side_lead_m == pytest.approx((v.full_width_m - v.folded_width_m) / 2)
    assert geo.max_shift_m == pytest.approx(v.guard_radius_m)
    assert geo.depth_m == pytest.approx(v.arm_length_m * math.cos(v.beta_folded_rad) + v.guard_radius_m)
    assert geo.clear_m == pytest.approx(v.full_width_m)
    wider = dataclasses.replace(v, full_width_m=0.45, guard_radius_m=0.1)
    assert entrance_geometry(wider).side_lead_m == pytest.approx((0.45 - v.folded_width_m) / 2)
