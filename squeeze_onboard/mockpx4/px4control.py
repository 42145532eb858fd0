"""PX4's multicopter control cascade, re-implemented in numpy (pure: time is passed in).

* ``PositionControl``: P on position -> PID on velocity giving an acceleration -> thrust vector
  (PX4 mc_pos_control/PositionControl: gains MPC_XY_P, MPC_Z_P, MPC_*_VEL_{P,I,D}_ACC in m/s^2 per m/s,
  hover thrust MPC_THR_HOVER, tilt limit MPC_TILTMAX_AIR).
* ``thrust_to_attitude``: body z along -thrust, heading from the yaw setpoint (PX4 bodyzToAttitude).
* ``AttitudeControl``: quaternion P controller with reduced-attitude (tilt first) priority and yaw weight
  (PX4 mc_att_control/AttitudeControl, after Brescianini et al. 2013, "Nonlinear quadrocopter attitude
  control", ETH report).
* ``RateControl``: K (P e + I int(e) - D d(omega)/dt) + FF omega_sp, output torque normalised to [-1, 1]
  (PX4 mc_rate_control/RateControl with MC_*RATE_K, _P, _I, _D, _FF and integrator limits).
Frames: world NED, body FRD, quaternions (w, x, y, z) body -> world.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.mockpx4.constants import ONE_G_M_S2 as GRAVITY_M_S2
from squeeze_onboard.mockpx4.rotations import (
    cross3,
    quat_conjugate,
    quat_multiply,
    quat_to_rotation,
    rotation_to_quat,
)

FloatArray = NDArray[np.float64]

_E1 = np.array([1.0, 0.0, 0.0])
_E2 = np.array([0.0, 1.0, 0.0])
_E3 = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True, slots=True)
class PositionGains:
    """MPC_* parameters, SI units (tilt in rad)."""

    xy_p: float
    z_p: float
    xy_vel_p: float
    xy_vel_i: float
    xy_vel_d: float
    z_vel_p: float
    z_vel_i: float
    z_vel_d: float
    xy_vel_max_m_s: float
    z_vel_max_up_m_s: float
    z_vel_max_dn_m_s: float
    tilt_max_rad: float
    thrust_hover: float
    thrust_min: float
    thrust_max: float


@dataclass(frozen=True, slots=True)
class PositionSetpoint:
    """NaN entries are "not controlled" (as in PX4's trajectory_setpoint)."""

    position_ned_m: FloatArray  # (3,)
    velocity_ned_m_s: FloatArray  # (3,) setpoint or feed-forward
    acceleration_ned_m_s2: FloatArray  # (3,) feed-forward
    yaw_rad: float
    yaw_rate_rad_s: float


class PositionControl:
    """PX4 PositionControl (position P, velocity PID, acceleration -> thrust vector)."""

    def __init__(self) -> None:
        self._vel_int = np.zeros(3)
        self._vel_prev: FloatArray | None = None
        self._gain_vectors: tuple[PositionGains, tuple[FloatArray, ...]] | None = None

    def reset(self) -> None:
        self._vel_int = np.zeros(3)
        self._vel_prev = None

    def _vectors(self, gains: PositionGains) -> tuple[FloatArray, ...]:
        """(P, vel P, vel I, vel D) per axis x, y, z; built again only for another gains object."""
        if self._gain_vectors is None or self._gain_vectors[0] is not gains:
            g = gains
            self._gain_vectors = (
                g,
                (
                    np.array([g.xy_p, g.xy_p, g.z_p]),
                    np.array([g.xy_vel_p, g.xy_vel_p, g.z_vel_p]),
                    np.array([g.xy_vel_i, g.xy_vel_i, g.z_vel_i]),
                    np.array([g.xy_vel_d, g.xy_vel_d, g.z_vel_d]),
                ),
            )
        return self._gain_vectors[1]

    def update(
        self,
        gains: PositionGains,
        sp: PositionSetpoint,
        position_ned_m: FloatArray,
        velocity_ned_m_s: FloatArray,
        dt_s: float,
    ) -> FloatArray:
        """Normalised thrust vector in NED (norm = collective thrust 0..1, pointing up = -z)."""
        vel_sp = np.where(np.isnan(sp.velocity_ned_m_s), 0.0, sp.velocity_ned_m_s)
        pos_err = sp.position_ned_m - position_ned_m
        p_gain, kp, ki, kd = self._vectors(gains)
        vel_sp = vel_sp + np.where(np.isnan(pos_err), 0.0, pos_err * p_gain)
        # PX4 limits the horizontal speed as a vector and the vertical one per direction.
        xy_speed = math.hypot(vel_sp[0], vel_sp[1])
        if xy_speed > gains.xy_vel_max_m_s:
            vel_sp[0:2] *= gains.xy_vel_max_m_s / xy_speed
        vel_sp[2] = min(max(vel_sp[2], -gains.z_vel_max_up_m_s), gains.z_vel_max_dn_m_s)

        if self._vel_prev is None:
            self._vel_prev = velocity_ned_m_s.copy()
        vel_dot = (velocity_ned_m_s - self._vel_prev) / dt_s if dt_s > 0.0 else np.zeros(3)
        self._vel_prev = velocity_ned_m_s.copy()
        vel_err = vel_sp - velocity_ned_m_s
        acc_ff = np.where(np.isnan(sp.acceleration_ned_m_s2), 0.0, sp.acceleration_ned_m_s2)
        acc_sp = acc_ff + kp * vel_err + self._vel_int - kd * vel_dot

        body_z = np.array([-acc_sp[0], -acc_sp[1], GRAVITY_M_S2])
        body_z /= np.linalg.norm(body_z)
        body_z = _limit_tilt(body_z, gains.tilt_max_rad)
        collective = acc_sp[2] * (gains.thrust_hover / GRAVITY_M_S2) - gains.thrust_hover
        collective /= max(float(body_z[2]), 1e-3)
        collective = min(collective, -gains.thrust_min)
        thr_sp = body_z * collective
        # Saturate as PX4: vertical first, horizontal gets what is left of thrust_max.
        thr_z = min(max(thr_sp[2], -gains.thrust_max), -gains.thrust_min)
        thr_xy_max = math.sqrt(max(gains.thrust_max**2 - thr_z**2, 0.0))
        thr_xy = thr_sp[0:2]
        n_xy = float(np.linalg.norm(thr_xy))
        if n_xy > thr_xy_max:
            thr_xy = thr_xy * (thr_xy_max / n_xy)
        thr_out = np.array([thr_xy[0], thr_xy[1], thr_z])

        # Anti-windup as PX4: stop integrating vertically while the thrust saturates in the same sense.
        vel_err_i = vel_err.copy()
        if (thr_sp[2] <= -gains.thrust_max and vel_err[2] < 0.0) or (
            thr_sp[2] >= -gains.thrust_min and vel_err[2] > 0.0
        ):
            vel_err_i[2] = 0.0
        self._vel_int += ki * vel_err_i * dt_s
        # Keep the horizontal integral within what the tilt allows (PX4 limits it to the maximum accel).
        lim = GRAVITY_M_S2 * math.tan(gains.tilt_max_rad)
        self._vel_int[0:2] = np.clip(self._vel_int[0:2], -lim, lim)
        self._vel_int[2] = min(max(self._vel_int[2], -GRAVITY_M_S2), GRAVITY_M_S2)
        return thr_out


def _limit_tilt(body_z: FloatArray, tilt_max_rad: float) -> FloatArray:
    """Clamp the angle between the body z axis (unit, NED) and world down to tilt_max (PX4 limitTilt)."""
    cos_tilt = float(body_z[2])
    angle = math.acos(min(max(cos_tilt, -1.0), 1.0))
    if angle <= tilt_max_rad:
        return body_z
    horiz = np.array([body_z[0], body_z[1], 0.0])
    n = float(np.linalg.norm(horiz))
    if n < 1e-9:
        return _E3.copy()
    horiz /= n
    return math.cos(tilt_max_rad) * _E3 + math.sin(tilt_max_rad) * horiz


def thrust_to_attitude(thrust_ned: FloatArray, yaw_rad: float) -> tuple[FloatArray, float]:
    """(attitude quaternion, collective thrust 0..1) for a normalised NED thrust vector and a heading."""
    norm = float(np.linalg.norm(thrust_ned))
    body_z = -thrust_ned / norm if norm > 1e-6 else _E3.copy()
    y_c = np.array([-math.sin(yaw_rad), math.cos(yaw_rad), 0.0])
    body_x = cross3(y_c, body_z)
    if body_z[2] < 0.0:
        body_x = -body_x
    nx = float(np.linalg.norm(body_x))
    if nx < 1e-6:
        body_x = np.array([1.0, 0.0, 0.0])
    else:
        body_x /= nx
    body_y = cross3(body_z, body_x)
    R = np.column_stack([body_x, body_y, body_z])
    return rotation_to_quat(R), norm


@dataclass(frozen=True, slots=True)
class AttitudeGains:
    roll_p: float
    pitch_p: float
    yaw_p: float
    yaw_weight: float
    rate_max_rad_s: tuple[float, float, float]


def _quat_between(a: FloatArray, b: FloatArray) -> FloatArray:
    """Shortest rotation taking unit vector a to unit vector b (PX4 Quatf(a, b))."""
    cr = cross3(a, b)
    dt = float(a @ b)
    if dt < -1.0 + 1e-5 and float(np.linalg.norm(cr)) < 1e-5:
        # 180 deg: rotate about any axis orthogonal to a.
        axis = cross3(a, _E1) if abs(a[0]) < 0.9 else cross3(a, _E2)
        axis /= np.linalg.norm(axis)
        return np.array([0.0, *axis])
    q = np.array([dt + math.sqrt(float(a @ a) * float(b @ b)), *cr])
    return q / np.linalg.norm(q)


class AttitudeControl:
    """PX4 AttitudeControl::update: attitude error -> body rate setpoint [rad/s]."""

    def update(
        self, gains: AttitudeGains, q: FloatArray, q_sp: FloatArray, yaw_rate_sp_rad_s: float = 0.0
    ) -> FloatArray:
        R = quat_to_rotation(q)
        e_z = R[:, 2]
        e_z_d = quat_to_rotation(q_sp)[:, 2]
        qd_red = _quat_between(e_z, e_z_d)
        if abs(qd_red[1]) > 1.0 - 1e-5 or abs(qd_red[2]) > 1.0 - 1e-5:
            qd_red = q_sp.copy()
        else:
            qd_red = quat_multiply(qd_red, q)
        q_mix = quat_multiply(quat_conjugate(qd_red), q_sp)
        if q_mix[0] < 0.0:
            q_mix = -q_mix
        q0 = min(max(q_mix[0], -1.0), 1.0)
        q3 = min(max(q_mix[3], -1.0), 1.0)
        w = gains.yaw_weight
        qd = quat_multiply(
            qd_red, np.array([math.cos(w * math.acos(q0)), 0.0, 0.0, math.sin(w * math.asin(q3))])
        )
        qe = quat_multiply(quat_conjugate(q), qd)
        if qe[0] < 0.0:
            qe = -qe
        eq = 2.0 * qe[1:4]
        p = np.array([gains.roll_p, gains.pitch_p, gains.yaw_p])
        # PX4 divides the yaw gain by the yaw weight, because the weight already scaled the yaw error.
        if w > 1e-4:
            p[2] /= w
        rate_sp = eq * p
        if math.isfinite(yaw_rate_sp_rad_s):
            rate_sp = rate_sp + R[2, :] * yaw_rate_sp_rad_s
        lim = np.asarray(gains.rate_max_rad_s)
        return np.clip(rate_sp, -lim, lim)


@dataclass(frozen=True, slots=True)
class RateGains:
    """MC_*RATE_*: already multiplied by K (PX4's "K*(P,I,D)" form), per axis roll, pitch, yaw."""

    p: tuple[float, float, float]
    i: tuple[float, float, float]
    d: tuple[float, float, float]
    ff: tuple[float, float, float]
    int_lim: tuple[float, float, float]


class RateControl:
    """PX4 RateControl: body-rate error -> normalised torque."""

    def __init__(self) -> None:
        self._int = np.zeros(3)
        self._rate_prev: FloatArray | None = None

    def reset(self) -> None:
        self._int = np.zeros(3)
        self._rate_prev = None

    def update(
        self,
        gains: RateGains,
        rate_frd_rad_s: FloatArray,
        rate_sp_frd_rad_s: FloatArray,
        dt_s: float,
        *,
        landed: bool,
        saturation_positive: tuple[bool, bool, bool] = (False, False, False),
        saturation_negative: tuple[bool, bool, bool] = (False, False, False),
    ) -> FloatArray:
        """Torque for this step. ``saturation_positive``/``_negative``: the allocator could not deliver
        the last step's torque on that axis in that sense (ControlAllocator.saturation); as PX4's
        RateControl::updateIntegral, the integrator may then unwind but not grow further that way."""
        if self._rate_prev is None:
            self._rate_prev = rate_frd_rad_s.copy()
        ang_acc = (rate_frd_rad_s - self._rate_prev) / dt_s if dt_s > 0.0 else np.zeros(3)
        self._rate_prev = rate_frd_rad_s.copy()
        err = rate_sp_frd_rad_s - rate_frd_rad_s
        p = np.asarray(gains.p)
        torque = (
            p * err + self._int - np.asarray(gains.d) * ang_acc + np.asarray(gains.ff) * rate_sp_frd_rad_s
        )
        # PX4 does not integrate on the ground (it would wind up against the ground contact).
        if not landed:
            for axis in range(3):
                e = float(err[axis])
                if saturation_positive[axis]:
                    e = min(e, 0.0)
                if saturation_negative[axis]:
                    e = max(e, 0.0)
                # PX4 attenuates the integration for large errors (i_factor, 400 deg/s reference).
                i_factor = max(0.0, 1.0 - (e / math.radians(400.0)) ** 2)
                new = self._int[axis] + i_factor * gains.i[axis] * e * dt_s
                lim = gains.int_lim[axis]
                self._int[axis] = min(max(new, -lim), lim)
        else:
            self._int[:] = 0.0
        return np.clip(torque, -1.0, 1.0)
