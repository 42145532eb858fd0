"""The blind stop (control/blind_stop.py): dead reckoning on the autopilot's attitude and accelerometer,
a brake that stops a point mass, and finding where a frozen pose began."""

from __future__ import annotations

import math

import numpy as np
import pytest

from squeeze_onboard.control.blind_stop import (
    BlindStop,
    BlindStopParams,
    MotionHistory,
    measured_acceleration_ne,
    tilt_acceleration_ne,
)
from squeeze_onboard.model import GRAVITY_M_S2
from squeeze_onboard.model.rotations import euler_zyx_to_quat, quat_to_rotation

PARAMS = BlindStopParams(math.radians(20.0), 4.0, 2.0, 0.05, 2.0)
DT_S = 0.004


def _q(roll_deg: float, pitch_deg: float, yaw_deg: float = 0.0) -> tuple[float, float, float, float]:
    q = euler_zyx_to_quat(math.radians(roll_deg), math.radians(pitch_deg), math.radians(yaw_deg))
    return (float(q[0]), float(q[1]), float(q[2]), float(q[3]))


def _tilt_deg(q: tuple[float, float, float, float]) -> float:
    return math.degrees(math.acos(float(quat_to_rotation(np.asarray(q))[2, 2])))


def test_a_frame_holding_its_height_accelerates_g_tan_tilt_along_its_tilt() -> None:
    np.testing.assert_allclose(tilt_acceleration_ne(_q(0, 0)), 0.0, atol=1e-12)
    g_tan = GRAVITY_M_S2 * math.tan(math.radians(10.0))
    np.testing.assert_allclose(tilt_acceleration_ne(_q(0, -10)), (g_tan, 0.0), atol=1e-9)  # nose down: north
    np.testing.assert_allclose(tilt_acceleration_ne(_q(10, 0)), (0.0, g_tan), atol=1e-9)  # right roll: east
    # facing east, nose down: east
    np.testing.assert_allclose(tilt_acceleration_ne(_q(0, -10, 90)), (0.0, g_tan), atol=1e-9)
    # past 60 deg it says nothing about level flight
    np.testing.assert_allclose(tilt_acceleration_ne(_q(70, 0)), 0.0)


def test_the_accelerometer_gives_the_same_in_level_flight_and_the_wall_forces_besides() -> None:
    q = _q(0, -10)
    R = quat_to_rotation(np.asarray(q))
    hover_force_frd = np.array([0.0, 0.0, -GRAVITY_M_S2 / math.cos(math.radians(10.0))])
    np.testing.assert_allclose(
        measured_acceleration_ne(hover_force_frd, q), tilt_acceleration_ne(q), atol=1e-9
    )
    # held by a wall: the same tilt, but the specific force has a wall's push back north
    wall = R.T @ np.array([-2.0, 0.0, 0.0])
    a = measured_acceleration_ne(hover_force_frd + wall, q)
    assert a[0] == pytest.approx(tilt_acceleration_ne(q)[0] - 2.0, abs=1e-9)


def _fly(
    stop: BlindStop, v0: tuple[float, float], seconds: float
) -> tuple[np.ndarray, list[float], list[bool]]:
    """A point mass that takes each commanded attitude at once: the brake's own plant."""
    v = np.array(v0, dtype=float)
    tilts, braking = [], []
    t = stop.started_s
    for _ in range(int(seconds / DT_S)):
        cmd = stop.command(t, 0.0)
        tilts.append(_tilt_deg(cmd.quat_ned_frd_wxyz))
        braking.append(cmd.braking)
        a = tilt_acceleration_ne(cmd.quat_ned_frd_wxyz)
        v += a * DT_S
        t += DT_S
        stop.propagate(t, a)
    return v, tilts, braking


