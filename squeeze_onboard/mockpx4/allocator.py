"""PX4-style multicopter control allocation: geometry -> effectiveness (model), pseudo-inverse (solver).

Model (PX4 ActuatorEffectivenessRotors): rotor i at p_i (FRD, from the CG, CA_ROTORi_P*), thrust axis
a_i (default (0, 0, -1)), coefficients CT_i and KM_i. Its column of the 6 x n effectiveness matrix is
(moment, force) = (CT (p x a) - CT KM a, CT a). With the paper's c_tau as |KM| and the yaw signs of
eq. (torque) this is eq. (cam) up to PX4's normalisation.

Solver (PX4 ControlAllocationPseudoInverse + SequentialDesaturation): mix = pinv(B), with roll/pitch
columns scaled alike, yaw by its largest entry and thrust by the mean, so that a normalised torque
demand in [-1, 1] and thrust in [0, 1] give motor outputs in [0, 1]; then "airmode disabled"
desaturation: thrust only reduced, roll/pitch then yaw reduced to fit, with a 15 % yaw margin.

Feedback (PX4 ControlAllocator's control_allocator_status): the torque the outputs deliver against the
torque asked for. What is left over (``unallocated_torque``) tells the rate loop in which direction of
which axis the mixer is saturated, so that its integrators stop winding up that way
(px4control.RateControl).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

# PX4 ControlAllocationSequentialDesaturation::MINIMUM_YAW_MARGIN: yaw may use 15 % above full scale.
MINIMUM_YAW_MARGIN = 0.15
_SMALL = 1e-3  # PX4 treats |mix| below this as "no authority" when counting rotors for the scale
# PX4 computeDesaturationGain: an actuator whose entry in the desaturation direction is below this does
# not set the gain ("weak effectiveness": it would ask for a large one)
DESATURATION_MIN_EFFECTIVENESS = 0.2
_EPS = 1.1920929e-07  # FLT_EPSILON, where PX4 compares against it
# PX4 ControlAllocator: torque_setpoint_achieved while |unallocated torque|^2 is below this (normalised).
TORQUE_ACHIEVED_NORM_SQ = 1e-6
NO_SATURATION = ((False, False, False), (False, False, False))  # (positive, negative) per torque axis

ROLL, PITCH, YAW, THRUST_X, THRUST_Y, THRUST_Z = range(6)


@dataclass(frozen=True, slots=True)
class RotorGeometry:
    """One rotor as PX4's CA_ROTORi_* parameters describe it."""

    position_frd_m: tuple[float, float, float]
    axis_frd: tuple[float, float, float] = (0.0, 0.0, -1.0)
    thrust_coeff: float = 6.5  # CA_ROTORi_CT; columns are renormalised, so only ratios matter
    moment_ratio_m: float = 0.05  # CA_ROTORi_KM, positive for a CCW rotor


def effectiveness_matrix(rotors: tuple[RotorGeometry, ...]) -> FloatArray:
    """The 6 x n effectiveness matrix (rows roll, pitch, yaw moment, Fx, Fy, Fz) of PX4's rotor model."""
    b = np.zeros((6, len(rotors)))
    for i, r in enumerate(rotors):
        axis = np.asarray(r.axis_frd, dtype=float)
        n = float(np.linalg.norm(axis))
        if n < _EPS:
            raise ValueError(f"rotor {i}: thrust axis {r.axis_frd} has zero length")
        axis = axis / n
        p = np.asarray(r.position_frd_m, dtype=float)
        b[0:3, i] = r.thrust_coeff * np.cross(p, axis) - r.thrust_coeff * r.moment_ratio_m * axis
        b[3:6, i] = r.thrust_coeff * axis
    return b


def normalized_mix(effectiveness: FloatArray) -> FloatArray:
    """pinv(B) with PX4's multicopter normalisation; shape n x 6."""
    mix: FloatArray = np.asarray(np.linalg.pinv(effectiveness), dtype=np.float64)
    nz_roll = int(np.sum(np.abs(mix[:, ROLL]) > _SMALL))
    nz_pitch = int(np.sum(np.abs(mix[:, PITCH]) > _SMALL))
    roll_scale = float(np.sqrt(np.sum(mix[:, ROLL] ** 2) / (nz_roll / 2.0))) if nz_roll else 1.0
    pitch_scale = float(np.sqrt(np.sum(mix[:, PITCH] ** 2) / (nz_pitch / 2.0))) if nz_pitch else 1.0
    scale = np.ones(6)
    scale[ROLL] = scale[PITCH] = max(roll_scale, pitch_scale)
    scale[YAW] = float(np.max(mix[:, YAW]))
    scale[THRUST_Z] = 1.0
    for axis in (THRUST_Z, THRUST_Y, THRUST_X):
        col = np.abs(mix[:, axis])
        count = int(np.sum(col > _EPS))
        scale[axis] = float(col.sum() / count) if count else scale[THRUST_Z]
    for axis in range(6):
        if scale[axis] > _EPS:
            mix[:, axis] /= scale[axis]
    mix[np.abs(mix) < 1e-3] = 0.0
    return mix


