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

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.model.params import VehicleParams

FloatArray = NDArray[np.float64]

# (-1)^i of eq. (torque): motors 1 and 3 give -c_tau per newton, motors 2 and 4 give +c_tau.
ROTOR_YAW_SIGNS_T = (-1.0, 1.0, -1.0, 1.0)
ROTOR_YAW_SIGNS = np.array(ROTOR_YAW_SIGNS_T)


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


def _rotor_positions(l: float, h: float, beta1_rad: float, beta2_rad: float) -> tuple[tuple[float, ...], ...]:
    return (
        (l, 0.0, 0.0),
        (-l * math.cos(beta1_rad), -l * math.sin(beta1_rad), h),
        (-l, 0.0, 0.0),
        (-l * math.cos(beta2_rad), l * math.sin(beta2_rad), h),
    )


def rotor_positions_q(params: VehicleParams, beta1_rad: float, beta2_rad: float) -> FloatArray:
    """Motor positions p_1..p_4 in the q frame, shape (4, 3) [m] (Fig. 4)."""
    return np.array(_rotor_positions(params.arm_length_m, params.arm_height_m, beta1_rad, beta2_rad))


def mass_properties(params: VehicleParams, beta1_rad: float, beta2_rad: float) -> MassProperties:
    """CG (eq. cg), inertia about the CG (eq. moi) and rotor positions for fold angles beta1, beta2 [rad]."""
    # Scalar arithmetic on purpose: this runs every control step and numpy's per-call cost on 3-vectors
    # would dominate (tools/bench_step.py).
    l, h = params.arm_length_m, params.arm_height_m
    M, m = params.center_mass_kg, params.arm_mass_kg
    total = M + 4.0 * m
    pos = _rotor_positions(l, h, beta1_rad, beta2_rad)
    # eq. (cg): cg = C * sum p_i with C = m / (M + 4 m), i.e. (-C l (cos b1 + cos b2), -C l (sin b1 - sin b2),
    # 2 C h); the sphere sits at the origin.
    C = m / total
    (x1, y1, z1), (x2, y2, z2), (x3, y3, z3), (x4, y4, z4) = pos
    cx, cy, cz = C * (x1 + x2 + x3 + x4), C * (y1 + y2 + y3 + y4), C * (z1 + z2 + z3 + z4)
    rel = (
        (x1 - cx, y1 - cy, z1 - cz),
        (x2 - cx, y2 - cy, z2 - cz),
        (x3 - cx, y3 - cy, z3 - cz),
        (x4 - cx, y4 - cy, z4 - cz),
    )
    sxx = syy = szz = sxy = sxz = syz = 0.0
    for rx, ry, rz in rel:
        sxx += rx * rx
        syy += ry * ry
        szz += rz * rz
        sxy += rx * ry
        sxz += rx * rz
        syz += ry * rz
    # Sphere about its centre (2/5 M R^2, R = D/2), parallel axis to the CG (its offset is -cg), then the
    # four point masses: J = sum m (|r|^2 I - r r^T).
    sphere = 0.4 * M * (0.5 * params.center_diameter_m) ** 2
    jxx = sphere + M * (cy * cy + cz * cz) + m * (syy + szz)
    jyy = sphere + M * (cx * cx + cz * cz) + m * (sxx + szz)
    jzz = sphere + M * (cx * cx + cy * cy) + m * (sxx + syy)
    jxy = -M * cx * cy - m * sxy
    jxz = -M * cx * cz - m * sxz
    jyz = -M * cy * cz - m * syz
    cg = np.array((cx, cy, cz))
    inertia = np.array(((jxx, jxy, jxz), (jxy, jyy, jyz), (jxz, jyz, jzz)))
    positions = np.array(pos)
    rel_arr = np.array(rel)
    for arr in (cg, inertia, positions, rel_arr):
        arr.setflags(write=False)
    return MassProperties(
        beta1_rad=float(beta1_rad),
        beta2_rad=float(beta2_rad),
        total_mass_kg=total,
        cg_m=cg,
        inertia_kg_m2=inertia,
        rotor_positions_q_m=positions,
        rotor_positions_cg_m=rel_arr,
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
    """The 4x4 CAM of eq. (cam): rows (f, tau1, tau2, tau3), columns motors 1..4, arms from the CG."""
    props = mass_properties(params, beta1_rad, beta2_rad)
    return allocation_matrix_from_positions(props.rotor_positions_cg_m, params.yaw_moment_coeff_m)


def allocation_matrix_from_positions(
    rotor_positions_cg_m: FloatArray, yaw_moment_coeff_m: float
) -> FloatArray:
    """CAM of eq. (cam) from rotor positions relative to the CG (FRD) [m] and c_tau [m].

    With gamma_i = atan2(-y_i, -x_i) (``arm_polar_from_cg``) the paper's entries r sin(gamma) and
    -r cos(gamma) are exactly -y_i and x_i, the moments of a unit thrust along -b3; no trigonometry needed.
    """
    xs, ys = rotor_positions_cg_m[:, 0].tolist(), rotor_positions_cg_m[:, 1].tolist()
    c = yaw_moment_coeff_m
    cam = np.array(
        (
            (1.0, 1.0, 1.0, 1.0),
            (-ys[0], -ys[1], -ys[2], -ys[3]),
            tuple(xs),
            tuple(sign * c for sign in ROTOR_YAW_SIGNS_T),
        )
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


def entrance_centring_limit_m(params: VehicleParams, opening_width_m: float) -> float | None:
    """Largest lateral offset [m] from an opening's centre line at which both arms still fold inwards.

    The guard ring of an unfolded arm has its centre at +-l from the hinges (Fig. 4, beta = 90 deg). Met
    centred, each ring touches its wall end outside its centre, so the contact pushes the arm back and
    slightly inwards on both sides. Once the offset exceeds w/2 - l, the near side's ring centre is behind
    its wall end (pushed straight back: that arm folds fully yet still overlaps the wall), while the far
    side's ring meets its corner nearer its rim, is pushed further towards the near wall and slips into
    the opening unfolded: the entrance wedge of docs/SIMULATOR.md. Geometry only: no friction, no yaw.

    None when the formula does not apply: an opening narrower than 2 l (both ring centres are behind
    the wall ends even when centred) or wider than the unfolded frame (nothing to fold).
    """
    half_width = opening_width_m / 2.0
    if half_width < params.arm_length_m or opening_width_m >= params.full_width_m:
        return None
    return half_width - params.arm_length_m


@dataclass(frozen=True, slots=True)
class EntranceGeometry:
    """The lengths of the contact strategy's fold centring (runtime/mission.py), all from the vehicle."""

    side_lead_m: float  # (W_u - W_f) / 2: off an opening's centre by this, a frame touches with one arm only
    depth_m: float  # l cos(beta_f) + r: this far past the first fold the folded guards are past the wall ends
    max_shift_m: float  # r = W_u / 2 - l: the line walks at most a guard radius beside the leg
    clear_m: float  # W_u: open this far along the leg, the next fold is another obstacle's


def entrance_geometry(params: VehicleParams) -> EntranceGeometry:
    """The fold centring's lengths for this vehicle (docs/APP.md, "The contact strategy").

    * side_lead: the frame can stand off an opening's centre by at most half its fold range, (W_u - W_f)/2,
      with one arm folded to its stop and the other open on its wall end: the centring walks the line at
      most this far beside the vehicle;
    * depth: a folded arm's guard reaches l cos(beta_f) + r behind the hinge; once the frame is that far past
      where its arms first folded, both guards are past the wall ends and the opening's walls guide it;
    * max_shift: a wall end met farther than a guard radius r beside the line is met by the nose guard's
      side: the line never walks farther than r from the leg;
    * clear: a frame whose arms have been open for its whole unfolded length W_u is clear of the obstacle.
    """
    r, l = params.guard_radius_m, params.arm_length_m
    return EntranceGeometry(
        side_lead_m=(params.full_width_m - params.folded_width_m) / 2.0,
        depth_m=l * math.cos(params.beta_folded_rad) + r,
        max_shift_m=r,
        clear_m=params.full_width_m,
    )
