"""Mass properties and control allocation matrix of SQUEEZE as functions of the fold angles.

Implements the paper's section III-B and III-C:

* eq. (cg): the centre of gravity in the {q1, q2, q3} frame;
* eq. (moi) with Table "Moment of inertia calculation": the inertia tensor about the CG;
* eq. (torque) and eq. (cam): the 4x4 control allocation matrix (CAM) and its determinant.

Geometry (Fig. 4, q frame parallel to body FRD, origin at the geometric centre): motor 1 at (l, 0, 0),
motor 3 at (-l, 0, 0); arm 2 at angle beta1 from the negative q1 axis towards -q2 and arm 4 at beta2
towards +q2, both at height h:  p2 = (-l cos b1, -l sin b1, h),  p4 = (-l cos b2, +l sin b2, h).
beta = pi/2 is unfolded; folding swings arms 2 and 4 back towards motor 3.

Resolution of the paper's typos (see docs/MODEL.md): the tensor is the proper one,
J = J_sphere + M (|c|^2 I - c c^T) + sum_i m (|r_i|^2 I - r_i r_i^T) with r_i = p_i - cg and c = -cg the
sphere's offset from the CG. Its diagonal equals the paper's Table entries term by term. The Table's
off-diagonal rows list *products* of inertia sum m x y (and J_xy omits arm 4's term); the tensor holds
their negatives, with every arm's term included.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.model.params import VehicleParams

FloatArray = NDArray[np.float64]

# (-1)^i of eq. (torque): motors 1 and 3 give -c_tau per newton, motors 2 and 4 give +c_tau.
ROTOR_YAW_SIGNS = np.array([-1.0, 1.0, -1.0, 1.0])


@dataclass(frozen=True, slots=True)
class MassProperties:
    """Mass properties at one fold configuration. Frame: q (FRD axes), positions in metres."""

    beta1_rad: float
    beta2_rad: float
    total_mass_kg: float
    cg_m: FloatArray  # (3,) CG in the q frame (paper eq. cg; note the paper lists it as (cg_y, cg_x, cg_z))
    inertia_kg_m2: FloatArray  # (3, 3) inertia tensor about the CG, FRD axes
    rotor_positions_q_m: FloatArray  # (4, 3) motor positions in the q frame
    rotor_positions_cg_m: FloatArray  # (4, 3) motor positions relative to the CG (FRD), as PX4's CA_ROTOR*_P*


def rotor_positions_q(params: VehicleParams, beta1_rad: float, beta2_rad: float) -> FloatArray:
    """Motor positions p_1..p_4 in the q frame, shape (4, 3) [m] (Fig. 4)."""
    l, h = params.arm_length_m, params.arm_height_m
    return np.array(
        [
            [l, 0.0, 0.0],
            [-l * np.cos(beta1_rad), -l * np.sin(beta1_rad), h],
            [-l, 0.0, 0.0],
            [-l * np.cos(beta2_rad), l * np.sin(beta2_rad), h],
        ]
    )


def _point_inertia(mass_kg: float, r_m: FloatArray) -> FloatArray:
    """m (|r|^2 I - r r^T): a point mass's inertia tensor about the origin of r."""
    return mass_kg * (float(r_m @ r_m) * np.eye(3) - np.outer(r_m, r_m))


def mass_properties(params: VehicleParams, beta1_rad: float, beta2_rad: float) -> MassProperties:
    """CG (eq. cg), inertia about the CG (eq. moi) and rotor positions for fold angles beta1, beta2 [rad]."""
    positions = rotor_positions_q(params, beta1_rad, beta2_rad)
    total = params.total_mass_kg
    # eq. (cg): cg = C * sum p_i with C = m / (M + 4 m); the sphere sits at the origin.
    cg = params.arm_mass_kg * positions.sum(axis=0) / total
    radius = params.center_diameter_m / 2.0
    inertia = 0.4 * params.center_mass_kg * radius**2 * np.eye(3)
    inertia += _point_inertia(params.center_mass_kg, -cg)
    rel = positions - cg
    for r in rel:
        inertia += _point_inertia(params.arm_mass_kg, r)
    inertia = 0.5 * (inertia + inertia.T)
    for arr in (cg, inertia, positions, rel):
        arr.setflags(write=False)
    return MassProperties(
        beta1_rad=float(beta1_rad),
        beta2_rad=float(beta2_rad),
        total_mass_kg=total,
        cg_m=cg,
        inertia_kg_m2=inertia,
        rotor_positions_q_m=positions,
        rotor_positions_cg_m=rel,
    )


def arm_polar_from_cg(rotor_positions_cg_m: FloatArray) -> tuple[FloatArray, FloatArray]:
    """(r_i, gamma_i) of eq. (torque) from rotor positions relative to the CG.

    The paper's rows tau1 = sum f_i r_i sin(gamma_i) and tau2 = -sum f_i r_i cos(gamma_i) are the
    moments about b1 and b2 of thrusts along -b3 exactly when (x_i, y_i) = -r_i (cos gamma_i, sin gamma_i),
    so gamma_i = atan2(-y_i, -x_i). (The paper calls tau1, tau2 "pitch, roll"; they are about b1 and b2.)
    """
    x = rotor_positions_cg_m[:, 0]
    y = rotor_positions_cg_m[:, 1]
    return np.hypot(x, y), np.arctan2(-y, -x)


def allocation_matrix(params: VehicleParams, beta1_rad: float, beta2_rad: float) -> FloatArray:
    """The 4x4 CAM of eq. (cam): rows (f, tau1, tau2, tau3), columns motors 1..4, arms measured from the CG."""
    props = mass_properties(params, beta1_rad, beta2_rad)
    return allocation_matrix_from_positions(props.rotor_positions_cg_m, params.yaw_moment_coeff_m)


def allocation_matrix_from_positions(rotor_positions_cg_m: FloatArray, yaw_moment_coeff_m: float) -> FloatArray:
    """CAM of eq. (cam) from rotor positions relative to the CG (FRD) [m] and c_tau [m]."""
    r, gamma = arm_polar_from_cg(rotor_positions_cg_m)
    cam = np.vstack(
        [
            np.ones(4),
            r * np.sin(gamma),
            -r * np.cos(gamma),
            ROTOR_YAW_SIGNS * yaw_moment_coeff_m,
        ]
    )
    cam.setflags(write=False)
    return cam


def cam_determinant_closed_form(r: FloatArray, gamma: FloatArray, yaw_moment_coeff_m: float) -> float:
    """Closed form of det(CAM) for eq. (cam), with the paper's sign typo corrected.

    det = 2 c_tau (r1 r2 sin(g2 - g1) + r1 r4 sin(g1 - g4) + r2 r3 sin(g3 - g2) + r3 r4 sin(g4 - g3)).
    The paper prints sin(g1 - g2) in the first term; expanding the 4x4 determinant gives sin(g2 - g1),
    and only the corrected form vanishes when arms 2, 3 and 4 coincide, as the paper states it must.
    """
    r1, r2, r3, r4 = r
    g1, g2, g3, g4 = gamma
    return float(
        2.0
        * yaw_moment_coeff_m
        * (
            r1 * r2 * np.sin(g2 - g1)
            + r1 * r4 * np.sin(g1 - g4)
            + r2 * r3 * np.sin(g3 - g2)
            + r3 * r4 * np.sin(g4 - g3)
        )
    )
