"""Messages exchanged between stages, like PX4's uORB topics.

Every message is a frozen, slotted dataclass whose first field is ``timestamp_s``: the monotonic time
[s] on the receiving computer when the sample became available. Vectors are tuples (immutable).
Frames and units are in the field names; quaternions are (w, x, y, z) body (FRD) to world (NED).
"""

from __future__ import annotations

from dataclasses import dataclass

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

# Arm IMU index convention: 0 is the IMU under arm 2 (angle beta1), 1 the IMU under arm 4 (beta2).
ARM_IMU_COUNT = 2


@dataclass(frozen=True, slots=True)
class MocapPose:
    """One rigid-body pose from the motion-capture system, already converted to NED/FRD at the driver."""

    timestamp_s: float  # monotonic receive time on this computer
    frame_number: int  # Motive's frame counter
    capture_latency_s: float  # Motive-reported camera-exposure-to-transmit latency; NaN if not reported
    position_ned_m: Vec3  # rigid-body origin (the CG marker set-up), NED
    quat_ned_frd_wxyz: Quat  # body FRD -> NED
    tracking_valid: bool  # Motive's tracking-valid flag for this body
    rigid_body_id: int


@dataclass(frozen=True, slots=True)
class ArmImuSample:
    """One sample of an arm IMU, decoded from the serial protocol (docs/arm_imu_protocol.md).

    The arm frame A_i is the body FRD frame rotated about body z by the arm's fold: at beta = 90 deg it is
    parallel to FRD. The arm under arm 2 is rotated by (beta1 - pi/2), the one under arm 4 by (pi/2 - beta2),
    so its z gyro reads Omega_z + d(beta1)/dt (arm 2) or Omega_z - d(beta2)/dt (arm 4).
    """

    timestamp_s: float  # monotonic receive time on this computer
    arm_index: int  # 0 = arm 2 (beta1), 1 = arm 4 (beta2)
    sequence: int  # the board's 16-bit frame counter
    sensor_time_s: float  # the board's own clock at sampling
    gyro_arm_rad_s: Vec3  # angular rate in the arm frame
    accel_arm_m_s2: Vec3  # specific force in the arm frame


@dataclass(frozen=True, slots=True)
class ArmAngles:
    """Estimated fold angles (paper's beta1, beta2; pi/2 = unfolded)."""

    timestamp_s: float
    beta1_rad: float
    beta2_rad: float
    beta1_rate_rad_s: float
    beta2_rate_rad_s: float
    valid: tuple[bool, bool]  # per arm: its IMU is fresh


@dataclass(frozen=True, slots=True)
class BodyAttitude:
    """Body attitude and rates (from the autopilot's telemetry or an onboard estimator)."""

    timestamp_s: float
    quat_ned_frd_wxyz: Quat
    omega_frd_rad_s: Vec3
