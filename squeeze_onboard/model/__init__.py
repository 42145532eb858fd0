"""Pure vehicle model of SQUEEZE: parameters, mass properties J(beta1, beta2), control allocation.

Public API (numpy + stdlib only):

* ``VehicleParams``: the airframe (lumped-mass model of paper section III-B, actuator limits).
* ``mass_properties(params, beta1_rad, beta2_rad) -> MassProperties``: CG (eq. cg), J about the CG
  (eq. moi, Table moi_calc), rotor positions.
* ``allocation_matrix(params, beta1_rad, beta2_rad)``: the 4x4 CAM of eq. (cam), rows (f, tau1, tau2, tau3).
* ``allocate(cam, thrust_n, torque_nm, limits: MotorLimits) -> (4,)`` motor thrusts [N]; priorities and the
  singular fallback are described in ``model/allocation.py`` and docs/MODEL.md.
* ``yaw_torque_range(cam, thrust_n, limits)``: the yaw torque the motors can give at that thrust (the
  folded frame's yaw authority is lopsided: ``tools/yaw_authority.py``).
* ``rotations``: hat/vee, quaternion (w, x, y, z) helpers.
"""

from squeeze_onboard.model.allocation import (
    AllocationResult,
    MotorLimits,
    allocate,
    allocate_detailed,
    generalized_inverse,
    yaw_torque_range,
)
from squeeze_onboard.model.geometry import (
    EntranceGeometry,
    MassProperties,
    allocation_matrix,
    allocation_matrix_from_positions,
    arm_polar_from_cg,
    cam_determinant_closed_form,
    entrance_centring_limit_m,
    entrance_geometry,
    mass_properties,
    rotor_positions_q,
)
from squeeze_onboard.model.params import GRAVITY_M_S2, VehicleParams

__all__ = [
    "GRAVITY_M_S2",
    "AllocationResult",
    "EntranceGeometry",
    "MassProperties",
    "MotorLimits",
    "VehicleParams",
    "allocate",
    "allocate_detailed",
    "allocation_matrix",
    "allocation_matrix_from_positions",
    "arm_polar_from_cg",
    "cam_determinant_closed_form",
    "entrance_centring_limit_m",
    "entrance_geometry",
    "generalized_inverse",
    "mass_properties",
    "rotor_positions_q",
    "yaw_torque_range",
]
