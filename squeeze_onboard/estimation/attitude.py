"""Quaternion complementary filter for attitude (paper section V-A): gyro integration, tilt from gravity,
heading from the motion capture (Mahony et al. 2008, explicit complementary filter with bias).

    omega_c = omega_gyro - b + k_a (d_meas x d_est) + k_psi wrap(psi_mocap - psi_est) R^T e3
    b'      = -k_i (d_meas x d_est + wrap(psi_mocap - psi_est) R^T e3)      (clamped to |b| <= max_bias)
    q+      = q (x) exp(omega_c dt / 2)

d = R^T e3 is "down" in the body frame; the accelerometer measures specific force, -g R^T e3 in
unaccelerated flight, so d_meas = -a/|a|, used only when |a| is within ``accel_gate_fraction`` of g.
The heading term turns about the world vertical only, so the mocap yaw never disturbs roll and pitch.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.estimation.params import AttitudeFilterParams
from squeeze_onboard.model.params import GRAVITY_M_S2
from squeeze_onboard.model.rotations import (
    cross3,
    euler_zyx_to_quat,
    quat_multiply,
    quat_normalize,
    quat_to_rotation,
    rotation_to_quat,
    wrap_pi,
    yaw_of_rotation,
)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class AttitudeEstimate:
    """Output of ``ComplementaryAttitudeFilter.update``."""

    timestamp_s: float
    quat_ned_frd_wxyz: FloatArray  # (4,)
    omega_frd_rad_s: FloatArray  # (3,) gyro minus the estimated bias
    gyro_bias_rad_s: FloatArray  # (3,)
    accel_used: bool  # the accelerometer passed the gate this step


def _quat_exp(phi: FloatArray) -> FloatArray:
    """Unit quaternion of the rotation vector phi [rad]."""
    angle = math.sqrt(float(phi @ phi))
    if angle < 1e-9:
        return np.array([1.0, 0.5 * phi[0], 0.5 * phi[1], 0.5 * phi[2]])
    s = math.sin(0.5 * angle) / angle
    return np.array([math.cos(0.5 * angle), s * phi[0], s * phi[1], s * phi[2]])


def tilt_from_accel(accel_frd_m_s2: FloatArray, yaw_rad: float = 0.0) -> FloatArray:
    """Quaternion with the roll/pitch that make gravity read ``accel`` at rest, and the given yaw."""
    a = np.asarray(accel_frd_m_s2, dtype=float)
    down = -a / float(np.linalg.norm(a))  # world e3 in body axes
    roll = math.atan2(down[1], down[2])
    pitch = math.atan2(-down[0], math.hypot(down[1], down[2]))
    return euler_zyx_to_quat(roll, pitch, yaw_rad)


class ComplementaryAttitudeFilter:
    """Attitude (w, x, y, z, body FRD -> NED) from gyro + accelerometer, heading from the motion capture."""

    def __init__(self, params: AttitudeFilterParams, gravity_m_s2: float = GRAVITY_M_S2) -> None:
        self._p = params
        self._g = float(gravity_m_s2)
        self._q = np.array([1.0, 0.0, 0.0, 0.0])
        self._bias = np.zeros(3)
        self._initialized = False

    @property
    def initialized(self) -> bool:
        return self._initialized

    @property
    def quat_ned_frd_wxyz(self) -> FloatArray:
        return self._q.copy()

    @property
    def gyro_bias_rad_s(self) -> FloatArray:
        return self._bias.copy()

    def reset(self, quat_ned_frd_wxyz: FloatArray, gyro_bias_rad_s: FloatArray | None = None) -> None:
        self._q = quat_normalize(np.asarray(quat_ned_frd_wxyz, dtype=float))
        self._bias = np.zeros(3) if gyro_bias_rad_s is None else np.array(gyro_bias_rad_s, dtype=float)
        self._initialized = True

    def update(
        self,
        timestamp_s: float,
        gyro_frd_rad_s: FloatArray,
        accel_frd_m_s2: FloatArray,
        dt_s: float,
        yaw_mocap_rad: float | None = None,
    ) -> AttitudeEstimate:
        """One IMU sample: gyro [rad/s] and specific force [m/s^2] (FRD) over ``dt_s``; ``yaw_mocap_rad`` when
        a new mocap heading (NED) is available. A non-finite sample is skipped (the estimate is returned
        unchanged); a negative ``dt_s`` is a ValueError. Before the first ``reset`` the first sample with a
        usable accelerometer initialises tilt (and heading, if given).
        """
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ValueError(f"dt_s must be finite and >= 0, got {dt_s!r}")
        gyro = np.asarray(gyro_frd_rad_s, dtype=float)
        accel = np.asarray(accel_frd_m_s2, dtype=float)
        p = self._p
        a_norm = float(np.linalg.norm(accel))
        accel_ok = math.isfinite(a_norm) and abs(a_norm - self._g) <= p.accel_gate_fraction * self._g
        if not np.all(np.isfinite(gyro)):
            return self._estimate(timestamp_s, gyro * 0.0, accel_used=False)
        if yaw_mocap_rad is not None and not math.isfinite(yaw_mocap_rad):
            yaw_mocap_rad = None
        if not self._initialized:
            if not accel_ok:
                return self._estimate(timestamp_s, gyro - self._bias, accel_used=False)
            self._q = tilt_from_accel(accel, yaw_mocap_rad or 0.0)
            self._initialized = True
            return self._estimate(timestamp_s, gyro - self._bias, accel_used=True)
        R = quat_to_rotation(self._q)
        omega = gyro - self._bias
        correction = np.zeros(3)
        if accel_ok:
            d_meas = -accel / a_norm
            d_est = R[2, :]  # R^T e3
            e = cross3(d_meas, d_est)
            correction += p.accel_gain_1_s * e
            self._bias = self._bias - p.bias_gain_1_s2 * e * dt_s
            self._clamp_bias()
        if yaw_mocap_rad is not None:
            yaw_err = wrap_pi(yaw_mocap_rad - yaw_of_rotation(R))
            e_yaw = yaw_err * R[2, :]  # about the world vertical, in body axes
            correction += p.yaw_gain_1_s * e_yaw
            # The heading error also feeds the bias integral, else the vertical gyro bias stays unobservable
            # in level flight and becomes a constant heading error of b_z / k_psi.
            self._bias = self._bias - p.bias_gain_1_s2 * e_yaw * dt_s
            self._clamp_bias()
        self._q = quat_normalize(quat_multiply(self._q, _quat_exp((omega + correction) * dt_s)))
        return self._estimate(timestamp_s, omega, accel_used=accel_ok)

    def set_heading(self, yaw_rad: float) -> None:
        """Replace the heading, keeping roll and pitch (e.g. on the first mocap frame)."""
        R = quat_to_rotation(self._q)
        turn = wrap_pi(yaw_rad - yaw_of_rotation(R))
        c, s = math.cos(turn), math.sin(turn)
        Rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        self._q = rotation_to_quat(Rz @ R)

    def _clamp_bias(self) -> None:
        b_norm = float(np.linalg.norm(self._bias))
        if b_norm > self._p.max_bias_rad_s:
            self._bias *= self._p.max_bias_rad_s / b_norm

    def _estimate(self, timestamp_s: float, omega: FloatArray, *, accel_used: bool) -> AttitudeEstimate:
        return AttitudeEstimate(timestamp_s, self._q.copy(), omega, self._bias.copy(), accel_used)
