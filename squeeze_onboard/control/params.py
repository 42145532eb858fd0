"""Configuration of the control stack: the ``control`` section of config/squeeze.yaml.

Attitude gains are in the paper's J-normalised form of eq. (control_tau), tau = J(-k_R e_R - k_Omega e_Omega
...) + Omega x J Omega, so they are angular-acceleration gains [1/s^2], [1/s] that do not change when J
does. The admittance defaults are the paper's (section V-A). Values the paper does not give carry a
one-line rationale.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field
from typing import Literal

from squeeze_onboard.settings.loader import field_spec

Vec3 = tuple[float, float, float]

# Relative tolerance on D^2 = 4 M K for "critically damped" (the issue asks for 1 %).
CRITICAL_DAMPING_REL_TOL = 0.01


class ConfigWarning(UserWarning):
    """A config value is legal but probably not what was meant (e.g. a not critically damped admittance)."""


@dataclass(frozen=True, slots=True)
class AdmittanceParams:
    """Gains of eq. (admittance), M psi_d'' + D psi_d' + K psi_d = K psi (see control/admittance.py)."""

    m_psi_s2: float = field_spec(0.01, unit="s^2", min=0.0, min_exclusive=True, live=True,
                                 doc="M_psi, virtual inertia of the yaw set-point (paper V-A)")
    d_psi_s: float = field_spec(0.2, unit="s", min=0.0, live=True,
                                doc="D_psi, virtual damping (paper V-A); 2 sqrt(M K) is critical")
    k_psi: float = field_spec(1.0, unit="1", min=0.0, min_exclusive=True, live=True,
                              doc="K_psi, virtual stiffness (paper V-A)")

    @property
    def damping_ratio(self) -> float:
        return self.d_psi_s / (2.0 * math.sqrt(self.m_psi_s2 * self.k_psi))


@dataclass(frozen=True, slots=True)
class AttitudeGains:
    """Gains of eq. (control_tau), per body axis (FRD x, y, z), as angular accelerations per unit error."""

    k_r_1_s2: Vec3 = field_spec(  # noqa: RUF009 - field_spec returns a dataclasses.field
        (150.0, 150.0, 20.0), unit="1/s^2", min=0.0, min_exclusive=True,
                                doc="k_R: roll/pitch natural frequency ~12 rad/s, well inside motor lag "
                                    "1/0.03 s; yaw ~4.5 rad/s because c_tau makes yaw torque scarce")
    k_omega_1_s: Vec3 = field_spec(  # noqa: RUF009
        (20.0, 20.0, 8.0), unit="1/s", min=0.0, min_exclusive=True,
                                   doc="k_Omega: damping ratio ~0.8 on roll/pitch, ~0.9 on yaw")
    k_omega_d: float = field_spec(0.0, unit="1", min=0.0,
                                  doc="k_Omega_d on d(e_Omega)/dt; the paper drops it in flight (noisy)")


@dataclass(frozen=True, slots=True)
class PositionGains:
    """P-PID position loop (position P to a velocity set-point, velocity PID to an acceleration)."""

    position_p_xy_1_s: float = field_spec(1.0, unit="1/s", min=0.0,
                                          doc="PX4's MPC_XY_P is 0.95; 1 s time constant to the set-point")
    position_p_z_1_s: float = field_spec(1.0, unit="1/s", min=0.0, doc="as PX4's MPC_Z_P")
    velocity_p_xy_1_s: float = field_spec(2.0, unit="1/s", min=0.0, doc="PX4's MPC_XY_VEL_P_ACC is 1.8")
    velocity_i_xy_1_s2: float = field_spec(0.5, unit="1/s^2", min=0.0, doc="PX4's MPC_XY_VEL_I_ACC is 0.4")
    velocity_d_xy: float = field_spec(0.1, unit="1", min=0.0,
                                      doc="on the measured acceleration; small: velocity is noisy")
    velocity_p_z_1_s: float = field_spec(4.0, unit="1/s", min=0.0, doc="PX4's MPC_Z_VEL_P_ACC")
    velocity_i_z_1_s2: float = field_spec(2.0, unit="1/s^2", min=0.0,
                                          doc="PX4's MPC_Z_VEL_I_ACC: learns the hover thrust")
    velocity_d_z: float = field_spec(0.0, unit="1", min=0.0, doc="PX4's MPC_Z_VEL_D_ACC")
    max_speed_xy_m_s: float = field_spec(2.0, unit="m/s", min=0.0, min_exclusive=True,
                                         doc="indoor arena: 2 m/s crosses a 5 m room in a few seconds")
    max_speed_z_m_s: float = field_spec(1.0, unit="m/s", min=0.0, min_exclusive=True,
                                        doc="gentle vertical speed near the floor and the ceiling")
    integrator_limit_xy_m_s2: float = field_spec(3.0, unit="m/s^2", min=0.0,
                                                 doc="anti-windup bound; 3 m/s^2 = 17 deg of tilt, room for "
                                                     "a folded CG shift")
    integrator_limit_z_m_s2: float = field_spec(4.0, unit="m/s^2", min=0.0,
                                                doc="anti-windup bound: +-40 % of the hover thrust")
    max_tilt_rad: float = field_spec(math.radians(35.0), unit="rad", degrees=True, min=1.0, max=80.0,
                                     doc="tilt of the desired thrust from vertical; PX4's MPC_TILTMAX_AIR=45")
    min_thrust_fraction: float = field_spec(0.1, unit="1", min=0.0, max=1.0,
                                            doc="lowest total thrust as a fraction of m_t g: keeps the "
                                                "props loaded so the attitude loop keeps authority")


@dataclass(frozen=True, slots=True)
class ControlParams:
    """The ``control`` section: which control path the app runs, and every gain of the pure core."""

    mode: Literal["px4", "attitude", "squeeze-firmware"] = field_spec(
        "px4", doc="px4: position set-points to stock PX4; attitude: R_d + thrust; squeeze-firmware: "
                   "torque + thrust to a firmware running eq. (control_tau)")
    adaptive: bool = field_spec(True, doc="J(beta) and the CAM follow the fold angles (False: the paper's "
                                          "standard controller with the unfolded J)")
    admittance: AdmittanceParams = field(default_factory=AdmittanceParams)
    attitude: AttitudeGains = field(default_factory=AttitudeGains)
    position: PositionGains = field(default_factory=PositionGains)

    def __post_init__(self) -> None:
        a = self.admittance
        critical = 4.0 * a.m_psi_s2 * a.k_psi
        if abs(a.d_psi_s**2 - critical) > CRITICAL_DAMPING_REL_TOL * critical:
            warnings.warn(
                f"control.admittance is not critically damped: D^2 = {a.d_psi_s**2:.6g} but 4 M K = "
                f"{critical:.6g} (damping ratio {a.damping_ratio:.3f}); the paper asks for critical damping "
                f"(d_psi_s = {2.0 * math.sqrt(a.m_psi_s2 * a.k_psi):.6g} s)",
                ConfigWarning,
                stacklevel=3,
            )
