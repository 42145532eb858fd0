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
    spec = dataclasses.replace(_hook_spec(), takeoff_speed_m_s=0.4, start_enu_m=(0.0, 0.0, 1.0))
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


def _retry_spec(**kw: object) -> MissionSpec:
    base = dataclasses.replace(
        _spec(speed_m_s=0.3, lead_m=1.0), retry_stall_s=1.5, retry_back_off_m=0.4, retry_hold_s=2.0
    )
    return dataclasses.replace(base, **kw)  # type: ignore[arg-type]


def _fly_into_a_wedge(
    spec: MissionSpec, fold_rad: tuple[float, float], wedge_north_m: float = 0.8, release_after: int = 99
) -> tuple[MissionReference, list[Reference]]:
    """The vehicle follows the reference, but is held at ``wedge_north_m`` with its arms folded as
    ``fold_rad`` (left, right) while it is there, for the first ``release_after`` tries."""
    ref = MissionReference(spec)
    ref.begin_legs(0.0, START_NED_M)
    pos = START_NED_M.copy()
    out: list[Reference] = []
    for k in range(1, round(40.0 / DT_S) + 1):
        held = len(ref.retries) < release_after and pos[0] >= wedge_north_m
        fold = fold_rad if held else (0.0, 0.0)
        r = ref.update(k * DT_S, pos, fold)
        out.append(r)
        pos = np.asarray(r.position_ned_m, dtype=float)
        if held:
            pos[0] = min(pos[0], wedge_north_m)
        if r.phase == "hover":
            break
    return ref, out


def test_without_retry_a_wedged_vehicle_is_pushed_on_and_the_reference_never_backs_off() -> None:
    ref, out = _fly_into_a_wedge(_retry_spec(retry_stall_s=0.0), (1.0, 0.2))
    north = [r.position_ned_m[0] for r in out]
    assert not ref.retries
    assert all(b >= a - 1e-12 for a, b in itertools.pairwise(north))
    assert max(north) == pytest.approx(0.8 + 1.0, abs=1e-6)  # stuck one max_lead ahead of the wedge


def test_a_wedge_backs_the_reference_off_and_the_next_try_runs_right_of_a_left_wedge() -> None:
    spec = _retry_spec(max_retries=2)
    ref, out = _fly_into_a_wedge(spec, (1.0, 0.2), release_after=1)  # left arm folded: too far left
    assert len(ref.retries) == 1
    leg, t_retry, shift, cause = ref.retries[0]
    # wedged on the line: 3 cm right
    assert leg == 0 and cause == "wedge" and shift == pytest.approx(spec.retry_shift_m)
    after = [r for r in out if r.timestamp_s > t_retry]
    north = np.array([r.position_ned_m[0] for r in after])
    assert north.min() == pytest.approx(0.8 - spec.retry_back_off_m, abs=1e-6)  # backed off 0.4 m
    assert max(abs(r.velocity_ned_m_s[0]) for r in after) <= spec.retry_speed_m_s + 1e-9
    # The next try: east (right of a north leg) by the shift, at least at the retry speed.
    later = [r for r in after if r.position_ned_m[0] > 1.0]
    assert later and all(r.position_ned_m[1] == pytest.approx(shift) for r in later[:50])
    assert max(r.velocity_ned_m_s[0] for r in later) == pytest.approx(spec.retry_speed_m_s)
    # Through and clear: the shift fades out before the goal, which is reached on the line.
    assert out[-1].phase == "hover" and abs(out[-1].position_ned_m[1]) < 1e-3


def test_a_right_wedge_shifts_left_a_symmetric_one_not_at_all_and_retries_are_limited() -> None:
    ref, _ = _fly_into_a_wedge(_retry_spec(max_retries=1), (0.2, 1.0))
    assert [r.shift_m for r in ref.retries] == [pytest.approx(-0.03)]
    ref, _ = _fly_into_a_wedge(_retry_spec(max_retries=3), (1.0, 1.0))
    assert len(ref.retries) == 3 and all(r.shift_m == 0.0 for r in ref.retries)


def test_a_wedge_that_fires_again_with_its_retries_used_up_is_recorded_as_retries_exhausted() -> None:
    spec = _retry_spec(max_retries=2)
    ref, out = _fly_into_a_wedge(spec, (1.0, 1.0))  # wedged on every try
    assert len(ref.retries) == 2
    exhausted = ref.retries_exhausted
    assert exhausted is not None and (exhausted.leg, exhausted.cause) == (0, "wedge")
    # The third wedge: retry_stall_s after the last try met the wedge again, with no back-off of its own.
    assert exhausted.time_s > ref.retries[-1].time_s + spec.retry_hold_s + spec.retry_stall_s
    after = [r.position_ned_m[0] for r in out if r.timestamp_s > exhausted.time_s]
    assert all(b >= a - 1e-12 for a, b in itertools.pairwise(after))  # the mission itself pushes on
    through, _ = _fly_into_a_wedge(spec, (1.0, 1.0), release_after=2)  # freed on the last try
    assert len(through.retries) == 2 and through.retries_exhausted is None
    off, _ = _fly_into_a_wedge(_retry_spec(retry_stall_s=0.0), (1.0, 1.0))  # no wedge rule: nothing to use up
    assert off.retries_exhausted is None


