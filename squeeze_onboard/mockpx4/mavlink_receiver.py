"""The MAVLink receiver (PX4's mavlink_receiver): decoded messages into the topics and calls of the
modules: vision into the estimator, offboard setpoints, vehicle commands to the commander (stream
commands to the streams), parameters to the parameter protocol. Bad content is rejected, never raised."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

from squeeze_onboard.mockpx4.commander import Commander
from squeeze_onboard.mockpx4.ekf import QUAT_NORM_TOLERANCE, VisionSample
from squeeze_onboard.mockpx4.estimator import Estimator
from squeeze_onboard.mockpx4.mavlink_links import MavlinkLinks
from squeeze_onboard.mockpx4.mavlink_parameters import MavlinkParameters
from squeeze_onboard.mockpx4.mavlink_streams import MavlinkStreams, autopilot_version
from squeeze_onboard.mockpx4.params import AutopilotParams
from squeeze_onboard.mockpx4.px4control import PositionSetpoint
from squeeze_onboard.mockpx4.rotations import quat_to_rotation, yaw_of_quat
from squeeze_onboard.mockpx4.squeeze_fw import SqueezeAttitudeLoop
from squeeze_onboard.mockpx4.topics import OffboardSetpoint

_NAN3 = np.full(3, math.nan)
# SET_POSITION_TARGET_LOCAL_NED type_mask bits (POSITION_TARGET_TYPEMASK).
_POS_BITS = 0b111
_VEL_BITS = 0b111000
_ACC_BITS = 0b111000000
_FORCE_BIT = 512
_YAW_IGNORE = 1024
_YAW_RATE_IGNORE = 2048
_POSITION_TARGET_COMBINATIONS = (  # (position, velocity, acceleration) used: what PX4 1.14+ accepts
    (True, False, False),
    (False, True, False),
    (False, False, True),
    (True, True, False),
    (True, True, True),
)
# SET_ATTITUDE_TARGET type_mask bits (ATTITUDE_TARGET_TYPEMASK).
_ATT_RATE_BITS = 0b111
_ATT_THRUST_BODY = 32
_ATT_THROTTLE_IGNORE = 64
_ATT_ATTITUDE_IGNORE = 128

_ODOMETRY_FRAMES_NED = (mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_FRD)
_ODOMETRY_FRAMES_ENU = (mav.MAV_FRAME_LOCAL_ENU, mav.MAV_FRAME_LOCAL_FLU)
_VISION_ESTIMATORS = (mav.MAV_ESTIMATOR_TYPE_VISION, mav.MAV_ESTIMATOR_TYPE_VIO)
_REJECTED = (ValueError, TypeError, OverflowError, IndexError)


class MavlinkReceiver:
    def __init__(
        self,
        p: AutopilotParams,
        links: MavlinkLinks,
        streams: MavlinkStreams,
        parameters: MavlinkParameters,
        commander: Commander,
        estimator: Estimator,
        squeeze: SqueezeAttitudeLoop | None,
    ) -> None:
        self.p = p
        self.links = links
        self.streams = streams
        self.commander = commander
        self.estimator = estimator
        self.squeeze = squeeze
        self.offboard: OffboardSetpoint | None = None  # the latest offboard setpoint
        self.origin: tuple[float, float, float] | None = None  # lat [rad], lon [rad], alt AMSL [m]
        self.messages_rejected = 0
        self.vision_samples_rejected = 0
        self._handlers: dict[str, Callable[[int, Any, float], None]] = {
            "COMMAND_LONG": self._on_command_long,
            "COMMAND_INT": self._on_command_int,
            "PARAM_REQUEST_LIST": parameters.on_request_list,
            "PARAM_REQUEST_READ": parameters.on_request_read,
            "PARAM_SET": parameters.on_set,
            "TIMESYNC": self._on_timesync,
            "VISION_POSITION_ESTIMATE": self._on_vision_position_estimate,
            "ODOMETRY": self._on_odometry,
            "SET_POSITION_TARGET_LOCAL_NED": self._on_set_position_target_local_ned,
            "SET_ATTITUDE_TARGET": self._on_set_attitude_target,
            "DEBUG_FLOAT_ARRAY": self._on_debug_float_array,
            "MISSION_REQUEST_LIST": self._on_mission_request_list,
            "SET_GPS_GLOBAL_ORIGIN": self._on_set_gps_global_origin,
        }

    def handle(self, link_id: int, msg: Any, now_s: float) -> None:
        mtype = msg.get_type()
        handler = self._handlers.get(mtype)
        if handler is None:
            return
        try:
            handler(link_id, msg, now_s)
        except _REJECTED as exc:
            # A field the handlers did not anticipate (NaN where an id is expected, ...): drop the message,
            # keep flying, say why. Nothing was changed: handlers validate before they assign.
            self.messages_rejected += 1
            self.links.statustext(mav.MAV_SEVERITY_WARNING, f"{mtype} rejected: {exc}", now_s)

    # ------------------------------------------------------------ commands
    def _for_us(self, msg: Any) -> bool:
        return msg.target_system in (0, self.p.system_id) and msg.target_component in (0, self.p.component_id)

    def _on_command_long(self, link_id: int, msg: Any, now_s: float) -> None:
        if self._for_us(msg):
            params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
            self._answer(link_id, msg, self._command_checked(link_id, int(msg.command), params, now_s))

    def _on_command_int(self, link_id: int, msg: Any, now_s: float) -> None:
        if self._for_us(msg):
            params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
            self._answer(link_id, msg, self._command_checked(link_id, int(msg.command), params, now_s))

    def _answer(self, link_id: int, msg: Any, result: int) -> None:
        ack = mav.MAVLink_command_ack_message(
            int(msg.command), result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
        )
        self.links.send(link_id, ack)

    def _command_checked(self, link_id: int, command: int, p: tuple[float, ...], now_s: float) -> int:
        """``_command``, with parameters that cannot be what the command needs answered DENIED."""
        try:
            return self._command(link_id, command, p, now_s)
        except (ValueError, OverflowError) as exc:  # e.g. int(NaN) for a message id or a mode
            self.links.statustext(mav.MAV_SEVERITY_WARNING, f"command {command} rejected: {exc}", now_s)
            return mav.MAV_RESULT_DENIED

    def _command(self, link_id: int, command: int, p: tuple[float, ...], now_s: float) -> int:
        result = self.commander.handle_command(command, p, now_s)
        if result is not None:
            return result
        if command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self.streams.set_message_interval(link_id, int(p[0]), p[1], now_s)
        if command == mav.MAV_CMD_REQUEST_MESSAGE:
            msg = self.streams.build(int(p[0]), now_s)
            if msg is None:
                return mav.MAV_RESULT_DENIED
            self.links.send(link_id, msg)
            return mav.MAV_RESULT_ACCEPTED
        if command == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.links.send(link_id, autopilot_version())
            return mav.MAV_RESULT_ACCEPTED
        return mav.MAV_RESULT_UNSUPPORTED

    def _on_timesync(self, link_id: int, msg: Any, now_s: float) -> None:
        if msg.tc1 == 0:
            self.links.send(link_id, mav.MAVLink_timesync_message(self.streams.time_ns(now_s), int(msg.ts1)))

    # ------------------------------------------------------------ vision
    def _on_vision_position_estimate(self, link_id: int, msg: Any, now_s: float) -> None:
        values = (msg.x, msg.y, msg.z, msg.roll, msg.pitch, msg.yaw)
        if not all(math.isfinite(v) for v in values[:3]):
            self._reject_vision("VISION_POSITION_ESTIMATE position is not finite", now_s)
            return
        yaw = float(msg.yaw) if math.isfinite(msg.yaw) else math.nan
        self._fuse(VisionSample(now_s, np.array(values[:3], dtype=float), yaw, _NAN3.copy()))

    def _on_odometry(self, link_id: int, msg: Any, now_s: float) -> None:
        if msg.estimator_type not in _VISION_ESTIMATORS:
            return  # EKF2 fuses only VISION and VIO odometry (MOCAP is ignored), as PX4_FACTS says
        pos = np.array([msg.x, msg.y, msg.z], dtype=float)
        if msg.frame_id in _ODOMETRY_FRAMES_ENU:
            pos = np.array([pos[1], pos[0], -pos[2]])
        elif msg.frame_id not in _ODOMETRY_FRAMES_NED:
            self._reject_vision(f"ODOMETRY frame_id {msg.frame_id} not supported", now_s)
            return
        if not np.all(np.isfinite(pos)):
            self._reject_vision("ODOMETRY position is not finite", now_s)
            return
        q = np.array(msg.q, dtype=float)
        yaw = math.nan
        if np.all(np.isfinite(q)):
            if abs(1.0 - float(np.linalg.norm(q))) > QUAT_NORM_TOLERANCE:
                self._reject_vision("ODOMETRY quaternion not normalised: attitude dropped", now_s)
            else:
                yaw = yaw_of_quat(q)
        self._fuse(VisionSample(now_s, pos, yaw, self._odometry_velocity_ned(msg)))

    def _odometry_velocity_ned(self, msg: Any) -> Any:
        """The velocity in NED by its ``child_frame_id``, as PX4's handler reads it (simulator_mavlink and
        mavlink_receiver: LOCAL_NED/FRD as given, LOCAL_ENU/FLU converted, the body frames rotated by
        the attitude estimate; any other frame is not a velocity PX4 uses)."""
        vel = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
        if not np.all(np.isfinite(vel)):
            return _NAN3.copy()
        frame = msg.child_frame_id
        if frame in (mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_FRD):
            return vel
        if frame == mav.MAV_FRAME_LOCAL_ENU:
            return np.array([vel[1], vel[0], -vel[2]])
        if frame == mav.MAV_FRAME_LOCAL_FLU:
            return np.array([vel[0], -vel[1], -vel[2]])
        if frame in (mav.MAV_FRAME_BODY_FRD, mav.MAV_FRAME_BODY_NED, mav.MAV_FRAME_BODY_OFFSET_NED):
            return quat_to_rotation(self.estimator.estimate.quat_wxyz) @ vel
        return _NAN3.copy()

    def _reject_vision(self, why: str, now_s: float) -> None:
        self.vision_samples_rejected += 1
        self.links.statustext(mav.MAV_SEVERITY_WARNING, why, now_s)

    def _fuse(self, sample: VisionSample) -> None:
        self.estimator.fuse_vision(sample, self.commander.params.get_int("EKF2_EV_CTRL"))

    # ------------------------------------------------------------ offboard
    def _on_set_position_target_local_ned(self, link_id: int, msg: Any, now_s: float) -> None:
        if msg.target_system != self.p.system_id:
            return
        if msg.coordinate_frame not in (mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_BODY_NED):
            return
        mask = int(msg.type_mask)
        groups = []
        for bits in (_POS_BITS, _VEL_BITS, _ACC_BITS):
            ignored = mask & bits
            if ignored not in (0, bits):
                return  # PX4 1.14+ accepts whole vectors only
            groups.append(ignored == 0)
        use_pos, use_vel, use_acc = groups
        if mask & _FORCE_BIT or (use_pos, use_vel, use_acc) not in _POSITION_TARGET_COMBINATIONS:
            return
        pos = np.array([msg.x, msg.y, msg.z], dtype=float) if use_pos else _NAN3.copy()
        vel = np.array([msg.vx, msg.vy, msg.vz], dtype=float) if use_vel else _NAN3.copy()
        acc = np.array([msg.afx, msg.afy, msg.afz], dtype=float) if use_acc else _NAN3.copy()
        if msg.coordinate_frame == mav.MAV_FRAME_BODY_NED:
            est = self.estimator.estimate
            yaw_now = yaw_of_quat(est.quat_wxyz)
            c, s = math.cos(yaw_now), math.sin(yaw_now)
            rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            pos = est.position_ned_m + rot @ pos if use_pos else pos
            vel = rot @ vel if use_vel else vel
            acc = rot @ acc if use_acc else acc
        for used, vec in ((use_pos, pos), (use_vel, vel), (use_acc, acc)):
            if used and not np.all(np.isfinite(vec)):
                return
        yaw = float(msg.yaw) if not mask & _YAW_IGNORE and math.isfinite(msg.yaw) else math.nan
        yaw_rate = (
            float(msg.yaw_rate) if not mask & _YAW_RATE_IGNORE and math.isfinite(msg.yaw_rate) else math.nan
        )
        self.offboard = OffboardSetpoint(
            now_s, "position", position=PositionSetpoint(pos, vel, acc, yaw, yaw_rate)
        )

    def _on_set_attitude_target(self, link_id: int, msg: Any, now_s: float) -> None:
        if msg.target_system != self.p.system_id:
            return
        mask = int(msg.type_mask)
        thrust = math.nan
        if not mask & _ATT_THROTTLE_IGNORE:
            if mask & _ATT_THRUST_BODY and hasattr(msg, "thrust_body"):
                thrust = -float(msg.thrust_body[2])
            else:
                thrust = float(msg.thrust)
            if not math.isfinite(thrust):
                return
            thrust = min(max(thrust, 0.0), 1.0)
        rates = np.array([msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate], dtype=float)
        if not mask & _ATT_ATTITUDE_IGNORE:
            q = np.array(msg.q, dtype=float)
            n = float(np.linalg.norm(q))
            if not math.isfinite(n) or n < 0.5:
                return
            rates = np.where([bool(mask & 1), bool(mask & 2), bool(mask & 4)], 0.0, rates)
            self.offboard = OffboardSetpoint(
                now_s, "attitude", quat_wxyz=q / n, body_rates_rad_s=np.nan_to_num(rates), thrust=thrust
            )
        elif mask & _ATT_RATE_BITS == 0:
            if not np.all(np.isfinite(rates)):
                return
            self.offboard = OffboardSetpoint(now_s, "rates", body_rates_rad_s=rates, thrust=thrust)

    # ------------------------------------------------------------ the rest
    def _on_set_gps_global_origin(self, link_id: int, msg: Any, now_s: float) -> None:
        if msg.target_system not in (0, self.p.system_id):
            return
        lat, lon, alt = msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise ValueError(f"origin ({lat}, {lon}) outside the globe")
        self.origin = (math.radians(lat), math.radians(lon), alt)

    def _on_mission_request_list(self, link_id: int, msg: Any, now_s: float) -> None:
        # No mission support: answer "0 items" so ground stations finish their download instead of
        # timing out (PX4 with an empty mission answers the same).
        if msg.target_system not in (0, self.p.system_id):
            return
        count = mav.MAVLink_mission_count_message(
            msg.get_srcSystem(), msg.get_srcComponent(), 0, int(msg.mission_type)
        )
        self.links.send(link_id, count)

    def _on_debug_float_array(self, link_id: int, msg: Any, now_s: float) -> None:
        if self.squeeze is None:
            return  # stock PX4 has no use for it
        error = self.squeeze.handle_geometry(msg, now_s)
        if error:
            self.links.statustext(mav.MAV_SEVERITY_WARNING, error, now_s)
