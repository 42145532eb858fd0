"""The ``squeeze`` firmware flavour: the paper's modified Pixhawk attitude loop.

Replaces PX4's attitude + rate loops and allocator with the adaptive controller of eq. (control_tau)
(``squeeze_onboard.control.GeometricAttitudeController``) and the allocation of eq. (cam), both using
the fold geometry the companion streams in SQZGEOM (DEBUG_FLOAT_ARRAY, docs/SQZGEOM.md): beta1, beta2,
the CG in the q frame and J about the CG. A stream older than ``geometry_stale_s`` falls back to the
nominal (unfolded) J and geometry, like a firmware that cannot trust what it last heard.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.control.attitude import GeometricAttitudeController
from squeeze_onboard.mockpx4.ekf import EkfOutput
from squeeze_onboard.mockpx4.params import AutopilotParams
from squeeze_onboard.model.allocation import MotorLimits, allocate_detailed, generalized_inverse
from squeeze_onboard.model.geometry import (
    allocation_matrix_from_positions,
    mass_properties,
    rotor_positions_q,
)
from squeeze_onboard.model.params import VehicleParams
from squeeze_onboard.model.rotations import quat_to_rotation

FloatArray = NDArray[np.float64]

SQZGEOM_NAME = "SQZGEOM"
SQZGEOM_ARRAY_ID = 1
SQZGEOM_LENGTH = 11  # beta1, beta2, cg x y z, J xx yy zz xy yz zx
_MAX_CG_OFFSET_M = 0.5  # a CG further than this from the geometric centre is not this airframe


@dataclass(frozen=True, slots=True)
class GeometrySample:
    """A decoded SQZGEOM message."""

    timestamp_s: float  # receive time
    beta_rad: tuple[float, float]
    cg_q_m: FloatArray  # (3,)
    inertia_kg_m2: FloatArray  # (3, 3)


def decode_sqzgeom(
    name: str, array_id: int, data: list[float] | tuple[float, ...], now_s: float
) -> GeometrySample:
    """Validate and decode a SQZGEOM payload; ValueError says what is wrong."""
    if name != SQZGEOM_NAME:
        raise ValueError(f"DEBUG_FLOAT_ARRAY name {name!r} is not {SQZGEOM_NAME}")
    if array_id != SQZGEOM_ARRAY_ID:
        raise ValueError(f"SQZGEOM array_id {array_id} unsupported (expected {SQZGEOM_ARRAY_ID})")
    if len(data) < SQZGEOM_LENGTH:
        raise ValueError(f"SQZGEOM needs {SQZGEOM_LENGTH} values, got {len(data)}")
    vals = [float(v) for v in data[:SQZGEOM_LENGTH]]
    if not all(math.isfinite(v) for v in vals):
        raise ValueError("SQZGEOM: non-finite value")
    b1, b2 = vals[0], vals[1]
    if not (0.0 <= b1 <= math.pi and 0.0 <= b2 <= math.pi):
        raise ValueError(f"SQZGEOM: beta ({b1:.3f}, {b2:.3f}) rad outside [0, pi]")
    cg = np.array(vals[2:5])
    if float(np.linalg.norm(cg)) > _MAX_CG_OFFSET_M:
        raise ValueError(f"SQZGEOM: CG offset {float(np.linalg.norm(cg)):.3f} m is implausible")
    jxx, jyy, jzz, jxy, jyz, jzx = vals[5:11]
    J = np.array([[jxx, jxy, jzx], [jxy, jyy, jyz], [jzx, jyz, jzz]])
    if float(np.linalg.eigvalsh(J).min()) <= 0.0:
        raise ValueError("SQZGEOM: inertia is not positive definite")
    return GeometrySample(now_s, (b1, b2), cg, J)


class SqueezeAttitudeLoop:
    """Attitude setpoint + thrust [N] -> motor thrusts [N] via eq. (control_tau) and eq. (cam)."""

    def __init__(self, vehicle: VehicleParams, params: AutopilotParams) -> None:
        self.vehicle = vehicle
        self.stale_s = params.geometry_stale_s
        self.controller = GeometricAttitudeController(params.squeeze_attitude)
        gains = params.squeeze_attitude
        self._k_r = np.array(gains.k_r_1_s2, dtype=float)
        self._k_omega = np.array(gains.k_omega_1_s, dtype=float)
        self._k_i = np.array(params.squeeze_integral_1_s, dtype=float)
        self._i_limit = float(params.squeeze_integral_limit_rad_s2)
        self._integral = np.zeros(3)  # [rad/s^2] the integral term's angular acceleration
        nominal = mass_properties(vehicle, vehicle.beta_unfolded_rad, vehicle.beta_unfolded_rad)
        self.nominal_inertia = nominal.inertia_kg_m2
        self.nominal_cam = allocation_matrix_from_positions(
            nominal.rotor_positions_cg_m, vehicle.yaw_moment_coeff_m
        )
        self.geometry: GeometrySample | None = None
        self.samples_accepted = 0
        self.samples_rejected = 0
        self._cam = self.nominal_cam
        self._cam_key: tuple[float, ...] | None = None
        self.limits = MotorLimits.from_vehicle(vehicle)
        # The inverse is recomputed only when the geometry changes (STYLE 6), like PX4's allocator.
        self._nominal_inverse = generalized_inverse(self.nominal_cam)
        self._inverse = self._nominal_inverse
        self.last_yaw_scale = 1.0  # how much of the yaw torque the last allocation kept (1 = all)
        self.last_roll_pitch_scale = 1.0

    def handle_geometry(self, msg: Any, now_s: float) -> str | None:
        """Take a DEBUG_FLOAT_ARRAY; returns an error text for a bad SQZGEOM, None otherwise."""
        raw = msg.name
        name = (raw.decode("ascii", "replace") if isinstance(raw, bytes | bytearray) else str(raw)).split(
            "\0"
        )[0]
        if name != SQZGEOM_NAME:
            return None  # someone else's debug array
        try:
            sample = decode_sqzgeom(name, int(msg.array_id), list(msg.data), now_s)
        except ValueError as exc:
            self.samples_rejected += 1
            return str(exc)
        self.geometry = sample
        self.samples_accepted += 1
        return None

    def fresh(self, now_s: float) -> bool:
        return self.geometry is not None and now_s - self.geometry.timestamp_s <= self.stale_s

    def current_model(self, now_s: float) -> tuple[FloatArray, FloatArray]:
        """(J, CAM) in use now: from SQZGEOM when fresh, the unfolded nominal otherwise."""
        return self._model(now_s)[:2]

    def _model(
        self, now_s: float
    ) -> tuple[FloatArray, FloatArray, tuple[FloatArray, bool]]:
        g = self.geometry
        if g is None or not self.fresh(now_s):
            return self.nominal_inertia, self.nominal_cam, self._nominal_inverse
        key = (*g.beta_rad, *g.cg_q_m.tolist())
        if key != self._cam_key:
            positions = rotor_positions_q(self.vehicle, g.beta_rad[0], g.beta_rad[1]) - g.cg_q_m
            self._cam = allocation_matrix_from_positions(positions, self.vehicle.yaw_moment_coeff_m)
            self._inverse = generalized_inverse(self._cam)
            self._cam_key = key
        return g.inertia_kg_m2, self._cam, self._inverse

    def update(
        self,
        now_s: float,
        est: EkfOutput,
        q_sp: FloatArray,
        rates_sp: FloatArray | None,
        yaw_rate_sp: float,
        thrust_n: float,
        landed: bool,
        dt_s: float,
    ) -> FloatArray:
        J, cam, inverse = self._model(now_s)
        R = quat_to_rotation(est.quat_wxyz)
        if rates_sp is not None:
            R_d = R
            omega_d = np.asarray(rates_sp, dtype=float)
        else:
            R_d = quat_to_rotation(q_sp)
            omega_d = np.array([0.0, 0.0, yaw_rate_sp if math.isfinite(yaw_rate_sp) else 0.0])
        result = self.controller.compute(R, est.omega_frd_rad_s, R_d, omega_d, np.zeros(3), J, dt_s)
        on_ground = landed and thrust_n <= 4.0 * self.vehicle.motor_thrust_min_n
        if on_ground:
            self._integral = np.zeros(3)
            return self._allocate(cam, thrust_n, np.zeros(3))
        # Integral action on the PD error of eq. (control_tau) (Goodarzi, Lee, Leok 2013, "Geometric
        # nonlinear PID control of a quadrotor UAV on SE(3)"): the paper's law has none, so a steady torque
        # (a guard pressed on a wall below the CG, a CG estimate off by a few mm) leaves a steady attitude
        # error, and a vehicle that cannot hold its forward tilt cannot push its arms into the passage.
        # PX4's rate loop integrates its rate error for the same reason; the ratio I/P is PX4's.
        pd = self._k_r * result.e_r + self._k_omega * result.e_omega_rad_s
        self._integral = np.clip(self._integral - self._k_i * pd * dt_s, -self._i_limit, self._i_limit)
        torque = result.torque_nm + J @ self._integral
        return self._allocate(cam, thrust_n, torque, inverse)

    def _allocate(
        self,
        cam: FloatArray,
        thrust_n: float,
        torque: FloatArray,
        inverse: tuple[FloatArray, bool] | None = None,
    ) -> FloatArray:
        # The core's solver (model/allocation.py): limits first, then roll/pitch, then thrust, and yaw
        # trimmed to what fits before it is dropped, the same priorities as the app's own allocation.
        alloc = allocate_detailed(cam, thrust_n, torque, self.limits, inverse)
        self.last_yaw_scale = alloc.yaw_scale
        self.last_roll_pitch_scale = alloc.roll_pitch_scale
        return alloc.motor_thrust_n
