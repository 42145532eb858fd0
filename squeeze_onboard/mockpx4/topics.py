"""The mock PX4's uORB: the typed messages its modules exchange (PX4's ``msg/*.msg``).

Each is frozen, ``timestamp_s`` (sim time) first, frames and units in the field names; quaternions
are (w, x, y, z), body FRD to NED. The estimator's output is ekf.EkfOutput (PX4's vehicle_local_position
and vehicle_attitude in one), the vision input ekf.VisionSample, the mode rules' input
mode_requirements.VehicleConditions; the rest are here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.mockpx4.modes import FlightMode
from squeeze_onboard.mockpx4.px4control import PositionSetpoint

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class SensorCombined:
    """The flight controller's own sensors for one cycle (PX4's sensor_combined, mag and baro)."""

    timestamp_s: float
    gyro_frd_rad_s: FloatArray  # (3,)
    accel_frd_m_s2: FloatArray  # (3,) specific force
    mag_yaw_rad: float  # compass heading
    baro_z_ned_m: float  # barometric height as NED z


@dataclass(frozen=True, slots=True)
class OffboardSetpoint:
    """The latest SET_POSITION_TARGET_LOCAL_NED / SET_ATTITUDE_TARGET (PX4's trajectory_setpoint or
    offboard vehicle_attitude_setpoint / vehicle_rates_setpoint)."""

    timestamp_s: float
    kind: str  # "position" (position/velocity/acceleration) | "attitude" | "rates"
    position: PositionSetpoint | None = None
    quat_wxyz: FloatArray | None = None
    body_rates_rad_s: FloatArray | None = None
    thrust: float = math.nan  # normalised collective [0, 1]; NaN = keep the last one


@dataclass(frozen=True, slots=True)
class VehicleStatus:
    """What the commander decided (PX4's vehicle_status)."""

    timestamp_s: float
    armed: bool
    mode: FlightMode
    failsafe: bool


@dataclass(frozen=True, slots=True)
class VehicleLandDetected:
    """The land detector's verdict (PX4's vehicle_land_detected)."""

    timestamp_s: float
    landed: bool
    landed_state: int  # MAV_LANDED_STATE
    landed_since_s: float  # NaN unless it landed after having flown
    was_airborne: bool  # took off since the last arming
    ground_contact: bool = False  # PX4's first stage: touching down (the position loop drops its xy thrust)


@dataclass(frozen=True, slots=True)
class AttitudeSetpoint:
    """The position controller's (or offboard's) output (PX4's vehicle_attitude_setpoint); with
    ``body_rates_rad_s`` set the attitude loop is bypassed (vehicle_rates_setpoint)."""

    timestamp_s: float
    quat_wxyz: FloatArray  # (4,)
    yaw_rate_rad_s: float  # feed-forward
    body_rates_rad_s: FloatArray | None  # (3,) FRD
    thrust: float  # normalised collective [0, 1]


@dataclass(frozen=True, slots=True)
class ActuatorOutputs:
    """What goes to the motors (PX4's actuator_motors, and the thrusts the physics applies)."""

    timestamp_s: float
    motor_thrust_n: FloatArray  # (ROTOR_COUNT,)
    motor_u: FloatArray  # (ROTOR_COUNT,) normalised commands [0, 1]
    collective: float  # normalised collective thrust of the cycle
