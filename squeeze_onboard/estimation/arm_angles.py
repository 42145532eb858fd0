"""Fold angles beta1, beta2 from the two arm IMUs and the body rate (paper section V-A).

The arm frame of arm 2 is FRD turned about body z by (beta1 - pi/2), that of arm 4 by (pi/2 - beta2)
(topics.ArmImuSample), so the z gyros read
    arm 2 (IMU 0): Omega_z + beta1',      arm 4 (IMU 1): Omega_z - beta2'.
The relative rate (IMU z minus body z, sign per arm) is integrated at each IMU sample, minus a learnt bias,
and the angle is clamped to the mechanical stops [VehicleParams.beta_folded_rad, pi/2].

Drift correction, in three parts, none of which can hide a fold:
* calibration: at power-up the springs hold both arms on their unfolded stops (beta = 90 deg), so the mean
  relative rate over the first ``calibration_s`` of integrated samples is each arm's bias;
* pinned: an estimate on the stop whose rate pushes past it is at rest there (the stop is mechanical), so
  the measured relative rate is bias: it is low-passed into the bias;
* rest: a rest-filtered rate (``rest_filter_time_constant_s``) below ``rest_rate_rad_s`` for ``rest_time_s``
  within ``rest_window_rad`` of the stop pulls the angle to 90 deg and trims the bias, slowly
  (``rest_bias_time_constant_s``: such a rest may be the first moments of a slow fold). The rate threshold
  (0.3 deg/s) sits below the slowest fold the estimator must see (0.5 deg/s) and above the calibrated
  bias' drift, and the window is 2 deg, so a slow fold leaves the window at its own rate instead of being
  held at 90 deg (issue 22: a 3.3 deg/s fold held at 70 deg was read as 89-90 deg under an 8 deg/s rule).
A fold at any rate from 0.5 deg/s to the fastest strike is then integrated from the gyros alone.

Timing: the step between two samples of one IMU is taken from the board clock (``sensor_time_s``) when it is
sane, else from the receive times; a step longer than ``max_step_s`` (dropout) or going backwards is not
integrated across. The body rate is the latest ``BodyAttitude`` (held); older than ``body_rate_timeout_s``
it is unusable and integration pauses, marking the arm invalid.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from squeeze_onboard.estimation.params import ArmAngleParams
from squeeze_onboard.topics import ARM_IMU_COUNT, ArmAngles, ArmImuSample, BodyAttitude

_HALF_PI = 0.5 * math.pi
# Sign of beta' in each IMU's z gyro (arm 2: +, arm 4: -), per the ArmImuSample convention.
_ARM_SIGN = (1.0, -1.0)


@dataclass(slots=True)
class _ArmState:
    beta_rad: float = _HALF_PI
    bias_rad_s: float = 0.0
    rate_rad_s: float = 0.0  # filtered, bias-corrected beta'
    rest_s: float = 0.0
    rest_rate_rad_s: float = 0.0  # rest-filtered, bias-corrected beta'
    calibrated_s: float = 0.0  # time integrated into the power-up calibration so far
    last_timestamp_s: float | None = None
    last_sensor_time_s: float | None = None
    integrating: bool = False  # the last sample was integrated (body rate fresh, step sane)


class ArmAngleEstimator:
    """Consumes ``ArmImuSample`` and ``BodyAttitude`` messages; ``estimate(now_s)`` gives ``ArmAngles``."""

    def __init__(self, params: ArmAngleParams, beta_folded_rad: float,
                 beta_unfolded_rad: float = _HALF_PI) -> None:
        if not 0.0 < beta_folded_rad < beta_unfolded_rad:
            raise ValueError(f"need 0 < beta_folded_rad < beta_unfolded_rad, got {beta_folded_rad}, "
                             f"{beta_unfolded_rad}")
        self._p = params
        self._lo = float(beta_folded_rad)
        self._hi = float(beta_unfolded_rad)
        self._arms = [_ArmState(beta_rad=self._hi) for _ in range(ARM_IMU_COUNT)]
        self._omega_z: float | None = None
        self._body_t = -math.inf
        self._omega_z_rate = 0.0  # d(omega_z)/dt from the last two body rates: the hold's lag removed
        self.rejected = 0

    def reset(self) -> None:
        """Both arms unfolded, biases forgotten (e.g. at start-up, arms at rest on their stops)."""
        self._arms = [_ArmState(beta_rad=self._hi) for _ in range(ARM_IMU_COUNT)]

    def update_body(self, attitude: BodyAttitude) -> None:
        w_z = float(attitude.omega_frd_rad_s[2])
        if not math.isfinite(w_z) or attitude.timestamp_s < self._body_t:
            self.rejected += 1
            return
        gap = attitude.timestamp_s - self._body_t
        if self._omega_z is not None and 0.0 < gap <= self._p.body_rate_timeout_s:
            self._omega_z_rate = (w_z - self._omega_z) / gap
        else:
            self._omega_z_rate = 0.0
        self._omega_z = w_z
        self._body_t = attitude.timestamp_s

    def update_imu(self, sample: ArmImuSample) -> bool:
        """Integrate one arm IMU sample; False if it was rejected (bad index, non-finite, out of order)."""
        idx = sample.arm_index
        if idx not in (0, 1) or not all(map(math.isfinite, sample.gyro_arm_rad_s)):
            self.rejected += 1
            return False
        arm = self._arms[idx]
        if arm.last_timestamp_s is not None and sample.timestamp_s < arm.last_timestamp_s:
            self.rejected += 1
            return False
        dt = self._step(arm, sample)
        arm.last_timestamp_s = sample.timestamp_s
        arm.last_sensor_time_s = sample.sensor_time_s
        body_age_s = sample.timestamp_s - self._body_t
        body_fresh = self._omega_z is not None and body_age_s <= self._p.body_rate_timeout_s
        arm.integrating = dt is not None and body_fresh
        if dt is None or not body_fresh or self._omega_z is None:
            return True
        p = self._p
        # The body rate at this sample's time, extrapolated from the last two (held, it lags by up to a
        # body period: at 1 rad/s^2 of yaw that is 0.6 deg/s of false fold rate, twice rest_rate).
        omega_z = self._omega_z + self._omega_z_rate * max(0.0, body_age_s)
        relative = _ARM_SIGN[idx] * (float(sample.gyro_arm_rad_s[2]) - omega_z)
        if arm.calibrated_s < p.calibration_s:
            # Power-up: on the stop, so all of the relative rate is bias (a running mean).
            arm.calibrated_s += dt
            arm.bias_rad_s += (dt / arm.calibrated_s) * (relative - arm.bias_rad_s)
            arm.bias_rad_s = min(max(arm.bias_rad_s, -p.max_bias_rad_s), p.max_bias_rad_s)
            arm.beta_rad = self._hi
            return True
        rate = relative - arm.bias_rad_s
        arm.beta_rad = min(max(arm.beta_rad + rate * dt, self._lo), self._hi)
        tau_f = p.rate_filter_time_constant_s
        alpha = 1.0 if tau_f == 0.0 else 1.0 - math.exp(-dt / tau_f)
        arm.rate_rad_s += alpha * (rate - arm.rate_rad_s)
        tau_r = p.rest_filter_time_constant_s
        alpha_r = 1.0 if tau_r == 0.0 else 1.0 - math.exp(-dt / tau_r)
        arm.rest_rate_rad_s += alpha_r * (rate - arm.rest_rate_rad_s)
        near_stop = self._hi - arm.beta_rad <= p.rest_window_rad
        pinned = arm.beta_rad >= self._hi and rate > 0.0
        if near_stop and (abs(arm.rest_rate_rad_s) <= p.rest_rate_rad_s or pinned):
            arm.rest_s += dt
        else:
            arm.rest_s = 0.0
        if arm.rest_s >= p.rest_time_s:
            # Pinned on the stop is proof of rest; a quiet estimate near it may be the first moments of
            # a slow fold, so it trims the bias only slowly (a fold's start cannot teach it the fold).
            tau_b = p.bias_time_constant_s if pinned else p.rest_bias_time_constant_s
            arm.bias_rad_s += (1.0 - math.exp(-dt / tau_b)) * (relative - arm.bias_rad_s)
            arm.bias_rad_s = min(max(arm.bias_rad_s, -p.max_bias_rad_s), p.max_bias_rad_s)
            arm.beta_rad += (1.0 - math.exp(-dt / p.rest_pull_time_constant_s)) * (self._hi - arm.beta_rad)
            arm.rate_rad_s = 0.0 if arm.beta_rad >= self._hi else arm.rate_rad_s
        return True

    def _step(self, arm: _ArmState, sample: ArmImuSample) -> float | None:
        max_step = self._p.max_step_s
        if arm.last_sensor_time_s is not None:
            d = sample.sensor_time_s - arm.last_sensor_time_s
            if 0.0 < d <= max_step:
                return d
        if arm.last_timestamp_s is not None:
            d = sample.timestamp_s - arm.last_timestamp_s
            if 0.0 < d <= max_step:
                return d
        return None

    def bias_rad_s(self, arm_index: int) -> float:
        return self._arms[arm_index].bias_rad_s

    def estimate(self, now_s: float) -> ArmAngles:
        """Latest fold angles; an arm is valid when its IMU is fresh at ``now_s`` and was being integrated."""
        a1, a2 = self._arms
        return ArmAngles(
            now_s,  # timestamp_s
            a1.beta_rad,
            a2.beta_rad,
            a1.rate_rad_s,
            a2.rate_rad_s,
            (self._valid(a1, now_s), self._valid(a2, now_s)),
        )

    def _valid(self, arm: _ArmState, now_s: float) -> bool:
        return (
            arm.integrating
            and arm.last_timestamp_s is not None
            and now_s - arm.last_timestamp_s <= self._p.imu_timeout_s
        )
