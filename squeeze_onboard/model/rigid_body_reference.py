"""A reference rigid-body model of eq. (dynamics), for the tests and tools/paper_sim.py only.

    m_t v' = m_t g e3 - f R e3,   x' = v,   R' = R hat(Omega),   J Omega' = tau - Omega x J Omega

This is not the project's simulator (``squeeze_onboard.sim`` has contacts, springs and arm dynamics); it
is the paper's own model, used to close the loop around the pure controllers. Integration per step of dt:
Omega by RK4 with (f, tau, J) held, R by the exponential map of the mid-step rate, x and v by the
trapezoid rule with the mid-step thrust direction; second order, and R stays a rotation.
Motors are optional first-order lags, discretised exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.model.params import GRAVITY_M_S2
from squeeze_onboard.model.rotations import cross3, exp_so3, orthonormalize

FloatArray = NDArray[np.float64]

# Re-project R onto SO(3) this often: the exponential map keeps it orthogonal to rounding, this bounds it.
_ORTHONORMALIZE_EVERY = 1000


@dataclass(frozen=True, slots=True)
class RigidBodyState:
    """State of eq. (dynamics): NED position/velocity of the CG, attitude body FRD -> NED, body rates."""

    time_s: float
    position_ned_m: FloatArray
    velocity_ned_m_s: FloatArray
    R: FloatArray
    omega_frd_rad_s: FloatArray


def _omega_dot(J: FloatArray, J_inv: FloatArray, tau: FloatArray, w: FloatArray) -> FloatArray:
    return J_inv @ (tau - cross3(w, J @ w))


class RigidBodyReference:
    """Integrates eq. (dynamics) with the wrench and J held constant over each ``step``."""

    def __init__(self, mass_kg: float, gravity_m_s2: float = GRAVITY_M_S2) -> None:
        if not mass_kg > 0.0:
            raise ValueError(f"mass_kg must be > 0, got {mass_kg!r}")
        self.mass_kg = float(mass_kg)
        self.gravity_m_s2 = float(gravity_m_s2)
        self._steps = 0
        self.time_s = 0.0
        self.position_ned_m = np.zeros(3)
        self.velocity_ned_m_s = np.zeros(3)
        self.R = np.eye(3)
        self.omega_frd_rad_s = np.zeros(3)

    def reset(self, position_ned_m: FloatArray, R: FloatArray, velocity_ned_m_s: FloatArray | None = None,
              omega_frd_rad_s: FloatArray | None = None) -> None:
        self.time_s = 0.0
        self.position_ned_m = np.array(position_ned_m, dtype=float)
        self.R = orthonormalize(np.array(R, dtype=float))
        self.velocity_ned_m_s = np.zeros(3) if velocity_ned_m_s is None else np.array(velocity_ned_m_s, float)
        self.omega_frd_rad_s = np.zeros(3) if omega_frd_rad_s is None else np.array(omega_frd_rad_s, float)

    @property
    def state(self) -> RigidBodyState:
        return RigidBodyState(self.time_s, self.position_ned_m.copy(), self.velocity_ned_m_s.copy(),
                              self.R.copy(), self.omega_frd_rad_s.copy())

    def step(self, thrust_n: float, torque_nm: FloatArray, inertia_kg_m2: FloatArray, dt_s: float) -> None:
        """Advance by dt_s under total thrust f [N] along -b3 and body torque tau [N m] about the CG."""
        J = np.asarray(inertia_kg_m2, dtype=float)
        J_inv = np.linalg.inv(J)
        tau = np.asarray(torque_nm, dtype=float)
        w0 = self.omega_frd_rad_s
        k1 = _omega_dot(J, J_inv, tau, w0)
        k2 = _omega_dot(J, J_inv, tau, w0 + 0.5 * dt_s * k1)
        k3 = _omega_dot(J, J_inv, tau, w0 + 0.5 * dt_s * k2)
        k4 = _omega_dot(J, J_inv, tau, w0 + dt_s * k3)
        w1 = w0 + dt_s / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        w_mid = 0.5 * (w0 + w1)
        R_mid = self.R @ exp_so3(0.5 * dt_s * w_mid)
        R1 = self.R @ exp_so3(dt_s * w_mid)
        accel = np.array([0.0, 0.0, self.gravity_m_s2]) - (thrust_n / self.mass_kg) * R_mid[:, 2]
        v1 = self.velocity_ned_m_s + dt_s * accel
        self.position_ned_m = self.position_ned_m + 0.5 * dt_s * (self.velocity_ned_m_s + v1)
        self.velocity_ned_m_s = v1
        self.omega_frd_rad_s = w1
        self._steps += 1
        self.R = orthonormalize(R1) if self._steps % _ORTHONORMALIZE_EVERY == 0 else R1
        self.time_s += dt_s


class FirstOrderMotors:
    """Motor thrusts following their commands with time constant tau: exact discretisation per step."""

    def __init__(self, time_constant_s: float, initial_thrust_n: FloatArray) -> None:
        if time_constant_s < 0.0:
            raise ValueError(f"time_constant_s must be >= 0, got {time_constant_s!r}")
        self.time_constant_s = float(time_constant_s)
        self.thrust_n = np.array(initial_thrust_n, dtype=float)

    def step(self, command_n: FloatArray, dt_s: float) -> FloatArray:
        alpha = 1.0 if self.time_constant_s == 0.0 else 1.0 - math.exp(-dt_s / self.time_constant_s)
        self.thrust_n = self.thrust_n + alpha * (np.asarray(command_n, dtype=float) - self.thrust_n)
        return self.thrust_n