def test_sliding_slowly_through_with_the_arms_folded_is_not_a_wedge() -> None:
    spec = _retry_spec()
    ref = MissionReference(spec)
    ref.begin_legs(0.0, START_NED_M)
    pos = START_NED_M.copy()
    for k in range(1, round(20.0 / DT_S) + 1):
        r = ref.update(k * DT_S, pos, (1.0, 1.0))  # folded all the time ...
        pos = pos + np.array([0.05 * DT_S, 0.0, 0.0])  # ... creeping at 5 cm/s
        assert r.position_ned_m[0] >= pos[0] - 1.0 - 1e-9
    assert not ref.retries


def test_a_heading_offset_yaws_the_nose_but_not_the_line() -> None:
    spec = dataclasses.replace(
        _spec(), segments=(MissionSegment(to_enu_m=(0.0, 3.0, 0.8), heading_offset_rad=math.radians(-10.0)),)
    )
    refs = _fly_following(MissionReference(spec), 12.0)
    legs = [r for r in refs if r.phase == "leg"]
    assert all(r.heading_rad == pytest.approx(math.radians(-10.0)) for r in legs)
    assert all(r.position_ned_m[1] == pytest.approx(0.0) for r in legs)  # still straight north
    assert refs[-1].position_ned_m == pytest.approx((3.0, 0.0, -0.8))


def test_a_vehicle_wedged_inside_the_opening_is_not_backed_out() -> None:
    """The arms fold only backwards: past retry_max_depth_m beyond the first fold there is no way back."""
    spec = _retry_spec()
    ref = MissionReference(spec)
    ref.begin_legs(0.0, START_NED_M)
    pos = START_NED_M.copy()
    for k in range(1, round(20.0 / DT_S) + 1):
        folded = pos[0] >= 0.5  # arms fold from 0.5 m on (the entrance) ...
        r = ref.update(k * DT_S, pos, (1.0, 0.2) if folded else (0.0, 0.0))
        pos = np.asarray(r.position_ned_m, dtype=float)
        pos[0] = min(pos[0], 0.8)  # ... and the vehicle sticks 0.3 m further in
    assert not ref.retries
    assert r.position_ned_m[0] == pytest.approx(0.8 + spec.max_lead_m, abs=1e-3)  # it pushes on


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
    spec = _spec(speed_m_s=0.5, lead_m=1.0)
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
    slow = dataclasses.replace(_spec(speed_m_s=0.3, lead_m=1.0), contact_fold_rad=math.radians(8.0))
    pushed = dataclasses.replace(slow, contact_speed_m_s=0.8, contact_max_lead_m=0.4)
    plain, firm = _held_at_an_entrance(slow), _held_at_an_entrance(pushed)

    def lead_after(run: list[tuple[Reference, float, bool]], s: float) -> float:
        first = next(i for i, (_, _, folded) in enumerate(run) if folded)
        r, north, _ = run[first + round(s / DT_S)]
        return r.position_ned_m[0] - north

    # from the touch the pushed reference runs at the floor at once: 0.15 s later (before the gate slows
    # it at half the cap) it leads by the floor's extra 0.5 m/s worth more than the plain one
    assert lead_after(firm, 0.15) - lead_after(plain, 0.15) == pytest.approx((0.8 - 0.3) * 0.15, abs=0.005)
    # held for seconds, the plain lead winds up towards max_lead_m, the pushed one stays at its cap
    assert lead_after(plain, 5.0) > 0.8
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
    """A 0.3 m/s leg with the contact push (0.8 m/s floor, 0.4 m lead cap), the brake off."""
    slow = _spec(speed_m_s=0.3, lead_m=1.0)
    return dataclasses.replace(slow, contact_speed_m_s=0.8, contact_max_lead_m=0.4)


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
    # with it: at most the release lead ahead once the frame has gained retry_progress_m, at the release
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


