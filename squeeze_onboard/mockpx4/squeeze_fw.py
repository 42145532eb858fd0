"""The ``squeeze`` firmware flavour: the paper's modified Pixhawk attitude loop, written for the mock.

Replaces PX4's attitude + rate loops and allocator with the adaptive controller of eq. (control_tau)
and the allocation of eq. (cam), both using the fold geometry the companion streams in SQZGEOM
(DEBUG_FLOAT_ARRAY, docs/SQZGEOM.md): beta1, beta2, the CG in the q frame and J about the CG. A stream
older than ``geometry_stale_s`` falls back to the nominal (unfolded) J and rotor layout, like a firmware
that cannot trust what it last heard. Written from the paper (section IV-A, Fig. 4, eq. control_tau)
and PX4's CA_ROTOR* parameters; it shares no code with the app's controller:

    e_R     = 1/2 (R_d^T R - R^T R_d)^vee
    e_Omega = Omega - R^T R_d Omega_d
    zeta_d  = -hat(Omega) R^T R_d Omega_d            (Omega_d' = 0: setpoints are piecewise constant)
    tau     = J (-k_R e_R - k_Omega e_Omega + zeta_d) + Omega x J Omega   (k_Omega_d = 0, as flown)

The rotors: motor 1 at (l, 0, 0), motor 3 at (-l, 0, 0), arm 2 at (-l cos b1, -l sin b1, h), arm 4 at
(-l cos b2, l sin b2, h) in the q frame (Fig. 4); their yaw moment per newton is CA_ROTORi_KM.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.mockpx4.ekf import EkfOutput
from squeeze_onboard.mockpx4.params import AutopilotParams
from squeeze_onboard.mockpx4.rotations import cross3, quat_to_rotation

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


def rotor_positions_q_m(
    arm_length_m: float, arm_height_m: float, beta1_rad: float, beta2_rad: float
) -> FloatArray:
    """Motor positions p_1..p_4 in the q frame (Fig. 4), shape (4, 3) [m]."""
    l, h = arm_length_m, arm_height_m
    return np.array(
        [
            [l, 0.0, 0.0],
            [-l * math.cos(beta1_rad), -l * math.sin(beta1_rad), h],
            [-l, 0.0, 0.0],
            [-l * math.cos(beta2_rad), l * math.sin(beta2_rad), h],
        ]
    )


def allocation_matrix(positions_cg_m: FloatArray, yaw_moment_m: FloatArray) -> FloatArray:
    """Eq. (cam): (f, tau_x, tau_y, tau_z) = CAM @ motor thrusts [N]; thrust along -z of FRD.

    A thrust f_i at p_i = (x, y, z) pushes along (0, 0, -f_i): its moment p x (0, 0, -f_i) = (-y f_i,
    x f_i, 0); the rotor's drag adds KM_i f_i about z (PX4's sign: positive KM is a CCW rotor).
    """
    cam = np.zeros((4, positions_cg_m.shape[0]))
    cam[0, :] = 1.0
    cam[1, :] = -positions_cg_m[:, 1]
    cam[2, :] = positions_cg_m[:, 0]
    cam[3, :] = yaw_moment_m
    return cam


def _hat(v: FloatArray) -> FloatArray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _vee(m: FloatArray) -> FloatArray:
    return np.array([m[2, 1], m[0, 2], m[1, 0]])


class SqueezeAttitudeLoop:
    """Attitude setpoint + thrust [N] -> motor thrusts [N] via eq. (control_tau) and eq. (cam)."""

    def __init__(
        self,
        params: AutopilotParams,
        nominal_positions_cg_m: FloatArray,
        yaw_moment_m: FloatArray,
        motor_thrust_min_n: float,
        motor_thrust_max_n: float,
    ) -> None:
        self.p = params
        self.stale_s = params.geometry_stale_s
        gains = params.squeeze_attitude
        self._k_r = np.array(gains.k_r_1_s2, dtype=float)
        self._k_omega = np.array(gains.k_omega_1_s, dtype=float)
        self._k_i = np.array(params.squeeze_integral_1_s, dtype=float)
        self._i_limit = float(params.squeeze_integral_limit_rad_s2)
        self._integral = np.zeros(3)  # [rad/s^2] the integral term's angular acceleration
        inertia = np.asarray(params.squeeze_nominal_inertia_kg_m2, dtype=float)
        self.nominal_inertia: FloatArray = np.diag(inertia)
        self.yaw_moment_m = np.asarray(yaw_moment_m, dtype=float)
        self.nominal_cam = allocation_matrix(
            np.asarray(nominal_positions_cg_m, dtype=float), self.yaw_moment_m
        )
        self.motor_min_n = motor_thrust_min_n
        self.motor_max_n = motor_thrust_max_n
        self.geometry: GeometrySample | None = None
        self.samples_accepted = 0
        self.samples_rejected = 0
        # The inverse is recomputed only when the geometry changes (STYLE 6), like PX4's allocator.
        self._cam = self.nominal_cam
        self._cam_key: tuple[float, ...] | None = None
        self._nominal_inverse: FloatArray = np.asarray(np.linalg.pinv(self.nominal_cam), dtype=np.float64)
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
        J, cam, _ = self._model(now_s)
        return J, cam

    def _model(self, now_s: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        g = self.geometry
        if g is None or not self.fresh(now_s):
            return self.nominal_inertia, self.nominal_cam, self._nominal_inverse
        key = (*g.beta_rad, *g.cg_q_m.tolist())
        if key != self._cam_key:
            positions = (
                rotor_positions_q_m(self.p.squeeze_arm_length_m, self.p.squeeze_arm_height_m, *g.beta_rad)
                - g.cg_q_m
            )
            self._cam = allocation_matrix(positions, self.yaw_moment_m)
            self._inverse = np.asarray(np.linalg.pinv(self._cam), dtype=np.float64)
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
        J, _cam, inverse = self._model(now_s)
        R = quat_to_rotation(est.quat_wxyz)
        omega = np.asarray(est.omega_frd_rad_s, dtype=float)
        if rates_sp is not None:
            R_d = R
            omega_d = np.asarray(rates_sp, dtype=float)
        else:
            R_d = quat_to_rotation(q_sp)
            omega_d = np.array([0.0, 0.0, yaw_rate_sp if math.isfinite(yaw_rate_sp) else 0.0])
        on_ground = landed and thrust_n <= 4.0 * self.motor_min_n
        if on_ground:
            self._integral = np.zeros(3)
            return self._allocate(inverse, thrust_n, np.zeros(3))
        e_r = 0.5 * _vee(R_d.T @ R - R.T @ R_d)
        omega_d_body = R.T @ R_d @ omega_d
        e_omega = omega - omega_d_body
        zeta_d = -_hat(omega) @ omega_d_body
        pd = self._k_r * e_r + self._k_omega * e_omega
        torque = J @ (-pd + zeta_d) + cross3(omega, J @ omega)
        # Integral action on the PD error (Goodarzi, Lee, Leok 2013, "Geometric nonlinear PID control of
        # a quadrotor UAV on SE(3)"): the paper's law has none, so a steady torque (a guard pressed on a
        # wall below the CG, a CG estimate off by a few mm) would leave a steady attitude error.
        self._integral = np.clip(self._integral - self._k_i * pd * dt_s, -self._i_limit, self._i_limit)
        torque = torque + J @ self._integral
        return self._allocate(inverse, thrust_n, torque)

    def _allocate(self, inverse: FloatArray, thrust_n: float, torque: FloatArray) -> FloatArray:
        """Motor thrusts within [min, max]: roll/pitch first, then the collective, yaw to what is left.

        1. the collective and roll/pitch torque; if a motor leaves its range the collective moves
           (up or down) to fit, and only if no collective fits is the roll/pitch torque scaled down;
        2. the yaw torque is added scaled to the largest part that keeps every motor in range.
        """
        lo, hi = self.motor_min_n, self.motor_max_n
        thrust_dir = inverse[:, 0]
        rp = inverse[:, 1] * torque[0] + inverse[:, 2] * torque[1]
        yaw = inverse[:, 3] * torque[2]
        scale_rp, base = 1.0, thrust_dir * thrust_n + rp
        for _ in range(30):
            base = thrust_dir * thrust_n + scale_rp * rp
            shift = _fit_shift(base, thrust_dir, lo, hi)
            if shift is not None:
                base = base + shift * thrust_dir
                break
            scale_rp *= 0.8
        else:
            base = thrust_dir * thrust_n
        k = _largest_scale(base, yaw, lo, hi)
        self.last_roll_pitch_scale = scale_rp
        self.last_yaw_scale = k
        out: FloatArray = np.clip(base + k * yaw, lo, hi)
        return out


def _fit_shift(u: FloatArray, direction: FloatArray, lo: float, hi: float) -> float | None:
    """The smallest |s| with lo <= u + s d <= hi for every motor (d > 0), None if none exists."""
    s_lo = float(np.max((lo - u) / direction))
    s_hi = float(np.min((hi - u) / direction))
    if s_lo > s_hi + 1e-12:
        return None
    return min(max(0.0, s_lo), s_hi)


def _largest_scale(u: FloatArray, direction: FloatArray, lo: float, hi: float) -> float:
    """The largest k in [0, 1] with lo <= u + k d <= hi for every motor."""
    k = 1.0
    for ui, di in zip(u.tolist(), direction.tolist(), strict=True):
        if di > 1e-12:
            k = min(k, max(0.0, (hi - ui) / di))
        elif di < -1e-12:
            k = min(k, max(0.0, (lo - ui) / di))
    return k
