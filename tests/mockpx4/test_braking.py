"""The mock's failsafe Land with the vehicle in motion, judged as real PX4 SITL is
(tests/px4sitl/test_failsafe_land_px4.py, tests/conformance/landing.py): it brakes on PX4's jerk-limited
curve, overshoots where Land began, comes back slowly and touches down nearly still. Until
2026-12-24 the mock flew straight back to the point of entry and touched down at 0.3-0.6 m/s, which
tipped the frame over on the floor after a link loss in the passage (docs/SAFETY.md)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from squeeze_onboard.mockpx4.ekf import EkfOutput
from squeeze_onboard.mockpx4.land_detector import LandDetector
from squeeze_onboard.mockpx4.mc_position_control import McPositionControl
from squeeze_onboard.mockpx4.modes import FlightMode
from squeeze_onboard.mockpx4.parameters import ParamStore
from squeeze_onboard.mockpx4.params import AutopilotParams
from squeeze_onboard.mockpx4.px4_params import px4_param_defs
from squeeze_onboard.mockpx4.px4control import PositionSetpoint
from squeeze_onboard.mockpx4.smoothing import HorizontalSmoothing, braking_distance_m
from squeeze_onboard.mockpx4.topics import SensorCombined, VehicleStatus
from tests.conformance.landing import CRUISE_NORTH_M_S, CRUISE_S, Sample, judge
from tests.mockpx4.helpers import command, from_client
from tests.mockpx4.test_closed_loop import AP_DT_S, Flight

HOVER_UP_M = 0.8
POSITION_YAW_MASK, VELOCITY_YAW_MASK = 2552, 2503
_NAN3 = np.full(3, math.nan)


def _setpoint(f: Flight, mask: int, pos: tuple[float, float, float], vel: tuple[float, float, float]) -> None:
    f.ap.handle_message(
        f.link,
        from_client(
            mav.MAVLink_set_position_target_local_ned_message(
                0, 1, 1, mav.MAV_FRAME_LOCAL_NED, mask, *pos, *vel, 0, 0, 0, 0.0, 0.0
            )
        ),
        f.t,
    )


def _hover_in_offboard(f: Flight, hover_s: float) -> None:
    """As tests/px4sitl's hover_in_offboard: setpoints 0.8 m up, OFFBOARD, arm, hover ``hover_s``."""
    g = f.sim.state.position_ned_m.copy()
    hover = (float(g[0]), float(g[1]), float(g[2]) - HOVER_UP_M)

    def stream_hover() -> None:
        _setpoint(f, POSITION_YAW_MASK, hover, (0.0, 0.0, 0.0))

    f.fly(0.5, each=stream_hover)
    assert f.send(command(mav.MAV_CMD_DO_SET_MODE, 1.0, 6.0)).result == mav.MAV_RESULT_ACCEPTED  # type: ignore[attr-defined]
    assert f.send(command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)).result == mav.MAV_RESULT_ACCEPTED  # type: ignore[attr-defined]
    f.fly(hover_s, each=stream_hover)


def _sample(f: Flight) -> Sample:
    s = f.sim.state
    p, v = s.position_ned_m, s.velocity_ned_m_s
    return Sample(
        f.t, float(p[0]), float(p[2]), float(v[0]), float(v[1]), float(v[2]), s.on_ground, s.crashed
    )


def test_the_offboard_loss_land_brakes_overshoots_and_touches_down_as_real_px4() -> None:
    f = Flight(origin=False)  # as real PX4 SITL indoors: no global position, Land aims where it began
    f.ap.params.set("COM_OBL_RC_ACT", 4)  # Land (as the app's preflight sets it)
    _hover_in_offboard(f, 6.0)
    samples: list[Sample] = []

    def cruise() -> None:
        _setpoint(f, VELOCITY_YAW_MASK, (0.0, 0.0, 0.0), (CRUISE_NORTH_M_S, 0.0, 0.0))
        samples.append(_sample(f))

    f.fly(CRUISE_S, each=cruise)
    loss_t = f.t
    assert f.fly(15.0, until=lambda: not f.ap.armed, each=lambda: samples.append(_sample(f)))
    assert f.ap.mode is FlightMode.LAND or not f.ap.armed
    assert max(s.v_north_m_s for s in samples if s.t_s < loss_t) > 0.7 * CRUISE_NORTH_M_S
    verdict = judge(samples, loss_t)
    print(f"mock: {verdict}")  # beside real PX4's (pytest -s)
    assert not verdict.problems(), (verdict.problems(), verdict)