def _fly_at_an_offset_opening(
    spec: MissionSpec,
    opening_east_m: float,
    t_end_s: float = 30.0,
    within_m: float = 0.02,
    ref: MissionReference | None = None,
) -> list[tuple[Reference, np.ndarray, tuple[float, float]]]:
    """An opening at north 0.8 to 1.8 m whose centre is ``opening_east_m`` off the leg's line. Its
    geometry as the fold angles see it: more than ``within_m`` off the centre (2 cm: w/2 - l) the near arm
    folds to its stop and the far one hardly, and the frame cannot go in; within it both fold alike and it
    passes. The vehicle follows the reference with a 0.3 s lag: (reference, vehicle position, folds) per
    step. ``ref``: the reference generator to fly (its retries are read after), a new one by default."""
    ref = MissionReference(spec) if ref is None else ref
    ref.begin_legs(0.0, START_NED_M)
    pos = START_NED_M.copy()
    out = []
    for k in range(1, round(t_end_s / DT_S) + 1):
        off = pos[1] - opening_east_m  # + : right (east) of the opening's centre
        inside = 0.8 <= pos[0] <= 1.8
        if not inside:
            fold = (0.0, 0.0)
        elif abs(off) > within_m:
            fold = (0.1, 1.0) if off > 0.0 else (1.0, 0.1)  # the near arm at its stop
        else:
            fold = (0.9, 0.9)
        r = ref.update(k * DT_S, pos, fold)
        out.append((r, pos.copy(), fold))
        north_before = pos[0]
        pos = pos + (np.asarray(r.position_ned_m) - pos) * (DT_S / 0.3)
        if north_before <= 0.8 < pos[0] and abs(pos[1] - opening_east_m) > within_m:
            pos[0] = 0.8  # the wedge: the near ring against its wall end
        if r.phase in ("hover", "done"):
            break
    return out


def test_an_off_centre_entrance_walks_the_line_away_from_the_more_folded_arm_until_it_goes_in() -> None:
    plain = dataclasses.replace(
        _spec(speed_m_s=0.5, lead_m=1.0), contact_speed_m_s=0.8, contact_max_lead_m=0.4
    )
    centring = dataclasses.replace(plain, centring_rate_m_s_rad=0.15)
    # without the centring the frame stays wedged at the entrance, the line where it was
    wedged = _fly_at_an_offset_opening(plain, 0.05, t_end_s=20.0)
    assert max(p[0] for _, p, _ in wedged) <= 0.8 + 1e-9
    assert all(r.position_ned_m[1] == 0.0 for r, _, _ in wedged)
    for opening_east in (0.05, -0.05):  # right, then left of the line
        run = _fly_at_an_offset_opening(centring, opening_east)
        side = math.copysign(1.0, opening_east)
        east_ref = np.array([r.position_ned_m[1] for r, _, _ in run])
        east_ff = np.array([r.velocity_ned_m_s[1] for r, _, _ in run])
        # the line only ever moves towards the opening, never beyond centring_max_shift_m
        assert (side * np.diff(east_ref) >= -1e-12).sum() > 0
        assert np.abs(east_ref).max() <= centring.centring_max_shift_m + 1e-12
        # while it walks, the cross-track feed-forward is the line's rate (the derivative of the reference)
        walking = [i for i in range(1, len(run)) if run[i][0].velocity_ned_m_s[1] != 0.0]
        assert walking
        for i in walking:
            assert east_ff[i] == pytest.approx((east_ref[i] - east_ref[i - 1]) / DT_S, rel=1e-6)
        # ... at the rate per radian of asymmetry beyond the dead band (0.9 rad here)
        assert side * east_ff[walking[0]] == pytest.approx(0.15 * (0.9 - centring.centring_asymmetry_rad))
        # ... and meanwhile the reference presses on by at most centring_max_lead_m, not the contact
        # push's 0.4 m, and the line runs at most centring_side_lead_m beside the vehicle
        for i in walking:
            r, p, _ = run[i]
            assert r.position_ned_m[0] - p[0] <= centring.centring_max_lead_m + 1e-9
            assert abs(r.position_ned_m[1] - p[1]) <= centring.centring_side_lead_m + 1e-9
        # the frame got in: through the opening within 2 cm of its centre, and to the goal
        through = [p for _, p, _ in run if 1.0 <= p[0] <= 1.6]
        assert through and all(abs(p[1] - opening_east) <= 0.02 + 1e-9 for p in through)
        # once through with its arms open, the shift fades out: the goal is reached on the line
        assert run[-1][0].phase in ("hover", "done") and abs(run[-1][0].position_ned_m[1]) < 1e-3


def test_arms_that_fold_alike_or_within_the_dead_band_leave_the_line_where_it_is() -> None:
    spec = dataclasses.replace(_spec(speed_m_s=0.5, lead_m=1.0), centring_rate_m_s_rad=0.15)
    for fold in ((0.9, 0.9), (0.9, 0.9 - spec.centring_asymmetry_rad + 0.01)):
        ref = MissionReference(spec)
        ref.begin_legs(0.0, START_NED_M)
        pos = START_NED_M.copy()
        for k in range(1, round(12.0 / DT_S) + 1):
            r = ref.update(k * DT_S, pos, fold if 0.8 <= pos[0] <= 1.8 else (0.0, 0.0))
            assert r.position_ned_m[1] == 0.0 and r.velocity_ned_m_s[1] == 0.0
            pos = np.asarray(r.position_ned_m, dtype=float)