class ControlAllocator:
    """Normalised (torque, thrust) demand -> motor outputs in [0, 1]; rebuilt when the geometry changes."""

    def __init__(self, rotors: tuple[RotorGeometry, ...]) -> None:
        self._rotors: tuple[RotorGeometry, ...] = ()
        self.mix: FloatArray = np.zeros((0, 6))
        self.effectiveness: FloatArray = np.zeros((6, 0))
        self.update_geometry(rotors)

    @property
    def rotors(self) -> tuple[RotorGeometry, ...]:
        return self._rotors

    def update_geometry(self, rotors: tuple[RotorGeometry, ...]) -> None:
        """Rebuild the matrices; a geometry with no roll, pitch or yaw authority is refused (ValueError)."""
        b = effectiveness_matrix(rotors)
        if np.linalg.matrix_rank(b[[0, 1, 2, 5], :], tol=1e-9) < 4:
            raise ValueError("rotor geometry has no full roll/pitch/yaw/thrust authority (singular matrix)")
        self.mix = normalized_mix(b)
        # Outputs -> the normalised (roll, pitch, yaw, thrust) they deliver: the inverse of the mix
        # actually used, so an allocation without saturation gives back its demand to rounding.
        self._control_of_outputs = np.linalg.pinv(self.mix[:, [ROLL, PITCH, YAW, THRUST_Z]])
        self.effectiveness = b
        self._rotors = tuple(rotors)

    def allocate(self, torque_norm: FloatArray, thrust_norm: float) -> FloatArray:
        """Motor outputs u in [0, 1] for normalised torque (roll, pitch, yaw) and collective thrust."""
        mix = self.mix
        thrust_z = mix[:, THRUST_Z]
        u = mix[:, ROLL] * torque_norm[0] + mix[:, PITCH] * torque_norm[1] + thrust_z * (-thrust_norm)
        lo = np.zeros_like(u)
        hi = np.ones_like(u)
        u = _desaturate(u, thrust_z, lo, hi, increase_only=True)
        u = _desaturate(u, mix[:, ROLL], lo, hi)
        u = _desaturate(u, mix[:, PITCH], lo, hi)
        u = u + mix[:, YAW] * torque_norm[2]
        u = _desaturate(u, mix[:, YAW], lo, hi + (hi - lo) * MINIMUM_YAW_MARGIN)
        u = _desaturate(u, thrust_z, lo, hi, increase_only=True)
        return np.clip(u, 0.0, 1.0)

    def allocated_torque(self, outputs: FloatArray) -> FloatArray:
        """The normalised (roll, pitch, yaw) torque that motor outputs ``outputs`` deliver."""
        result: FloatArray = self._control_of_outputs[0:3] @ np.asarray(outputs, dtype=float)
        return result

    def saturation(
        self, torque_norm: FloatArray, outputs: FloatArray
    ) -> tuple[tuple[bool, bool, bool], tuple[bool, bool, bool]]:
        """(positive, negative) saturation per torque axis, as PX4's rate loop reads control_allocator_status:
        none while the torque asked for is achieved; otherwise an axis whose unallocated torque is above
        (below) +-FLT_EPSILON is saturated in the positive (negative) sense."""
        unallocated = np.asarray(torque_norm, dtype=float) - self.allocated_torque(outputs)
        if float(unallocated @ unallocated) < TORQUE_ACHIEVED_NORM_SQ:
            return NO_SATURATION
        positive = tuple(bool(x > _EPS) for x in unallocated)
        negative = tuple(bool(x < -_EPS) for x in unallocated)
        return (positive[0], positive[1], positive[2]), (negative[0], negative[1], negative[2])


def _gain(direction: FloatArray, u: FloatArray, lo: FloatArray, hi: FloatArray) -> float:
    k_min = 0.0
    k_max = 0.0
    # on floats: the same arithmetic as on the arrays' elements, without a numpy scalar per operation
    for d, ui, lo_i, hi_i in zip(direction.tolist(), u.tolist(), lo.tolist(), hi.tolist(), strict=True):
        if abs(d) < DESATURATION_MIN_EFFECTIVENESS:
            continue
        if ui < lo_i:
            k = (lo_i - ui) / d
            k_min, k_max = min(k_min, k), max(k_max, k)
        if ui > hi_i:
            k = (hi_i - ui) / d
            k_min, k_max = min(k_min, k), max(k_max, k)
    return k_min + k_max


def _desaturate(
    u: FloatArray, direction: FloatArray, lo: FloatArray, hi: FloatArray, increase_only: bool = False
) -> FloatArray:
    """PX4 desaturateActuators: move u along ``direction`` to reduce saturation (twice, the second halved)."""
    g = _gain(direction, u, lo, hi)
    if increase_only and g < 0.0:
        return u
    u = u + g * direction
    g = _gain(direction, u, lo, hi)
    return u + 0.5 * g * direction
