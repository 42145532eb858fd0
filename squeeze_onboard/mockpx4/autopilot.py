"""The mock PX4: commander, navigator, EKF stand-in, control cascade and MAVLink protocol logic.

No sockets and no clock here: the I/O shell (mockpx4/link.py, sim_cli.py) hands decoded MAVLink
messages to ``handle_message(link_id, msg, now_s)``, calls ``step(now_s, truth)`` at the loop rate
(it returns the motor thrusts for ``Simulation.command_motors``) and sends what ``drain(link_id)``
returns. PX4 behaviour a client can observe follows /work/shared/PX4_FACTS.md; the deliberate
differences are listed in docs/SIMULATOR.md ("Mock autopilot").
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray
from pymavlink.dialects.v20 import common as mav

from squeeze_onboard.mockpx4.airframe import load_airframe, parse_airframe
from squeeze_onboard.mockpx4.allocator import NO_SATURATION, ControlAllocator, RotorGeometry
from squeeze_onboard.mockpx4.constants import EARTH_RADIUS_M
from squeeze_onboard.mockpx4.constants import ONE_G_M_S2 as GRAVITY_M_S2
from squeeze_onboard.mockpx4.ekf import (
    QUAT_NORM_TOLERANCE,
    EkfOutput,
    EkfTuning,
    VisionEkf,
    VisionSample,
)
from squeeze_onboard.mockpx4.failure_detector import FailureDetector, FailureDetectorParams
from squeeze_onboard.mockpx4.mode_requirements import (
    ARM_DENIED,
    HPOS_UNSTABLE,
    NO_HEADING,
    VehicleConditions,
    failsafe_fallback,
    mode_failures,
)
from squeeze_onboard.mockpx4.modes import (
    OFFBOARD_LOSS_ACTIONS,
    SELECTABLE_MODES,
    FlightMode,
    base_mode,
)
from squeeze_onboard.mockpx4.parameters import (
    PARAM_TYPE_INT32,
    PARAM_TYPE_REAL32,
    ParamRejectedError,
    ParamStore,
)
from squeeze_onboard.mockpx4.params import AutopilotParams
from squeeze_onboard.mockpx4.px4_params import (
    FLIGHTTERM_DISABLED,
    ROTOR_COUNT,
    apply_airframe,
    apply_boot_params,
    px4_param_defs,
)
from squeeze_onboard.mockpx4.px4control import (
    AttitudeControl,
    AttitudeGains,
    PositionControl,
    PositionGains,
    PositionSetpoint,
    RateControl,
    RateGains,
    thrust_to_attitude,
)
from squeeze_onboard.mockpx4.rotations import quat_to_euler_zyx, quat_to_rotation, yaw_of_quat
from squeeze_onboard.mockpx4.squeeze_fw import SqueezeAttitudeLoop
from squeeze_onboard.mockpx4.thrust_model import ThrustModel

FloatArray = NDArray[np.float64]

KILL_MAGIC = 21196.0  # MAV_CMD_COMPONENT_ARM_DISARM param2 forcing disarm (PX4 and MAVSDK)
_NAN3 = np.full(3, math.nan)
_WGS84_RADIUS_M = EARTH_RADIUS_M
_MAX_PARAMS_PER_DRAIN = 40  # PX4 paces PARAM_REQUEST_LIST answers; so does the mock
_MAX_OUTBOX = 2000  # per link: a stalled link must not grow memory without bound

# SET_POSITION_TARGET_LOCAL_NED type_mask bits (POSITION_TARGET_TYPEMASK).
_POS_BITS = 0b111
_VEL_BITS = 0b111000
_ACC_BITS = 0b111000000
_FORCE_BIT = 512
_YAW_IGNORE = 1024
_YAW_RATE_IGNORE = 2048
# SET_ATTITUDE_TARGET type_mask bits (ATTITUDE_TARGET_TYPEMASK).
_ATT_RATE_BITS = 0b111
_ATT_THRUST_BODY = 32
_ATT_THROTTLE_IGNORE = 64
_ATT_ATTITUDE_IGNORE = 128

_ODOMETRY_FRAMES_NED = (mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_FRD)
_ODOMETRY_FRAMES_ENU = (mav.MAV_FRAME_LOCAL_ENU, mav.MAV_FRAME_LOCAL_FLU)
_VISION_ESTIMATORS = (mav.MAV_ESTIMATOR_TYPE_VISION, mav.MAV_ESTIMATOR_TYPE_VIO)

_SENSORS_PRESENT = (
    mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mav.MAV_SYS_STATUS_SENSOR_VISION_POSITION
    | mav.MAV_SYS_STATUS_AHRS
    | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mav.MAV_SYS_STATUS_PREARM_CHECK
)
_SENSORS_ALWAYS_HEALTHY = (
    mav.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mav.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mav.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mav.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mav.MAV_SYS_STATUS_AHRS
    | mav.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
)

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
# ESTIMATOR_STATUS.flags as PX4 SITL streams them (tests/conformance): 495 on the ground (including
# CONST_POS_MODE and POS_VERT_AGL, whether or not vision is fused), 303 in the air with a valid estimate.
_EST_FLAGS_BASE = (
    mav.ESTIMATOR_ATTITUDE
    | mav.ESTIMATOR_VELOCITY_HORIZ
    | mav.ESTIMATOR_VELOCITY_VERT
    | mav.ESTIMATOR_POS_VERT_ABS
)
_EST_FLAGS_HPOS = mav.ESTIMATOR_POS_HORIZ_REL | mav.ESTIMATOR_PRED_POS_HORIZ_REL
_EST_FLAGS_GROUND = mav.ESTIMATOR_POS_VERT_AGL | mav.ESTIMATOR_CONST_POS_MODE
_MAX_STREAM_RATE_HZ = 1000.0


_PLACEHOLDER_ROTORS = tuple(
    RotorGeometry((x, y, 0.0), moment_ratio_m=km)
    for x, y, km in ((1.0, 0.0, -0.05), (0.0, -1.0, 0.05), (-1.0, 0.0, -0.05), (0.0, 1.0, 0.05))
)


class VehicleTruth(Protocol):
    """What the simulated flight controller's sensors read from the physics (any object with these)."""

    @property
    def position_ned_m(self) -> FloatArray: ...  # (3,) for the barometer

    @property
    def quat_wxyz(self) -> FloatArray: ...  # body FRD -> NED, for the compass heading

    @property
    def omega_frd_rad_s(self) -> FloatArray: ...  # gyro

    @property
    def specific_force_frd_m_s2(self) -> FloatArray: ...  # accelerometer


@dataclass(slots=True)
class _Link:
    name: str
    intervals_s: dict[int, float]  # msg id -> interval; absent or <= 0 = off
    next_due_s: dict[int, float] = field(default_factory=dict)
    outbox: deque[Any] = field(default_factory=deque)
    param_queue: deque[int] = field(default_factory=deque)


@dataclass(frozen=True, slots=True)
class _OffboardSetpoint:
    timestamp_s: float
    kind: str  # "position" (position/velocity/acceleration) | "attitude" | "rates"
    position: PositionSetpoint | None = None
    quat_wxyz: FloatArray | None = None
    body_rates_rad_s: FloatArray | None = None
    thrust: float = math.nan


@dataclass(frozen=True, slots=True)
class AutopilotStatus:
    """A snapshot for tests, logs and the CLI."""

    timestamp_s: float
    armed: bool
    mode: FlightMode
    landed_state: int  # MAV_LANDED_STATE
    local_position_valid: bool
    failsafe: bool
    motor_thrust_n: FloatArray