def _entrance_centring_spec() -> MissionSpec:
    """The entrance centring: 2 cm behind the vehicle meanwhile, within 0.1 m of the first fold."""
    return dataclasses.replace(
        _spec(speed_m_s=0.5, lead_m=1.0),
        centring_rate_m_s_rad=0.15,
        centring_max_lead_m=-0.02,
        centring_max_depth_m=0.1,
    )


def test_the_centring_acts_at_an_entrance_only_and_may_hold_the_reference_behind_the_vehicle() -> None:
    spec = _entrance_centring_spec()
    ref = MissionReference(spec)
    ref.begin_legs(0.0, START_NED_M)
    pos = START_NED_M.copy()
    walked_behind = []
    for k in range(1, round(12.0 / DT_S) + 1):
        # the arms fold alike from 0.8 m; 0.2 m further in (past centring_max_depth_m) one folds more
        if pos[0] < 0.8:
            fold = (0.0, 0.0)
        elif pos[0] < 1.0:
            fold = (0.9, 0.9)
        else:
            fold = (1.0, 0.1)
        r = ref.update(k * DT_S, pos, fold)
        assert r.position_ned_m[1] == 0.0  # deep in the opening the asymmetry walks nothing
        pos = np.asarray(r.position_ned_m, dtype=float)
    assert pos[0] > 1.5  # and the reference went on
    # the same asymmetry at the first fold walks the line and holds the reference 2 cm behind the vehicle
    ref = MissionReference(spec)
    ref.begin_legs(0.0, START_NED_M)
    pos = START_NED_M.copy()
    for k in range(1, round(6.0 / DT_S) + 1):
        r = ref.update(k * DT_S, pos, (1.0, 0.1) if pos[0] >= 0.8 else (0.0, 0.0))
        if r.velocity_ned_m_s[1] != 0.0:
            walked_behind.append(r.position_ned_m[0] - pos[0])
        pos = np.asarray(r.position_ned_m, dtype=float)
        pos[0] = min(pos[0], 0.8)
    assert walked_behind and max(walked_behind) == pytest.approx(-0.02)
    assert r.position_ned_m[1] > 0.01  # to the right: away from the left arm, which folds more


def _held_off_centre_at(depth_m: float, centring_max_depth_m: float) -> tuple[float, float]:
    """(cross-track shift, lead) after a frame held ``depth_m`` past its first fold, one arm folded more."""
    spec = dataclasses.replace(
        _entrance_centring_spec(),
        contact_speed_m_s=0.8,
        contact_max_lead_m=1.0,
        centring_max_depth_m=centring_max_depth_m,
    )
    ref = MissionReference(spec)
    ref.begin_legs(0.0, START_NED_M)
    pos = START_NED_M.copy()
    held = False
    for k in range(1, round(6.0 / DT_S) + 1):
        # the arms fold alike from 0.8 m; at depth_m in the wall end holds the frame, the right arm folded
        # more, and it moves neither way (the line walks, the frame does not follow)
        if pos[0] < 0.8:
            fold = (0.0, 0.0)
        elif not held:
            fold = (0.9, 0.9)
        else:
            fold = (0.5, 1.0)
        r = ref.update(k * DT_S, pos, fold)
        if not held:
            pos = np.asarray(r.position_ned_m, dtype=float)
            held = pos[0] >= 0.8 + depth_m
    return float(r.position_ned_m[1]), float(r.position_ned_m[0] - pos[0])


def test_the_centrings_depth_decides_if_a_frame_held_on_a_wall_end_is_centred_or_pressed_on() -> None:
    # Where an off-centre frame stands on a wall end, 0.09 to 0.12 m past the first fold (docs/EVALUATION.md,
    # "The centring's depth"): a depth of 0.1 m leaves it to the push, 0.2 m walks the line towards the centre
    shift, lead = _held_off_centre_at(depth_m=0.12, centring_max_depth_m=0.1)
    assert shift == 0.0 and lead > 0.5
    shift, lead = _held_off_centre_at(depth_m=0.12, centring_max_depth_m=0.2)
    assert shift < -0.03  # to the left: away from the right arm, which folds more
    assert lead == pytest.approx(-0.02)  # and meanwhile no push: 2 cm behind the vehicle


