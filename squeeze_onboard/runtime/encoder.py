"""MAVLink encoders for everything the app streams, with the guard that no non-finite value leaves.

Each function takes SI values in our frames (NED, FRD, quaternions (w, x, y, z) body FRD -> NED) and
returns packed bytes. Any NaN or infinity in an input raises ``NonFiniteError`` (a FrameError, so a
ValueError) before a byte is produced: the caller drops that message and reports it; the link is never
handed a half-built frame. NaN is only written where MAVLink defines it as "unknown" (covariances).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Iterable, Sequence

from pymavlink.dialects.v20 import common as mavlink

from squeeze_onboard.errors import FrameError

# SET_POSITION_TARGET_LOCAL_NED type mask: use position, velocity and yaw; ignore acceleration and
# yaw rate (bits 6-8 acceleration, 11 yaw rate). Same as MAVSDK's position+velocity+yaw setpoint.
POS_VEL_YAW_TYPE_MASK = (
    mavlink.POSITION_TARGET_TYPEMASK_AX_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    | mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
)
# Position + velocity + acceleration (feed-forwards) + yaw: one of the combinations PX4 1.14+ accepts.
POS_VEL_ACC_YAW_TYPE_MASK = mavlink.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
# SET_ATTITUDE_TARGET: use the quaternion and thrust, ignore the three body rates (bits 1, 2, 4).
ATTITUDE_IGNORE_RATES_MASK = (
    mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
    | mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
)
SQZGEOM_NAME = b"SQZGEOM"
SQZGEOM_ARRAY_ID = 1
SQZGEOM_ARRAY_LEN = 58  # DEBUG_FLOAT_ARRAY's fixed data length
ODOMETRY_FRAME_LOCAL_NED = mavlink.MAV_FRAME_LOCAL_NED
ODOMETRY_CHILD_FRAME_BODY_FRD = mavlink.MAV_FRAME_BODY_FRD
ESTIMATOR_TYPE_VISION = mavlink.MAV_ESTIMATOR_TYPE_VISION
QUAT_NORM_TOLERANCE = 1e-5  # EKF2 drops a vision quaternion whose norm is further than this from 1
MAVLINK2_MAGIC = 253
_V2_HEADER = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sysid, compid, msgid 24 bit
_CRC = struct.Struct("<H")
_CRC_SEED = 0xFFFF  # X.25 / MCRF4XX initial value
# pymavlink's C CRC (fastcrc) when installed, the same function pymavlink's x25crc calls; None without it
_MCRF4XX = getattr(mavlink, "mcrf4xx", None)
_ODOMETRY = mavlink.MAVLink_odometry_message
_POSITION_TARGET = mavlink.MAVLink_set_position_target_local_ned_message
_ATTITUDE_TARGET = mavlink.MAVLink_set_attitude_target_message
_NO_VELOCITY_COVARIANCE = (math.nan,) + (0.0,) * 20  # first element NaN: velocity unknown (MAVLink)
ODOMETRY_QUALITY_PERCENT = 100
# ODOMETRY's wire format split after the pose (time_usec, x, y, z, q[4]): the rest is the same every frame
_ODOMETRY_POSE_FORMAT = "<Qfff4f"
_ODOMETRY_POSE = struct.Struct(_ODOMETRY_POSE_FORMAT)
_ODOMETRY_TAIL = struct.Struct("<" + _ODOMETRY.unpacker.format[len(_ODOMETRY_POSE_FORMAT) :])
if not _ODOMETRY.unpacker.format.startswith(_ODOMETRY_POSE_FORMAT):  # a pymavlink with another order
    raise ImportError(f"ODOMETRY's wire format {_ODOMETRY.unpacker.format!r} does not start with the pose")


class NonFiniteError(FrameError):
    """A value about to be encoded is NaN or infinite; the message names which."""


def check_finite(name: str, values: float | Iterable[float]) -> None:
    """Raise NonFiniteError naming ``name`` if any value is not finite."""
    if isinstance(values, tuple | list) and all(map(math.isfinite, values)):
        return  # the usual case, without building the error's bookkeeping
    items = (values,) if isinstance(values, int | float) else tuple(values)
    for i, v in enumerate(items):
        if not math.isfinite(v):
            where = name if len(items) == 1 else f"{name}[{i}]"
            raise NonFiniteError(f"refusing to send {where} = {v!r}: not finite")


def normalised_quat(name: str, quat_wxyz: Sequence[float]) -> list[float]:
    """The quaternion scaled to unit norm (w >= 0), checked finite and non-degenerate."""
    check_finite(name, quat_wxyz)
    if len(quat_wxyz) != 4:
        raise FrameError(f"refusing to send {name}: a quaternion has 4 components, got {len(quat_wxyz)}")
    w, x, y, z = quat_wxyz
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if n < 1e-6:
        raise NonFiniteError(f"refusing to send {name}: quaternion has zero norm")
    sign = 1.0 if w >= 0.0 else -1.0
    return [sign * w / n, sign * x / n, sign * y / n, sign * z / n]


class Encoder:
    """Packs messages from one MAVLink identity (our system id, the app's component id)."""

    def __init__(self, system_id: int, component_id: int, target_system: int, target_component: int) -> None:
        self.mav = mavlink.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True
        self.target_system = target_system
        self.target_component = target_component
        # ODOMETRY's payload after the pose (unknown velocity, covariances, frames, reset, quality) for
        # the last (position std, attitude std, reset counter): the same every frame
        self._odometry_tail: tuple[tuple[float, float, int], bytes] | None = None

    def _pack(self, msg: mavlink.MAVLink_message) -> bytes:
        return bytes(msg.pack(self.mav))

    def _frame(self, message: type[mavlink.MAVLink_message], *wire_fields: object) -> bytes:
        """The bytes ``message(...).pack(self.mav)`` gives, without building the message object.

        ``wire_fields`` in the message's wire order (its ``unpacker`` format, arrays flattened), as the
        generated ``pack`` passes them. pymavlink's ``MAVLink_message._pack`` for an unsigned MAVLink 2
        frame: the payload's trailing zero bytes dropped (one byte kept), the header with the current
        ``seq`` (``pack`` does not advance it), the X.25 CRC over all but the magic byte, then the
        message's CRC extra. A signing ``self.mav`` goes through pymavlink itself.
        """
        return self._framed(message, message.unpacker.pack(*wire_fields))

    def _framed(self, message: type[mavlink.MAVLink_message], payload: bytes) -> bytes:
        """``_frame`` from the packed payload (all of its wire fields, in wire order)."""
        mav = self.mav
        if mav.signing.sign_outgoing:
            raise RuntimeError("Encoder._frame writes unsigned frames only; the link signs them")
        payload = payload.rstrip(b"\x00") or payload[:1]
        msg_id = message.id
        header = _V2_HEADER.pack(
            MAVLINK2_MAGIC, len(payload), 0, 0, mav.seq, mav.srcSystem, mav.srcComponent,
            msg_id & 0xFFFF, msg_id >> 16,
        )
        body = header[1:] + payload
        checked = body + bytes((message.crc_extra,))  # the CRC runs on over the CRC extra byte
        crc = _MCRF4XX(checked, _CRC_SEED) if _MCRF4XX is not None else mavlink.x25crc(checked).crc
        return header[:1] + body + _CRC.pack(crc)

    def odometry(
        self,
        time_usec: int,
        position_ned_m: Sequence[float],
        quat_ned_frd_wxyz: Sequence[float],
        position_std_m: float,
        attitude_std_rad: float,
        reset_counter: int = 0,
    ) -> bytes:
        """External vision as ODOMETRY (estimator VISION, LOCAL_NED position, FRD body), no velocity."""
        check_finite("vision position_ned_m", position_ned_m)
        q = normalised_quat("vision quat_ned_frd_wxyz", quat_ned_frd_wxyz)
        key = (position_std_m, attitude_std_rad, reset_counter)
        cached = self._odometry_tail
        if cached is not None and cached[0] == key:
            tail = cached[1]
        else:  # the same every frame: packed once (the payload's fields are packed without padding)
            tail = self._odometry_tail_bytes(position_std_m, attitude_std_rad, reset_counter)
            self._odometry_tail = (key, tail)
        return self._framed(_ODOMETRY, _ODOMETRY_POSE.pack(time_usec, *position_ned_m, *q) + tail)

    @staticmethod
    def _odometry_tail_bytes(position_std_m: float, attitude_std_rad: float, reset_counter: int) -> bytes:
        check_finite("vision std", (position_std_m, attitude_std_rad))
        pos_var = position_std_m**2
        att_var = attitude_std_rad**2
        # Upper-triangular 6x6 (21 values): variances on the diagonal (0, 6, 11, 15, 18, 20), 0 elsewhere.
        pose_cov = (
            pos_var, 0.0, 0.0, 0.0, 0.0, 0.0, pos_var, 0.0, 0.0, 0.0, 0.0, pos_var, 0.0, 0.0, 0.0,
            att_var, 0.0, 0.0, att_var, 0.0, att_var,
        )
        nan = math.nan
        return _ODOMETRY_TAIL.pack(
            nan, nan, nan,  # velocity: unknown
            nan, nan, nan,  # body rates: unknown
            *pose_cov,
            *_NO_VELOCITY_COVARIANCE,
            ODOMETRY_FRAME_LOCAL_NED,
            ODOMETRY_CHILD_FRAME_BODY_FRD,
            reset_counter,
            ESTIMATOR_TYPE_VISION,
            ODOMETRY_QUALITY_PERCENT,
        )

    def vision_position_estimate(
        self,
        time_usec: int,
        position_ned_m: Sequence[float],
        roll_pitch_yaw_rad: Sequence[float],
        reset_counter: int = 0,
    ) -> bytes:
        check_finite("vision position_ned_m", position_ned_m)
        check_finite("vision roll_pitch_yaw_rad", roll_pitch_yaw_rad)
        cov = [math.nan] + [0.0] * 20
        msg = self.mav.vision_position_estimate_encode(
            time_usec, *position_ned_m, *roll_pitch_yaw_rad, cov, reset_counter
        )
        return self._pack(msg)

    def position_target(
        self,
        time_boot_ms: int,
        position_ned_m: Sequence[float],
        velocity_ned_m_s: Sequence[float],
        yaw_rad: float,
        acceleration_ned_m_s2: Sequence[float] | None = None,
    ) -> bytes:
        """Position + velocity (+ acceleration when given) + yaw; the velocity and acceleration are
        feed-forwards of the position reference."""
        acc = (0.0, 0.0, 0.0) if acceleration_ned_m_s2 is None else tuple(acceleration_ned_m_s2)
        fields = (*position_ned_m, *velocity_ned_m_s, yaw_rad, *acc)
        if len(fields) != 10 or not all(map(math.isfinite, fields)):  # else one check per field, named
            check_finite("setpoint position_ned_m", position_ned_m)
            check_finite("setpoint velocity_ned_m_s", velocity_ned_m_s)
            check_finite("setpoint yaw_rad", yaw_rad)
            check_finite("setpoint acceleration_ned_m_s2", acc)
        return self._frame(
            _POSITION_TARGET,
            time_boot_ms & 0xFFFFFFFF,
            *position_ned_m,
            *velocity_ned_m_s,
            *acc,
            yaw_rad,
            0.0,  # yaw rate
            POS_VEL_YAW_TYPE_MASK if acceleration_ned_m_s2 is None else POS_VEL_ACC_YAW_TYPE_MASK,
            self.target_system,
            self.target_component,
            mavlink.MAV_FRAME_LOCAL_NED,
        )

    def attitude_target(
        self, time_boot_ms: int, quat_ned_frd_wxyz: Sequence[float], thrust_normalised: float
    ) -> bytes:
        q = normalised_quat("attitude setpoint quat", quat_ned_frd_wxyz)
        check_finite("attitude setpoint thrust", thrust_normalised)
        if not 0.0 <= thrust_normalised <= 1.0:
            raise NonFiniteError(f"refusing to send thrust {thrust_normalised!r}: outside 0..1")
        return self._frame(
            _ATTITUDE_TARGET,
            time_boot_ms & 0xFFFFFFFF,
            *q,
            0.0, 0.0, 0.0,  # body rates (ignored: ATTITUDE_IGNORE_RATES_MASK)
            thrust_normalised,
            self.target_system,
            self.target_component,
            ATTITUDE_IGNORE_RATES_MASK,
        )

    def sqzgeom(
        self,
        time_usec: int,
        beta_rad: Sequence[float],
        cg_q_m: Sequence[float],
        inertia_kg_m2: Sequence[Sequence[float]],
    ) -> bytes:
        """DEBUG_FLOAT_ARRAY "SQZGEOM": beta1, beta2, CG (q frame), J (xx, yy, zz, xy, yz, zx)."""
        J = inertia_kg_m2
        data = [*beta_rad, *cg_q_m, J[0][0], J[1][1], J[2][2], J[0][1], J[1][2], J[2][0]]
        check_finite("SQZGEOM data", data)
        data += [0.0] * (SQZGEOM_ARRAY_LEN - len(data))
        msg = self.mav.debug_float_array_encode(time_usec, SQZGEOM_NAME, SQZGEOM_ARRAY_ID, data)
        return self._pack(msg)

    def param_set(self, name: str, value: float, param_type: int) -> bytes:
        check_finite(f"parameter {name}", value)
        if len(name) > 16:
            raise FrameError(f"parameter name {name!r} is longer than 16 characters")
        wire = param_wire_value(value, param_type)
        msg = self.mav.param_set_encode(
            self.target_system, self.target_component, name.encode(), wire, param_type
        )
        return self._pack(msg)

    def param_request_read(self, name: str) -> bytes:
        msg = self.mav.param_request_read_encode(self.target_system, self.target_component, name.encode(), -1)
        return self._pack(msg)

    def command_long(self, command: int, params: Sequence[float]) -> bytes:
        p = [*params] + [0.0] * (7 - len(params))
        msg = self.mav.command_long_encode(self.target_system, self.target_component, command, 0, *p)
        return self._pack(msg)

    def setup_signing(self, secret_key: bytes, initial_timestamp: int) -> bytes:
        """SETUP_SIGNING (256): the autopilot's new key and the timestamp [10 us since 2015] to start from."""
        msg = self.mav.setup_signing_encode(
            self.target_system, self.target_component, secret_key, initial_timestamp
        )
        return self._pack(msg)

    def heartbeat(self) -> bytes:
        msg = self.mav.heartbeat_encode(
            mavlink.MAV_TYPE_ONBOARD_CONTROLLER, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, mavlink.MAV_STATE_ACTIVE
        )
        return self._pack(msg)

    def timesync(self, tc1: int, ts1: int) -> bytes:
        return self._pack(self.mav.timesync_encode(tc1, ts1))


def param_wire_value(value: float, param_type: int) -> float:
    """PX4 encodes integer parameters bytewise: the int32's bytes reinterpreted as the float32 field."""
    import struct

    if param_type == mavlink.MAV_PARAM_TYPE_INT32:
        return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
    return float(value)


def param_value_from_wire(wire: float, param_type: int) -> float:
    """Inverse of ``param_wire_value``."""
    import struct

    if param_type == mavlink.MAV_PARAM_TYPE_INT32:
        return float(struct.unpack("<i", struct.pack("<f", wire))[0])
    return float(wire)
