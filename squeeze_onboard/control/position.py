"""P-PID position loop of paper Fig. (cbd): total thrust f and desired attitude R_d for eq. (control_tau).

Position error -> velocity set-point (P, saturated) -> acceleration command (PID on velocity, derivative on
the measured velocity so set-point steps do not kick). With eq. (dynamics), m_t v' = m_t g e3 - f R e3, the
thrust force that yields the command a is T = m_t (a - g e3) (NED, so T points up at hover);
b3d = -T/|T| and f = -T . (R e3), the part of T the current attitude can produce (Lee et al. 2010).

Limits, in order: the vertical part of T is at least ``min_thrust_fraction`` m_t g (props stay loaded), its
tilt from vertical at most ``max_tilt_rad``, and |T| at most ``max_thrust_n`` (horizontal part shortened
first). Anti-windup: the integrator is clamped per axis and stops integrating in a direction that would
push further into a limit that is currently active.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.control.attitude import desired_attitude
from squeeze_onboard.control.params import PositionGains
from squeeze_onboard.model.params import GRAVITY_M_S2

FloatArray = NDArray[np.float64]

_ZERO3 = np.zeros(3)
_ZERO3.setflags(write=False)


@dataclass(frozen=True, slots=True)
class PositionControlResult:
    """One step of the position loop. Vectors are NED."""

    thrust_n: float  # f, total thrust along -b3 to command
    R_d: FloatArray  # (3, 3) desired attitude, body FRD -> NED
    thrust_force_ned_n: FloatArray  # (3,) T after the limits (the force the loop wants)
    velocity_setpoint_ned_m_s: FloatArray  # (3,)
    acceleration_command_ned_m_s2: FloatArray  # (3,) before the limits
    integrator_ned_m_s2: FloatArray  # (3,)
    saturated: bool  # a tilt, minimum or maximum thrust limit was active


class PositionController:
    """P-PID position controller; time enters only through ``dt_s``."""

    __slots__ = ("_g", "_gains", "_integ", "_kd", "_ki", "_kp", "_kv", "_mass", "_max_thrust",
                 "_prev_velocity", "_sat_dir", "_vmax")

    def __init__(self, gains: PositionGains, mass_kg: float, max_thrust_n: float,
                 gravity_m_s2: float = GRAVITY_M_S2) -> None:
        if not (mass_kg > 0.0 and max_thrust_n > mass_kg * gravity_m_s2):
            raise ValueError(f"need mass_kg > 0 and max_thrust_n > m g; got {mass_kg} kg, {max_thrust_n} N")
        self._gains = gains
        self._mass = float(mass_kg)
        self._max_thrust = float(max_thrust_n)
        self._g = float(gravity_m_s2)
        self._kp = np.array([gains.position_p_xy_1_s, gains.position_p_xy_1_s, gains.position_p_z_1_s])
        self._kv = np.array([gains.velocity_p_xy_1_s, gains.velocity_p_xy_1_s, gains.velocity_p_z_1_s])
        self._ki = np.array([gains.velocity_i_xy_1_s2, gains.velocity_i_xy_1_s2, gains.velocity_i_z_1_s2])
        self._kd = np.array([gains.velocity_d_xy, gains.velocity_d_xy, gains.velocity_d_z])
        self._vmax = (gains.max_speed_xy_m_s, gains.max_speed_z_m_s)
        self._integ = np.zeros(3)
        self._prev_velocity: FloatArray | None = None
        self._sat_dir = np.zeros(3)  # sign per axis of the acceleration that the active limit cut off

    def reset(self, integrator_ned_m_s2: FloatArray | None = None) -> None:
        """Clear the loop memory; optionally pre-load the integrator (e.g. a known hover offset)."""
        self._integ = np.zeros(3) if integrator_ned_m_s2 is None else np.array(integrator_ned_m_s2, float)
        self._prev_velocity = None
        self._sat_dir = np.zeros(3)

    def update(
        self,
        position_ned_m: FloatArray,
        velocity_ned_m_s: FloatArray,
        R: FloatArray,
        position_setpoint_ned_m: FloatArray,
        b1d: FloatArray,
        dt_s: float,
        velocity_feedforward_ned_m_s: FloatArray = _ZERO3,
        acceleration_feedforward_ned_m_s2: FloatArray = _ZERO3,
    ) -> PositionControlResult:
        """One step: state (position, velocity, attitude R), set-point, heading b1d (NED), dt_s > 0."""
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            raise ValueError(f"dt_s must be finite and > 0, got {dt_s!r}")
        g = self._gains
        p = np.asarray(position_ned_m, dtype=float)
        v = np.asarray(velocity_ned_m_s, dtype=float)
        v_sp = velocity_feedforward_ned_m_s + self._kp * (np.asarray(position_setpoint_ned_m, float) - p)
        v_sp = _limit_velocity(v_sp, *self._vmax)
        ev = v_sp - v
        # Conditional integration: skip an axis whose error would drive deeper into the active limit.
        grow = ev * self._sat_dir <= 0.0
        self._integ = np.where(grow, self._integ + self._ki * ev * dt_s, self._integ)
        lim = np.array([g.integrator_limit_xy_m_s2, g.integrator_limit_xy_m_s2, g.integrator_limit_z_m_s2])
        self._integ = np.clip(self._integ, -lim, lim)
        accel_meas = _ZERO3 if self._prev_velocity is None else (v - self._prev_velocity) / dt_s
        self._prev_velocity = v
        a_cmd = acceleration_feedforward_ned_m_s2 + self._kv * ev + self._integ - self._kd * accel_meas
        T, saturated = self._limit_thrust(self._mass * (a_cmd - np.array([0.0, 0.0, self._g])))
        a_out = T / self._mass + np.array([0.0, 0.0, self._g])
        self._sat_dir = np.sign(a_cmd - a_out) if saturated else np.zeros(3)
        norm_t = math.sqrt(float(T @ T))
        R_d = desired_attitude(-T / norm_t, b1d, fallback_b1=R[:, 0])
        f = min(max(-float(T @ R[:, 2]), 0.0), self._max_thrust)
        return PositionControlResult(
            thrust_n=f,
            R_d=R_d,
            thrust_force_ned_n=T,
            velocity_setpoint_ned_m_s=v_sp,
            acceleration_command_ned_m_s2=a_cmd,
            integrator_ned_m_s2=self._integ.copy(),
            saturated=saturated,
        )

    def _limit_thrust(self, T: FloatArray) -> tuple[FloatArray, bool]:
        g = self._gains
        saturated = False
        up = -float(T[2])
        up_min = g.min_thrust_fraction * self._mass * self._g
        if up < up_min:
            up, saturated = up_min, True
        if up > self._max_thrust:
            up, saturated = self._max_thrust, True
        horiz = T[:2].copy()
        h = math.hypot(float(horiz[0]), float(horiz[1]))
        h_max = min(math.tan(g.max_tilt_rad) * up, math.sqrt(max(self._max_thrust**2 - up * up, 0.0)))
        if h > h_max:
            horiz *= h_max / h
            saturated = True
        return np.array([horiz[0], horiz[1], -up]), saturated


def _limit_velocity(v: FloatArray, vmax_xy: float, vmax_z: float) -> FloatArray:
    out = v.copy()
    h = math.hypot(float(v[0]), float(v[1]))
    if h > vmax_xy:
        out[:2] *= vmax_xy / h
    out[2] = min(max(float(v[2]), -vmax_z), vmax_z)
    return out
