"""The pure estimation core of SQUEEZE (numpy + stdlib only; time comes from the messages or ``dt_s``).

Public API:

* ``ComplementaryAttitudeFilter(params.attitude)``: ``update(timestamp_s, gyro_frd_rad_s, accel_frd_m_s2,
  dt_s, yaw_mocap_rad=None) -> AttitudeEstimate``; ``reset(quat)``; ``set_heading(yaw_rad)``.
* ``MocapKalmanFilter(params.mocap)``: ``update(timestamp_s, position_ned_m) -> FrameVerdict``;
  ``predict(now_s) -> PositionEstimate``; late frames are rejected (see estimation/mocap_kf.py).
* ``ArmAngleEstimator(params.arm_angles, beta_folded_rad)`` (or ``arm_angle_estimator(params, vehicle)``):
  ``update_imu(ArmImuSample) -> bool``, ``update_body(BodyAttitude)``, ``estimate(now_s) -> ArmAngles``.
* ``EstimationParams`` (the ``estimation`` config section) and its parts.
"""

from squeeze_onboard.estimation.arm_angles import ArmAngleEstimator
from squeeze_onboard.estimation.attitude import AttitudeEstimate, ComplementaryAttitudeFilter, tilt_from_accel
from squeeze_onboard.estimation.mocap_kf import FrameVerdict, MocapKalmanFilter, PositionEstimate
from squeeze_onboard.estimation.params import (
    ArmAngleParams,
    AttitudeFilterParams,
    EstimationParams,
    MocapFilterParams,
)
from squeeze_onboard.model.params import VehicleParams


def arm_angle_estimator(params: EstimationParams, vehicle: VehicleParams) -> ArmAngleEstimator:
    """The estimator with the vehicle's mechanical stops."""
    return ArmAngleEstimator(params.arm_angles, vehicle.beta_folded_rad, vehicle.beta_unfolded_rad)


__all__ = [
    "ArmAngleEstimator",
    "ArmAngleParams",
    "AttitudeEstimate",
    "AttitudeFilterParams",
    "ComplementaryAttitudeFilter",
    "EstimationParams",
    "FrameVerdict",
    "MocapFilterParams",
    "MocapKalmanFilter",
    "PositionEstimate",
    "arm_angle_estimator",
    "tilt_from_accel",
]
