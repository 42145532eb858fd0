"""PX4's simulator interface, our side: ground truth -> HIL_SENSOR, HIL_ACTUATOR_CONTROLS -> motor thrust.

PX4's ``simulator_mavlink`` module (src/modules/simulation/simulator_mavlink) connects to the simulator
over TCP and, in lockstep, sets its clock from each HIL_SENSOR (id 0) ``time_usec``, publishes the
accelerometer, gyro, magnetometer and barometer fields named in ``fields_updated``, and answers every
new ``actuator_outputs_sim`` (once its estimator and logger are done with that step) with
HIL_ACTUATOR_CONTROLS: ``controls[i]`` is output ``i`` (``PWM_MAIN_FUNC{i+1}``), a motor's value in
[0, 1] (its ESC command), and everything is 0 while disarmed; ``mode`` carries 128 when armed.

Frames: the body FRD at the CG, world NED. Units as MAVLink's HIL_SENSOR: m/s^2, rad/s, gauss, hPa, m,
degC. Pure: the noise generator and the time are passed in.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

from squeeze_onboard.px4sitl.params import Px4SitlParams
from squeeze_onboard.sim.state import SimState

# HIL_SENSOR.fields_updated bits PX4 reads (simulator_mavlink's SensorSource)
FIELDS_ACCEL = 0b111
FIELDS_GYRO = 0b111000
FIELDS_MAG = 0b111000000
FIELDS_BARO = 0b1101000000000  # abs_pressure, pressure_alt, temperature
ARMED_MODE_FLAG = 128  # HIL_ACTUATOR_CONTROLS.mode when armed (MAV_MODE_FLAG_SAFETY_ARMED)
SEA_LEVEL_PRESSURE_PA = 101325.0
# ISA troposphere: p = p0 (1 - L h / T0)^(g M / (R L)) with L/T0 = 2.25577e-5 1/m and exponent 5.25588
ISA_LAPSE_PER_M = 2.25577e-5
ISA_EXPONENT = 5.25588


def pressure_hpa(altitude_amsl_m: float) -> float:
    """Static pressure [hPa] of the ISA atmosphere at an altitude [m] (what PX4's baro model inverts)."""
    return SEA_LEVEL_PRESSURE_PA * (1.0 - ISA_LAPSE_PER_M * altitude_amsl_m) ** ISA_EXPONENT / 100.0


def world_to_body(quat_wxyz: Any, v_ned: Sequence[float]) -> tuple[float, float, float]:
    """Rotate a NED vector into the body FRD frame: R(q)^T v for q body -> NED, (w, x, y, z)."""
    w, x, y, z = (float(c) for c in quat_wxyz)
    a, b, c = (float(c) for c in v_ned)
    # rows of R^T are the columns of R
    return (
        (1 - 2 * (y * y + z * z)) * a + 2 * (x * y + w * z) * b + 2 * (x * z - w * y) * c,
        2 * (x * y - w * z) * a + (1 - 2 * (x * x + z * z)) * b + 2 * (y * z + w * x) * c,
        2 * (x * z + w * y) * a + 2 * (y * z - w * x) * b + (1 - 2 * (x * x + y * y)) * c,
    )


@dataclass(frozen=True, slots=True)
class SensorSchedule:
    """Which optional fields a sensor step carries: every n-th step for the slower sensors."""

    mag_every: int
    baro_every: int

    @classmethod
    def from_params(cls, p: Px4SitlParams) -> SensorSchedule:
        return cls(
            max(1, round(p.imu_rate_hz / p.mag_rate_hz)), max(1, round(p.imu_rate_hz / p.baro_rate_hz))
        )

    def fields(self, step: int) -> int:
        bits = FIELDS_ACCEL | FIELDS_GYRO
        if step % self.mag_every == 0:
            bits |= FIELDS_MAG
        if step % self.baro_every == 0:
            bits |= FIELDS_BARO
        return bits


def hil_sensor(
    state: SimState, time_us: int, fields: int, p: Px4SitlParams, rng: np.random.Generator
) -> mav.MAVLink_hil_sensor_message:
    """The HIL_SENSOR of the flight controller's IMU, compass and barometer for this ground truth."""
    acc = np.asarray(state.specific_force_frd_m_s2) + rng.normal(0.0, p.accel_noise_std_m_s2, 3)
    gyro = np.asarray(state.omega_frd_rad_s) + rng.normal(0.0, p.gyro_noise_std_rad_s, 3)
    # Earth's field in NED with the magnetic declination taken as 0 (PX4 sees the same without GPS)
    field_ned = (
        p.mag_field_gauss * math.cos(p.mag_inclination_rad),
        0.0,
        p.mag_field_gauss * math.sin(p.mag_inclination_rad),
    )
    mag = np.array(world_to_body(state.quat_wxyz, field_ned)) + rng.normal(0.0, p.mag_noise_std_gauss, 3)
    altitude_m = (
        p.home_alt_amsl_m - float(state.position_ned_m[2]) + float(rng.normal(0.0, p.baro_noise_std_m))
    )
    return mav.MAVLink_hil_sensor_message(
        time_us,
        float(acc[0]), float(acc[1]), float(acc[2]),
        float(gyro[0]), float(gyro[1]), float(gyro[2]),
        float(mag[0]), float(mag[1]), float(mag[2]),
        pressure_hpa(altitude_m), 0.0, altitude_m, p.temperature_c,
        fields, 0,
    )  # fmt: skip


# ODOMETRY's 21-value covariances are the upper triangle of a 6x6 matrix, row by row: its diagonal
POSE_COVARIANCE_DIAGONAL = (0, 6, 11, 15, 18, 20)


def vision_odometry(
    state: SimState, time_us: int, position_std_m: float, attitude_std_rad: float
) -> mav.MAVLink_odometry_message:
    """The true pose as external vision (ODOMETRY, estimator VISION, LOCAL_NED) with its variances.

    EKF2 weighs vision by the message's variances (EKF2_EV_NOISE_MD 0) and does not fuse a pose whose
    variance is NaN: real PX4 then stays on "no heading reference".
    """
    p, v, q = state.position_ned_m, state.velocity_ned_m_s, state.quat_wxyz
    pose_cov = [0.0] * 21
    for k, i in enumerate(POSE_COVARIANCE_DIAGONAL):
        pose_cov[i] = (position_std_m if k < 3 else attitude_std_rad) ** 2
    unknown = [math.nan] * 21
    nan = math.nan
    return mav.MAVLink_odometry_message(
        time_us, mav.MAV_FRAME_LOCAL_NED, mav.MAV_FRAME_LOCAL_NED,
        float(p[0]), float(p[1]), float(p[2]), [float(c) for c in q],
        float(v[0]), float(v[1]), float(v[2]), nan, nan, nan,
        pose_cov, unknown, 0, mav.MAV_ESTIMATOR_TYPE_VISION, 100,
    )  # fmt: skip


def motor_thrusts_n(
    controls: Sequence[float],
    armed: bool,
    thrust_idle_n: float,
    thrust_max_n: float,
    curve_factor: float,
    motor_count: int = 4,
) -> tuple[float, ...]:
    """Thrust [N] of motors 1..n for PX4's outputs 0..n-1: idle + range x ((1 - c) s + c s^2); 0 disarmed.

    A motor output ``s`` is PX4's ESC command in [0, 1] (its THR_MDL_FAC already applied), so a motor
    whose curve c equals THR_MDL_FAC gives thrust linear in PX4's normalised thrust. Non-finite or
    out-of-range values are clamped to [0, 1] (a NaN counts as 0: a stopped output).
    """
    if not armed:
        return (0.0,) * motor_count
    out = []
    for i in range(motor_count):
        s = float(controls[i]) if i < len(controls) else 0.0
        s = min(max(s, 0.0), 1.0) if math.isfinite(s) else 0.0
        fraction = (1.0 - curve_factor) * s + curve_factor * s * s
        out.append(thrust_idle_n + (thrust_max_n - thrust_idle_n) * fraction)
    return tuple(out)