def test_the_brake_stops_a_frame_within_its_tilt_limit_then_holds_level() -> None:
    v0 = (1.9, 0.3)
    stop = BlindStop(PARAMS, np.array(v0), 10.0, 0.0)
    v, tilts, braking = _fly(stop, v0, 2.0)
    assert float(np.linalg.norm(v)) < PARAMS.stopped_m_s
    assert max(tilts) <= 20.0 + 1e-6
    assert max(tilts) > 19.0  # it used the tilt it had
    assert stop.stopped_s is not None and stop.stopped_s - 10.0 < 1.2  # 1.9 m/s at 3.6 m/s^2 and the tail
    end = braking.index(False)
    assert all(not b for b in braking[end:]) and max(tilts[end:]) < 1e-6  # level from then on


def test_the_brake_ends_at_its_time_limit_whatever_the_estimate() -> None:
    stop = BlindStop(PARAMS, np.array([1.0, 0.0]), 0.0, 0.0)
    for k in range(int(3.0 / DT_S)):  # an estimate that never comes down (nothing propagates it)
        cmd = stop.command(k * DT_S, None)
    assert not cmd.braking and stop.stopped_s == pytest.approx(PARAMS.brake_max_s, abs=DT_S)


def test_sinking_asks_for_more_thrust_and_climbing_for_less() -> None:
    stop = BlindStop(PARAMS, np.zeros(2), 0.0, 0.0)
    level = stop.command(0.0, 0.0).specific_thrust_m_s2
    assert level == pytest.approx(GRAVITY_M_S2)
    assert stop.command(0.0, 0.5).specific_thrust_m_s2 == pytest.approx(GRAVITY_M_S2 + 2.0 * 0.5)
    assert stop.command(0.0, -0.5).specific_thrust_m_s2 < level


def test_the_heading_is_kept() -> None:
    stop = BlindStop(PARAMS, np.array([0.0, 0.5]), 0.0, math.radians(30.0))
    q = stop.command(0.0, 0.0).quat_ned_frd_wxyz
    R = quat_to_rotation(np.asarray(q))
    assert math.degrees(math.atan2(R[1, 0], R[0, 0])) == pytest.approx(30.0, abs=3.0)


def test_a_frozen_pose_is_found_where_it_began_and_its_speed_carried_to_now() -> None:
    rng = np.random.default_rng(5)
    h = MotionHistory(2.0)
    # 0.8 m/s north until t = 1.0, then the pose stands still (noise 2 mm) while the frame pitches
    # nose down 10 deg (PX4's attitude) and its accelerometer says so
    q = _q(0, -10)
    f = np.array([0.0, 0.0, -GRAVITY_M_S2 / math.cos(math.radians(10.0))])
    for k in range(240):
        t = k / 120.0
        x = 0.8 * min(t, 1.0)
        h.add_pose(
            t, (x + rng.normal(0, 0.002), rng.normal(0, 0.002), -0.8), (0.8 if t < 1.0 else 0.0, 0.0, 0.0)
        )
        h.add_attitude(t, q if t >= 1.0 else _q(0, 0))
        h.add_imu(t, f if t >= 1.0 else np.array([0.0, 0.0, -GRAVITY_M_S2]), q if t >= 1.0 else _q(0, 0))
    since = h.still_since(0.01)
    assert since is not None and 0.98 <= since <= 1.03
    start = h.velocity_before(since)
    assert start is not None and start[0] == pytest.approx(0.8)
    v = h.carried(start, since, 239 / 120.0)
    assert v[0] == pytest.approx(
        0.8 + GRAVITY_M_S2 * math.tan(math.radians(10.0)) * (239 / 120.0 - since), abs=0.05
    )


def test_a_hover_before_the_freeze_reads_as_still_from_the_start_at_rest() -> None:
    h = MotionHistory(2.0)
    for k in range(120):
        h.add_pose(k / 120.0, (1.0, 0.0, -0.8), (0.0, 0.0, 0.0))
    assert h.still_since(0.01) == 0.0
    assert h.velocity_before(0.5) is not None and not h.velocity_before(0.0 + 1e-9).any()  # type: ignore[union-attr]
    assert h.velocity_before(0.0) is None  # nothing older
