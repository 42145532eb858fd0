"""Independent mechanics of the lumped model, computed from a SimState (not from the simulator's code).

Each body is a point mass (motors; the arm tips) or the centre sphere; positions come from
``model.mass_properties`` and velocities from the state's rates, so these checks share nothing with
the simulator's inner loop but the model library.
"""

from __future__ import annotations

import numpy as np

from squeeze_onboard.model import VehicleParams, mass_properties
from squeeze_onboard.model.rotations import quat_to_rotation
from squeeze_onboard.sim import SimState


def _bodies(vp: VehicleParams, state: SimState) -> tuple[list[float], np.ndarray, np.ndarray]:
    """Masses, positions relative to the CG (body) and their velocities relative to the body frame."""
    b1, b2 = state.beta_rad
    bd1, bd2 = state.beta_rate_rad_s
    props = mass_properties(vp, b1, b2)
    l = vp.arm_length_m
    q_dot = np.zeros((4, 3))
    q_dot[1] = l * bd1 * np.array([np.sin(b1), -np.cos(b1), 0.0])
    q_dot[3] = l * bd2 * np.array([np.sin(b2), np.cos(b2), 0.0])
    cg_dot = vp.arm_mass_kg * q_dot.sum(axis=0) / vp.total_mass_kg
    masses = [vp.center_mass_kg] + [vp.arm_mass_kg] * 4
    rho = np.vstack([-props.cg_m, props.rotor_positions_cg_m])
    rho_dot = np.vstack([-cg_dot, q_dot - cg_dot])
    return masses, rho, rho_dot


def angular_momentum_ned(vp: VehicleParams, state: SimState) -> np.ndarray:
    """Total angular momentum about the CG, NED [kg m^2/s]."""
    masses, rho, rho_dot = _bodies(vp, state)
    w = state.omega_frd_rad_s
    sphere = 0.4 * vp.center_mass_kg * (vp.center_diameter_m / 2) ** 2
    h = sphere * w
    for mk, r, rd in zip(masses, rho, rho_dot, strict=True):
        h = h + mk * np.cross(r, np.cross(w, r) + rd)
    return quat_to_rotation(state.quat_wxyz) @ h


def kinetic_energy_j(vp: VehicleParams, state: SimState) -> float:
    masses, rho, rho_dot = _bodies(vp, state)
    w = state.omega_frd_rad_s
    sphere = 0.4 * vp.center_mass_kg * (vp.center_diameter_m / 2) ** 2
    e = 0.5 * vp.total_mass_kg * float(state.velocity_ned_m_s @ state.velocity_ned_m_s)
    e += 0.5 * sphere * float(w @ w)
    for mk, r, rd in zip(masses, rho, rho_dot, strict=True):
        u = np.cross(w, r) + rd
        e += 0.5 * mk * float(u @ u)
    return e


def spring_energy_j(vp: VehicleParams, state: SimState) -> float:
    d = np.asarray(state.beta_rad) - vp.spring_rest_rad
    return 0.5 * vp.spring_stiffness_nm_rad * float(d @ d)
