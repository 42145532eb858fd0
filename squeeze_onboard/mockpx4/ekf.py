"""The mock's EKF2 stand-in: IMU-propagated attitude and position corrected by external vision.

Not PX4's 24-state EKF, but the same contract a client can observe:

* external vision (``VisionSample``, from VISION_POSITION_ESTIMATE or ODOMETRY with estimator type
  VISION/VIO) is fused per the EKF2_EV_CTRL bits (1 horizontal position, 2 vertical position,
  4 velocity, 8 yaw);
* a gap longer than ``reset_gap_s`` (EKF2: 200 ms) resets the position states to the next sample;
* the local position is valid only while the fused vision is younger than ``valid_timeout_s``
  (EKF2_NOAID_TOUT: EKF2 dead-reckons on the IMU that long; set live by the estimator module).

Attitude: gyro integration with a Mahony-style accelerometer tilt correction and a heading
correction from vision yaw (bit 8) or, without it, from the simulated magnetometer heading.
Position: a second-order complementary observer (natural frequency ``pos_omega_rad_s``, critically
damped) driven by the accelerometer, corrected at each vision sample; while no vision height is fresh
the barometer holds the height (``fuse_baro``), so the "descend" failsafe still has a vertical speed.
Pure: time is passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.mockpx4.constants import ONE_G_M_S2 as GRAVITY_M_S2
from squeeze_onboard.mockpx4.rotations import (
    cross3,
    quat_multiply,
    quat_normalize,
    quat_to_rotation,
    wrap_pi,
    yaw_of_quat,
)

FloatArray = NDArray[np.float64]

EV_CTRL_HPOS = 1
EV_CTRL_VPOS = 2
EV_CTRL_VEL = 4
EV_CTRL_YAW = 8

# EKF2 drops a vision quaternion whose norm is off by more than this (PX4_FACTS).
QUAT_NORM_TOLERANCE = 1e-5


@dataclass(frozen=True, slots=True)
class VisionSample:
    """One external-vision measurement, already in NED/FRD; NaN fields are absent."""

    timestamp_s: float
    position_ned_m: FloatArray  # (3,)
    yaw_rad: float  # heading from the sample's attitude; NaN if absent or rejected
    velocity_ned_m_s: FloatArray  # (3,), NaN if absent


@dataclass(frozen=True, slots=True)
class EkfTuning:
    attitude_acc_gain_rad_s: float  # tilt correction gain [rad/s per unit error]
    attitude_yaw_gain_rad_s: float  # heading correction gain [rad/s per rad]
    pos_omega_rad_s: float  # position observer natural frequency
    reset_gap_s: float
    baro_omega_rad_s: float


@dataclass(frozen=True, slots=True)
class EkfOutput:
    timestamp_s: float
    quat_wxyz: FloatArray
    omega_frd_rad_s: FloatArray
    position_ned_m: FloatArray
    velocity_ned_m_s: FloatArray
    acceleration_ned_m_s2: FloatArray
    xy_valid: bool
    z_valid: bool
    reset_counter: int


class VisionEkf:
    """See the module doc. ``predict`` at the IMU rate, ``fuse_vision`` whenever a sample arrives."""

    def __init__(self, tuning: EkfTuning, initial_quat_wxyz: FloatArray) -> None:
        self.tuning = tuning
        self.valid_timeout_s = 5.0  # EKF2_NOAID_TOUT [s], PX4's default; the estimator sets the param's
        self.q = quat_normalize(np.asarray(initial_quat_wxyz, dtype=float))
        self.omega = np.zeros(3)
        self.p = np.zeros(3)
        self.v = np.zeros(3)
        self.a = np.zeros(3)
        self.reset_counter = 0
        self._last_h_s = -math.inf  # last fused horizontal position
        self._last_v_s = -math.inf  # last fused vertical position
        self._last_sample_s = -math.inf
        self._pending_yaw_err = 0.0
        self._now_s = 0.0
        # Baro reads height with its own datum; the offset to the EKF's z is learnt while vision is good.
        self._baro_offset: float | None = None

    def predict(
        self,
        now_s: float,
        dt_s: float,
        gyro_frd_rad_s: FloatArray,
        accel_frd_m_s2: FloatArray,
        mag_yaw_rad: float,
        ev_ctrl: int,
    ) -> None:
        self._now_s = now_s
        R = quat_to_rotation(self.q)
        correction = np.zeros(3)
        fn = float(np.linalg.norm(accel_frd_m_s2))
        # Trust the accelerometer for tilt only near 1 g (it also measures manoeuvres).
        if 0.5 * GRAVITY_M_S2 < fn < 1.5 * GRAVITY_M_S2:
            up_pred = R[2, :] * -1.0  # world "up" (-e3) seen in the body frame: R^T (-e3)
            correction += self.tuning.attitude_acc_gain_rad_s * cross3(accel_frd_m_s2 / fn, up_pred)
        yaw_fresh = ev_ctrl & EV_CTRL_YAW and now_s - self._last_sample_s < self.valid_timeout_s
        if yaw_fresh:
            yaw_err = self._pending_yaw_err
        elif math.isfinite(mag_yaw_rad):
            yaw_err = wrap_pi(mag_yaw_rad - yaw_of_quat(self.q))
        else:
            yaw_err = 0.0
        correction += R[2, :] * (self.tuning.attitude_yaw_gain_rad_s * yaw_err)  # R^T e3 * err
        self._pending_yaw_err *= math.exp(-self.tuning.attitude_yaw_gain_rad_s * dt_s)
        w = gyro_frd_rad_s + correction
        self.omega = gyro_frd_rad_s.copy()
        w_norm = float(np.linalg.norm(w))
        angle = w_norm * dt_s
        if angle > 1e-12:
            axis = w / w_norm
            dq = np.array([math.cos(angle / 2.0), *(axis * math.sin(angle / 2.0))])
            self.q = quat_normalize(quat_multiply(self.q, dq))
        R = quat_to_rotation(self.q)
        self.a = R @ accel_frd_m_s2 + np.array([0.0, 0.0, GRAVITY_M_S2])
        self.p = self.p + self.v * dt_s + 0.5 * self.a * dt_s * dt_s
        self.v = self.v + self.a * dt_s

    def fuse_vision(self, sample: VisionSample, ev_ctrl: int) -> None:
        t = sample.timestamp_s
        gap = t - self._last_sample_s
        use_h = bool(ev_ctrl & EV_CTRL_HPOS)
        use_v = bool(ev_ctrl & EV_CTRL_VPOS)
        use_vel = bool(ev_ctrl & EV_CTRL_VEL) and bool(np.all(np.isfinite(sample.velocity_ned_m_s)))
        if not (use_h or use_v or use_vel or ev_ctrl & EV_CTRL_YAW):
            return
        pos = sample.position_ned_m
        if gap > self.tuning.reset_gap_s:
            # EKF2 resets the vision-aided states after a gap instead of slowly pulling them over.
            if use_h:
                self.p[0:2] = pos[0:2]
            if use_v:
                self.p[2] = pos[2]
            # Position only: the velocity stays the IMU's unless vision brings one (EKF2 resets a
            # state only from a source that observes it).
            if use_vel:
                self.v = sample.velocity_ned_m_s.copy()
            self.reset_counter = (self.reset_counter + 1) % 256
            if math.isfinite(sample.yaw_rad) and ev_ctrl & EV_CTRL_YAW:
                self._snap_yaw(sample.yaw_rad)
        else:
            dt = gap
            om = self.tuning.pos_omega_rad_s
            err = pos - self.p
            mask = np.array([use_h, use_h, use_v], dtype=float)
            self.p = self.p + 2.0 * om * err * dt * mask
            self.v = self.v + om * om * err * dt * mask
            if use_vel:
                self.v = self.v + min(1.0, 2.0 * om * dt) * (sample.velocity_ned_m_s - self.v)
            if math.isfinite(sample.yaw_rad) and ev_ctrl & EV_CTRL_YAW:
                self._pending_yaw_err = wrap_pi(sample.yaw_rad - yaw_of_quat(self.q))
        self._last_sample_s = t
        if use_h:
            self._last_h_s = t
        if use_v:
            self._last_v_s = t

    def fuse_baro(self, now_s: float, dt_s: float, z_ned_m: float) -> None:
        """Barometric height (NED z): EKF2's height fallback while no vision height is fresh.

        Without it a vision loss would leave the height to dead reckoning; PX4 keeps flying on baro.
        """
        if self.z_valid(now_s) or not math.isfinite(z_ned_m):
            self._baro_offset = self.p[2] - z_ned_m if self._baro_offset is None else self._baro_offset
            return
        if self._baro_offset is None:
            self._baro_offset = self.p[2] - z_ned_m
        err = z_ned_m + self._baro_offset - self.p[2]
        om = self.tuning.baro_omega_rad_s
        self.p[2] += 2.0 * om * err * dt_s
        self.v[2] += om * om * err * dt_s

    def _snap_yaw(self, yaw_rad: float) -> None:
        dyaw = wrap_pi(yaw_rad - yaw_of_quat(self.q))
        self.q = quat_normalize(
            quat_multiply(np.array([math.cos(dyaw / 2), 0.0, 0.0, math.sin(dyaw / 2)]), self.q)
        )
        self._pending_yaw_err = 0.0

    def xy_valid(self, now_s: float) -> bool:
        return now_s - self._last_h_s < self.valid_timeout_s

    def z_valid(self, now_s: float) -> bool:
        return now_s - self._last_v_s < self.valid_timeout_s

    def output(self, now_s: float) -> EkfOutput:
        return EkfOutput(
            timestamp_s=now_s,
            quat_wxyz=self.q.copy(),
            omega_frd_rad_s=self.omega.copy(),
            position_ned_m=self.p.copy(),
            velocity_ned_m_s=self.v.copy(),
            acceleration_ned_m_s2=self.a.copy(),
            xy_valid=self.xy_valid(now_s),
            z_valid=self.z_valid(now_s),
            reset_counter=self.reset_counter,
        )
