"""Pure vehicle model of SQUEEZE: parameters, mass properties J(beta1, beta2), control allocation."""

from squeeze_onboard.model.geometry import (
    MassProperties,
    allocation_matrix,
    allocation_matrix_from_positions,
    arm_polar_from_cg,
    cam_determinant_closed_form,
    mass_properties,
    rotor_positions_q,
)
from squeeze_onboard.model.params import GRAVITY_M_S2, VehicleParams

__all__ = [
    "GRAVITY_M_S2",
    "MassProperties",
    "VehicleParams",
    "allocation_matrix",
    "allocation_matrix_from_positions",
    "arm_polar_from_cg",
    "cam_determinant_closed_form",
    "mass_properties",
    "rotor_positions_q",
]
