"""The MAVLink streams (PX4's mavlink_main streams and MAV_CMD_SET_MESSAGE_INTERVAL /
MAV_CMD_REQUEST_MESSAGE): per-link intervals, and each message built from the latest topics."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray
from pymavlink.dialects.v20 import common as mav

from squeeze_onboard.mockpx4.commander import Home
from squeeze_onboard.mockpx4.constants import EARTH_RADIUS_M
from squeeze_onboard.mockpx4.ekf import EkfOutput
from squeeze_onboard.mockpx4.mavlink_links import MavlinkLinks
from squeeze_onboard.mockpx4.modes import FlightMode, base_mode
from squeeze_onboard.mockpx4.params import AutopilotParams
from squeeze_onboard.mockpx4.rotations import quat_to_euler_zyx, quat_to_rotation, yaw_of_quat
from squeeze_onboard.mockpx4.topics import SensorCombined

FloatArray = NDArray[np.float64]
MAX_STREAM_RATE_HZ = 1000.0
BATTERY_CELLS = 3

# Streams the mock can send (periodically or on MAV_CMD_REQUEST_MESSAGE).
STREAM_IDS: dict[str, int] = {
    "heartbeat": mav.MAVLINK_MSG_ID_HEARTBEAT,
    "sys_status": mav.MAVLINK_MSG_ID_SYS_STATUS,
    "extended_sys_state": mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    "attitude": mav.MAVLINK_MSG_ID_ATTITUDE,
    "attitude_quaternion": mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    "local_position_ned": mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    "global_position_int": mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    "home_position": mav.MAVLINK_MSG_ID_HOME_POSITION,
    "odometry": mav.MAVLINK_MSG_ID_ODOMETRY,
    "altitude": mav.MAVLINK_MSG_ID_ALTITUDE,
    "battery_status": mav.MAVLINK_MSG_ID_BATTERY_STATUS,
    "highres_imu": mav.MAVLINK_MSG_ID_HIGHRES_IMU,
    "vfr_hud": mav.MAVLINK_MSG_ID_VFR_HUD,
    "timesync": mav.MAVLINK_MSG_ID_TIMESYNC,
    "estimator_status": mav.MAVLINK_MSG_ID_ESTIMATOR_STATUS,
}

SENSORS_PRESENT = (
    mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mav.MAV_SYS_STATUS_SENSOR_VISION_POSITION
    | mav.MAV_SYS_STATUS_AHRS
    | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mav.MAV_SYS_STATUS_PREARM_CHECK
)
SENSORS_ALWAYS_HEALTHY = (
    mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mav.MAV_SYS_STATUS_AHRS
    | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
)
# ESTIMATOR_STATUS.flags as PX4 SITL streams them (tests/conformance): 495 on the ground (including
# CONST_POS_MODE and POS_VERT_AGL, whether or not vision is fused), 303 in the air with a valid estimate.
EST_FLAGS_BASE = (
    mav.ESTIMATOR_ATTITUDE
    | mav.ESTIMATOR_VELOCITY_HORIZ
    | mav.ESTIMATOR_VELOCITY_VERT
    | mav.ESTIMATOR_POS_VERT_ABS
)
EST_FLAGS_HPOS = mav.ESTIMATOR_POS_HORIZ_REL | mav.ESTIMATOR_PRED_POS_HORIZ_REL
EST_FLAGS_GROUND = mav.ESTIMATOR_POS_VERT_AGL | mav.ESTIMATOR_CONST_POS_MODE


class StreamSource(Protocol):
    """The latest topics the streams read (the autopilot facade provides them)."""

    @property
    def estimate(self) -> EkfOutput: ...
    @property
    def armed(self) -> bool: ...
    @property
    def mode(self) -> FlightMode: ...
    @property
    def failsafe(self) -> bool: ...
    @property
    def landed(self) -> bool: ...
    @property
    def landed_state(self) -> int: ...
    @property
    def collective(self) -> float: ...
    @property
    def imu(self) -> SensorCombined: ...
    @property
    def home(self) -> Home: ...
    @property
    def global_origin(self) -> tuple[float, float, float] | None: ...
    def local_position_valid(self, now_s: float) -> bool: ...
    def global_position_valid(self, now_s: float) -> bool: ...
    def prearm_ok(self, now_s: float) -> bool: ...


def autopilot_version() -> Any:
    caps = (
        mav.MAV_PROTOCOL_CAPABILITY_MAVLINK2
        | mav.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        | mav.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
        | mav.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED
        | mav.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
        | mav.MAV_PROTOCOL_CAPABILITY_MISSION_INT
    )
    # PX4 1.16.0 release, type FIRMWARE_VERSION_TYPE_OFFICIAL (255).
    sw = (1 << 24) | (16 << 16) | (0 << 8) | 255
    custom = list(b"sqzmock\0")
    return mav.MAVLink_autopilot_version_message(
        caps, sw, sw, 0, 0, custom, [0] * 8, [0] * 8, 0x26AC, 0x0011, 0x5351_5A00_0000_0001
    )


class MavlinkStreams:
    def __init__(self, p: AutopilotParams, links: MavlinkLinks, src: StreamSource, boot_s: float) -> None:
        self.p = p
        self.links = links
        self.src = src
        self._boot_s = boot_s
        self._builders: dict[int, Callable[[float], Any]] = {
            mav.MAVLINK_MSG_ID_HEARTBEAT: self._heartbeat,
            mav.MAVLINK_MSG_ID_SYS_STATUS: self._sys_status,
            mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: self._extended_sys_state,
            mav.MAVLINK_MSG_ID_ATTITUDE: self._attitude,
            mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: self._attitude_quaternion,
            mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED: self._local_position_ned,
            mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: self._global_position_int,
            mav.MAVLINK_MSG_ID_HOME_POSITION: self._home_position,
            mav.MAVLINK_MSG_ID_ODOMETRY: self._odometry,
            mav.MAVLINK_MSG_ID_ALTITUDE: self._altitude,
            mav.MAVLINK_MSG_ID_BATTERY_STATUS: self._battery_status,
            mav.MAVLINK_MSG_ID_HIGHRES_IMU: self._highres_imu,
            mav.MAVLINK_MSG_ID_VFR_HUD: self._vfr_hud,
            mav.MAVLINK_MSG_ID_TIMESYNC: lambda now_s: mav.MAVLink_timesync_message(0, self.time_ns(now_s)),
            mav.MAVLINK_MSG_ID_ESTIMATOR_STATUS: self._estimator_status,
            mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION: lambda now_s: autopilot_version(),
        }

    # ------------------------------------------------------------ intervals
    def default_intervals(self) -> dict[int, float]:
        intervals: dict[int, float] = {}
        for key, msg_id in STREAM_IDS.items():
            rate = float(getattr(self.p.streams, f"{key}_hz"))
            if rate > 0.0:
                intervals[msg_id] = 1.0 / rate
        return intervals

    def set_message_interval(self, link_id: int, msg_id: int, interval_us: float, now_s: float) -> int:
        if msg_id not in STREAM_IDS.values():
            return mav.MAV_RESULT_DENIED
        link = self.links.links[link_id]
        if interval_us < -0.5:
            link.intervals_s.pop(msg_id, None)
        elif interval_us < 0.5:
            key = next(k for k, v in STREAM_IDS.items() if v == msg_id)
            rate = float(getattr(self.p.streams, f"{key}_hz"))
            if rate > 0.0:
                link.intervals_s[msg_id] = 1.0 / rate
            else:
                link.intervals_s.pop(msg_id, None)
        else:
            # The loop runs at loop_rate_hz; faster requests are served once per loop, as PX4 caps them.
            link.intervals_s[msg_id] = max(interval_us * 1e-6, 1.0 / MAX_STREAM_RATE_HZ)
        link.next_due_s[msg_id] = now_s
        return mav.MAV_RESULT_ACCEPTED

    def emit(self, now_s: float) -> None:
        """Send every stream that is due; one message per id and cycle, shared by the links."""
        cache: dict[int, Any] = {}
        for i, link in enumerate(self.links.links):
            for msg_id, interval in link.intervals_s.items():
                due = link.next_due_s.get(msg_id, now_s)
                if now_s + 1e-9 < due:
                    continue
                # Keep the phase but never burst to catch up after a stall.
                link.next_due_s[msg_id] = max(due + interval, now_s)
                if msg_id not in cache:
                    cache[msg_id] = self.build(msg_id, now_s)
                msg = cache[msg_id]
                if msg is not None:
                    self.links.send(i, msg)

    def build(self, msg_id: int, now_s: float) -> Any:
        """The message ``msg_id`` now, or None when PX4 would not send it (or the mock has none)."""
        builder = self._builders.get(msg_id)
        return None if builder is None else builder(now_s)

    # ------------------------------------------------------------ time and place
    def time_boot_ms(self, now_s: float) -> int:
        return int((now_s - self._boot_s) * 1000.0) & 0xFFFFFFFF

    def time_usec(self, now_s: float) -> int:
        return int((now_s - self._boot_s) * 1e6)

    def time_ns(self, now_s: float) -> int:
        return int((now_s - self._boot_s) * 1e9) + 1  # never 0: tc1 = 0 marks a request

    def _lat_lon_alt(self, p_ned: FloatArray) -> tuple[int, int, int]:
        lat0, lon0, alt0 = self.src.global_origin or (
            self.p.home_lat_rad,
            self.p.home_lon_rad,
            self.p.home_alt_amsl_m,
        )
        lat = lat0 + p_ned[0] / EARTH_RADIUS_M
        lon = lon0 + p_ned[1] / (EARTH_RADIUS_M * math.cos(lat0))
        alt_m = alt0 - (p_ned[2] - self.src.home.position_ned_m[2])
        return round(math.degrees(lat) * 1e7), round(math.degrees(lon) * 1e7), round(alt_m * 1000)

    def _height_above_home_m(self) -> float:
        return -(self.src.estimate.position_ned_m[2] - self.src.home.position_ned_m[2])

    # ------------------------------------------------------------ messages
    def _heartbeat(self, now_s: float) -> Any:
        s = self.src
        state = (
            mav.MAV_STATE_CRITICAL
            if s.failsafe
            else (mav.MAV_STATE_ACTIVE if s.armed else mav.MAV_STATE_STANDBY)
        )
        return mav.MAVLink_heartbeat_message(
            mav.MAV_TYPE_QUADROTOR, mav.MAV_AUTOPILOT_PX4, base_mode(s.armed), s.mode.custom_mode, state, 3
        )

    def _sys_status(self, now_s: float) -> Any:
        health = SENSORS_ALWAYS_HEALTHY
        if self.src.local_position_valid(now_s):
            health |= mav.MAV_SYS_STATUS_SENSOR_VISION_POSITION
        if self.src.prearm_ok(now_s):
            health |= mav.MAV_SYS_STATUS_PREARM_CHECK
        battery_mv = int(self.p.battery_voltage_v * 1000)
        return mav.MAVLink_sys_status_message(
            SENSORS_PRESENT,
            SENSORS_PRESENT,
            health,
            300,
            battery_mv,
            -1,
            self.p.battery_remaining_percent,
            0,
            0,
            0,
            0,
            0,
            0,
        )

    def _extended_sys_state(self, now_s: float) -> Any:
        return mav.MAVLink_extended_sys_state_message(mav.MAV_VTOL_STATE_UNDEFINED, self.src.landed_state)

    def _attitude(self, now_s: float) -> Any:
        est = self.src.estimate
        roll, pitch, yaw = quat_to_euler_zyx(est.quat_wxyz)
        w = est.omega_frd_rad_s
        return mav.MAVLink_attitude_message(self.time_boot_ms(now_s), roll, pitch, yaw, w[0], w[1], w[2])

    def _attitude_quaternion(self, now_s: float) -> Any:
        est = self.src.estimate
        q, w = est.quat_wxyz, est.omega_frd_rad_s
        return mav.MAVLink_attitude_quaternion_message(
            self.time_boot_ms(now_s), q[0], q[1], q[2], q[3], w[0], w[1], w[2]
        )

    def _local_position_ned(self, now_s: float) -> Any:
        # PX4 streams it whether or not the estimate is valid (validity: ESTIMATOR_STATUS, health).
        est = self.src.estimate
        p, v = est.position_ned_m, est.velocity_ned_m_s
        return mav.MAVLink_local_position_ned_message(
            self.time_boot_ms(now_s), p[0], p[1], p[2], v[0], v[1], v[2]
        )

    def _global_position_int(self, now_s: float) -> Any:
        if not self.src.global_position_valid(now_s):
            return None  # PX4 without GNSS or an origin sends none (seen on SITL)
        est = self.src.estimate
        p, v = est.position_ned_m, est.velocity_ned_m_s
        lat, lon, alt = self._lat_lon_alt(p)
        rel = round(-(p[2] - self.src.home.position_ned_m[2]) * 1000)
        hdg = round(math.degrees(yaw_of_quat(est.quat_wxyz)) * 100) % 36000
        return mav.MAVLink_global_position_int_message(
            self.time_boot_ms(now_s),
            lat,
            lon,
            alt,
            rel,
            int(v[0] * 100),
            int(v[1] * 100),
            int(v[2] * 100),
            hdg,
        )

    def _home_position(self, now_s: float) -> Any:
        if not self.src.global_position_valid(now_s):
            return None  # no global position, no home (seen on SITL)
        home = self.src.home
        if not home.valid:
            if not self.src.local_position_valid(now_s):
                return None
            home.set_once(self.src.estimate.position_ned_m)
        h = home.position_ned_m
        lat, lon, alt = self._lat_lon_alt(h)
        return mav.MAVLink_home_position_message(
            lat,
            lon,
            alt,
            h[0],
            h[1],
            h[2],
            [1.0, 0.0, 0.0, 0.0],
            math.nan,
            math.nan,
            math.nan,
            self.time_usec(now_s),
        )

    def _odometry(self, now_s: float) -> Any:
        est = self.src.estimate
        p, q, w = est.position_ned_m, est.quat_wxyz, est.omega_frd_rad_s
        v_body = quat_to_rotation(q).T @ est.velocity_ned_m_s
        cov = [math.nan] + [0.0] * 20
        quality = 100 if self.src.local_position_valid(now_s) else 0
        return mav.MAVLink_odometry_message(
            self.time_usec(now_s),
            mav.MAV_FRAME_LOCAL_NED,
            mav.MAV_FRAME_BODY_FRD,
            p[0],
            p[1],
            p[2],
            list(q),
            v_body[0],
            v_body[1],
            v_body[2],
            w[0],
            w[1],
            w[2],
            cov,
            cov,
            est.reset_counter,
            mav.MAV_ESTIMATOR_TYPE_AUTOPILOT,
            quality,
        )

    def _altitude(self, now_s: float) -> Any:
        z = self.src.estimate.position_ned_m[2]
        rel = -(z - self.src.home.position_ned_m[2])
        amsl = self.p.home_alt_amsl_m + rel
        return mav.MAVLink_altitude_message(self.time_usec(now_s), amsl, amsl, -z, rel, math.nan, math.nan)

    def _battery_status(self, now_s: float) -> Any:
        mv = int(self.p.battery_voltage_v * 1000 / BATTERY_CELLS)
        return mav.MAVLink_battery_status_message(
            0,
            mav.MAV_BATTERY_FUNCTION_ALL,
            mav.MAV_BATTERY_TYPE_LIPO,
            2500,
            [mv] * BATTERY_CELLS + [65535] * (10 - BATTERY_CELLS),
            -1,
            -1,
            -1,
            self.p.battery_remaining_percent,
        )

    def _highres_imu(self, now_s: float) -> Any:
        imu = self.src.imu
        a, g = imu.accel_frd_m_s2, imu.gyro_frd_rad_s
        est = self.src.estimate
        pressure_alt = self.p.home_alt_amsl_m - (est.position_ned_m[2] - self.src.home.position_ned_m[2])
        return mav.MAVLink_highres_imu_message(
            self.time_usec(now_s),
            a[0],
            a[1],
            a[2],
            g[0],
            g[1],
            g[2],
            0.21,
            0.0,
            0.42,
            970.0,
            0.0,
            pressure_alt,
            25.0,
            0b1_1111_1111_1111,
        )

    def _vfr_hud(self, now_s: float) -> Any:
        est = self.src.estimate
        v = est.velocity_ned_m_s
        hdg = round(math.degrees(yaw_of_quat(est.quat_wxyz))) % 360
        return mav.MAVLink_vfr_hud_message(
            0.0,
            math.hypot(v[0], v[1]),
            hdg,
            int(self.src.collective * 100),
            self._height_above_home_m(),
            -v[2],
        )

    def _estimator_status(self, now_s: float) -> Any:
        landed = self.src.landed
        flags = EST_FLAGS_BASE
        if self.src.local_position_valid(now_s) or landed:
            flags |= EST_FLAGS_HPOS
        if landed:
            flags |= EST_FLAGS_GROUND
        return mav.MAVLink_estimator_status_message(
            self.time_usec(now_s), flags, math.nan, 0.01, 0.01, 0.0, 0.0, math.nan, 0.04, 0.02
        )
