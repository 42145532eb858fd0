"""Control allocation (model/allocation.py): exact inverse, saturation priorities, singular fallback."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from squeeze_onboard.model import (
    GRAVITY_M_S2,
    MotorLimits,
    VehicleParams,
    allocate,
    allocate_detailed,
    allocation_matrix,
    allocation_matrix_from_positions,
    yaw_torque_range,
)

P = VehicleParams()
LIMITS = MotorLimits.from_vehicle(P)
BETA = st.floats(min_value=P.beta_folded_rad, max_value=P.beta_unfolded_rad)
HOVER_N = P.total_mass_kg * 9.81


def _inside(u: np.ndarray, limits: MotorLimits = LIMITS) -> bool:
    finite = bool(np.all(np.isfinite(u)))
    return finite and bool(u.min() >= limits.min_n - 1e-12 and u.max() <= limits.max_n + 1e-12)


@settings(max_examples=300, deadline=None)
@given(BETA, BETA, st.lists(st.floats(P.motor_thrust_min_n, P.motor_thrust_max_n), min_size=4, max_size=4))
def test_feasible_wrench_is_reproduced_exactly(beta1: float, beta2: float, thrusts: list[float]) -> None:
    """Any wrench that some admissible thrusts produce is met exactly: CAM @ allocate(w) == w."""
    cam = allocation_matrix(P, beta1, beta2)
    wrench = cam @ np.array(thrusts)
    u = allocate(cam, wrench[0], wrench[1:], LIMITS)
    np.testing.assert_allclose(cam @ u, wrench, atol=1e-9)
    np.testing.assert_allclose(u, thrusts, atol=1e-8)


@settings(max_examples=200, deadline=None)
@given(BETA, BETA, st.floats(0.5, 1.25), st.floats(-0.05, 0.05), st.floats(-0.05, 0.05), st.floats(0.0, 1.5))
def test_yaw_torque_range_is_the_yaw_allocate_can_give(
    beta1: float, beta2: float, thrust_scale: float, t1: float, t2: float, beyond: float
) -> None:
    """Inside the range a yaw request is met exactly; beyond either end, allocate stops at that end."""
    cam = allocation_matrix(P, beta1, beta2)
    thrust = thrust_scale * HOVER_N
    least, greatest = yaw_torque_range(cam, thrust, LIMITS, (t1, t2))
    assert least < 0.0 < greatest
    for inside in (least, greatest, 0.5 * (least + greatest)):
        res = allocate_detailed(cam, thrust, np.array([t1, t2, inside]), LIMITS)
        np.testing.assert_allclose(res.achieved_wrench, [thrust, t1, t2, inside], atol=1e-8)
    for end, request in ((least, least - beyond - 1e-3), (greatest, greatest + beyond + 1e-3)):
        res = allocate_detailed(cam, thrust, np.array([t1, t2, request]), LIMITS)
        assert res.achieved_wrench[3] == pytest.approx(end, abs=1e-8)


def test_folded_yaw_authority_is_lopsided_and_unfolded_it_is_not() -> None:
    """Arms 2 and 4 spin the same way and fold towards motor 3: folded, nose-right yaw is scarce."""
    least, greatest = yaw_torque_range(allocation_matrix(P, P.beta_unfolded_rad, P.beta_unfolded_rad),
                                       HOVER_N, LIMITS)
    assert least == pytest.approx(-greatest, rel=1e-9)
    stop = P.beta_folded_rad
    least, greatest = yaw_torque_range(allocation_matrix(P, stop, stop), HOVER_N, LIMITS)
    assert greatest < 0.25 * -least
    one_open = yaw_torque_range(allocation_matrix(P, stop, P.beta_unfolded_rad), HOVER_N, LIMITS)
    assert one_open == pytest.approx(yaw_torque_range(allocation_matrix(P, P.beta_unfolded_rad, stop),
                                                      HOVER_N, LIMITS))
    with pytest.raises(ValueError, match="outside the motor limits"):
        yaw_torque_range(allocation_matrix(P, stop, stop), 5.0 * P.motor_thrust_max_n, LIMITS)


def test_the_yaw_authority_tool_prints_the_repository_vehicle_s_ranges() -> None:
    root = Path(__file__).resolve().parents[2]
    out = subprocess.run(
        [sys.executable, str(root / "tools" / "yaw_authority.py"), "--json"],
        capture_output=True, text=True, check=True, timeout=60,
    )
    rows = {r["state"]: r for r in json.loads(out.stdout)["rows"]}
    vehicle = VehicleParams.from_yaml(root / "config" / "squeeze.yaml")
    stop = vehicle.beta_folded_rad
    hover_n = vehicle.total_mass_kg * GRAVITY_M_S2
    least, greatest = yaw_torque_range(allocation_matrix(vehicle, stop, stop), hover_n,
                                       MotorLimits.from_vehicle(vehicle))
    folded = rows["both at the stop"]
    assert (folded["yaw_torque_min_nm"], folded["yaw_torque_max_nm"]) == pytest.approx((least, greatest))
    assert folded["negative_over_positive"] > 4.0
    assert rows["unfolded"]["negative_over_positive"] == pytest.approx(1.0)


@settings(max_examples=300, deadline=None)
@given(BETA, BETA, st.floats(-50.0, 80.0), st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3))
def test_any_request_stays_inside_the_limits(
    beta1: float, beta2: float, thrust: float, torque: list[float]
) -> None:
    cam = allocation_matrix(P, beta1, beta2)
    res = allocate_detailed(cam, thrust, np.array(torque), LIMITS)
    assert _inside(res.motor_thrust_n)
    assert 0.0 <= res.roll_pitch_scale <= 1.0 and 0.0 <= res.yaw_scale <= 1.0


@settings(max_examples=200, deadline=None)
# Up to 1.25 hover: at the folded stop motor 1 carries 4.2 N of a 10.7 N hover, 1.25 x that is 5.3 of 6 N.
@given(BETA, BETA, st.floats(0.5, 1.25), st.floats(-0.05, 0.05), st.floats(-0.05, 0.05), st.floats(-2.0, 2.0))
def test_yaw_gives_way_first(beta1: float, beta2: float, thrust_scale: float, t1: float, t2: float,
                             t3: float) -> None:
    """A moderate thrust and roll/pitch with any yaw: thrust and roll/pitch are kept, yaw is scaled."""
    cam = allocation_matrix(P, beta1, beta2)
    thrust = thrust_scale * HOVER_N
    res = allocate_detailed(cam, thrust, np.array([t1, t2, t3]), LIMITS)
    assert _inside(res.motor_thrust_n)
    np.testing.assert_allclose(res.achieved_wrench[:3], [thrust, t1, t2], atol=1e-9)
    assert res.achieved_wrench[3] == pytest.approx(res.yaw_scale * t3, abs=1e-9)
    if abs(t3) > 0.5:  # far beyond what c_tau = 0.016 m can give at this thrust
        assert res.yaw_scale < 1.0
        # ... and it got as much yaw as the limits allow: one motor sits on a limit.
        u = res.motor_thrust_n
        assert min(abs(u - LIMITS.min_n).min(), abs(u - LIMITS.max_n).min()) < 1e-9


def test_roll_pitch_keeps_priority_over_thrust_near_full_throttle() -> None:
    cam = allocation_matrix(P, math.pi / 2, math.pi / 2)
    res = allocate_detailed(cam, 23.0, np.array([0.3, 0.0, 0.0]), LIMITS)
    assert res.roll_pitch_scale == 1.0
    assert res.achieved_wrench[1] == pytest.approx(0.3, abs=1e-9)
    assert res.achieved_wrench[0] < 23.0  # thrust gave way, as little as needed: a motor is at max
    assert res.motor_thrust_n.max() == pytest.approx(LIMITS.max_n, abs=1e-9)
    # And near idle thrust is raised rather than roll/pitch dropped.
    low = allocate_detailed(cam, 0.8, np.array([0.0, 0.2, 0.0]), LIMITS)
    assert low.roll_pitch_scale == 1.0 and low.achieved_wrench[0] > 0.8
    assert low.motor_thrust_n.min() == pytest.approx(LIMITS.min_n, abs=1e-9)


def test_impossible_roll_pitch_is_scaled_along_its_direction() -> None:
    cam = allocation_matrix(P, math.radians(40.0), math.radians(70.0))
    request = np.array([3.0, -4.0, 0.5])
    res = allocate_detailed(cam, HOVER_N, request, LIMITS)
    assert 0.0 < res.roll_pitch_scale < 1.0
    achieved = res.achieved_wrench[1:3]
    np.testing.assert_allclose(achieved, res.roll_pitch_scale * request[:2], atol=1e-9)
    assert res.yaw_scale == 0.0 or abs(res.achieved_wrench[3]) <= abs(request[2])
    assert _inside(res.motor_thrust_n)


def test_scaled_roll_pitch_is_the_largest_feasible() -> None:
    """No larger roll/pitch scale is feasible with any thrust (brute force over a thrust grid)."""
    cam = allocation_matrix(P, math.radians(35.0), math.radians(80.0))
    request = np.array([1.5, 2.0, 0.0])
    res = allocate_detailed(cam, HOVER_N, request, LIMITS)
    G = np.linalg.inv(cam)
    s_better = res.roll_pitch_scale + 1e-3
    for f in np.linspace(0.0, 4 * LIMITS.max_n, 4001):
        u = G @ np.array([f, s_better * request[0], s_better * request[1], 0.0])
        assert not _inside(u)


def test_singular_cam_falls_back_finitely() -> None:
    """Arms 2, 3, 4 at one place (paper III-C): rank-deficient CAM, pseudo-inverse, finite, inside limits."""
    positions = np.array([[0.13, 0.02, 0.0], [-0.08, -0.05, 0.0], [-0.08, -0.05, 0.0], [-0.08, -0.05, 0.0]])
    cam = allocation_matrix_from_positions(positions, P.yaw_moment_coeff_m)
    assert abs(np.linalg.det(cam)) < 1e-15
    rng = np.random.default_rng(3)
    for _ in range(200):
        thrust = rng.uniform(0.0, 30.0)
        torque = rng.normal(0.0, 0.5, 3)
        res = allocate_detailed(cam, thrust, torque, LIMITS)
        assert res.singular
        assert _inside(res.motor_thrust_n)
    # A wrench the degenerate geometry can still produce (thrust, yaw) is met.
    u_true = np.array([2.0, 3.0, 1.0, 3.0])
    w = cam @ u_true
    res = allocate_detailed(cam, w[0], w[1:], LIMITS)
    np.testing.assert_allclose(res.achieved_wrench, w, atol=1e-9)


def test_nearly_singular_is_also_finite() -> None:
    positions = np.array([[0.13, 0.02, 0.0], [-0.08, -0.05, 0.0], [-0.08, -0.05 + 1e-9, 0.0],
                          [-0.08 + 1e-9, -0.05, 0.0]])
    cam = allocation_matrix_from_positions(positions, P.yaw_moment_coeff_m)
    res = allocate_detailed(cam, HOVER_N, np.array([0.1, -0.2, 0.05]), LIMITS)
    assert res.singular and _inside(res.motor_thrust_n)


def test_bad_requests_and_limits_are_errors() -> None:
    cam = allocation_matrix(P, math.pi / 2, math.pi / 2)
    with pytest.raises(ValueError, match="finite"):
        allocate(cam, math.nan, np.zeros(3), LIMITS)
    with pytest.raises(ValueError, match="finite"):
        allocate(cam, 10.0, np.array([0.0, math.inf, 0.0]), LIMITS)
    with pytest.raises(ValueError, match="min_n < max_n"):
        MotorLimits(2.0, 1.0)
    with pytest.raises(ValueError, match="finite"):
        MotorLimits(0.0, math.inf)


def test_motor_limits_come_from_the_vehicle() -> None:
    limits = MotorLimits.from_vehicle(P)
    assert (limits.min_n, limits.max_n) == (P.motor_thrust_min_n, P.motor_thrust_max_n)
