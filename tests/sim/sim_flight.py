"""A deliberately simple position + attitude controller for flying the simulator in tests.

PD on position (acceleration clipped), geometric attitude PD on SO(3) with J(beta) from the model
library, allocation by solving eq. (cam) at the measured fold angles. Not the project's controller:
just enough to push the vehicle through a gap the way a pilot would.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from squeeze_onboard.model import VehicleParams, allocation_matrix, mass_properties
from squeeze_onboard.model.rotations import quat_to_rotation, vee
from squeeze_onboard.sim import SimState

POSITION_KP_1_S2 = 6.0
POSITION_KD_1_S = 4.5
ACCEL_LIMIT_M_S2 = 3.0
ATTITUDE_KR_1_S2 = 80.0
ATTITUDE_KW_1_S = 14.0
YAW_GAIN_SCALE = 0.3  # soft yaw: contacts may turn the vehicle, as in the paper


@dataclass
class SimpleFlightController:
    vehicle: VehicleParams
    gravity_m_s2: float = 9.81

    def motors(self, state: SimState, position_sp_ned_m: np.ndarray, velocity_sp_ned_m_s: np.ndarray,
               yaw_sp_rad: float = 0.0) -> np.ndarray:
        vp = self.vehicle
        mt = vp.total_mass_kg
        acc = POSITION_KP_1_S2 * (position_sp_ned_m - state.position_ned_m)
        acc += POSITION_KD_1_S * (velocity_sp_ned_m_s - state.velocity_ned_m_s)
        horiz = np.hypot(acc[0], acc[1])
        if horiz > ACCEL_LIMIT_M_S2:
            acc[:2] *= ACCEL_LIMIT_M_S2 / horiz
        force = mt * (self.gravity_m_s2 * np.array([0.0, 0.0, 1.0]) - acc)  # = T b3
        R = quat_to_rotation(state.quat_wxyz)
        thrust = float(force @ R[:, 2])
        b3d = force / np.linalg.norm(force)
        b1c = np.array([np.cos(yaw_sp_rad), np.sin(yaw_sp_rad), 0.0])
        b2d = np.cross(b3d, b1c)
        b2d /= np.linalg.norm(b2d)
        Rd = np.column_stack([np.cross(b2d, b3d), b2d, b3d])
        e_r = 0.5 * vee(Rd.T @ R - R.T @ Rd)
        e_r[2] *= YAW_GAIN_SCALE
        w = state.omega_frd_rad_s
        b1, b2 = state.beta_rad
        J = mass_properties(vp, b1, b2).inertia_kg_m2
        tau = J @ (-ATTITUDE_KR_1_S2 * e_r - ATTITUDE_KW_1_S * w) + np.cross(w, J @ w)
        # thrust along -b3: the wrench rows of eq. (cam) are (f, tau1, tau2, tau3) with f = T
        cam = allocation_matrix(vp, b1, b2)
        f = np.linalg.solve(cam, np.array([thrust, *tau]))
        return np.clip(f, vp.motor_thrust_min_n, vp.motor_thrust_max_n)
