"""Adaptive geometric attitude control, eq. (control_tau), closed around the rigid body of eq. (dynamics)."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from squeeze_onboard.control import (
    AttitudeGains,
    GeometricAttitudeController,
    attitude_error,
    desired_attitude,
)
from squeeze_onboard.model import VehicleParams, mass_properties
from squeeze_onboard.model.rigid_body_reference import RigidBodyReference
from squeeze_onboard.model.rotations import exp_so3, hat

P = VehicleParams()
GAINS = AttitudeGains()
DT_S = 0.004  # 250 Hz, the app's control rate
CONVERGED_RAD = math.radians(0.5)


def _folding(t: float) -> tuple[float, float]:
    """Fold angles that keep changing: both arms swing between the stops at different rates."""
    lo, hi = P.beta_folded_rad, P.beta_unfolded_rad
    mid, amp = 0.5 * (lo + hi), 0.5 * (hi - lo)
    return mid + amp * math.sin(2.0 * t), mid + amp * math.cos(3.1 * t)


def _fly(
    R0: np.ndarray,
    duration_s: float,
    reference: Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]],
    controller: GeometricAttitudeController,
    adaptive: bool = True,
    omega0: np.ndarray | None = None,
) -> tuple[list[float], RigidBodyReference]:
    body = RigidBodyReference(P.total_mass_kg)
    body.reset(np.zeros(3), R0, omega_frd_rad_s=omega0)
    errors = []
    for k in range(int(duration_s / DT_S)):
        t = k * DT_S
        J = mass_properties(P, *_folding(t)).inertia_kg_m2
        R_d, w_d, w_d_dot = reference(t)
        J_given = J if adaptive else None
        res = controller.compute(body.R, body.omega_frd_rad_s, R_d, w_d, w_d_dot, J_given, DT_S)
        assert np.all(np.isfinite(res.torque_nm))
        errors.append(res.error_angle_rad)
        body.step(P.total_mass_kg * 9.81, res.torque_nm, J, DT_S)
    return errors, body


def _hold(R_d: np.ndarray) -> Callable[[float], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    zero = np.zeros(3)
    return lambda t: (R_d, zero, zero)


def _initial_attitudes() -> list[np.ndarray]:
    rng = np.random.default_rng(7)
    out = []
    for _ in range(12):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        out.append(exp_so3(axis * rng.uniform(0.1, math.pi - 0.05)))
    for axis in (np.array([1.0, 0, 0]), np.array([0, 1.0, 0]), np.array([0, 0, 1.0]), np.array([1.0, 1, 1])):
        for angle_deg in (170.0, 179.0, 179.9):
            out.append(exp_so3(axis / np.linalg.norm(axis) * math.radians(angle_deg)))
    return out


@pytest.mark.parametrize("R0", _initial_attitudes())
def test_converges_from_any_attitude_while_folding(R0: np.ndarray) -> None:
    R_d = exp_so3(np.array([0.1, -0.2, 0.8]))
    errors, body = _fly(R0, 9.0, _hold(R_d), GeometricAttitudeController(GAINS))
    assert errors[-1] < CONVERGED_RAD, math.degrees(errors[-1])
    assert np.linalg.norm(body.omega_frd_rad_s) < 0.01


def test_tracks_a_rotating_reference_with_feedforward() -> None:
    """Omega_d and Omega_d' enter through e_Omega and zeta_d: tracking a tumbling reference has no lag."""
    w_d = np.array([0.6, -0.4, 1.2])
    alpha = np.array([0.3, 0.2, -0.1])
    R_base = exp_so3(np.array([0.3, 0.1, -0.5]))

    # R_d' = R_d hat(Omega_d) with Omega_d = w_d + alpha t, integrated with the mid-step rate (O(dt^3)).
    ref: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
    R = R_base.copy()
    for k in range(int(6.0 / DT_S) + 1):
        w = w_d + alpha * k * DT_S
        ref.append((R.copy(), w, alpha))
        R = R @ exp_so3((w + 0.5 * alpha * DT_S) * DT_S)

    def reference(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return ref[round(t / DT_S)]

    R0 = ref[0][0] @ exp_so3(np.array([0.4, 0.0, 0.0]))
    errors, _ = _fly(R0, 6.0, reference, GeometricAttitudeController(GAINS))
    assert max(errors[-250:]) < math.radians(0.2)
    # The standard controller (unfolded J while the arms fold) tracks the same reference visibly worse.
    J_nom = mass_properties(P, math.pi / 2, math.pi / 2).inertia_kg_m2
    std_errors, _ = _fly(R0, 6.0, reference, GeometricAttitudeController(GAINS, J_nom), adaptive=False)
    assert max(std_errors[-250:]) > 5.0 * max(errors[-250:])


def test_standard_controller_uses_its_fixed_inertia() -> None:
    J_nom = mass_properties(P, math.pi / 2, math.pi / 2).inertia_kg_m2
    std = GeometricAttitudeController(GAINS, J_nom)
    ada = GeometricAttitudeController(GAINS)
    assert not std.adaptive and ada.adaptive
    R = exp_so3(np.array([0.2, 0.1, 0.0]))
    w = np.array([0.5, -0.3, 0.2])
    args = (R, w, np.eye(3), np.zeros(3), np.zeros(3))
    expected = ada.compute(*args, J_nom, DT_S).torque_nm
    np.testing.assert_allclose(std.compute(*args, None, DT_S).torque_nm, expected)
    with pytest.raises(ValueError, match="inertia"):
        ada.compute(*args, None, DT_S)


def test_torque_is_the_papers_formula() -> None:
    """tau = J(-k_R e_R - k_Omega e_Omega + zeta_d) + Omega x J Omega, computed independently."""
    rng = np.random.default_rng(1)
    ctrl = GeometricAttitudeController(GAINS)
    kR, kW = np.array(GAINS.k_r_1_s2), np.array(GAINS.k_omega_1_s)
    for _ in range(20):
        R, R_d = exp_so3(rng.normal(size=3)), exp_so3(rng.normal(size=3))
        w, w_d, w_d_dot = rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        J = mass_properties(P, *rng.uniform(P.beta_folded_rad, P.beta_unfolded_rad, 2)).inertia_kg_m2
        e_R = 0.5 * np.array([(R_d.T @ R - R.T @ R_d)[2, 1], (R_d.T @ R - R.T @ R_d)[0, 2],
                              (R_d.T @ R - R.T @ R_d)[1, 0]])
        e_W = w - R.T @ R_d @ w_d
        zeta = -hat(w) @ R.T @ R_d @ w_d + R.T @ R_d @ w_d_dot
        expected = J @ (-kR * e_R - kW * e_W + zeta) + np.cross(w, J @ w)
        np.testing.assert_allclose(ctrl.compute(R, w, R_d, w_d, w_d_dot, J, DT_S).torque_nm, expected,
                                   atol=1e-12)


def test_derivative_gain_when_enabled_still_converges() -> None:
    gains = AttitudeGains(k_omega_d=0.05)
    R0 = exp_so3(np.array([1.0, 0.5, -0.3]))
    errors, _ = _fly(R0, 4.0, _hold(np.eye(3)), GeometricAttitudeController(gains))
    assert errors[-1] < CONVERGED_RAD


def test_exactly_antipodal_is_finite() -> None:
    R = exp_so3(np.array([0.0, 0.0, math.pi]))
    e_r, angle = attitude_error(R, np.eye(3))
    assert angle == pytest.approx(math.pi)
    assert np.all(np.isfinite(e_r)) and np.linalg.norm(e_r) < 1e-12
    res = GeometricAttitudeController(GAINS).compute(R, np.zeros(3), np.eye(3), np.zeros(3), np.zeros(3),
                                                     np.diag([0.004, 0.004, 0.007]), DT_S)
    assert np.all(np.isfinite(res.torque_nm))


def _is_rotation(R: np.ndarray) -> bool:
    return bool(np.allclose(R.T @ R, np.eye(3), atol=1e-12) and np.linalg.det(R) == pytest.approx(1.0))


def test_desired_attitude_follows_lee() -> None:
    rng = np.random.default_rng(2)
    for _ in range(100):
        b3 = rng.normal(size=3)
        b1 = rng.normal(size=3)
        R_d = desired_attitude(b3, b1)
        assert _is_rotation(R_d)
        np.testing.assert_allclose(R_d[:, 2], b3 / np.linalg.norm(b3), atol=1e-12)
        # b1d lies in the plane of the first and third axes: the projection of b1d onto R_d's b2 is zero.
        assert abs(R_d[:, 1] @ b1) < 1e-9 and R_d[:, 0] @ b1 > 0.0
    np.testing.assert_allclose(desired_attitude(np.array([0.0, 0, 1]), np.array([1.0, 0, 0])), np.eye(3))


def test_desired_attitude_when_heading_is_parallel_to_thrust() -> None:
    b3 = np.array([1.0, 0.0, 0.0])
    R_d = desired_attitude(b3, np.array([2.0, 0.0, 0.0]), fallback_b1=np.array([0.0, 0.0, -1.0]))
    assert _is_rotation(R_d)
    np.testing.assert_allclose(R_d[:, 0], [0.0, 0.0, -1.0], atol=1e-12)
    R_d = desired_attitude(b3, b3)  # no fallback: a world axis is used
    assert _is_rotation(R_d) and np.all(np.isfinite(R_d))
    with pytest.raises(ValueError):
        desired_attitude(np.zeros(3), b3)