class MockAutopilot:
    """See the module doc. ``firmware`` "px4" flies PX4's cascade; "squeeze" swaps the attitude and
    rate loops for the adaptive controller of eq. (control_tau) fed by SQZGEOM (docs/SQZGEOM.md)."""

    def __init__(
        self,
        params: AutopilotParams,
        *,
        seed: int = 0,
        start_time_s: float = 0.0,
        airframe: str | None = None,
    ) -> None:
        """``airframe``: the text of the airframe file to boot with when ``params.airframe_file`` is ""
        (squeeze-sim passes the SQUEEZE airframe it generates from the vehicle, the one real PX4 boots)."""
        self.p = params
        self.firmware = params.firmware
        self._rng = np.random.default_rng(seed)
        self.params = ParamStore(px4_param_defs())
        # Boot as PX4's rcS: defaults, the airframe file's lines, then the PX4_PARAM_* style overrides.
        self.boot_messages: list[str] = []
        if params.airframe_file not in ("", "none"):
            path = params.airframe_file
            self.boot_messages += apply_airframe(self.params, load_airframe(path), path)
        elif params.airframe_file == "" and airframe is not None:
            self.boot_messages += apply_airframe(self.params, parse_airframe(airframe), "airframe")
        apply_boot_params(self.params, params.px4_params)
        self.params.on_change(self._on_param_change)
        self._boot_s = start_time_s
        self._links: list[_Link] = []
        self._ekf = VisionEkf(
            EkfTuning(
                params.ekf_tilt_gain_rad_s,
                params.ekf_yaw_gain_rad_s,
                params.ekf_pos_omega_rad_s,
                params.ev_reset_gap_s,
                params.ev_valid_timeout_s,
                params.ekf_baro_omega_rad_s,
            ),
            np.array([1.0, 0.0, 0.0, 0.0]),
        )
        self._est: EkfOutput = self._ekf.output(start_time_s)
        self._pos_ctl = PositionControl()
        self._att_ctl = AttitudeControl()
        self._rate_ctl = RateControl()
        # the allocator's (positive, negative) saturation per torque axis after the last loop, read by
        # the next rate loop as PX4's mc_rate_control reads control_allocator_status
        self._saturation: tuple[tuple[bool, bool, bool], tuple[bool, bool, bool]] = NO_SATURATION
        # Until an airframe gives a usable CA_ROTOR* geometry (PX4's defaults have none) the allocator
        # keeps a placeholder "+" layout and arming is refused.
        self._allocator = ControlAllocator(_PLACEHOLDER_ROTORS)
        self._geometry_ok = False
        self._geometry_dirty = True
        self._apply_geometry(start_time_s)
        self._rebuild_thrust_model()
        self._squeeze = self._build_squeeze_loop() if self.firmware == "squeeze" else None

        self.armed = False
        self.mode = FlightMode.HOLD
        self._user_mode = FlightMode.HOLD  # the last mode a client selected (PX4's user intention)
        self._mode_by_failsafe = False
        self._failure_detector = FailureDetector()
        self.flight_terminated = False
        self._ev_session_start_s = math.nan
        self._health_reported: set[str] = set()
        # SET_GPS_GLOBAL_ORIGIN: with it and a valid local position EKF2 has a global position indoors.
        self._origin: tuple[float, float, float] | None = None  # lat [rad], lon [rad], alt AMSL [m]
        self.landed = True
        self.failsafe = False
        self.landed_state = mav.MAV_LANDED_STATE_ON_GROUND
        self._arm_time_s = -math.inf
        self._was_airborne = False
        self._landed_since_s = math.nan
        self._land_criteria_since_s = math.nan
        self._arm_position_ned = np.zeros(3)
        self._home_ned = np.zeros(3)
        self._home_set = False
        self._hold_sp: PositionSetpoint | None = None
        self._takeoff_target: FloatArray | None = None
        self._takeoff_yaw = 0.0
        self._takeoff_z_sp = 0.0
        self._offboard: _OffboardSetpoint | None = None
        self._motors_n = np.full(ROTOR_COUNT, 0.0)
        self._motor_u = np.zeros(ROTOR_COUNT)
        self._collective = 0.0
        self._last_step_s = start_time_s
        self._imu_gyro = np.zeros(3)
        self._imu_accel = np.array([0.0, 0.0, -GRAVITY_M_S2])
        self.vision_samples_fused = 0
        self.messages_rejected = 0
        self.vision_samples_rejected = 0
        self._statustext_last: dict[str, float] = {}

    # ------------------------------------------------------------------ links
    def add_link(self, name: str) -> int:
        """Register a MAVLink link (UDP peer, serial); returns its id. Streams start at the defaults."""
        intervals: dict[int, float] = {}
        for key, msg_id in STREAM_IDS.items():
            rate = float(getattr(self.p.streams, f"{key}_hz"))
            if rate > 0.0:
                intervals[msg_id] = 1.0 / rate
        self._links.append(_Link(name, intervals))
        return len(self._links) - 1

    def stream_interval_s(self, link_id: int, msg_id: int) -> float:
        return self._links[link_id].intervals_s.get(msg_id, 0.0)

    def drain(self, link_id: int) -> list[Any]:
        """Messages to send on a link now (the I/O shell packs and sends them)."""
        link = self._links[link_id]
        for _ in range(min(_MAX_PARAMS_PER_DRAIN, len(link.param_queue))):
            link.outbox.append(self._param_value(self.params.name_at(link.param_queue.popleft()) or ""))
        out = list(link.outbox)
        link.outbox.clear()
        return out

    def _send(self, link_id: int, msg: Any) -> None:
        box = self._links[link_id].outbox
        if len(box) < _MAX_OUTBOX:
            box.append(msg)

    def _broadcast(self, msg: Any) -> None:
        for i in range(len(self._links)):
            self._send(i, msg)

    def statustext(self, severity: int, text: str, now_s: float | None = None) -> None:
        """STATUSTEXT to every link (PX4's mavlink_log); repeats of one text are limited to 1 per second."""
        if now_s is not None:
            last = self._statustext_last.get(text, -math.inf)
            if now_s - last < 1.0:
                return
            self._statustext_last[text] = now_s
        self._broadcast(mav.MAVLink_statustext_message(severity, text[:50].encode()))

    # ------------------------------------------------------------ parameters
    def _on_param_change(self, name: str, value: float) -> None:
        if name.startswith("CA_ROTOR") or name == "CA_AIRFRAME":
            # PX4 1.16: the allocator re-reads its geometry on the next cycle, armed or not.
            self._geometry_dirty = True
        if name == "THR_MDL_FAC":
            self._rebuild_thrust_model()

    def _rotor_geometry_from_params(self) -> tuple[RotorGeometry, ...]:
        g = self.params.get
        return tuple(
            RotorGeometry(
                position_frd_m=(g(f"CA_ROTOR{i}_PX"), g(f"CA_ROTOR{i}_PY"), g(f"CA_ROTOR{i}_PZ")),
                axis_frd=(g(f"CA_ROTOR{i}_AX"), g(f"CA_ROTOR{i}_AY"), g(f"CA_ROTOR{i}_AZ")),
                thrust_coeff=g(f"CA_ROTOR{i}_CT"),
                moment_ratio_m=g(f"CA_ROTOR{i}_KM"),
            )
            for i in range(ROTOR_COUNT)
        )

    def _apply_geometry(self, now_s: float) -> None:
        if not self._geometry_dirty:
            return
        self._geometry_dirty = False
        if self.params.get_int("CA_ROTOR_COUNT") != ROTOR_COUNT:
            self._geometry_ok = False
            return
        try:
            self._allocator.update_geometry(self._rotor_geometry_from_params())
            self._geometry_ok = True
        except ValueError as exc:
            self.statustext(mav.MAV_SEVERITY_ERROR, f"CA geometry rejected: {exc}", now_s)

    def _rebuild_thrust_model(self) -> None:
        self.thrust_model = ThrustModel(
            ROTOR_COUNT,
            self.p.motor_thrust_idle_n,
            self.p.motor_thrust_max_n,
            self.params.get("THR_MDL_FAC"),
            self.p.motor_curve_factor,
        )

    def _build_squeeze_loop(self) -> SqueezeAttitudeLoop:
        """The squeeze firmware's nominal layout is the airframe's CA_ROTOR* (PX4 parameters, as data)."""
        g = self.params.get
        positions = np.array([[g(f"CA_ROTOR{i}_P{a}") for a in "XYZ"] for i in range(ROTOR_COUNT)])
        km = np.array([g(f"CA_ROTOR{i}_KM") for i in range(ROTOR_COUNT)])
        p = self.p
        return SqueezeAttitudeLoop(p, positions, km, p.motor_thrust_idle_n, p.motor_thrust_max_n)

    @property
    def allocator(self) -> ControlAllocator:
        return self._allocator

    def _param_value(self, name: str) -> Any:
        d = self.params.definition(name)
        return mav.MAVLink_param_value_message(
            name.encode(),
            self.params.wire_value(name),
            d.param_type,
            len(self.params),
            self.params.index(name),
        )

    def _handle_param_set(self, link_id: int, msg: Any, now_s: float) -> None:
        if msg.target_system != self.p.system_id:
            return
        name = _param_name(msg.param_id)
        if name not in self.params:
            # PX4 ignores unknown names (no PARAM_VALUE; MAVSDK then times out).
            self.statustext(mav.MAV_SEVERITY_WARNING, f"unknown param {name}", now_s)
            return
        if msg.param_type not in (PARAM_TYPE_INT32, PARAM_TYPE_REAL32):
            self.statustext(mav.MAV_SEVERITY_ERROR, f"param {name}: only INT32/REAL32 supported", now_s)
            return
        if msg.param_type != self.params.definition(name).param_type:
            # Seen on PX4 SITL: a set with the other type is dropped without an echo.
            self.statustext(mav.MAV_SEVERITY_WARNING, f"param {name}: type mismatch, not set", now_s)
            return
        try:
            self.params.set_from_wire(name, float(msg.param_value), int(msg.param_type))
        except ParamRejectedError as exc:
            self.statustext(mav.MAV_SEVERITY_WARNING, f"param rejected: {exc}", now_s)
        # PX4 echoes the (possibly unchanged) value on every link, so all clients see it.
        self._broadcast(self._param_value(name))

    def _handle_param_read(self, link_id: int, msg: Any) -> None:
        if msg.target_system != self.p.system_id:
            return
        name = _param_name(msg.param_id) if msg.param_index < 0 else self.params.name_at(msg.param_index)
        if name is None or name not in self.params:
            return
        self._send(link_id, self._param_value(name))

    # -------------------------------------------------------------- messages
    def handle_message(self, link_id: int, msg: Any, now_s: float) -> None:
        """React to one decoded MAVLink message from a link. Bad content is rejected, never raised."""
        mtype = msg.get_type()
        handler = _HANDLERS.get(mtype)
        if handler is None:
            return
        try:
            handler(self, link_id, msg, now_s)
        except (ValueError, TypeError, OverflowError, IndexError) as exc:
            # A field the handlers did not anticipate (NaN where an id is expected, ...): drop the message,
            # keep flying, say why. Nothing was changed: handlers validate before they assign.
            self.messages_rejected += 1
            self.statustext(mav.MAV_SEVERITY_WARNING, f"{mtype} rejected: {exc}", now_s)

    def _on_command_long(self, link_id: int, msg: Any, now_s: float) -> None:
        if msg.target_system not in (0, self.p.system_id) or msg.target_component not in (
            0,
            self.p.component_id,
        ):
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        result = self._command_checked(link_id, int(msg.command), params, now_s)
        self._send(
            link_id,
            mav.MAVLink_command_ack_message(
                int(msg.command), result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            ),
        )

    def _on_command_int(self, link_id: int, msg: Any, now_s: float) -> None:
        if msg.target_system not in (0, self.p.system_id) or msg.target_component not in (
            0,
            self.p.component_id,
        ):
            return
        params = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        result = self._command_checked(link_id, int(msg.command), params, now_s)
        self._send(
            link_id,
            mav.MAVLink_command_ack_message(
                int(msg.command), result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            ),
        )

    def _command_checked(self, link_id: int, command: int, p: tuple[float, ...], now_s: float) -> int:
        """``_command``, with parameters that cannot be what the command needs answered DENIED."""
        try:
            return self._command(link_id, command, p, now_s)
        except (ValueError, OverflowError) as exc:  # e.g. int(NaN) for a message id or a mode
            self.statustext(mav.MAV_SEVERITY_WARNING, f"command {command} rejected: {exc}", now_s)
            return mav.MAV_RESULT_DENIED

    def _command(self, link_id: int, command: int, p: tuple[float, ...], now_s: float) -> int:
        if command == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] >= 0.5:
                return self._try_arm(now_s)
            return self._try_disarm(now_s, forced=abs(p[1] - KILL_MAGIC) < 0.5)
        if command == mav.MAV_CMD_DO_FLIGHTTERMINATION:
            if p[0] >= 0.5:
                self._disarm(now_s, "flight termination")
            return mav.MAV_RESULT_ACCEPTED
        if command == mav.MAV_CMD_NAV_TAKEOFF:
            return self._try_takeoff(now_s)
        if command == mav.MAV_CMD_NAV_LAND:
            return self._try_set_mode(FlightMode.LAND, now_s)
        if command == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self._try_set_mode(FlightMode.RTL, now_s)
        if command == mav.MAV_CMD_DO_SET_MODE:
            if not int(p[0]) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return mav.MAV_RESULT_UNSUPPORTED
            try:
                mode = FlightMode.from_main_sub(int(p[1]), int(p[2]))
            except ValueError:
                return mav.MAV_RESULT_UNSUPPORTED
            return self._try_set_mode(mode, now_s)
        if command == mav.MAV_CMD_SET_MESSAGE_INTERVAL:
            return self._set_message_interval(link_id, int(p[0]), p[1], now_s)
        if command == mav.MAV_CMD_REQUEST_MESSAGE:
            msg = self._build_message(int(p[0]), now_s)
            if msg is None:
                return mav.MAV_RESULT_DENIED
            self._send(link_id, msg)
            return mav.MAV_RESULT_ACCEPTED
        if command == mav.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self._send(link_id, self._autopilot_version())
            return mav.MAV_RESULT_ACCEPTED
        if command == mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            return mav.MAV_RESULT_DENIED
        return mav.MAV_RESULT_UNSUPPORTED

    def _set_message_interval(self, link_id: int, msg_id: int, interval_us: float, now_s: float) -> int:
        if msg_id not in STREAM_IDS.values():
            return mav.MAV_RESULT_DENIED
        link = self._links[link_id]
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
            link.intervals_s[msg_id] = max(interval_us * 1e-6, 1.0 / _MAX_STREAM_RATE_HZ)
        link.next_due_s[msg_id] = now_s
        return mav.MAV_RESULT_ACCEPTED

    def _on_param_request_list(self, link_id: int, msg: Any, now_s: float) -> None:
        if msg.target_system not in (0, self.p.system_id):
            return
        link = self._links[link_id]
        link.param_queue.clear()
        link.param_queue.extend(range(len(self.params)))

    def _on_param_request_read(self, link_id: int, msg: Any, now_s: float) -> None:
        self._handle_param_read(link_id, msg)

    def _on_param_set(self, link_id: int, msg: Any, now_s: float) -> None:
        self._handle_param_set(link_id, msg, now_s)

    def _on_timesync(self, link_id: int, msg: Any, now_s: float) -> None:
        if msg.tc1 == 0:
            self._send(link_id, mav.MAVLink_timesync_message(self._time_ns(now_s), int(msg.ts1)))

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
        vel = np.array([msg.vx, msg.vy, msg.vz], dtype=float)
        if np.all(np.isfinite(vel)):
            if msg.child_frame_id in (mav.MAV_FRAME_BODY_FRD, mav.MAV_FRAME_BODY_FLU):
                if msg.child_frame_id == mav.MAV_FRAME_BODY_FLU:
                    vel = np.array([vel[0], -vel[1], -vel[2]])
                vel = quat_to_rotation(self._est.quat_wxyz) @ vel
            elif msg.frame_id in _ODOMETRY_FRAMES_ENU:
                vel = np.array([vel[1], vel[0], -vel[2]])
        else:
            vel = _NAN3.copy()
        self._fuse(VisionSample(now_s, pos, yaw, vel))

    def _reject_vision(self, why: str, now_s: float) -> None:
        self.vision_samples_rejected += 1
        self.statustext(mav.MAV_SEVERITY_WARNING, why, now_s)

    def _fuse(self, sample: VisionSample) -> None:
        ev_ctrl = self.params.get_int("EKF2_EV_CTRL")
        if ev_ctrl == 0:
            return
        if not (self._ekf.xy_valid(sample.timestamp_s) or self._ekf.z_valid(sample.timestamp_s)):
            self._ev_session_start_s = sample.timestamp_s  # EKF2 starts (or restarts) vision fusion
        self._ekf.fuse_vision(sample, ev_ctrl)
        self.vision_samples_fused += 1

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
        if mask & _FORCE_BIT or (use_pos, use_vel, use_acc) not in (
            (True, False, False),
            (False, True, False),
            (False, False, True),
            (True, True, False),
            (True, True, True),
        ):
            return
        pos = np.array([msg.x, msg.y, msg.z], dtype=float) if use_pos else _NAN3.copy()
        vel = np.array([msg.vx, msg.vy, msg.vz], dtype=float) if use_vel else _NAN3.copy()
        acc = np.array([msg.afx, msg.afy, msg.afz], dtype=float) if use_acc else _NAN3.copy()
        if msg.coordinate_frame == mav.MAV_FRAME_BODY_NED:
            yaw_now = yaw_of_quat(self._est.quat_wxyz)
            c, s = math.cos(yaw_now), math.sin(yaw_now)
            rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
            pos = self._est.position_ned_m + rot @ pos if use_pos else pos
            vel = rot @ vel if use_vel else vel
            acc = rot @ acc if use_acc else acc
        for used, vec in ((use_pos, pos), (use_vel, vel), (use_acc, acc)):
            if used and not np.all(np.isfinite(vec)):
                return
        yaw = float(msg.yaw) if not mask & _YAW_IGNORE and math.isfinite(msg.yaw) else math.nan
        yaw_rate = (
            float(msg.yaw_rate) if not mask & _YAW_RATE_IGNORE and math.isfinite(msg.yaw_rate) else math.nan
        )
        sp = PositionSetpoint(pos, vel, acc, yaw, yaw_rate)
        self._offboard = _OffboardSetpoint(now_s, "position", position=sp)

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
        if not mask & _ATT_ATTITUDE_IGNORE:
            q = np.array(msg.q, dtype=float)
            n = float(np.linalg.norm(q))
            if not math.isfinite(n) or n < 0.5:
                return
            rates = np.array([msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate], dtype=float)
            rates = np.where([bool(mask & 1), bool(mask & 2), bool(mask & 4)], 0.0, rates)
            self._offboard = _OffboardSetpoint(
                now_s, "attitude", quat_wxyz=q / n, body_rates_rad_s=np.nan_to_num(rates), thrust=thrust
            )
        elif mask & _ATT_RATE_BITS == 0:
            rates = np.array([msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate], dtype=float)
            if not np.all(np.isfinite(rates)):
                return
            self._offboard = _OffboardSetpoint(now_s, "rates", body_rates_rad_s=rates, thrust=thrust)

    def _on_set_gps_global_origin(self, link_id: int, msg: Any, now_s: float) -> None:
        if msg.target_system not in (0, self.p.system_id):
            return
        lat, lon, alt = msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3
        if not (-90.0 <= lat <= 90.0 and -180.0 <= lon <= 180.0):
            raise ValueError(f"origin ({lat}, {lon}) outside the globe")
        self._origin = (math.radians(lat), math.radians(lon), alt)

    def _on_mission_request_list(self, link_id: int, msg: Any, now_s: float) -> None:
        # No mission support: answer "0 items" so ground stations finish their download instead of
        # timing out (PX4 with an empty mission answers the same).
        if msg.target_system not in (0, self.p.system_id):
            return
        self._send(
            link_id,
            mav.MAVLink_mission_count_message(
                msg.get_srcSystem(), msg.get_srcComponent(), 0, int(msg.mission_type)
            ),
        )

    def _on_debug_float_array(self, link_id: int, msg: Any, now_s: float) -> None:
        if self._squeeze is None:
            return  # stock PX4 has no use for it
        error = self._squeeze.handle_geometry(msg, now_s)
        if error:
            self.statustext(mav.MAV_SEVERITY_WARNING, error, now_s)

    # ------------------------------------------------------------- commander
    def conditions(self, now_s: float) -> VehicleConditions:
        off = self._offboard
        lpos = self._ekf.xy_valid(now_s) and self._ekf.z_valid(now_s)
        return VehicleConditions(
            now_s,
            local_position_valid=lpos,
            # no GNSS is simulated: global only from a client-set origin (SET_GPS_GLOBAL_ORIGIN)
            global_position_valid=self._origin is not None and lpos,
            manual_control_present=False,  # no RC or joystick
            offboard_signal_fresh=self._offboard_fresh(now_s),
            offboard_wants_position=off is not None and off.kind == "position",
        )

    def health_failures(self, now_s: float) -> list[str]:
        """PX4's health checks (estimator, attitude, termination), independent of the mode."""
        failures = []
        ev_ctrl = self.params.get_int("EKF2_EV_CTRL")
        vision_fresh = self._ekf.xy_valid(now_s) or self._ekf.z_valid(now_s)
        if (ev_ctrl & 8 and not vision_fresh) or (not ev_ctrl & 8 and not self.params.get_int("SYS_HAS_MAG")):
            failures.append(NO_HEADING)
        if self._ekf.xy_valid(now_s) and now_s - self._ev_session_start_s < self.p.ev_startup_s:
            failures.append(HPOS_UNSTABLE)  # EKF2's start-up after vision begins (seen on SITL, ~1 s)
        roll, pitch, _ = quat_to_euler_zyx(self._est.quat_wxyz)
        if max(abs(roll), abs(pitch)) > math.radians(60.0):
            failures.append("Attitude not level")
        if self.flight_terminated:
            failures.append("Flight termination active")
        if not self._geometry_ok:
            failures.append("Control allocation: rotor geometry (CA_ROTOR*) unusable")
        return failures

    def arming_check_failures(self, now_s: float) -> list[str]:
        """PX4-style preflight checks for arming in the current mode; empty when the vehicle may arm."""
        failures = self.health_failures(now_s) + mode_failures(self.mode, self.conditions(now_s))
        if not self.landed:
            failures.append("vehicle not landed")
        return failures

    def _try_arm(self, now_s: float) -> int:
        if self.armed:
            return mav.MAV_RESULT_ACCEPTED
        failures = self.arming_check_failures(now_s)
        if failures:
            for reason in failures:
                self.statustext(mav.MAV_SEVERITY_CRITICAL, f"Preflight Fail: {reason}")
            self.statustext(mav.MAV_SEVERITY_CRITICAL, ARM_DENIED)
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        self.armed = True
        self._failure_detector.reset()
        self.failsafe = False
        self._arm_time_s = now_s
        self._was_airborne = False
        self._arm_position_ned = self._est.position_ned_m.copy()
        if not self._home_set:
            self._home_ned = self._est.position_ned_m.copy()
            self._home_set = True
        self._pos_ctl.reset()
        self._rate_ctl.reset()
        self._saturation = NO_SATURATION
        self._capture_hold(now_s)
        self.statustext(mav.MAV_SEVERITY_INFO, "Armed by external command")
        return mav.MAV_RESULT_ACCEPTED

    def _try_disarm(self, now_s: float, forced: bool) -> int:
        if not self.armed:
            return mav.MAV_RESULT_ACCEPTED
        if not self.landed and not forced:
            self.statustext(mav.MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        self._disarm(now_s, "kill" if forced else "external command")
        return mav.MAV_RESULT_ACCEPTED

    def _disarm(self, now_s: float, why: str) -> None:
        if self.armed:
            self.statustext(mav.MAV_SEVERITY_INFO, f"Disarmed by {why}")
        self.armed = False
        self.failsafe = False
        self._takeoff_target = None
        if self._mode_by_failsafe:
            # PX4's failsafe ends with the disarm: the mode returns to what the client had selected.
            self.mode = self._user_mode
            self._mode_by_failsafe = False
        elif self.mode in (FlightMode.LAND, FlightMode.TAKEOFF, FlightMode.RTL):
            self.mode = self._user_mode = FlightMode.HOLD

    def _try_takeoff(self, now_s: float) -> int:
        if not self.armed:
            self.statustext(mav.MAV_SEVERITY_CRITICAL, "Takeoff denied: disarmed")
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        if not self._ekf.xy_valid(now_s) or not self._ekf.z_valid(now_s):
            self.statustext(mav.MAV_SEVERITY_CRITICAL, "Takeoff denied: no local position")
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        p = self._est.position_ned_m
        base_z = self._home_ned[2] if self._home_set else p[2]
        self._takeoff_target = np.array([p[0], p[1], base_z - self.params.get("MIS_TAKEOFF_ALT")])
        self._takeoff_yaw = yaw_of_quat(self._est.quat_wxyz)
        self._takeoff_z_sp = float(p[2])
        self.mode = FlightMode.TAKEOFF
        return mav.MAV_RESULT_ACCEPTED

    def _try_set_mode(self, mode: FlightMode, now_s: float) -> int:
        if mode not in SELECTABLE_MODES:
            return mav.MAV_RESULT_UNSUPPORTED
        if mode == self.mode:
            return mav.MAV_RESULT_ACCEPTED
        if mode == FlightMode.TAKEOFF:
            return self._try_takeoff(now_s)
        if self.armed:
            failures = mode_failures(mode, self.conditions(now_s))
            if mode == FlightMode.OFFBOARD and failures:
                # PX4_FACTS: armed, OFFBOARD without a fresh setpoint is TEMPORARILY_REJECTED.
                self.statustext(mav.MAV_SEVERITY_CRITICAL, f"Switching to Offboard denied: {failures[0]}")
                return mav.MAV_RESULT_TEMPORARILY_REJECTED
            if failures:
                # Seen on PX4 SITL: the command is ACCEPTED, the mode does not change, the reason is told.
                self.statustext(
                    mav.MAV_SEVERITY_CRITICAL, f"Switching to mode '{mode.name}' is currently not possible"
                )
                self.statustext(mav.MAV_SEVERITY_CRITICAL, failures[0])
                return mav.MAV_RESULT_ACCEPTED
        # Disarmed, PX4 lets a client select any mode; arming then checks what the mode needs.
        self._enter_mode(mode, now_s)
        self._user_mode = mode
        self._mode_by_failsafe = False
        return mav.MAV_RESULT_ACCEPTED

    def _enter_mode(self, mode: FlightMode, now_s: float) -> None:
        self.mode = mode
        self._capture_hold(now_s)
        self._land_criteria_since_s = math.nan

    def _capture_hold(self, now_s: float) -> None:
        p = self._est.position_ned_m.copy()
        self._hold_sp = PositionSetpoint(
            p, _NAN3.copy(), _NAN3.copy(), yaw_of_quat(self._est.quat_wxyz), math.nan
        )

    def _offboard_fresh(self, now_s: float) -> bool:
        sp = self._offboard
        return sp is not None and now_s - sp.timestamp_s <= self.params.get("COM_OF_LOSS_T")

    def _commander(self, now_s: float) -> None:
        lpos = self._est.xy_valid and self._est.z_valid
        # PX4's failsafe state machine acts only while armed; disarmed, OFFBOARD just cannot arm.
        if self.mode == FlightMode.OFFBOARD and self.armed and not self._offboard_fresh(now_s):
            action = self.params.get_int("COM_OBL_RC_ACT")
            wanted = OFFBOARD_LOSS_ACTIONS.get(action)
            self.statustext(mav.MAV_SEVERITY_CRITICAL, "Failsafe activated", now_s)
            if wanted is None:
                self._mode_by_failsafe = True
                self._disarm(now_s, "offboard loss: " + ("terminate" if action == 6 else "disarm"))
            else:
                # Position/Altitude/Stabilized need RC, Hold/Return a global position: PX4 falls back
                # to Land, or to a descent without a local position.
                target = failsafe_fallback(wanted, self.conditions(now_s))
                self._enter_mode(target or FlightMode.LAND, now_s)
                self._mode_by_failsafe = True
                if target is None:
                    self.failsafe = True
        if self.armed and not self.landed and not lpos and not self.failsafe:
            # Without a position estimate PX4 can only descend: the "Land (descend)" failsafe.
            self.failsafe = True
            self.statustext(mav.MAV_SEVERITY_CRITICAL, "Failsafe: no local position, descending", now_s)
            self._enter_mode(FlightMode.LAND, now_s)
            self._mode_by_failsafe = True
        if self.failsafe and lpos and self.landed:
            self.failsafe = False
        if self.armed:
            delay_land = self.params.get("COM_DISARM_LAND")
            delay_pre = self.params.get("COM_DISARM_PRFLT")
            if (
                self.landed
                and self._was_airborne
                and delay_land > 0.0
                and math.isfinite(self._landed_since_s)
                and now_s - self._landed_since_s > delay_land
            ):
                self._disarm(now_s, "landing")
            elif (
                self.landed
                and not self._was_airborne
                and delay_pre > 0.0
                and now_s - self._arm_time_s > delay_pre
                and self.mode != FlightMode.TAKEOFF
            ):
                self._disarm(now_s, "auto preflight disarming")

    def _report_health_changes(self, now_s: float) -> None:
        """PX4 reports a health failure when it appears ("Preflight Fail: ..."), not only on arming."""
        failures = set(self.health_failures(now_s))
        for reason in sorted(failures - self._health_reported):
            self.statustext(mav.MAV_SEVERITY_WARNING, f"Preflight Fail: {reason}", now_s)
        self._health_reported = failures

    def _detect_failures(self, now_s: float) -> None:
        """PX4's failure detector (attitude); termination only with CBRK_FLIGHTTERM released."""
        if not self.armed:
            return
        g = self.params.get
        roll, pitch, _ = quat_to_euler_zyx(self._est.quat_wxyz)
        fd = FailureDetectorParams(
            math.radians(g("FD_FAIL_R")),
            math.radians(g("FD_FAIL_P")),
            g("FD_FAIL_R_TTRI"),
            g("FD_FAIL_P_TTRI"),
        )
        if not self._failure_detector.update(now_s, roll, pitch, fd):
            return
        self.statustext(mav.MAV_SEVERITY_EMERGENCY, "Attitude failure detected", now_s)
        if self.params.get_int("CBRK_FLIGHTTERM") != FLIGHTTERM_DISABLED:
            self.flight_terminated = True
            self.statustext(mav.MAV_SEVERITY_EMERGENCY, "Flight termination active", now_s)
            self._disarm(now_s, "flight termination")

    # -------------------------------------------------------------- sensors
    def _sample_sensors(self, truth: VehicleTruth) -> tuple[FloatArray, FloatArray, float, float]:
        """Gyro, accelerometer, compass heading and baro height (NED z) of the flight controller."""
        gyro = truth.omega_frd_rad_s + self._rng.normal(0.0, self.p.gyro_noise_std_rad_s, 3)
        accel = truth.specific_force_frd_m_s2 + self._rng.normal(0.0, self.p.accel_noise_std_m_s2, 3)
        mag_yaw = yaw_of_quat(truth.quat_wxyz) + float(
            self._rng.normal(0.0, self.p.mag_heading_noise_std_rad)
        )
        baro_z = float(truth.position_ned_m[2]) + float(self._rng.normal(0.0, self.p.baro_noise_std_m))
        return gyro, accel, mag_yaw, baro_z

    # ----------------------------------------------------------------- step
    def step(self, now_s: float, truth: VehicleTruth) -> FloatArray:
        """One autopilot cycle at sim time ``now_s``: estimate, decide, control. Returns motor thrusts [N]."""
        dt = now_s - self._last_step_s
        if not dt > 0.0:
            dt = 1.0 / self.p.loop_rate_hz
        self._last_step_s = now_s
        gyro, accel, mag_yaw, baro_z = self._sample_sensors(truth)
        self._imu_gyro, self._imu_accel = gyro, accel
        self._ekf.predict(now_s, dt, gyro, accel, mag_yaw, self.params.get_int("EKF2_EV_CTRL"))
        self._ekf.fuse_baro(now_s, dt, baro_z)
        self._est = self._ekf.output(now_s)
        self._apply_geometry(now_s)
        self._detect_failures(now_s)
        self._report_health_changes(now_s)
        self._commander(now_s)
        if self.armed:
            self._control(now_s, dt)
        else:
            self._motors_n = np.zeros(ROTOR_COUNT)
            self._motor_u = np.zeros(ROTOR_COUNT)
            self._collective = 0.0
            self._pos_ctl.reset()
            self._rate_ctl.reset()
            self._saturation = NO_SATURATION
        self._land_detector(now_s)
        self._emit_streams(now_s)
        return self._motors_n.copy()

    def _position_gains(self) -> PositionGains:
        g = self.params.get
        return PositionGains(
            g("MPC_XY_P"),
            g("MPC_Z_P"),
            g("MPC_XY_VEL_P_ACC"),
            g("MPC_XY_VEL_I_ACC"),
            g("MPC_XY_VEL_D_ACC"),
            g("MPC_Z_VEL_P_ACC"),
            g("MPC_Z_VEL_I_ACC"),
            g("MPC_Z_VEL_D_ACC"),
            g("MPC_XY_VEL_MAX"),
            g("MPC_Z_VEL_MAX_UP"),
            g("MPC_Z_VEL_MAX_DN"),
            math.radians(g("MPC_TILTMAX_AIR")),
            g("MPC_THR_HOVER"),
            g("MPC_THR_MIN"),
            g("MPC_THR_MAX"),
        )

    def _attitude_gains(self) -> AttitudeGains:
        g = self.params.get
        return AttitudeGains(
            g("MC_ROLL_P"),
            g("MC_PITCH_P"),
            g("MC_YAW_P"),
            g("MC_YAW_WEIGHT"),
            (
                math.radians(g("MC_ROLLRATE_MAX")),
                math.radians(g("MC_PITCHRATE_MAX")),
                math.radians(g("MC_YAWRATE_MAX")),
            ),
        )

    def rate_gains(self) -> RateGains:
        """MC_*RATE_* with K folded in: PX4's K*(P, I, D) form."""
        g = self.params.get
        axes = ("ROLL", "PITCH", "YAW")
        k = [g(f"MC_{a}RATE_K") for a in axes]

        def trio(suffix: str, scale: bool = True) -> tuple[float, float, float]:
            vals = [g(f"MC_{a}RATE_{suffix}") * (k[i] if scale else 1.0) for i, a in enumerate(axes)]
            return vals[0], vals[1], vals[2]

        return RateGains(
            trio("P"),
            trio("I"),
            trio("D"),
            trio("FF", scale=False),  # PX4 scales P, I and D by K, not the feed-forward
            (g("MC_RR_INT_LIM"), g("MC_PR_INT_LIM"), g("MC_YR_INT_LIM")),
        )

    def _mode_setpoint(self, now_s: float, dt: float) -> PositionSetpoint | None:
        """The position-loop setpoint of the current mode; None = attitude/rate offboard or stabilized."""
        est = self._est
        if self.mode == FlightMode.OFFBOARD:
            sp = self._offboard
            if sp is not None and sp.kind == "position":
                return sp.position
            return None
        if self.mode == FlightMode.TAKEOFF and self._takeoff_target is not None:
            target = self._takeoff_target
            self._takeoff_z_sp = max(
                float(target[2]), self._takeoff_z_sp - self.params.get("MPC_TKO_SPEED") * dt
            )
            if abs(est.position_ned_m[2] - target[2]) < 0.1:
                # PX4's navigator loiters at the takeoff point once it is reached.
                self._enter_mode(FlightMode.HOLD, now_s)
                self._hold_sp = PositionSetpoint(
                    target.copy(), _NAN3.copy(), _NAN3.copy(), self._takeoff_yaw, math.nan
                )
                return self._hold_sp
            return PositionSetpoint(
                np.array([target[0], target[1], self._takeoff_z_sp]),
                np.array([math.nan, math.nan, math.nan]),
                _NAN3.copy(),
                self._takeoff_yaw,
                math.nan,
            )
        if self.mode == FlightMode.LAND:
            if self.failsafe:
                # "Descend": no horizontal position, so level attitude (see _control) and baro height.
                return PositionSetpoint(
                    _NAN3.copy(),
                    np.array([math.nan, math.nan, self.params.get("MPC_LAND_SPEED")]),
                    _NAN3.copy(),
                    math.nan,
                    math.nan,
                )
            hold = self._hold_sp
            assert hold is not None
            return PositionSetpoint(
                np.array([hold.position_ned_m[0], hold.position_ned_m[1], math.nan]),
                np.array([math.nan, math.nan, self.params.get("MPC_LAND_SPEED")]),
                _NAN3.copy(),
                hold.yaw_rad,
                math.nan,
            )
        if self.mode == FlightMode.RTL:
            hold = self._hold_sp
            assert hold is not None
            home = self._home_ned
            target = np.array([home[0], home[1], hold.position_ned_m[2]])
            if float(np.linalg.norm(est.position_ned_m[0:2] - home[0:2])) < 0.2:
                self._enter_mode(FlightMode.LAND, now_s)
            return PositionSetpoint(target, _NAN3.copy(), _NAN3.copy(), hold.yaw_rad, math.nan)
        if self.mode == FlightMode.ALTCTL:
            hold = self._hold_sp
            assert hold is not None
            return PositionSetpoint(
                np.array([math.nan, math.nan, hold.position_ned_m[2]]),
                np.array([0.0, 0.0, math.nan]),
                _NAN3.copy(),
                hold.yaw_rad,
                math.nan,
            )
        if self.mode == FlightMode.STABILIZED:
            return None
        # HOLD, POSCTL (sticks centred: hold the captured point).
        return self._hold_sp

    def _control(self, now_s: float, dt: float) -> None:
        est = self._est
        sp = self._mode_setpoint(now_s, dt)
        yaw_now = yaw_of_quat(est.quat_wxyz)
        q_sp: FloatArray
        yaw_rate_sp = 0.0
        rates_sp: FloatArray | None = None
        hover = self.params.get("MPC_THR_HOVER")
        if sp is not None:
            if self.landed and self._wants_to_stay_on_ground(sp):
                # PX4 keeps the motors at idle until a setpoint asks to go up (smooth takeoff logic).
                self._pos_ctl.reset()
                q_sp, thrust = thrust_to_attitude(np.array([0.0, 0.0, -1.0]), yaw_now)
                thrust = 0.0
            else:
                thr = self._pos_ctl.update(
                    self._position_gains(), sp, est.position_ned_m, est.velocity_ned_m_s, dt
                )
                if self.failsafe:
                    thr[0:2] = 0.0
                yaw_sp = sp.yaw_rad if math.isfinite(sp.yaw_rad) else yaw_now
                if math.isfinite(sp.yaw_rate_rad_s):
                    yaw_rate_sp = sp.yaw_rate_rad_s
                    if not math.isfinite(sp.yaw_rad):
                        yaw_sp = yaw_now
                q_sp, thrust = thrust_to_attitude(thr, yaw_sp)
        else:
            off = self._offboard if self.mode == FlightMode.OFFBOARD else None
            if off is not None and off.kind == "attitude":
                assert off.quat_wxyz is not None and off.body_rates_rad_s is not None
                q_sp = off.quat_wxyz
                yaw_rate_sp = float(off.body_rates_rad_s[2])
                thrust = off.thrust if math.isfinite(off.thrust) else self._collective
            elif off is not None and off.kind == "rates":
                assert off.body_rates_rad_s is not None
                rates_sp = off.body_rates_rad_s
                q_sp = est.quat_wxyz
                thrust = off.thrust if math.isfinite(off.thrust) else self._collective
            else:
                # Stabilized with centred sticks: level at hover thrust.
                q_sp, _ = thrust_to_attitude(np.array([0.0, 0.0, -1.0]), yaw_now)
                thrust = 0.0 if self.landed else hover
        self._collective = thrust
        if self._squeeze is not None:
            self._motors_n = self._squeeze.update(
                now_s, est, q_sp, rates_sp, yaw_rate_sp, self.thrust_model.thrust_n(thrust), self.landed, dt
            )
            self._motor_u = np.array([self.thrust_model.normalized(ROTOR_COUNT * f) for f in self._motors_n])
            return
        if rates_sp is None:
            rates_sp = self._att_ctl.update(self._attitude_gains(), est.quat_wxyz, q_sp, yaw_rate_sp)
        positive, negative = self._saturation
        torque = self._rate_ctl.update(
            self.rate_gains(),
            est.omega_frd_rad_s,
            rates_sp,
            dt,
            landed=self.landed,
            saturation_positive=positive,
            saturation_negative=negative,
        )
        if self.landed and thrust <= 0.0:
            torque = np.zeros(3)
        u = self._allocator.allocate(torque, thrust)
        self._saturation = self._allocator.saturation(torque, u)
        self._motor_u = u
        self._motors_n = np.array([self.thrust_model.motor_thrust_n(float(x)) for x in u])

    def _wants_to_stay_on_ground(self, sp: PositionSetpoint) -> bool:
        z = self._est.position_ned_m[2]
        if self.mode == FlightMode.LAND:
            return True
        up_pos = math.isfinite(sp.position_ned_m[2]) and sp.position_ned_m[2] < z - 0.05
        up_vel = math.isfinite(sp.velocity_ned_m_s[2]) and sp.velocity_ned_m_s[2] < -0.05
        up_acc = math.isfinite(sp.acceleration_ned_m_s2[2]) and sp.acceleration_ned_m_s2[2] < -0.05
        return not (up_pos or up_vel or up_acc)

    def _land_detector(self, now_s: float) -> None:
        est = self._est
        if not self.armed:
            self.landed = True
            self._landed_since_s = math.nan
            self.landed_state = mav.MAV_LANDED_STATE_ON_GROUND
            self._land_criteria_since_s = math.nan
            return
        hover = self.params.get("MPC_THR_HOVER")
        if self.landed:
            height = self._arm_position_ned[2] - est.position_ned_m[2]
            if self._collective > 0.5 * hover and (
                height > self.p.takeoff_detect_height_m or est.velocity_ned_m_s[2] < -0.3 or self.failsafe
            ):
                self.landed = False
                self._was_airborne = True
                self._landed_since_s = math.nan
        else:
            low_speed = (
                abs(est.velocity_ned_m_s[2]) < 0.15 and float(np.linalg.norm(est.velocity_ned_m_s[0:2])) < 0.3
            )
            if self.failsafe:
                # Horizontal velocity is dead-reckoned garbage: baro vertical speed and a 1 g accelerometer.
                f = float(np.linalg.norm(self._imu_accel))
                criteria = abs(est.velocity_ned_m_s[2]) < 0.15 and abs(f - GRAVITY_M_S2) < 0.05 * GRAVITY_M_S2
            elif self.mode == FlightMode.LAND:
                criteria = low_speed
            else:
                criteria = low_speed and self._collective < 0.3 * hover
            if criteria:
                if math.isnan(self._land_criteria_since_s):
                    self._land_criteria_since_s = now_s
                if now_s - self._land_criteria_since_s >= self.p.land_detect_time_s:
                    self.landed = True
                    self._landed_since_s = now_s
                    self._land_criteria_since_s = math.nan
            else:
                self._land_criteria_since_s = math.nan
        if self.landed:
            self.landed_state = mav.MAV_LANDED_STATE_ON_GROUND
        elif self.mode == FlightMode.LAND:
            self.landed_state = mav.MAV_LANDED_STATE_LANDING
        elif self.mode == FlightMode.TAKEOFF:
            self.landed_state = mav.MAV_LANDED_STATE_TAKEOFF
        else:
            self.landed_state = mav.MAV_LANDED_STATE_IN_AIR

    def status(self, now_s: float) -> AutopilotStatus:
        return AutopilotStatus(
            now_s,
            self.armed,
            self.mode,
            self.landed_state,
            self._ekf.xy_valid(now_s) and self._ekf.z_valid(now_s),
            self.failsafe,
            self._motors_n.copy(),
        )

    @property
    def estimate(self) -> EkfOutput:
        return self._est

    # -------------------------------------------------------------- streams
    def _emit_streams(self, now_s: float) -> None:
        cache: dict[int, Any] = {}
        for i, link in enumerate(self._links):
            for msg_id, interval in link.intervals_s.items():
                due = link.next_due_s.get(msg_id, now_s)
                if now_s + 1e-9 < due:
                    continue
                # Keep the phase but never burst to catch up after a stall.
                link.next_due_s[msg_id] = max(due + interval, now_s)
                if msg_id not in cache:
                    cache[msg_id] = self._build_message(msg_id, now_s)
                msg = cache[msg_id]
                if msg is not None:
                    self._send(i, msg)

    def _time_boot_ms(self, now_s: float) -> int:
        return int((now_s - self._boot_s) * 1000.0) & 0xFFFFFFFF

    def _time_usec(self, now_s: float) -> int:
        return int((now_s - self._boot_s) * 1e6)

    def _time_ns(self, now_s: float) -> int:
        return int((now_s - self._boot_s) * 1e9) + 1  # never 0: tc1 = 0 marks a request

    def _lat_lon_alt(self, p_ned: FloatArray) -> tuple[int, int, int]:
        lat0, lon0, alt0 = self._origin or (self.p.home_lat_rad, self.p.home_lon_rad, self.p.home_alt_amsl_m)
        lat = lat0 + p_ned[0] / _WGS84_RADIUS_M
        lon = lon0 + p_ned[1] / (_WGS84_RADIUS_M * math.cos(lat0))
        alt_m = alt0 - (p_ned[2] - self._home_ned[2])
        return (
            round(math.degrees(lat) * 1e7),
            round(math.degrees(lon) * 1e7),
            round(alt_m * 1000),
        )

    def _sensor_health(self, now_s: float) -> int:
        health = _SENSORS_ALWAYS_HEALTHY
        if self._ekf.xy_valid(now_s) and self._ekf.z_valid(now_s):
            health |= mav.MAV_SYS_STATUS_SENSOR_VISION_POSITION
        if not self.arming_check_failures(now_s):
            health |= mav.MAV_SYS_STATUS_PREARM_CHECK
        return health

    def _autopilot_version(self) -> Any:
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

    def _build_message(self, msg_id: int, now_s: float) -> Any:
        est = self._est
        q = est.quat_wxyz
        ms = self._time_boot_ms(now_s)
        lpos = self._ekf.xy_valid(now_s) and self._ekf.z_valid(now_s)
        if msg_id == mav.MAVLINK_MSG_ID_HEARTBEAT:
            status = (
                mav.MAV_STATE_CRITICAL
                if self.failsafe
                else (mav.MAV_STATE_ACTIVE if self.armed else mav.MAV_STATE_STANDBY)
            )
            return mav.MAVLink_heartbeat_message(
                mav.MAV_TYPE_QUADROTOR,
                mav.MAV_AUTOPILOT_PX4,
                base_mode(self.armed),
                self.mode.custom_mode,
                status,
                3,
            )
        if msg_id == mav.MAVLINK_MSG_ID_SYS_STATUS:
            return mav.MAVLink_sys_status_message(
                _SENSORS_PRESENT,
                _SENSORS_PRESENT,
                self._sensor_health(now_s),
                300,
                int(self.p.battery_voltage_v * 1000),
                -1,
                self.p.battery_remaining_percent,
                0,
                0,
                0,
                0,
                0,
                0,
            )
        if msg_id == mav.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return mav.MAVLink_extended_sys_state_message(mav.MAV_VTOL_STATE_UNDEFINED, self.landed_state)
        if msg_id == mav.MAVLINK_MSG_ID_ATTITUDE:
            roll, pitch, yaw = quat_to_euler_zyx(q)
            w = est.omega_frd_rad_s
            return mav.MAVLink_attitude_message(ms, roll, pitch, yaw, w[0], w[1], w[2])
        if msg_id == mav.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            w = est.omega_frd_rad_s
            return mav.MAVLink_attitude_quaternion_message(ms, q[0], q[1], q[2], q[3], w[0], w[1], w[2])
        if msg_id == mav.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            # PX4 streams it whether or not the estimate is valid (validity: ESTIMATOR_STATUS, health).
            p, v = est.position_ned_m, est.velocity_ned_m_s
            return mav.MAVLink_local_position_ned_message(ms, p[0], p[1], p[2], v[0], v[1], v[2])
        if msg_id == mav.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            if not self.conditions(now_s).global_position_valid:
                return None  # PX4 without GNSS or an origin sends none (seen on SITL)
            p, v = est.position_ned_m, est.velocity_ned_m_s
            lat, lon, alt = self._lat_lon_alt(p)
            rel = round(-(p[2] - self._home_ned[2]) * 1000)
            hdg = round(math.degrees(yaw_of_quat(q)) * 100) % 36000
            return mav.MAVLink_global_position_int_message(
                ms, lat, lon, alt, rel, int(v[0] * 100), int(v[1] * 100), int(v[2] * 100), hdg
            )
        if msg_id == mav.MAVLINK_MSG_ID_HOME_POSITION:
            if not self.conditions(now_s).global_position_valid:
                return None  # no global position, no home (seen on SITL)
            if not self._home_set:
                if not lpos:
                    return None
                self._home_ned = est.position_ned_m.copy()
                self._home_set = True
            h = self._home_ned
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
                self._time_usec(now_s),
            )
        if msg_id == mav.MAVLINK_MSG_ID_ODOMETRY:
            p, v = est.position_ned_m, est.velocity_ned_m_s
            v_body = quat_to_rotation(q).T @ v
            w = est.omega_frd_rad_s
            cov = [math.nan] + [0.0] * 20
            return mav.MAVLink_odometry_message(
                self._time_usec(now_s),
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
                100 if lpos else 0,
            )
        if msg_id == mav.MAVLINK_MSG_ID_ALTITUDE:
            z = est.position_ned_m[2]
            rel = -(z - self._home_ned[2])
            return mav.MAVLink_altitude_message(
                self._time_usec(now_s),
                self.p.home_alt_amsl_m + rel,
                self.p.home_alt_amsl_m + rel,
                -z,
                rel,
                math.nan,
                math.nan,
            )
        if msg_id == mav.MAVLINK_MSG_ID_BATTERY_STATUS:
            cells = 3
            mv = int(self.p.battery_voltage_v * 1000 / cells)
            return mav.MAVLink_battery_status_message(
                0,
                mav.MAV_BATTERY_FUNCTION_ALL,
                mav.MAV_BATTERY_TYPE_LIPO,
                2500,
                [mv] * cells + [65535] * 7,
                -1,
                -1,
                -1,
                self.p.battery_remaining_percent,
            )
        if msg_id == mav.MAVLINK_MSG_ID_HIGHRES_IMU:
            a, g = self._imu_accel, self._imu_gyro
            return mav.MAVLink_highres_imu_message(
                self._time_usec(now_s),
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
                self.p.home_alt_amsl_m - (est.position_ned_m[2] - self._home_ned[2]),
                25.0,
                0b1_1111_1111_1111,
            )
        if msg_id == mav.MAVLINK_MSG_ID_VFR_HUD:
            v = est.velocity_ned_m_s
            hdg = round(math.degrees(yaw_of_quat(q))) % 360
            return mav.MAVLink_vfr_hud_message(
                0.0,
                math.hypot(v[0], v[1]),
                hdg,
                int(self._collective * 100),
                -(est.position_ned_m[2] - self._home_ned[2]),
                -v[2],
            )
        if msg_id == mav.MAVLINK_MSG_ID_TIMESYNC:
            return mav.MAVLink_timesync_message(0, self._time_ns(now_s))
        if msg_id == mav.MAVLINK_MSG_ID_ESTIMATOR_STATUS:
            flags = _EST_FLAGS_BASE
            if lpos or self.landed:
                flags |= _EST_FLAGS_HPOS
            if self.landed:
                flags |= _EST_FLAGS_GROUND
            return mav.MAVLink_estimator_status_message(
                self._time_usec(now_s), flags, math.nan, 0.01, 0.01, 0.0, 0.0, math.nan, 0.04, 0.02
            )
        if msg_id == mav.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            return self._autopilot_version()
        return None


