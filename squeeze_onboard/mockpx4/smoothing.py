"""PX4's horizontal trajectory smoothing for the auto modes (Land, Hold) in small: from the vehicle's
position and velocity to a fixed target, with the acceleration changing at most MPC_JERK_AUTO, and at
most MPC_ACC_HOR. A vehicle that enters Land at speed brakes on that jerk-limited curve, overshoots the
point where Land began, and comes back to it (real PX4 SITL at 0.86 m/s: stopped 0.65 s after the
descent began, 0.35-0.45 m past it, and returned at about 0.2 m/s; tests/px4sitl/
test_failsafe_land_px4.py). With a global position PX4 aims at the braking stop point instead
(``braking_distance_m``: Navigator::preproject_stop_point), so it stops there without coming back.

Not PX4's VelocitySmoothing (a time-optimal jerk-limited profile per axis); the same limits, and the
speed towards the target PX4's FlightTaskAuto allows at that distance. Pure.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

# PX4's calculate_breaking_stop delays the braking by 0.6 x MPC_JERK_AUTO of acceleration build-up.
BRAKE_DELAY_ACC_PER_JERK = 0.6


def braking_distance_m(speed_m_s: float, jerk_m_s3: float, acc_m_s2: float) -> float:
    """PX4's computeBrakingDistanceFromVelocity with its navigator's acceleration delay."""
    return speed_m_s * (speed_m_s / (2.0 * acc_m_s2) + BRAKE_DELAY_ACC_PER_JERK)


def _speed_to_stop_within(distance_m: float, jerk_m_s3: float, acc_m_s2: float) -> float:
    """The speed PX4 allows towards a target ``distance_m`` away (its computeMaxSpeedFromDistance with
    a final speed of 0: v^2 + (4 a^2 / j) v = 2 a d, a conservative jerk-limited brake)."""
    b = 4.0 * acc_m_s2 * acc_m_s2 / jerk_m_s3
    return 0.5 * (-b + math.sqrt(b * b + 8.0 * acc_m_s2 * distance_m))


class HorizontalSmoothing:
    """The reference (position, velocity, acceleration), north-east, moving from its start to ``target``."""

    def __init__(
        self, position_ne_m: FloatArray, velocity_ne_m_s: FloatArray, target_ne_m: FloatArray
    ) -> None:
        self.position = np.asarray(position_ne_m, dtype=float).copy()
        self.velocity = np.asarray(velocity_ne_m_s, dtype=float).copy()
        self.acceleration = np.zeros(2)
        self.target = np.asarray(target_ne_m, dtype=float).copy()

    def update(self, dt_s: float, jerk_m_s3: float, acc_m_s2: float, speed_max_m_s: float) -> None:
        to_target = self.target - self.position
        distance = math.hypot(float(to_target[0]), float(to_target[1]))
        speed = min(speed_max_m_s, _speed_to_stop_within(distance, jerk_m_s3, acc_m_s2))
        v_wanted = to_target * (speed / distance) if distance > 0.0 else np.zeros(2)
        dv = v_wanted - self.velocity
        dv_norm = math.hypot(float(dv[0]), float(dv[1]))
        # the acceleration that reaches v_wanted as the jerk limit takes it back to zero
        a_wanted = (
            dv * (min(acc_m_s2, math.sqrt(2.0 * jerk_m_s3 * dv_norm)) / dv_norm) if dv_norm > 0.0 else dv
        )
        step = a_wanted - self.acceleration
        step_norm = math.hypot(float(step[0]), float(step[1]))
        if step_norm > jerk_m_s3 * dt_s:
            step *= jerk_m_s3 * dt_s / step_norm
        self.acceleration = self.acceleration + step
        v_next = self.velocity + self.acceleration * dt_s
        self.position = self.position + 0.5 * (self.velocity + v_next) * dt_s
        self.velocity = v_next
