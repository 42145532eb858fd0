"""P-PID position loop + desired attitude, closed around eq. (dynamics) with the adaptive attitude law."""

from __future__ import annotations

import math

import numpy as np
import pytest

from squeeze_onboard.control import (
    ControlParams,
    GeometricAttitudeController,
    PositionController,
    PositionGains,
    heading_vector,
)
from squeeze_onboard.model import (
    GRAVITY_M_S2,
    MotorLimits,
    VehicleParams,
    allocate,
    allocation_matrix,
    mass_properties,
)
from squeeze_onboard.model.rigid_body_reference import FirstOrderMotors, RigidBodyReference

P = VehicleParams()
C = ControlParams()
DT_S = 0.004
MAX_THRUST_N = 4 * P.motor_thrust_max_n


def _fly(target: np.ndarray, duration_s: float, beta: float, yaw_d: float = 0.0,
         true_mass_kg: float = P.total_mass_kg) -> tuple[RigidBodyReference, list[float], PositionController]:
    props = mass_properties(P, beta, beta)
    cam = allocation_matrix(P, beta, beta)
    limits = MotorLimits.from_vehicle(P)
    pos = PositionController(C.position, P.total_mass_kg, MAX_THRUST_N)
    att = GeometricAttitudeController(C.attitude)
    body = RigidBodyReference(true_mass_kg)
    body.reset(np.zeros(3), np.eye(3))
    motors = FirstOrderMotors(P.motor_time_constant_s, np.full(4, true_mass_kg * GRAVITY_M_S2 / 4))
    tilts = []
    for _ in range(int(duration_s / DT_S)):
        b1d = heading_vector(yaw_d)
        out = pos.update(body.position_ned_m, body.velocity_ned_m_s, body.R, target, b1d, DT_S)
        tilts.append(math.acos(min(1.0, float(out.R_d[2, 2]))))
        res = att.compute(body.R, body.omega_frd_rad_s, out.R_d, np.zeros(3), np.zeros(3),
                          props.inertia_kg_m2, DT_S)
        u = motors.step(allocate(cam, out.thrust_n, res.torque_nm, limits), DT_S)
        w = cam @ u
        body.step(float(w[0]), w[1:], props.inertia_kg_m2, DT_S)
    return body, tilts, pos


@pytest.mark.parametrize("beta_deg", [90.0, 30.0])
def test_reaches_a_set_point_folded_or_not(beta_deg: float) -> None:
    target = np.array([2.0, -1.5, -1.0])
    body, tilts, _ = _fly(target, 10.0, math.radians(beta_deg), yaw_d=0.7)
    assert np.linalg.norm(body.position_ned_m - target) < 0.03
    assert np.linalg.norm(body.velocity_ned_m_s) < 0.03
    assert max(tilts) <= C.position.max_tilt_rad + 1e-9
    yaw = math.atan2(body.R[1, 0], body.R[0, 0])
    assert yaw == pytest.approx(0.7, abs=math.radians(0.5))


def test_integrator_learns_an_unknown_mass() -> None:
    """The vehicle is 25 % heavier than the controller believes: the z integrator takes up the difference."""
    target = np.array([0.0, 0.0, -1.0])
    body, _, pos = _fly(target, 12.0, math.pi / 2, true_mass_kg=1.25 * P.total_mass_kg)
    assert np.linalg.norm(body.position_ned_m - target) < 0.02
    # The integrator holds the missing 25 % of g, in the up (-z) direction.
    out = pos.update(body.position_ned_m, body.velocity_ned_m_s, body.R, target, heading_vector(0.0), DT_S)
    assert out.integrator_ned_m_s2[2] == pytest.approx(-0.25 * GRAVITY_M_S2, abs=0.1)


def test_anti_windup_stops_integrating_into_the_tilt_limit() -> None:
    """Pinned far from the set-point: the tilt limit binds and the integrator stops where it binds."""
    g = C.position
    pos = PositionController(g, P.total_mass_kg, MAX_THRUST_N)
    zero = np.zeros(3)
    for _ in range(5000):
        out = pos.update(zero, zero, np.eye(3), np.array([100.0, 0.0, 0.0]), heading_vector(0.0), DT_S)
    assert out.saturated
    tilt = math.atan2(math.hypot(*out.thrust_force_ned_n[:2]), -out.thrust_force_ned_n[2])
    assert tilt == pytest.approx(g.max_tilt_rad, abs=1e-9)
    # Integration stopped at the acceleration where the tilt limit starts to bind, below its own clamp.
    binding = math.tan(g.max_tilt_rad) * GRAVITY_M_S2 - g.velocity_p_xy_1_s * g.max_speed_xy_m_s
    assert abs(out.integrator_ned_m_s2[0]) <= min(binding, g.integrator_limit_xy_m_s2) + 0.05
    assert abs(out.integrator_ned_m_s2[0]) < g.integrator_limit_xy_m_s2


def test_integrator_clamp_holds() -> None:
    gains = PositionGains(velocity_i_xy_1_s2=50.0, integrator_limit_xy_m_s2=0.5,
                          max_tilt_rad=math.radians(80))
    pos = PositionController(gains, P.total_mass_kg, MAX_THRUST_N)
    zero = np.zeros(3)
    for _ in range(500):
        out = pos.update(zero, np.array([0.0, 0.3, 0.0]), np.eye(3), zero, heading_vector(0.0), DT_S)
    assert abs(out.integrator_ned_m_s2[1]) == pytest.approx(0.5)


def test_hover_output_and_limits() -> None:
    pos = PositionController(C.position, P.total_mass_kg, MAX_THRUST_N)
    zero = np.zeros(3)
    out = pos.update(zero, zero, np.eye(3), zero, heading_vector(math.radians(30)), DT_S)
    assert out.thrust_n == pytest.approx(P.total_mass_kg * GRAVITY_M_S2)
    c, s = math.cos(math.radians(30)), math.sin(math.radians(30))
    np.testing.assert_allclose(out.R_d, np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), atol=1e-12)
    # Commanding a dive faster than gravity keeps the minimum thrust and stays upright.
    dive = pos.update(zero, zero, np.eye(3), zero, heading_vector(0.0), DT_S,
                      acceleration_feedforward_ned_m_s2=np.array([0.0, 0.0, 2.0 * GRAVITY_M_S2]))
    assert dive.thrust_n == pytest.approx(C.position.min_thrust_fraction * P.total_mass_kg * GRAVITY_M_S2)
    assert dive.R_d[2, 2] == pytest.approx(1.0)
    # Upside down, the thrust along the current b3 is clamped at zero rather than pushing the wrong way.
    flipped = np.diag([1.0, -1.0, -1.0])
    assert pos.update(zero, zero, flipped, zero, heading_vector(0.0), DT_S).thrust_n == 0.0
    with pytest.raises(ValueError):
        pos.update(zero, zero, np.eye(3), zero, heading_vector(0.0), 0.0)
    with pytest.raises(ValueError):
        PositionController(C.position, P.total_mass_kg, 1.0)
