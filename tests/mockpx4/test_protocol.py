"""The MAVLink behaviour a client can observe, on a stand-in vehicle at rest (no sockets, sim time)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mav

from squeeze_onboard.mockpx4.modes import FlightMode
from squeeze_onboard.mockpx4.parameters import PARAM_TYPE_INT32, int32_to_wire
from squeeze_onboard.mockpx4.params import AutopilotParams
from tests.mockpx4.helpers import CLIENT_COMPID, CLIENT_SYSID, Bench, command, from_client

ARM = mav.MAV_CMD_COMPONENT_ARM_DISARM


def _position_setpoint(x: float, y: float, z: float) -> object:
    return from_client(
        mav.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, mav.MAV_FRAME_LOCAL_NED, 2552, x, y, z, 0, 0, 0, 0, 0, 0, 0.0, 0.0
        )
    )


def test_heartbeat_identity_and_states() -> None:
    bench = Bench()
    bench.run(1.1)
    hb = bench.take("HEARTBEAT")
    assert len(hb) == 2  # 1 Hz
    assert (hb[0].type, hb[0].autopilot, hb[0].base_mode, hb[0].system_status) == (2, 12, 1, 3)
    assert hb[0].custom_mode == FlightMode.HOLD.custom_mode
    bench.ack(command(ARM, 1.0))
    bench.run(1.0)
    hb = bench.take("HEARTBEAT")[-1]
    assert hb.base_mode == 129 and hb.system_status == mav.MAV_STATE_ACTIVE


def test_ack_addresses_the_sender() -> None:
    bench = Bench()
    ack = bench.ack(command(mav.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7))
    assert (ack.command, ack.target_system, ack.target_component) == (22, CLIENT_SYSID, CLIENT_COMPID)
    assert ack.result == mav.MAV_RESULT_TEMPORARILY_REJECTED  # disarmed
    assert bench.ack(command(31999)).result == mav.MAV_RESULT_UNSUPPORTED


def test_arming_needs_fused_vision_and_health_bits_follow_it() -> None:
    bench = Bench()
    bench.run(0.5, vision=False)
    status = bench.take("SYS_STATUS")[-1]
    assert status.onboard_control_sensors_present & mav.MAV_SYS_STATUS_SENSOR_VISION_POSITION
    assert not status.onboard_control_sensors_health & mav.MAV_SYS_STATUS_SENSOR_VISION_POSITION
    assert not status.onboard_control_sensors_health & mav.MAV_SYS_STATUS_PREARM_CHECK
    assert bench.take("LOCAL_POSITION_NED")  # PX4 streams it while invalid: validity is in the health bits
    assert bench.ack(command(ARM, 1.0)).result == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert any(b"Arming denied" in m.text.encode() for m in bench.take("STATUSTEXT"))
    bench.run(0.5)
    status = bench.take("SYS_STATUS")[-1]
    assert status.onboard_control_sensors_health & mav.MAV_SYS_STATUS_SENSOR_VISION_POSITION
    assert status.onboard_control_sensors_health & mav.MAV_SYS_STATUS_PREARM_CHECK
    lpos = bench.take("LOCAL_POSITION_NED")[-1]
    assert lpos.z == pytest.approx(-0.07, abs=0.01)
    assert bench.ack(command(ARM, 1.0)).result == mav.MAV_RESULT_ACCEPTED
    assert bench.ap.armed


def test_ev_ctrl_zero_means_no_position_estimate() -> None:
    bench = Bench(AutopilotParams(px4_params=("EKF2_EV_CTRL=0",)))
    bench.run(0.5)
    assert not bench.ap.status(bench.t).local_position_valid
    assert bench.ack(command(ARM, 1.0)).result == mav.MAV_RESULT_TEMPORARILY_REJECTED


def _odometry(estimator_type: int, q: tuple[float, float, float, float], t_s: float) -> object:
    cov = [math.nan] + [0.0] * 20
    return from_client(
        mav.MAVLink_odometry_message(
            int(t_s * 1e6),
            mav.MAV_FRAME_LOCAL_NED,
            mav.MAV_FRAME_BODY_FRD,
            0.0,
            0.0,
            -0.07,
            list(q),
            math.nan,
            math.nan,
            math.nan,
            math.nan,
            math.nan,
            math.nan,
            cov,
            cov,
            0,
            estimator_type,
        )
    )


def test_odometry_vision_fused_mocap_ignored_bad_quaternion_rejected() -> None:
    bench = Bench()
    for k in range(50):
        bench.send(_odometry(mav.MAV_ESTIMATOR_TYPE_MOCAP, (1.0, 0.0, 0.0, 0.0), bench.t))
        bench.run(0.01, vision=False)
        del k
    assert bench.ap.vision_samples_fused == 0 and not bench.ap.status(bench.t).local_position_valid
    for _ in range(50):
        bench.send(_odometry(mav.MAV_ESTIMATOR_TYPE_VISION, (1.0, 0.0, 0.0, 0.0), bench.t))
        bench.run(0.01, vision=False)
    assert bench.ap.vision_samples_fused == 50 and bench.ap.status(bench.t).local_position_valid
    bench.send(_odometry(mav.MAV_ESTIMATOR_TYPE_VIO, (1.0, 0.01, 0.0, 0.0), bench.t))
    assert bench.ap.vision_samples_rejected == 1


def test_vision_gap_resets_the_fusion() -> None:
    bench = Bench()
    bench.run(0.3)
    resets = bench.ap.estimate.reset_counter
    bench.run(0.3, vision=False)  # > ev_reset_gap_s (0.2 s), < EKF2_NOAID_TOUT (5 s)
    assert bench.ap.status(bench.t).local_position_valid
    bench.run(0.1)
    assert bench.ap.estimate.reset_counter == resets + 1
    # EKF2 dead-reckons until EKF2_NOAID_TOUT (5 s): valid just before, invalid just after
    bench.run(4.8, vision=False)
    assert bench.ap.status(bench.t).local_position_valid
    bench.run(0.3, vision=False)
    assert not bench.ap.status(bench.t).local_position_valid


def test_the_dead_reckoning_limit_is_ekf2_noaid_tout_applied_live() -> None:
    bench = Bench()
    bench.run(0.3)
    bench.ap.params.set("EKF2_NOAID_TOUT", 500_000)  # [us] PX4's minimum
    bench.run(0.45, vision=False)
    assert bench.ap.status(bench.t).local_position_valid
    bench.run(0.1, vision=False)
    assert not bench.ap.status(bench.t).local_position_valid


def test_kill_disarms_immediately() -> None:
    bench = Bench()
    bench.run(0.3)
    bench.ack(command(ARM, 1.0))
    assert bench.ack(command(ARM, 0.0, 21196.0)).result == mav.MAV_RESULT_ACCEPTED
    assert not bench.ap.armed


def test_offboard_switch_needs_a_fresh_setpoint_and_loss_falls_back() -> None:
    # As PX4 SITL (tests/conformance): disarmed, OFFBOARD can be selected without a setpoint, but
    # arming needs a fresh one; armed, a switch without one is refused.
    bench = Bench(AutopilotParams(px4_params=("EKF2_EV_CTRL=15", "COM_OBL_RC_ACT=4")))
    bench.run(0.3)
    set_offboard = command(mav.MAV_CMD_DO_SET_MODE, 1.0, 6.0, 0.0)
    assert bench.ack(set_offboard).result == mav.MAV_RESULT_ACCEPTED
    assert bench.ap.mode is FlightMode.OFFBOARD
    assert bench.ack(command(ARM, 1.0)).result == mav.MAV_RESULT_TEMPORARILY_REJECTED
    assert "Preflight Fail: No offboard signal" in [m.text for m in bench.take("STATUSTEXT")]
    bench.send(_position_setpoint(0.0, 0.0, -1.0))
    bench.run(1.5)  # older than COM_OF_LOSS_T = 1 s: stale
    assert bench.ack(command(ARM, 1.0)).result == mav.MAV_RESULT_TEMPORARILY_REJECTED
    bench.send(_position_setpoint(0.0, 0.0, -1.0))
    assert bench.ack(command(ARM, 1.0)).result == mav.MAV_RESULT_ACCEPTED
    bench.run(0.9)
    assert bench.ap.mode is FlightMode.OFFBOARD
    bench.run(0.2)
    assert bench.ap.mode is FlightMode.LAND  # COM_OBL_RC_ACT = 4
    bench.ack(command(ARM, 0.0, 21196.0))
    assert bench.ap.mode is FlightMode.OFFBOARD  # the failsafe ended with the disarm: back to the choice
    bench.run(2.0)
    assert bench.ap.mode is FlightMode.OFFBOARD  # disarmed: no failsafe, but no arming either
    assert bench.ack(command(ARM, 1.0)).result == mav.MAV_RESULT_TEMPORARILY_REJECTED


def test_request_message_and_message_interval() -> None:
    bench = Bench()
    ack = bench.ack(command(mav.MAV_CMD_REQUEST_MESSAGE, 148.0))
    assert ack.result == mav.MAV_RESULT_ACCEPTED
    version = bench.take("AUTOPILOT_VERSION")
    assert len(version) == 1 and version[0].capabilities & mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert bench.ack(command(mav.MAV_CMD_REQUEST_MESSAGE, 9999.0)).result == mav.MAV_RESULT_DENIED
    assert (
        bench.ack(command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, 4000.0)).result == mav.MAV_RESULT_ACCEPTED
    )
    bench.received.clear()
    bench.run(1.0)
    assert 245 <= len(bench.take("ATTITUDE")) <= 251  # 250 Hz, one per 4 ms loop
    bench.ack(command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, 30.0, -1.0))
    bench.run(0.5)
    assert not bench.take("ATTITUDE")


def test_timesync_requests_are_answered_and_px4_sends_its_own() -> None:
    bench = Bench()
    bench.run(1.0)
    own = bench.take("TIMESYNC")
    assert 9 <= len(own) <= 11 and all(m.tc1 == 0 and m.ts1 > 0 for m in own)
    bench.send(from_client(mav.MAVLink_timesync_message(0, 123456)))
    reply = [m for m in bench.ap.drain(bench.link) if m.get_type() == "TIMESYNC"]
    assert len(reply) == 1 and reply[0].ts1 == 123456 and reply[0].tc1 > 0


def test_param_read_is_bytewise_and_unknown_names_are_ignored() -> None:
    bench = Bench()
    bench.send(from_client(mav.MAVLink_param_request_read_message(1, 1, b"COM_OBL_RC_ACT", -1)))
    bench.send(from_client(mav.MAVLink_param_set_message(1, 1, b"NO_SUCH_PARAM", 1.0, 9)))
    bench.send(from_client(mav.MAVLink_param_set_message(7, 1, b"MIS_TAKEOFF_ALT", 1.0, 9)))  # other system
    values = [m for m in bench.ap.drain(bench.link) if m.get_type() == "PARAM_VALUE"]
    assert len(values) == 1
    assert values[0].param_type == PARAM_TYPE_INT32 and values[0].param_value == int32_to_wire(5)
    assert bench.ap.params.get("MIS_TAKEOFF_ALT") == 2.5


def test_mission_download_is_answered_empty() -> None:
    bench = Bench()
    bench.send(from_client(mav.MAVLink_mission_request_list_message(1, 1, 0)))
    count = [m for m in bench.ap.drain(bench.link) if m.get_type() == "MISSION_COUNT"]
    assert len(count) == 1 and count[0].count == 0 and count[0].target_system == CLIENT_SYSID


def test_takeoff_reaches_mis_takeoff_alt_on_the_standin() -> None:
    """The commander accepts takeoff when armed and switches to TAKEOFF (the stand-in does not move)."""
    bench = Bench()
    bench.run(0.3)
    bench.ack(command(ARM, 1.0))
    assert bench.ack(command(mav.MAV_CMD_NAV_TAKEOFF, *[math.nan] * 7)).result == mav.MAV_RESULT_ACCEPTED
    assert bench.ap.mode is FlightMode.TAKEOFF
    bench.run(0.2)
    assert np.all(bench.ap.status(bench.t).motor_thrust_n > bench.ap.p.motor_thrust_idle_n)


_FLOATS = st.floats(allow_nan=True, allow_infinity=True, width=32)


@settings(max_examples=150, deadline=None)
@given(
    st.sampled_from([400, 22, 21, 20, 176, 511, 512, 520, 185, 246, 0, 65535]),
    st.lists(_FLOATS, min_size=7, max_size=7),
)
def test_any_command_gets_exactly_one_ack_and_never_raises(cmd: int, params: list[float]) -> None:
    bench = Bench()
    bench.run(0.05)
    ack = bench.ack(command(cmd, *params))
    assert ack.command == cmd
    assert ack.result in (
        mav.MAV_RESULT_ACCEPTED,
        mav.MAV_RESULT_TEMPORARILY_REJECTED,
        mav.MAV_RESULT_DENIED,
        mav.MAV_RESULT_UNSUPPORTED,
    )
    bench.run(0.05)  # and the autopilot keeps running


@settings(max_examples=100, deadline=None)
@given(st.integers(0, 0xFFFF), st.lists(_FLOATS, min_size=16, max_size=16))
def test_garbage_setpoints_and_vision_are_rejected_without_corrupting_the_estimate(
    mask: int, v: list[float]
) -> None:
    bench = Bench()
    bench.run(0.2)
    before = bench.ap.estimate.position_ned_m.copy()
    bench.send(from_client(mav.MAVLink_set_position_target_local_ned_message(0, 1, 1, 1, mask, *v[:11])))
    bench.send(from_client(mav.MAVLink_set_attitude_target_message(0, 1, 1, mask & 0xFF, v[:4], *v[4:8])))
    bench.send(from_client(mav.MAVLink_vision_position_estimate_message(0, *v[:6])))
    bench.ap.step(bench.t, bench.state)
    after = bench.ap.estimate.position_ned_m
    assert np.all(np.isfinite(after))
    if not all(math.isfinite(x) for x in v[:3]):
        np.testing.assert_allclose(after, before, atol=0.05)


@pytest.mark.parametrize(
    "child_frame",
    [mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_ENU, mav.MAV_FRAME_LOCAL_FLU, mav.MAV_FRAME_BODY_FRD, 99],
)
def test_odometry_with_a_velocity_in_any_child_frame_is_taken_not_raised(child_frame: int) -> None:
    """The velocity frame is ODOMETRY's child_frame_id, as PX4 reads it; once a frame name that the
    dialect lacks made every ODOMETRY with a finite velocity raise out of handle_message."""
    bench = Bench()
    cov = [float("nan")] * 21
    for k in range(20):
        odometry = mav.MAVLink_odometry_message(
            k * 20_000, mav.MAV_FRAME_LOCAL_NED, child_frame, 0.0, 0.0, -0.05, [1.0, 0.0, 0.0, 0.0],
            0.0, 0.0, 0.0, float("nan"), float("nan"), float("nan"), cov, cov, 0,
            mav.MAV_ESTIMATOR_TYPE_VISION, 100,
        )  # fmt: skip
        bench.send(from_client(odometry))
        bench.run(0.02, vision=False)
    assert bench.ap.vision_samples_fused >= 19