def test_arms_that_read_open_for_a_moment_deep_in_the_opening_start_no_centring_there() -> None:
    spec = _entrance_centring_spec()
    ref = MissionReference(spec)
    ref.begin_legs(0.0, START_NED_M)
    pos = START_NED_M.copy()
    blink_at: float | None = None
    for k in range(1, round(12.0 / DT_S) + 1):
        # folded alike from 0.8 m; at 1.2 m both arms read open for one step (a bounce, a reading at the
        # threshold), then one folds more: the same obstacle, 0.4 m past its first fold
        if pos[0] < 0.8 or pos[0] > 1.8:
            fold = (0.0, 0.0)
        elif pos[0] < 1.2 or (blink_at is not None and k > blink_at):
            fold = (0.9, 0.9) if pos[0] < 1.2 else (1.0, 0.1)
        else:
            blink_at, fold = k, (0.0, 0.0)
        r = ref.update(k * DT_S, pos, fold)
        assert r.position_ned_m[1] == 0.0  # the line walks nothing in there ...
        if blink_at is not None and 1.25 < pos[0] < 1.7:
            assert r.position_ned_m[0] - pos[0] > 0.0  # ... nor is the reference held behind the vehicle
        pos = np.asarray(r.position_ned_m, dtype=float)
    assert blink_at is not None and pos[0] > 1.8


def test_the_walked_line_stops_centring_side_lead_m_beside_a_vehicle_that_does_not_move() -> None:
    spec = dataclasses.replace(_spec(speed_m_s=0.5, lead_m=1.0), centring_rate_m_s_rad=0.15)
    ref = MissionReference(spec)
    ref.begin_legs(0.0, START_NED_M)
    held = np.array([0.8, 0.0, -0.8])  # wedged and held sideways by the walls' friction
    for k in range(1, round(3.0 / DT_S) + 1):
        r = ref.update(k * DT_S, held, (1.0, 0.1))
    assert spec.centring_side_lead_m < spec.centring_max_shift_m
    assert r.position_ned_m[1] == pytest.approx(spec.centring_side_lead_m)
    assert r.velocity_ned_m_s[1] == 0.0  # stopped there: nothing fed forward


def _caught_on_a_wall_end(
    spec: MissionSpec,
    aside_m: float,
    fold_from_north_m: float = 0.76,
    caught_north_m: float = 0.78,
    tries_caught: int = 1,
    t_end_s: float = 40.0,
    hang_fold: tuple[float, float] | None = (0.0, 0.0),
) -> tuple[MissionReference, list[tuple[Reference, np.ndarray]]]:
    """The arms fold at ``fold_from_north_m`` (an entrance); at ``caught_north_m`` the springs throw the
    vehicle ``aside_m`` east of the line, where it hangs (a wall end in the notch between its nose guard
    and a side arm), its arms folded ``hang_fold``, for the first ``tries_caught`` tries. Otherwise it
    follows the reference with a 0.3 s lag, and the opening lets it through with its arms folded."""
    ref = MissionReference(spec)
    ref.begin_legs(0.0, START_NED_M)
    pos = START_NED_M.copy()
    out = []
    hanging = False
    for k in range(1, round(t_end_s / DT_S) + 1):
        if len(ref.retries) < tries_caught and pos[0] >= caught_north_m:
            hanging = True
        fold: tuple[float, float] | None = (0.0, 0.0)
        if hanging:
            fold = hang_fold
        elif fold_from_north_m <= pos[0] <= 1.8:
            fold = (0.6, 0.6)
        r = ref.update(k * DT_S, pos, fold)
        out.append((r, pos.copy()))
        pos = pos + (np.asarray(r.position_ned_m) - pos) * (DT_S / 0.3)
        if hanging and r.position_ned_m[0] < caught_north_m:
            hanging = False  # the reference backs off: the frame comes off the wall end with it
        if hanging:
            pos[0], pos[1] = caught_north_m, aside_m
        if r.phase in ("hover", "done"):
            break
    return ref, out


def _hook_spec(**kw: object) -> MissionSpec:
    base = dataclasses.replace(
        _spec(speed_m_s=0.5, lead_m=1.0), contact_speed_m_s=0.8, contact_max_lead_m=0.4, hook_stall_s=2.0
    )
    return dataclasses.replace(base, **kw)  # type: ignore[arg-type]


