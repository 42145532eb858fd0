"""Fold angles beta1, beta2 from the two arm IMUs and the body rate (paper section V-A).

The arm frame of arm 2 is FRD turned about body z by (beta1 - pi/2), that of arm 4 by (pi/2 - beta2)
(topics.ArmImuSample), so the z gyros read
    arm 2 (IMU 0): Omega_z + beta1',      arm 4 (IMU 1): Omega_z - beta2'.
The relative rate (IMU z minus body z, sign per arm) is integrated at each IMU sample, minus a learnt bias,
and the angle is clamped to the mechanical stops [VehicleParams.beta_folded_rad, pi/2].

Drift correction: with no contact the spring holds an arm on its unfolded stop (beta = 90 deg). When the
filtered relative rate has stayed below ``rest_rate_rad_s`` for ``rest_time_s`` while the estimate is within
``rest_window_rad`` of 90 deg (or pinned on the stop), the arm is taken to rest there: its bias is low-passed
towards the measured relative rate and its angle is pulled to 90 deg. A slow fold that stays within the
window can be mistaken for rest; that costs at most the window, and a fold fast enough to matter is not slow.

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
        self.rejected = 0

    def reset(self) -> None:
        """Both arms unfolded, biases forgotten (e.g. at start-up, arms at rest on their stops)."""
        self._arms = [_ArmState(beta_rad=self._hi) for _ in range(ARM_IMU_COUNT)]

    def update_body(self, attitude: BodyAttitude) -> None:
        w_z = float(attitude.omega_frd_rad_s[2])
        if not math.isfinite(w_z) or attitude.timestamp_s < self._body_t:
            self.rejected += 1
            return
        self._omega_z = w_z
        self._body_t = attitude.timestamp_s

    def update_imu(self, sample: ArmImuSample) -> bool:
        """Integrate one arm IMU sample; False if it was rejected (bad index, non-finite, out of order)."""
        idx = sample.arm_index
        if idx not in (0, 1) or not all(math.isfinite(v) for v in sample.gyro_arm_rad_s):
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
        relative = _ARM_SIGN[idx] * (float(sample.gyro_arm_rad_s[2]) - self._omega_z)
        rate = relative - arm.bias_rad_s
        arm.beta_rad = min(max(arm.beta_rad + rate * dt, self._lo), self._hi)
        tau_f = p.rate_filter_time_constant_s
        alpha = 1.0 if tau_f == 0.0 else 1.0 - math.exp(-dt / tau_f)
        arm.rate_rad_s += alpha * (rate - arm.rate_rad_s)
        near_stop = self._hi - arm.beta_rad <= p.rest_window_rad
        pinned = arm.beta_rad >= self._hi and rate > 0.0
        if near_stop and (abs(arm.rate_rad_s) <= p.rest_rate_rad_s or pinned):
            arm.rest_s += dt
        else:
            arm.rest_s = 0.0
        if arm.rest_s >= p.rest_time_s:
            arm.bias_rad_s += (1.0 - math.exp(-dt / p.bias_time_constant_s)) * (relative - arm.bias_rad_s)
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
        valid = tuple(
            a.integrating
            and a.last_timestamp_s is not None
            and now_s - a.last_timestamp_s <= self._p.imu_timeout_s
            for a in self._arms
        )
        a1, a2 = self._arms
        return ArmAngles(
            timestamp_s=now_s,
            beta1_rad=a1.beta_rad,
            beta2_rad=a2.beta_rad,
            beta1_rate_rad_s=a1.rate_rad_s,
            beta2_rate_rad_s=a2.rate_rad_s,
            valid=(valid[0], valid[1]),
        )
