"""The pure control core of SQUEEZE (numpy + stdlib only; time enters as ``dt_s``).

Public API:

* ``YawAdmittance(m, d, k)``: eq. (admittance). ``reset(psi_rad)`` engages bumplessly (psi_d = psi, rate 0);
  ``update(psi_rad, dt_s) -> psi_d_rad`` (wrapped to [-pi, pi)); ``set_gains(m, d, k)`` for live reload.
  Whether the admittance is engaged is the app's business: call ``reset`` on engage, stop calling
  ``update`` on disengage.
* ``GeometricAttitudeController(gains)`` (adaptive) or ``GeometricAttitudeController(gains, nominal_J)``
  (the paper's standard controller); ``compute(R, omega_frd_rad_s, R_d, omega_d_rad_s, omega_d_dot_rad_s2,
  inertia_kg_m2, dt_s) -> AttitudeControlResult`` (``.torque_nm``). Pass J(beta) as ``inertia_kg_m2`` for the
  adaptive law, None for the fixed J. eq. (control_tau).
* ``PositionController(gains, mass_kg, max_thrust_n)``; ``update(position_ned_m, velocity_ned_m_s, R,
  position_setpoint_ned_m, b1d, dt_s, velocity_feedforward_ned_m_s=0, acceleration_feedforward_ned_m_s2=0)
  -> PositionControlResult`` (``.thrust_n``, ``.R_d``); ``reset()``.
* ``desired_attitude(b3d, b1d, fallback_b1=None) -> R_d`` (Lee et al. 2010).
* ``ControlParams`` (the ``control`` config section: ``mode``, ``adaptive``, ``admittance``, ``attitude``,
  ``position``), ``AdmittanceParams``, ``AttitudeGains``, ``PositionGains``, ``ConfigWarning``.
* ``yaw_admittance_from_params(params)``, ``heading_vector(psi_rad)``: small conveniences.
"""

from __future__ import annotations

import math

import numpy as np

from squeeze_onboard.control.admittance import YawAdmittance
from squeeze_onboard.control.attitude import (
    AttitudeControlResult,
    GeometricAttitudeController,
    attitude_error,
    desired_attitude,
)
from squeeze_onboard.control.params import (
    AdmittanceParams,
    AttitudeGains,
    ConfigWarning,
    ControlParams,
    PositionGains,
)
from squeeze_onboard.control.position import PositionController, PositionControlResult


def yaw_admittance_from_params(params: AdmittanceParams) -> YawAdmittance:
    return YawAdmittance(params.m_psi_s2, params.d_psi_s, params.k_psi)


def heading_vector(psi_rad: float) -> np.ndarray:
    """b1d for a desired yaw psi [rad] (NED: 0 = north, pi/2 = east)."""
    return np.array([math.cos(psi_rad), math.sin(psi_rad), 0.0])


__all__ = [
    "AdmittanceParams",
    "AttitudeControlResult",
    "AttitudeGains",
    "ConfigWarning",
    "ControlParams",
    "GeometricAttitudeController",
    "PositionControlResult",
    "PositionController",
    "PositionGains",
    "YawAdmittance",
    "attitude_error",
    "desired_attitude",
    "heading_vector",
    "yaw_admittance_from_params",
]
