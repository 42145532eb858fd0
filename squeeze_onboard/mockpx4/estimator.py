"""The estimator module (PX4's ekf2 shell): runs ekf.VisionEkf on the sensors and the vision samples
the MAVLink receiver decoded, and publishes its output (ekf.EkfOutput)."""

from __future__ import annotations

import math

import numpy as np

from squeeze_onboard.mockpx4.ekf import EkfOutput, EkfTuning, VisionEkf, VisionSample
from squeeze_onboard.mockpx4.params import AutopilotParams
from squeeze_onboard.mockpx4.topics import SensorCombined


class Estimator:
    def __init__(self, p: AutopilotParams, start_time_s: float) -> None:
        self._ekf = VisionEkf(
            EkfTuning(
                p.ekf_tilt_gain_rad_s,
                p.ekf_yaw_gain_rad_s,
                p.ekf_pos_omega_rad_s,
                p.ev_reset_gap_s,
                p.ekf_baro_omega_rad_s,
            ),
            np.array([1.0, 0.0, 0.0, 0.0]),
        )
        self.estimate: EkfOutput = self._ekf.output(start_time_s)
        self.ev_session_start_s = math.nan  # when vision fusion last (re)started
        self.vision_samples_fused = 0

    def update(
        self, now_s: float, dt_s: float, imu: SensorCombined, ev_ctrl: int, noaid_timeout_s: float
    ) -> EkfOutput:
        """``noaid_timeout_s``: EKF2_NOAID_TOUT, applied live as EKF2 does."""
        self._ekf.valid_timeout_s = noaid_timeout_s
        self._ekf.predict(now_s, dt_s, imu.gyro_frd_rad_s, imu.accel_frd_m_s2, imu.mag_yaw_rad, ev_ctrl)
        self._ekf.fuse_baro(now_s, dt_s, imu.baro_z_ned_m)
        self.estimate = self._ekf.output(now_s)
        return self.estimate

    def fuse_vision(self, sample: VisionSample, ev_ctrl: int) -> None:
        """EKF2_EV_CTRL 0 ignores vision; a sample after a gap restarts the fusion session."""
        if ev_ctrl == 0:
            return
        if not self.vision_fresh(sample.timestamp_s):
            self.ev_session_start_s = sample.timestamp_s
        self._ekf.fuse_vision(sample, ev_ctrl)
        self.vision_samples_fused += 1

    def xy_valid(self, now_s: float) -> bool:
        return self._ekf.xy_valid(now_s)

    def local_position_valid(self, now_s: float) -> bool:
        return self._ekf.xy_valid(now_s) and self._ekf.z_valid(now_s)

    def vision_fresh(self, now_s: float) -> bool:
        return self._ekf.xy_valid(now_s) or self._ekf.z_valid(now_s)
