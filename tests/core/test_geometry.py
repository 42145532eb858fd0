"""Mass properties (eq. cg, eq. moi, Table moi_calc, Table moi) and the CAM (eq. torque, eq. cam)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from squeeze_onboard.model import (
    VehicleParams,
    allocation_matrix,
    allocation_matrix_from_positions,
    arm_polar_from_cg,
    cam_determinant_closed_form,
    entrance_centring_limit_m,
    mass_properties,
)

P = VehicleParams()
BETA = st.floats(min_value=P.beta_folded_rad, max_value=P.beta_unfolded_rad)
# Any angle, for the identities that hold beyond the mechanical stops too.
ANY_BETA = st.floats(min_value=0.0, max_value=math.pi)


def _table_moi_calc(beta1: float, beta2: float, p: VehicleParams = P) -> dict[str, float]:
    """The paper's Table moi_calc typed in literally (R = D/2), cg from eq. (cg)."""
    M, m, l, h = p.center_mass_kg, p.arm_mass_kg, p.arm_length_m, p.arm_height_m
    R = p.center_diameter_m / 2
    C = m / (M + 4 * m)
    cg_y = -C * l * (math.sin(beta1) - math.sin(beta2))
    cg_x = -C * l * (math.cos(beta1) + math.cos(beta2))
    cg_z = 2 * C * h
    s1, c1, s2, c2 = math.sin(beta1), math.cos(beta1), math.sin(beta2), math.cos(beta2)
    sphere = 2 / 5 * M * R**2
    jxx = (sphere + M * (cg_y**2 + cg_z**2) + 2 * m * (cg_y**2 + cg_z**2)
           + m * ((-l * s1 - cg_y) ** 2 + (h - cg_z) ** 2) + m * ((l * s2 - cg_y) ** 2 + (h - cg_z) ** 2))
    jyy = (sphere + M * (cg_x**2 + cg_z**2)
           + m * ((l - cg_x) ** 2 + cg_z**2) + m * ((-l - cg_x) ** 2 + cg_z**2)
           + m * ((-l * c1 - cg_x) ** 2 + (h - cg_z) ** 2) + m * ((-l * c2 - cg_x) ** 2 + (h - cg_z) ** 2))
    jzz = (sphere + M * (cg_x**2 + cg_y**2)
           + m * (cg_y**2 + (l - cg_x) ** 2) + m * (cg_y**2 + (-l - cg_x) ** 2)
           + m * ((-l * s1 - cg_y) ** 2 + (-l * c1 - cg_x) ** 2)
           + m * ((l * s2 - cg_y) ** 2 + (-l * c2 - cg_x) ** 2))
    # Products of inertia as printed, plus the arm-4 term the printed J_xy omits.
    pxy = (M * cg_y * cg_x - m * cg_y * (l - cg_x) - m * cg_y * (-l - cg_x)
           + m * (-l * s1 - cg_y) * (-l * c1 - cg_x) + m * (l * s2 - cg_y) * (-l * c2 - cg_x))
    pyz = (M * cg_y * cg_z + 2 * m * cg_y * cg_z + m * (-l * s1 - cg_y) * (h - cg_z)
           + m * (l * s2 - cg_y) * (h - cg_z))
    pzx = (M * cg_x * cg_z - m * (l - cg_x) * cg_z - m * (-l - cg_x) * cg_z
           + m * (-l * c1 - cg_x) * (h - cg_z) + m * (-l * c2 - cg_x) * (h - cg_z))
    return {"xx": jxx, "yy": jyy, "zz": jzz, "pxy": pxy, "pyz": pyz, "pzx": pzx,
            "cg_x": cg_x, "cg_y": cg_y, "cg_z": cg_z}


@settings(max_examples=200, deadline=None)
@given(ANY_BETA, ANY_BETA)
def test_inertia_equals_the_papers_table_term_by_term(beta1: float, beta2: float) -> None:
    table = _table_moi_calc(beta1, beta2)
    props = mass_properties(P, beta1, beta2)
    J = props.inertia_kg_m2
    np.testing.assert_allclose(props.cg_m, [table["cg_x"], table["cg_y"], table["cg_z"]], atol=1e-15)
    assert J[0, 0] == pytest.approx(table["xx"], abs=1e-15)
    assert J[1, 1] == pytest.approx(table["yy"], abs=1e-15)
    assert J[2, 2] == pytest.approx(table["zz"], abs=1e-15)
    # The tensor holds the negated products of inertia (the Table lists the products themselves).
    assert J[0, 1] == pytest.approx(-table["pxy"], abs=1e-15)
    assert J[1, 2] == pytest.approx(-table["pyz"], abs=1e-15)
    assert J[0, 2] == pytest.approx(-table["pzx"], abs=1e-15)