def _param_name(raw: Any) -> str:
    text = raw.decode("ascii", "replace") if isinstance(raw, bytes | bytearray) else str(raw)
    return text.split("\0", 1)[0]


_HANDLERS = {
    "COMMAND_LONG": MockAutopilot._on_command_long,
    "COMMAND_INT": MockAutopilot._on_command_int,
    "PARAM_REQUEST_LIST": MockAutopilot._on_param_request_list,
    "PARAM_REQUEST_READ": MockAutopilot._on_param_request_read,
    "PARAM_SET": MockAutopilot._on_param_set,
    "TIMESYNC": MockAutopilot._on_timesync,
    "VISION_POSITION_ESTIMATE": MockAutopilot._on_vision_position_estimate,
    "ODOMETRY": MockAutopilot._on_odometry,
    "SET_POSITION_TARGET_LOCAL_NED": MockAutopilot._on_set_position_target_local_ned,
    "SET_ATTITUDE_TARGET": MockAutopilot._on_set_attitude_target,
    "DEBUG_FLOAT_ARRAY": MockAutopilot._on_debug_float_array,
    "MISSION_REQUEST_LIST": MockAutopilot._on_mission_request_list,
    "SET_GPS_GLOBAL_ORIGIN": MockAutopilot._on_set_gps_global_origin,
}