def test_a_vehicle_caught_on_a_wall_end_beside_the_line_backs_off_and_goes_in_on_the_second_try() -> None:
    spec = _hook_spec()
    ref, out = _caught_on_a_wall_end(spec, aside_m=0.10)
    assert [(r.leg, r.cause, r.shift_m) for r in ref.retries] == [(0, "hook", 0.0)]
    t_retry = ref.retries[0].time_s
    # It hung there from the first step it was thrown aside: hook_stall_s later the retry began.
    t_caught = next(r.timestamp_s for r, pos in out if pos[1] == 0.10)
    assert t_retry - t_caught == pytest.approx(spec.hook_stall_s, abs=2 * DT_S)
    after = [r for r, _ in out if r.timestamp_s > t_retry]
    north = np.array([r.position_ned_m[0] for r in after])
    assert north.min() == pytest.approx(0.78 - spec.retry_back_off_m, abs=1e-6)
    # Back on the line, through the opening, to the goal.
    assert all(r.position_ned_m[1] == 0.0 for r in after)
    assert out[-1][0].phase == "hover" and out[-1][1][0] > 2.9


def test_without_the_hook_rule_a_caught_vehicle_is_pushed_on_and_never_backed_off() -> None:
    ref, out = _caught_on_a_wall_end(_hook_spec(hook_stall_s=0.0), aside_m=0.10, t_end_s=20.0)
    assert not ref.retries and out[-1][0].phase == "leg"
    caught = [r for r, pos in out if pos[1] == 0.10]
    north = [r.position_ned_m[0] for r in caught]
    assert north == sorted(north)  # the reference never comes back


def test_a_vehicle_nearer_the_line_than_hook_off_line_m_is_not_caught() -> None:
    spec = _hook_spec()
    ref, out = _caught_on_a_wall_end(spec, aside_m=spec.hook_off_line_m - 0.005, t_end_s=20.0)
    assert not ref.retries and out[-1][0].phase == "leg"


def test_a_vehicle_stuck_beside_the_line_deep_in_the_opening_is_not_backed_out() -> None:
    """Past retry_max_depth_m beyond the first fold the frame is inside: its folded arms would jam."""
    spec = _hook_spec()
    ref, out = _caught_on_a_wall_end(
        spec, aside_m=0.05, fold_from_north_m=0.78, caught_north_m=1.2, t_end_s=20.0
    )
    assert not ref.retries and out[-1][0].phase == "leg"
    # The same, caught within retry_max_depth_m of the first fold: backed off.
    ref, _ = _caught_on_a_wall_end(
        spec, aside_m=0.05, fold_from_north_m=0.78, caught_north_m=0.85, t_end_s=20.0
    )
    assert [r.cause for r in ref.retries] == ["hook"]


def test_a_vehicle_caught_on_every_try_is_backed_off_at_most_max_retries() -> None:
    spec = _hook_spec(max_retries=2)
    ref, out = _caught_on_a_wall_end(spec, aside_m=0.10, tries_caught=99, t_end_s=40.0)
    assert [r.cause for r in ref.retries] == ["hook", "hook"]
    assert out[-1][0].phase == "leg"
    assert ref.retries_exhausted is not None and ref.retries_exhausted.cause == "hook"


def _hang_past_the_exit(
    spec: MissionSpec, hang_north_m: float, refold_from_m: float, hang_fold: tuple[float, float]
) -> tuple[MissionReference, Reference]:
    """Through the opening (folded from 0.76 to 1.8 m), the arms fold ``hang_fold`` again from
    ``refold_from_m`` on, and at ``hang_north_m`` the vehicle hangs 0.10 m beside the line."""
    ref = MissionReference(spec)
    ref.begin_legs(0.0, START_NED_M)
    pos = START_NED_M.copy()
    for k in range(1, round(20.0 / DT_S) + 1):
        hanging = pos[0] >= hang_north_m
        refolded = hang_fold if pos[0] >= refold_from_m else (0.0, 0.0)
        fold = (0.6, 0.6) if 0.76 <= pos[0] <= 1.8 else refolded
        r = ref.update(k * DT_S, pos, fold)
        pos = pos + (np.asarray(r.position_ned_m) - pos) * (DT_S / 0.3)
        if hanging:
            pos[0], pos[1] = hang_north_m, 0.10
    return ref, r


def test_a_vehicle_caught_at_the_exit_is_not_backed_into_the_opening() -> None:
    """A fold within retry_back_off_m of where the arms opened is the same obstacle's (its exit): a frame
    hanging there beside the line is not backed off into the opening it has just left."""
    spec = _hook_spec()
    ref, last = _hang_past_the_exit(spec, hang_north_m=1.85, refold_from_m=1.85, hang_fold=(0.3, 0.0))
    assert not ref.retries and last.phase == "leg"
    # The same hang 0.5 m past the exit (more than retry_back_off_m of open arms): a new entrance.
    ref, _ = _hang_past_the_exit(spec, hang_north_m=2.3, refold_from_m=2.28, hang_fold=(0.6, 0.6))
    assert ref.retries and all(r.cause == "hook" for r in ref.retries)