# Table "Validation of moment of inertia formulation", lumped-model diagonal (printed to 4 decimals).
PAPER_MOI_DIAGONAL = {
    (90.0, 90.0): (0.0037, 0.0037, 0.0067),
    (45.0, 45.0): (0.0023, 0.0050, 0.0062),
    (60.0, 30.0): (0.0022, 0.0050, 0.0062),
}
# The printed numbers are not reproducible to rounding by any lumped (R, h) (docs/MODEL.md); they agree
# with the Table's own formulas to this bound.
PAPER_MOI_TOLERANCE_KG_M2 = 2e-4


@pytest.mark.parametrize(("betas_deg", "diagonal"), sorted(PAPER_MOI_DIAGONAL.items()))
def test_inertia_close_to_the_papers_validation_table(
    betas_deg: tuple[float, float], diagonal: tuple[float, float, float]
) -> None:
    J = mass_properties(P, *np.radians(betas_deg)).inertia_kg_m2
    np.testing.assert_allclose(np.diag(J), diagonal, atol=PAPER_MOI_TOLERANCE_KG_M2)


def test_unfolded_inertia_matches_the_lead_found_values() -> None:
    # diag (0.00382, 0.00382, 0.00665) is the Table's formulas at beta = (90, 90) (see docs/MODEL.md).
    J = mass_properties(P, math.pi / 2, math.pi / 2).inertia_kg_m2
    np.testing.assert_allclose(np.diag(J), (0.00382, 0.00382, 0.00665), atol=5e-6)
    np.testing.assert_allclose(J - np.diag(np.diag(J)), 0.0, atol=1e-18)


@settings(max_examples=200, deadline=None)
@given(BETA, BETA)
def test_inertia_symmetric_positive_definite(beta1: float, beta2: float) -> None:
    J = mass_properties(P, beta1, beta2).inertia_kg_m2
    np.testing.assert_array_equal(J, J.T)
    eig = np.linalg.eigvalsh(J)
    assert eig.min() > 1e-4
    # A physical inertia obeys the triangle inequality of its principal moments.
    assert eig[0] + eig[1] >= eig[2] - 1e-15


@settings(max_examples=100, deadline=None)
@given(BETA, BETA)
def test_parallel_axis_theorem(beta1: float, beta2: float) -> None:
    """J about the q origin computed directly equals J_cg + m_t (|c|^2 I - c c^T)."""
    props = mass_properties(P, beta1, beta2)
    R = P.center_diameter_m / 2
    J_origin = 0.4 * P.center_mass_kg * R**2 * np.eye(3)
    for p in props.rotor_positions_q_m:
        J_origin += P.arm_mass_kg * (p @ p * np.eye(3) - np.outer(p, p))
    c = props.cg_m
    shifted = props.inertia_kg_m2 + props.total_mass_kg * (c @ c * np.eye(3) - np.outer(c, c))
    np.testing.assert_allclose(shifted, J_origin, atol=1e-15)
    # The CG is the mass-weighted mean of the parts: the first moment about it vanishes.
    first_moment = P.center_mass_kg * (-c) + P.arm_mass_kg * props.rotor_positions_cg_m.sum(axis=0)
    np.testing.assert_allclose(first_moment, 0.0, atol=1e-16)


def test_folding_moves_the_cg_back_and_swaps_inertia() -> None:
    unfolded = mass_properties(P, math.pi / 2, math.pi / 2)
    folded = mass_properties(P, P.beta_folded_rad, P.beta_folded_rad)
    assert folded.cg_m[0] < unfolded.cg_m[0] - 0.015  # arms swing back towards motor 3
    assert folded.inertia_kg_m2[0, 0] < unfolded.inertia_kg_m2[0, 0]  # mass moves onto the x axis
    assert folded.inertia_kg_m2[1, 1] > unfolded.inertia_kg_m2[1, 1]


