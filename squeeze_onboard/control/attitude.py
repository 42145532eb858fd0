"""Adaptive geometric attitude control of paper section IV-A, eq. (control_tau), after Lee et al. (2010).

    e_R     = 1/2 (R_d^T R - R^T R_d)^vee
    e_Omega = Omega - R^T R_d Omega_d
    zeta_d  = -hat(Omega) R^T R_d Omega_d + R^T R_d Omega_d'
    tau     = J (-k_R e_R - k_Omega e_Omega - k_Omega_d e_Omega' + zeta_d) + Omega x J Omega

The gains multiply angular accelerations, so the same gains fit every J. The "adaptive" controller is handed
J(beta1(t), beta2(t)) each step; the paper's "standard" controller is the same law with a fixed nominal J.
k_Omega_d defaults to 0 as in the paper's flights (the derivative of e_Omega is a numerical difference).

Near 180 deg of attitude error e_R shrinks like sin(angle) and vanishes at exactly 180 deg, an unstable
equilibrium of this law (Lee et al. 2010 note it); nothing divides by |e_R|, so the output stays finite
and any perturbation leaves that point. The tests fly it out of 179.9 deg.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.control.params import AttitudeGains
from squeeze_onboard.model.rotations import cross3

FloatArray = NDArray[np.float64]


def _error_from_relative(E: FloatArray) -> tuple[FloatArray, float]:
    e = E.tolist()
    e_r = np.array((0.5 * (e[2][1] - e[1][2]), 0.5 * (e[0][2] - e[2][0]), 0.5 * (e[1][0] - e[0][1])))
    cos_angle = 0.5 * (e[0][0] + e[1][1] + e[2][2] - 1.0)
    return e_r, math.acos(min(1.0, max(-1.0, cos_angle)))


def attitude_error(R: FloatArray, R_d: FloatArray) -> tuple[FloatArray, float]:
    """(e_R, angle): the error vector of eq. (control_tau) and the rotation angle of R_d^T R [rad]."""
    return _error_from_relative(R_d.T @ R)


@dataclass(frozen=True, slots=True)
class AttitudeControlResult:
    """One step of eq. (control_tau). Vectors are body FRD."""

    torque_nm: FloatArray  # (3,) tau
    e_r: FloatArray  # (3,) e_R [1]
    e_omega_rad_s: FloatArray  # (3,) e_Omega
    error_angle_rad: float  # angle of R_d^T R, 0..pi


class GeometricAttitudeController:
    """Torque from eq. (control_tau).

    ``GeometricAttitudeController(gains)`` is the adaptive controller: pass J(beta) to every ``compute``.
    ``GeometricAttitudeController(gains, nominal_inertia_kg_m2)`` is the paper's standard controller: its J
    is fixed and ``compute(..., inertia_kg_m2=None, ...)`` uses it (a J passed anyway overrides it).
    """

    __slots__ = ("_e_omega_prev", "_fixed_inertia", "_k_omega", "_k_omega_d", "_k_r")

    def __init__(self, gains: AttitudeGains, nominal_inertia_kg_m2: FloatArray | None = None) -> None:
        self._k_r = np.array(gains.k_r_1_s2, dtype=float)
        self._k_omega = np.array(gains.k_omega_1_s, dtype=float)
        self._k_omega_d = float(gains.k_omega_d)
        self._fixed_inertia: FloatArray | None = None
        if nominal_inertia_kg_m2 is not None:
            inertia = np.array(nominal_inertia_kg_m2, dtype=float)
            _check_inertia(inertia)
            inertia.setflags(write=False)
            self._fixed_inertia = inertia
        self._e_omega_prev: FloatArray | None = None

    @property
    def adaptive(self) -> bool:
        return self._fixed_inertia is None

    def reset(self) -> None:
        """Forget the previous e_Omega (used only by the k_Omega_d term)."""
        self._e_omega_prev = None

    def compute(
        self,
        R: FloatArray,
        omega_frd_rad_s: FloatArray,
        R_d: FloatArray,
        omega_d_rad_s: FloatArray,
        omega_d_dot_rad_s2: FloatArray,
        inertia_kg_m2: FloatArray | None,
        dt_s: float,
    ) -> AttitudeControlResult:
        """Torque [N m] for R (body to NED), rates Omega [rad/s, FRD], reference R_d, Omega_d, Omega_d'.

        ``inertia_kg_m2`` is J(beta) about the CG (3x3, FRD) for the adaptive controller, or None to use the
        fixed nominal J. ``dt_s`` (> 0) is the time since the previous call, used by the k_Omega_d term.
        """
        J = inertia_kg_m2 if inertia_kg_m2 is not None else self._fixed_inertia
        if J is None:
            raise ValueError("adaptive GeometricAttitudeController needs inertia_kg_m2 on every compute()")
        omega = np.asarray(omega_frd_rad_s, dtype=float)
        E = R_d.T @ R
        e_r, angle = _error_from_relative(E)
        rel = E.T  # R^T R_d
        omega_d_body = rel @ omega_d_rad_s
        e_omega = omega - omega_d_body
        zeta_d = rel @ omega_d_dot_rad_s2 - cross3(omega, omega_d_body)
        acc = zeta_d - self._k_r * e_r - self._k_omega * e_omega
        if self._k_omega_d != 0.0:
            if self._e_omega_prev is not None and dt_s > 0.0:
                acc = acc - self._k_omega_d * (e_omega - self._e_omega_prev) / dt_s
            self._e_omega_prev = e_omega
        torque = J @ acc + cross3(omega, J @ omega)
        return AttitudeControlResult(torque_nm=torque, e_r=e_r, e_omega_rad_s=e_omega, error_angle_rad=angle)


def _check_inertia(J: FloatArray) -> None:
    if J.shape != (3, 3) or not np.all(np.isfinite(J)):
        raise ValueError(f"inertia must be a finite 3x3 matrix, got shape {J.shape}")
    if not np.allclose(J, J.T, atol=1e-12) or float(np.linalg.eigvalsh(J).min()) <= 0.0:
        raise ValueError("inertia must be symmetric positive definite")


def desired_attitude(
    b3d: FloatArray, b1d: FloatArray, fallback_b1: FloatArray | None = None
) -> FloatArray:
    """R_d = [b2d x b3d, b2d, b3d] with b2d = (b3d x b1d)/|.| (Lee et al. 2010, section IV).

    ``b3d`` is the desired body z (down) axis in NED, -thrust direction; ``b1d`` the desired heading
    direction. When b1d is (nearly) parallel to b3d the heading is undefined: ``fallback_b1`` (e.g. the
    current body x axis) is used, then whichever world axis is most perpendicular, so R_d is always a
    rotation.
    """
    b3 = np.asarray(b3d, dtype=float)
    n3 = math.sqrt(float(b3 @ b3))
    if not math.isfinite(n3) or n3 < 1e-9:
        raise ValueError(f"b3d must be a finite non-zero vector, got {b3d!r}")
    b3 = b3 / n3
    candidates = [np.asarray(b1d, dtype=float)]
    if fallback_b1 is not None:
        candidates.append(np.asarray(fallback_b1, dtype=float))
    candidates.append(np.eye(3)[int(np.argmin(np.abs(b3)))])
    for b1 in candidates:
        b2 = cross3(b3, b1)
        n2 = math.sqrt(float(b2 @ b2))
        # 1e-6 of sin(angle): below it, rounding decides the heading.
        if math.isfinite(n2) and n2 > 1e-6 * max(1.0, math.sqrt(float(b1 @ b1))):
            b2 = b2 / n2
            return np.column_stack((cross3(b2, b3), b2, b3))
    raise AssertionError("unreachable: the world axis least aligned with b3d is never parallel to it")