def test_a_vehicle_pressing_an_arm_back_beyond_hook_max_fold_or_without_arm_angles_is_not_backed_off() -> (
    None
):
    """An arm folded that far back is going in (the push and the centring work on it); without fresh arm
    angles the rule cannot tell a hook from an opening."""
    spec = _hook_spec()
    beyond = spec.hook_max_fold_rad + 0.02
    for hang_fold in ((beyond, 0.0), (0.0, beyond), None):
        ref, out = _caught_on_a_wall_end(spec, aside_m=0.10, hang_fold=hang_fold, t_end_s=20.0)
        assert not ref.retries and out[-1][0].phase == "leg", hang_fold
    within = spec.hook_max_fold_rad - 0.02
    ref, _ = _caught_on_a_wall_end(spec, aside_m=0.10, hang_fold=(within, 0.0), t_end_s=20.0)
    assert [r.cause for r in ref.retries] == ["hook"]


def test_a_vehicle_coming_back_from_a_surge_past_the_reference_is_not_backed_off() -> None:
    """Thrown past the reference (which waits for it, max_overrun_m), a vehicle creeping back beside the
    line is not held back by anything: no hook, though it folded its arms and stands beside the line."""
    spec = _hook_spec()
    ref = MissionReference(spec)
    ref.begin_legs(0.0, START_NED_M)
    pos = START_NED_M.copy()
    t = 0.0
    while pos[0] < 1.0:  # up to 1 m along the leg, following the reference
        t += DT_S
        r = ref.update(t, pos, (0.0, 0.0))
        pos = np.asarray(r.position_ned_m, dtype=float)
    thrown = pos + np.array([0.6, 0.2, 0.0])  # the springs throw it 0.6 m on and 0.2 m aside ...
    for k in range(round(6.0 / DT_S)):
        t += DT_S
        fold = (0.5, 0.0) if k < 30 else (0.0, 0.0)  # ... its arms swinging as it brakes
        ref.update(t, thrown, fold)
    assert not ref.retries


def _searched(spec: MissionSpec, centre_m: float) -> MissionReference:
    """The reference after a minute at an opening ``centre_m`` right of the line, 5 mm to spare a side."""
    ref = MissionReference(spec)
    _fly_at_an_offset_opening(spec, centre_m, t_end_s=60.0, within_m=0.005, ref=ref)
    return ref


def test_each_retry_flies_the_middle_of_where_the_touches_put_the_openings_centre() -> None:
    spec = dataclasses.replace(
        _hook_spec(hook_stall_s=0.0), retry_stall_s=1.0, max_retries=3, entrance_bracket_m=0.08
    )
    # 3 cm right of the line, 5 mm to spare: the touch on the line puts the centre in [0, 8] cm, the
    # retry at 4 cm (right arm folds more) in [0, 4], at 2 cm (left arm) in [2, 4], at 3 cm it goes in
    ref = _searched(spec, centre_m=0.03)
    assert [(r.cause, round(r.shift_m, 3)) for r in ref.retries] == [
        ("wedge", 0.04), ("wedge", 0.02), ("wedge", 0.03)
    ]
    assert ref.phase in ("hover", "done") and not ref.timed_out_legs
    # without the bracket a retry runs retry_shift_m beside where the vehicle was held, whatever the
    # touches before said: 2 cm off that centre the second and third tries step back and forth
    plain = _searched(dataclasses.replace(spec, entrance_bracket_m=0.0), centre_m=0.05)
    assert [round(r.shift_m, 3) for r in plain.retries] == [0.03, 0.06, 0.03]
    assert plain.phase == "leg"  # out of retries, still held at the entrance a minute on
    search = _searched(spec, centre_m=0.05)
    assert [round(r.shift_m, 3) for r in search.retries] == [0.04, 0.06, 0.05]
    assert search.phase in ("hover", "done") and not search.timed_out_legs


def test_a_touch_against_the_bracket_is_dropped_and_deep_touches_do_not_count() -> None:
    spec = dataclasses.replace(
        _hook_spec(hook_stall_s=0.0), retry_stall_s=1.0, max_retries=3, entrance_bracket_m=0.08
    )
    ref = MissionReference(spec)
    ref.begin_legs(0.0, START_NED_M)
    t = 0.0
    # at the entrance 2 cm right of the line with the left arm folded more: the centre is right of 2 cm;
    # a touch that then says it is left of the line contradicts that and is dropped
    for east, fold, duration in ((0.02, (1.0, 0.1), 0.5), (0.0, (0.1, 1.0), 2.0)):
        for _ in range(round(duration / DT_S)):
            t += DT_S
            ref.update(t, np.array([0.8, east, -0.8]), fold)
    assert [round(r.shift_m, 3) for r in ref.retries] == [0.05]
    # deeper than retry_max_depth_m past the first fold the folds are the passage's, not the entrance's
    deep = MissionReference(spec)
    deep.begin_legs(0.0, START_NED_M)
    t = 0.0
    for north, east in ((0.8, 0.0), (1.0, 0.06)):
        for _ in range(round(0.5 / DT_S)):
            t += DT_S
            deep.update(t, np.array([north, east, -0.8]), (0.1, 1.0) if north > 0.9 else (1.0, 0.1))
    assert deep._bracket == pytest.approx((0.0, 0.08))
    # the next obstacle (a fold after retry_back_off_m of open arms) starts from the whole bracket again
    for north, fold in ((1.2, (0.0, 0.0)), (1.7, (0.0, 0.0)), (1.75, (0.5, 0.5))):
        t += DT_S
        deep.update(t, np.array([north, 0.0, -0.8]), fold)
    assert deep._bracket == pytest.approx((-0.08, 0.08))


