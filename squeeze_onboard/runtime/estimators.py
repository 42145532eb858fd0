"""Thin estimator stages: feed the pure estimators from the topics, publish their outputs.

* ``ArmAngleStage``: arm IMU samples + PX4's body rate (ATTITUDE_QUATERNION) -> ``ArmAngles``
  (estimation/arm_angles.py);
* ``VelocityStage``: mocap positions -> velocity (estimation/mocap_kf.py), for the attitude mode's
  position loop.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from squeeze_onboard.estimation.arm_angles import ArmAngleEstimator
from squeeze_onboard.estimation.mocap_kf import FrameVerdict, MocapKalmanFilter
from squeeze_onboard.topics import ArmAngles, ArmImuSample, BodyAttitude, MocapPose

if TYPE_CHECKING:
    from squeeze_onboard.runtime.config import AppConfig


class ArmAngleStage:
    def __init__(self, config: AppConfig) -> None:
        v = config.vehicle
        self.estimator = ArmAngleEstimator(
            config.estimation.arm_angles, v.beta_folded_rad, v.beta_unfolded_rad
        )
        self._last_body_t = -float("inf")

    def update(self, sample: ArmImuSample, body: BodyAttitude | None, now_s: float) -> ArmAngles | None:
        if body is not None and body.timestamp_s > self._last_body_t:
            self._last_body_t = body.timestamp_s
            self.estimator.update_body(body)
        if not self.estimator.update_imu(sample):
            return None
        return self.estimator.estimate(now_s)


class VelocityStage:
    def __init__(self, config: AppConfig) -> None:
        self.filter = MocapKalmanFilter(config.estimation.mocap)
        self._max_age_s = config.failsafe.mocap_timeout_s

    def update(self, pose: MocapPose) -> FrameVerdict:
        return self.filter.update(pose.timestamp_s, pose.position_ned_m)

    def velocity(self, now_s: float) -> tuple[float, float, float] | None:
        """The filter's velocity [m/s, NED] while its last frame is fresh, else None."""
        t = self.filter.time_s
        if t is None or now_s - t > self._max_age_s:
            return None
        return self.filter.velocity_at(now_s)