@settings(max_examples=200, deadline=None)
@given(BETA, BETA, st.lists(st.floats(0.0, 10.0), min_size=4, max_size=4))
def test_cam_is_the_moment_of_the_rotor_thrusts(beta1: float, beta2: float, thrusts: list[float]) -> None:
    """eq. (cam) equals sum_i p_i x (0, 0, -f_i) about the CG plus the drag torques of eq. (torque)."""
    props = mass_properties(P, beta1, beta2)
    cam = allocation_matrix(P, beta1, beta2)
    f = np.array(thrusts)
    arms = zip(props.rotor_positions_cg_m, f, strict=True)
    moment = np.sum([np.cross(p, [0.0, 0.0, -fi]) for p, fi in arms], axis=0)
    yaw = sum((-1) ** i * P.yaw_moment_coeff_m * fi for i, fi in enumerate(f, start=1))
    np.testing.assert_allclose(cam @ f, [f.sum(), moment[0], moment[1], yaw], atol=1e-12)
    # And the paper's polar form r_i sin(gamma_i), -r_i cos(gamma_i) gives the same rows.
    r, gamma = arm_polar_from_cg(props.rotor_positions_cg_m)
    np.testing.assert_allclose(cam[1], r * np.sin(gamma), atol=1e-15)
    np.testing.assert_allclose(cam[2], -r * np.cos(gamma), atol=1e-15)


@settings(max_examples=200, deadline=None)
@given(ANY_BETA, ANY_BETA)
def test_determinant_closed_form_matches_numpy(beta1: float, beta2: float) -> None:
    props = mass_properties(P, beta1, beta2)
    cam = allocation_matrix(P, beta1, beta2)
    r, gamma = arm_polar_from_cg(props.rotor_positions_cg_m)
    det = cam_determinant_closed_form(r, gamma, P.yaw_moment_coeff_m)
    assert det == pytest.approx(float(np.linalg.det(cam)), abs=1e-14)


def test_paper_printed_determinant_has_a_sign_typo() -> None:
    """The printed sin(g1 - g2) is not det(CAM); only the corrected form vanishes for coincident arms."""
    props = mass_properties(P, math.radians(60.0), math.radians(40.0))
    r, g = arm_polar_from_cg(props.rotor_positions_cg_m)
    c = P.yaw_moment_coeff_m
    printed = 2 * c * (r[0] * r[1] * math.sin(g[0] - g[1]) + r[0] * r[3] * math.sin(g[0] - g[3])
                       + r[1] * r[2] * math.sin(g[2] - g[1]) + r[2] * r[3] * math.sin(g[3] - g[2]))
    true_det = float(np.linalg.det(allocation_matrix(P, math.radians(60.0), math.radians(40.0))))
    assert abs(printed - true_det) > 1e-3 * abs(true_det)
    # Arms 2, 3 and 4 at one place: the CAM is singular and the corrected closed form says so; the printed
    # one does not vanish there.
    positions = np.array([[0.13, 0.02, 0.0], [-0.08, -0.05, 0.0], [-0.08, -0.05, 0.0], [-0.08, -0.05, 0.0]])
    r, g = arm_polar_from_cg(positions)
    assert np.linalg.det(allocation_matrix_from_positions(positions, c)) == pytest.approx(0.0, abs=1e-18)
    assert cam_determinant_closed_form(r, g, c) == pytest.approx(0.0, abs=1e-18)
    printed = 2 * c * (r[0] * r[1] * math.sin(g[0] - g[1]) + r[0] * r[3] * math.sin(g[0] - g[3])
                       + r[1] * r[2] * math.sin(g[2] - g[1]) + r[2] * r[3] * math.sin(g[3] - g[2]))
    assert abs(printed) > 1e-5


def test_entrance_centring_limit_is_the_half_width_beyond_the_ring_centres() -> None:
    # Paper passageway 0.29 m, l = 0.125 m: the near ring's centre reaches its wall end at 0.02 m off.
    assert entrance_centring_limit_m(P, 0.29) == pytest.approx(0.145 - P.arm_length_m)
    assert entrance_centring_limit_m(P, 0.30) == pytest.approx(0.15 - P.arm_length_m)
    # Wider openings tolerate more; the limit never exceeds what the unfolded frame overlaps.
    assert entrance_centring_limit_m(P, 0.36) > entrance_centring_limit_m(P, 0.29)  # type: ignore[operator]


def test_entrance_centring_limit_outside_its_domain_is_none() -> None:
    assert entrance_centring_limit_m(P, 2 * P.arm_length_m - 0.01) is None  # ring centres behind both ends
    assert entrance_centring_limit_m(P, P.full_width_m) is None  # nothing to fold