def _entry_spec(speed_m_s: float, entry_speed_m_s: float, entry: bool = True) -> MissionSpec:
    base = _spec(length_m=4.0, speed_m_s=speed_m_s, lead_m=1.0)
    segment = dataclasses.replace(base.segments[0], entry_enu_m=(0.3, 2.0, 0.8) if entry else None)
    return dataclasses.replace(
        base, segments=(segment,), entry_speed_m_s=entry_speed_m_s, entry_window_m=0.5
    )


def _speed_by_north(spec: MissionSpec) -> tuple[np.ndarray, np.ndarray]:
    refs = [r for r in _fly_following(MissionReference(spec), 20.0) if r.phase == "leg"]
    return np.array([r.position_ned_m[0] for r in refs]), np.array([r.velocity_ned_m_s[0] for r in refs])


def test_a_fast_leg_slows_to_the_entry_speed_before_its_entrance_and_speeds_up_after() -> None:
    spec = _entry_spec(speed_m_s=1.0, entry_speed_m_s=0.6)
    north, speed = _speed_by_north(spec)
    accel = np.diff(speed) / DT_S
    assert accel.min() >= -spec.accel_limit_m_s2 - 1e-6  # braked within the profile's limit ...
    window = (north >= 1.5) & (north <= 2.5)  # 2.0 m north, 0.3 m aside: its projection on the leg
    assert np.all(speed[window] <= 0.6 + 1e-9)  # ... to the entry speed where the window begins
    assert speed[window].min() == pytest.approx(0.6, abs=5e-3)
    before = (north > 0.8) & (north < 1.4)
    assert speed[before].max() > 0.7  # not slow all the way
    assert speed[north > 2.5].max() > 0.9  # back to the leg's speed past the window


def test_a_slow_leg_speeds_up_to_the_entry_speed_and_none_without_an_entrance_or_speed() -> None:
    north, speed = _speed_by_north(_entry_spec(speed_m_s=0.3, entry_speed_m_s=0.6))
    assert speed[north < 1.5].max() == pytest.approx(0.3, abs=1e-9)
    at_entrance = (north >= 1.8) & (north <= 2.5)
    assert speed[at_entrance].min() == pytest.approx(0.6, abs=1e-6)
    assert speed[north > 2.6].max() == pytest.approx(0.3, abs=1e-9)
    for spec in (_entry_spec(0.3, 0.6, entry=False), _entry_spec(0.3, 0.0)):
        _, plain = _speed_by_north(spec)
        assert plain.max() == pytest.approx(0.3, abs=1e-9)


def test_a_stale_arm_imu_while_wedged_is_unknown_not_no_contact_and_starts_nothing() -> None:
    """The wedge that starts a retry with known folds: the same flight with the folds unknown once the
    arms have folded (a stale IMU) neither retries (as a wedge) nor re-anchors as at an exit (no contact)."""
    spec = _retry_spec()
    known, _ = _fly_into_a_wedge(spec, (1.0, 0.2))
    assert known.retries  # the criterion fires on known folds
    ref = MissionReference(spec)
    ref.begin_legs(0.0, START_NED_M)
    pos = START_NED_M.copy()
    unknown_from: float | None = None
    norths: list[float] = []
    for k in range(1, round(20.0 / DT_S) + 1):
        t = k * DT_S
        at_wedge = pos[0] >= 0.8
        if at_wedge and unknown_from is None:
            unknown_from = t + 0.1
        unknown = unknown_from is not None and t >= unknown_from
        r = ref.update(t, pos, None if unknown else ((1.0, 0.2) if at_wedge else (0.0, 0.0)),
                       fold_unknown=unknown)
        pos = np.asarray(r.position_ned_m, dtype=float)
        pos[0] = min(pos[0], 0.8)
        if unknown:
            norths.append(r.position_ned_m[0])
    assert not ref.retries
    # Still the contact's state: the reference is not pulled back as at an exit (no contact).
    assert min(norths) >= 0.8 - 1e-9