def test_the_smoothing_brakes_within_the_jerk_limit_and_settles_on_its_target() -> None:
    jerk, acc, dt = 4.0, 3.0, 0.004
    sm = HorizontalSmoothing(np.zeros(2), np.array([0.86, 0.0]), np.zeros(2))
    prev_acc, furthest, stop_t = sm.acceleration.copy(), 0.0, None
    for i in range(int(15.0 / dt)):  # the final approach slows with the distance (v ~ 2 a d j / 4 a^2)
        sm.update(dt, jerk, acc, 12.0)
        assert float(np.linalg.norm(sm.acceleration - prev_acc)) <= jerk * dt + 1e-12
        assert float(np.linalg.norm(sm.acceleration)) <= acc + 1e-12
        prev_acc = sm.acceleration.copy()
        furthest = max(furthest, float(sm.position[0]))
        if stop_t is None and sm.velocity[0] <= 0.0:
            stop_t = (i + 1) * dt
    assert stop_t == pytest.approx(math.sqrt(2 * 0.86 / jerk), abs=0.05)  # a jerk-limited brake
    assert 0.2 < furthest < 0.5
    np.testing.assert_allclose(sm.position, 0.0, atol=0.01)
    np.testing.assert_allclose(sm.velocity, 0.0, atol=0.01)


def test_the_braking_stop_point_is_px4s() -> None:
    # PX4's computeBrakingDistanceFromVelocity(v, j, a, 0.6 j) = v (v / 2a + 0.6)
    assert braking_distance_m(1.0, 4.0, 3.0) == pytest.approx(1.0 / 6.0 + 0.6)
    assert braking_distance_m(0.0, 4.0, 3.0) == 0.0


def test_attitude_offboard_flies_on_without_a_position_and_its_loss_is_a_descent() -> None:
    """As real PX4 SITL (tests/px4sitl/test_failsafe_land_px4.py): vision gone, EKF2_NOAID_TOUT at its
    minimum, OFFBOARD on attitude setpoints stays; when they stop, Land without a position descends."""
    f = Flight(origin=False)
    f.ap.params.set("COM_OBL_RC_ACT", 4)
    _hover_in_offboard(f, 5.0)
    f.ap.params.set("EKF2_NOAID_TOUT", 500_000)
    hover_thrust = f.ap.params.get("MPC_THR_HOVER")

    def stream_level() -> None:
        f.ap.handle_message(
            f.link,
            from_client(
                mav.MAVLink_set_attitude_target_message(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, hover_thrust)
            ),
            f.t,
        )

    f.vision = False
    modes: set[FlightMode] = set()
    f.fly(3.0, each=lambda: (stream_level(), modes.add(f.ap.mode)))
    assert modes == {FlightMode.OFFBOARD}
    assert not f.ap.status(f.t).local_position_valid
    assert f.fly(20.0, until=lambda: not f.ap.armed), "never landed and disarmed"
    assert f.sim.state.on_ground and not f.sim.state.crashed


def _est(velocity_ned: tuple[float, float, float]) -> EkfOutput:
    return EkfOutput(
        0.0,
        np.array([1.0, 0, 0, 0]),
        np.zeros(3),
        np.zeros(3),
        np.array(velocity_ned),
        np.zeros(3),
        True,
        True,
        0,
    )


def test_ground_contact_comes_after_a_third_of_the_land_time_and_drops_the_horizontal_thrust() -> None:
    """PX4's land detector (user guide): ground contact when there is no vertical or horizontal movement
    (LNDMC_Z_VEL_MAX, LNDMC_XY_VEL_MAX: 1.5 m/s, so a drifting estimate still counts) and the descent has
    stopped; the position loop then sets its horizontal thrust to zero. Until 2026-12-24 the mock had
    no such stage and, its land detector at 0.3 m/s, pushed a landed frame along the floor after a
    drifting dead-reckoned estimate (a 5 s link loss: 47 deg on the floor)."""
    params = ParamStore(px4_param_defs())
    p = AutopilotParams()
    land = LandDetector(p, params)
    land.landed = False  # in the air, descending in Land
    status = VehicleStatus(0.0, True, FlightMode.LAND, False)
    imu = SensorCombined(0.0, np.zeros(3), np.array([0.0, 0.0, -9.81]), 0.0, 0.0)
    drifting = _est((0.8, 0.0, 0.02))  # on the floor, the estimate drifting at 0.8 m/s
    contact_at = None
    for k in range(int(p.land_detect_time_s / AP_DT_S)):
        land.update(k * AP_DT_S, status, drifting, 0.5, imu)
        if land.ground_contact and contact_at is None:
            contact_at = k * AP_DT_S
    assert contact_at == pytest.approx(p.land_detect_time_s / 3.0, abs=2 * AP_DT_S)
    pos = McPositionControl(params)
    descend = np.array([math.nan, math.nan, 0.7])
    sp = PositionSetpoint(np.array([-1.0, 0.0, math.nan]), descend, _NAN3, 0.0, math.nan)  # 1 m behind
    kw = {"landed": False, "landing": True, "failsafe": False}
    pushing = pos.update(0.0, AP_DT_S, drifting, sp, None, **kw, ground_contact=False)
    level = pos.update(0.0, AP_DT_S, drifting, sp, None, **kw, ground_contact=True)
    assert _tilt_deg_q(pushing.quat_wxyz) > 5.0 and _tilt_deg_q(level.quat_wxyz) < 1e-6


def _tilt_deg_q(q: np.ndarray) -> float:
    _w, x, y, _z = (float(c) for c in q)
    return math.degrees(math.acos(min(1.0, 1.0 - 2.0 * (x * x + y * y))))
