"""Each physics kernel (squeeze_onboard/sim/dynamics) on its own: the physics it models, checked against
an independent statement of it (numpy cross products, the defining equation's residual, exact solutions)
rather than against the step it is part of (the reference runs pin that, test_sim_reference.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from squeeze_onboard.model import VehicleParams
from squeeze_onboard.sim import PhysicsParams, Simulation, load_world
from squeeze_onboard.sim.dynamics.contact_force import penalty_force
from squeeze_onboard.sim.dynamics.contacts import part_contacts
from squeeze_onboard.sim.dynamics.drag import drag_force, drag_torque
from squeeze_onboard.sim.dynamics.geometry import arm_geometry, rotation
from squeeze_onboard.sim.dynamics.ground import floor_contacts
from squeeze_onboard.sim.dynamics.hinges import hinge_torques, stop_torque
from squeeze_onboard.sim.dynamics.imu import imu_reading
from squeeze_onboard.sim.dynamics.motors import motor_lag, thrust_wrench
from squeeze_onboard.sim.dynamics.params import KernelParams, kernel_params, obstacle_table
from squeeze_onboard.sim.dynamics.rigid_body import accelerations, angular_momentum, body_rate, integrate
from squeeze_onboard.sim.dynamics.state import (
    FD_COLUMNS,
    FD_DEPTH,
    FD_NORMAL,
    FD_OBSTACLE,
    FD_PART,
    GROUND,
    PART_GEAR1,
    Body,
    table_rows,
)

UNFOLDED = (math.pi / 2, math.pi / 2)
LEVEL = (1.0, 0.0, 0.0, 0.0)
ZERO3 = (0.0, 0.0, 0.0)
vec3 = st.tuples(*[st.floats(-5.0, 5.0)] * 3)


def params(rigid: bool = False, clamped: bool = False, **physics: float | bool) -> KernelParams:
    return kernel_params(VehicleParams(), PhysicsParams(**physics), rigid=rigid, clamped=clamped)  # type: ignore[arg-type]


def _sym(s: tuple[float, ...]) -> np.ndarray:
    xx, xy, xz, yy, yz, zz = s
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


# ------------------------------------------------------------------ motors


def test_motor_lag_is_the_exact_first_order_response() -> None:
    p = params()
    tau_s = VehicleParams().motor_time_constant_s
    f, cmd = (0.0, 1.0, 2.0, 0.5), (2.0, 1.0, 0.0, 1.5)
    n = 30
    for _ in range(n):
        f = motor_lag(f, cmd, p.alpha)
    decay = math.exp(-n * p.dt / tau_s)  # f(t) = cmd + (f0 - cmd) e^(-t / tau)
    expected = [c + (f0 - c) * decay for f0, c in zip((0.0, 1.0, 2.0, 0.5), cmd, strict=True)]
    assert f == pytest.approx(expected, abs=1e-12)


@settings(max_examples=40, deadline=None)
@given(st.tuples(*[st.floats(0.0, 3.0)] * 4), st.floats(0.5, math.pi / 2), st.floats(0.5, math.pi / 2))
def test_thrust_wrench_is_the_sum_of_rotor_forces_and_yaw_moments(
    f: tuple[float, float, float, float], b1: float, b2: float
) -> None:
    p = params()
    geo = arm_geometry(p, (b1, b2), (0.0, 0.0))
    fz, tau, Q = thrust_wrench(p, geo, f, (0.0, 0.0, 0.0, 0.0), ZERO3, (0.0, 0.0))
    assert fz == pytest.approx(-sum(f))  # body z points down: thrust is negative z
    rotors = (geo.r1, geo.r2, geo.r3, geo.r4)
    moment = sum(np.cross(r, (0.0, 0.0, -fk)) for r, fk in zip(rotors, f, strict=True))
    yaw = sum(k * fk for k, fk in zip(p.ky, f, strict=True))
    assert np.array(tau[:2]) == pytest.approx(moment[:2], abs=1e-12)
    assert tau[2] == pytest.approx(yaw, abs=1e-12)
    assert Q == (0.0, 0.0)  # rotor_torque_on_arm off by default


def test_equal_thrust_unfolded_gives_no_roll_or_pitch_and_a_lost_rotor_gives_both() -> None:
    p = params()
    geo = arm_geometry(p, UNFOLDED, (0.0, 0.0))
    hover = (1.0, 1.0, 1.0, 1.0)
    fz, tau, _ = thrust_wrench(p, geo, hover, (0.0, 0.0, 0.0, 0.0), ZERO3, (0.0, 0.0))
    assert fz == -4.0 and abs(tau[0]) < 1e-15 and abs(tau[1]) < 1e-15
    fz, tau, _ = thrust_wrench(p, geo, hover, (1.0, 0.0, 0.0, 0.0), ZERO3, (0.0, 0.0))
    assert fz == -3.0 and tau[1] < -0.1  # rotor 1 (front) lost: the nose drops (pitch down)


def test_rotor_drag_torque_reaches_the_hinges_only_when_enabled() -> None:
    p = params(rotor_torque_on_arm=True)
    geo = arm_geometry(p, UNFOLDED, (0.0, 0.0))
    _, _, hinge = thrust_wrench(p, geo, (0.0, 2.0, 0.0, 3.0), (0.0, 0.0, 0.0, 0.0), ZERO3, (0.1, 0.2))
    assert hinge == pytest.approx((0.1 + p.ky[1] * 2.0, 0.2 - p.ky[3] * 3.0))


# ------------------------------------------------------------------ hinges


@settings(max_examples=40, deadline=None)
@given(st.floats(0.6, 1.5), st.floats(-3.0, 3.0))
def test_hinge_spring_pulls_towards_rest_and_friction_opposes_the_rate(beta: float, rate: float) -> None:
    p = params(hinge_stops=False)
    q1, q2 = hinge_torques(p, (beta, beta), (rate, 0.0), (0.0, 0.0))
    assert q1 == pytest.approx(-p.k_spring * (beta - p.rest) - p.c_hinge * rate)
    assert q2 == pytest.approx(-p.k_spring * (beta - p.rest))
    assert (q2 > 0.0) == (beta < p.rest)  # folded below the rest angle: the spring opens the arm


def test_hinge_stops_push_back_past_either_stop_and_never_pull() -> None:
    p = params()
    past = 0.01
    assert stop_torque(p, p.b_unf + past, 0.0) == pytest.approx(-p.k_stop * past)
    assert stop_torque(p, p.b_fold - past, 0.0) == pytest.approx(p.k_stop * past)
    assert stop_torque(p, 0.5 * (p.b_unf + p.b_fold), 5.0) == 0.0  # between the stops: free
    # leaving the stop fast, the damping would pull the arm back into it: clipped to no torque
    assert stop_torque(p, p.b_unf + past, -100.0) == 0.0
    assert stop_torque(p, p.b_fold - past, 100.0) == 0.0
    # the stop adds to the spring; a rigid airframe has no hinge torques at all
    beyond = (p.b_unf + past, p.b_unf + past)
    assert hinge_torques(p, beyond, (0.0, 0.0), (0.0, 0.0))[0] < hinge_torques(
        params(hinge_stops=False), beyond, (0.0, 0.0), (0.0, 0.0))[0]
    assert hinge_torques(params(rigid=True), beyond, (1.0, 1.0), (0.3, 0.4)) == (0.3, 0.4)


# ------------------------------------------------------------------ ground and contact force


def _floor(p: KernelParams, z_ned_m: float, q: tuple[float, float, float, float] = LEVEL
           ) -> tuple[int, bool, bool, np.ndarray]:
    geo = arm_geometry(p, UNFOLDED, (0.0, 0.0))
    found = np.zeros((table_rows(0), FD_COLUMNS))
    n, on_ground, crashed = floor_contacts(p, rotation(q), (0.0, 0.0, z_ned_m), geo, found, 0, False)
    return n, on_ground, crashed, found[:n]


def test_the_floor_touches_only_feet_that_penetrate_it_pushing_up() -> None:
    p = params()
    sim = Simulation(VehicleParams(), PhysicsParams(), load_world("open"))
    touch_z = sim.rest_height_ned_m() - VehicleParams().total_mass_kg * p.g / (4.0 * p.k_gr)  # feet at z = 0
    assert _floor(p, touch_z - 1e-4)[:3] == (0, False, False)  # 0.1 mm above: nothing
    n, on_ground, crashed, rows = _floor(p, touch_z + 1e-3)
    assert (n, on_ground, crashed) == (4, True, False)
    assert set(rows[:, FD_PART].astype(int)) == set(range(PART_GEAR1, PART_GEAR1 + 4))
    assert (rows[:, FD_OBSTACLE] == GROUND).all()
    assert rows[:, FD_NORMAL:FD_NORMAL + 3] == pytest.approx(np.tile([0.0, 0.0, -1.0], (4, 1)))
    assert rows[:, FD_DEPTH] == pytest.approx([1e-3] * 4, abs=1e-12)


def test_on_the_floor_tipped_past_the_crash_tilt_is_a_crash() -> None:
    p = params()
    tilt = math.acos(p.cos_crash_tilt) + 0.1
    q = (math.cos(tilt / 2), math.sin(tilt / 2), 0.0, 0.0)
    n, on_ground, crashed, _ = _floor(p, -0.05, q)
    assert n > 0 and on_ground and crashed


@settings(max_examples=60, deadline=None)
@given(st.floats(0.0, 2e-3), vec3)
def test_penalty_force_pushes_out_never_pulls_and_friction_opposes_slip(depth: float, vP: tuple) -> None:
    p = params()
    normal = (0.0, 1.0, 0.0)
    vn = vP[1]
    for floor in (False, True):
        pushes, f = penalty_force(p, depth, vP, vn, normal, floor, 1.0, 1.0)
        fn = f[1]
        assert pushes == (fn > 0.0)
        assert fn >= 0.0  # never pulls the vehicle into the obstacle
        if depth == 0.0 and vn >= 0.0:
            assert not pushes  # no penetration and not approaching: no force
        tangential = np.array([f[0], 0.0, f[2]])
        slip = np.array([vP[0], 0.0, vP[2]])
        assert tangential @ slip <= 0.0
        mu = p.mu_gr if floor else p.mu_c
        assert np.linalg.norm(tangential) <= mu * fn + 1e-12


def test_a_guard_pressed_on_a_wall_touches_it_along_its_outward_normal() -> None:
    p = params()
    world = load_world("passageway")
    obstacles = obstacle_table(world)
    geo = arm_geometry(p, UNFOLDED, (0.0, 0.0))
    found = np.zeros((table_rows(len(world.obstacles)), FD_COLUMNS))
    north = world.walls[0].center_ne_m[0]
    n, crashed, _ = part_contacts(p, obstacles, rotation(LEVEL), (north, 0.0, -0.8), geo, found, 0, False)
    # unfolded (0.4 m wide) centred in the 0.29 m passage: guards 2 and 4 are deep in the walls
    assert n == 2 and not crashed
    for row in found[:n]:
        east_normal = row[FD_NORMAL + 1]
        guard_east = -1.0 if int(row[FD_PART]) == 1 else 1.0  # guard 2 on the west (-east) side
        assert east_normal == pytest.approx(-guard_east)  # pointing out of the wall, towards the vehicle
        assert row[FD_DEPTH] > 0.0
    far = (north - 2.0, 0.0, -0.8)
    assert part_contacts(p, obstacles, rotation(LEVEL), far, geo, found, 0, False)[0] == 0


# ------------------------------------------------------------------ drag


@settings(max_examples=60, deadline=None)
@given(vec3, vec3)
def test_drag_opposes_velocity_and_body_rate(v: tuple, w: tuple) -> None:
    p = params()
    f = np.array(drag_force(p, v))
    speed = float(np.linalg.norm(v))
    assert f == pytest.approx(-p.k_drag * speed * np.array(v), abs=1e-12)  # quadratic, along -v
    assert f @ np.array(v) <= 0.0
    assert np.array(drag_torque(p, w)) @ np.array(w) <= 0.0


# ------------------------------------------------------------------ rigid body


def _body(p: KernelParams, w: tuple, beta: tuple = UNFOLDED, beta_rate: tuple = (0.0, 0.0)) -> Body:
    geo = arm_geometry(p, beta, beta_rate)
    L = angular_momentum(rotation(LEVEL), geo, w, beta_rate)
    return Body((0.0, 0.0, -1.0), ZERO3, LEVEL, L, beta, beta_rate, (0.0, 0.0, 0.0, 0.0))


def test_free_fall_gains_g_t_of_speed_and_keeps_attitude_and_momentum() -> None:
    p = params(rigid=True)
    body = _body(p, ZERO3)
    n = 200
    for _ in range(n):
        geo = arm_geometry(p, body.beta, body.beta_rate)
        body = integrate(p, geo, rotation(body.q), body, ZERO3, ZERO3, (0.0, 0.0))
    t = n * p.dt
    assert body.v == pytest.approx((0.0, 0.0, p.g * t), rel=1e-12)
    # semi-implicit Euler: x_n = x_0 + g dt^2 n (n + 1) / 2
    assert body.x[2] == pytest.approx(-1.0 + p.g * p.dt * p.dt * n * (n + 1) / 2, rel=1e-12)
    assert body.q == LEVEL and body.L == ZERO3


@pytest.mark.parametrize("rigid", [True, False])
def test_torque_free_spin_keeps_angular_momentum_and_energy(rigid: bool) -> None:
    p = params(rigid=rigid, hinge_stops=False, hinge_damping_nm_s_rad=0.0, gravity_m_s2=0.0)
    body = _body(p, (2.0, -1.0, 4.0), beta=(1.2, 1.4))
    L0 = body.L

    def energy(b: Body) -> float:  # of the rigid body: w . H / 2
        w, H = body_rate(rotation(b.q), b.L, arm_geometry(p, b.beta, b.beta_rate), b.beta_rate)
        return 0.5 * float(np.dot(w, H))

    e0 = energy(body)
    for _ in range(2000):
        geo = arm_geometry(p, body.beta, body.beta_rate)
        R = rotation(body.q)
        w, H = body_rate(R, body.L, geo, body.beta_rate)
        Q = hinge_torques(p, body.beta, body.beta_rate, (0.0, 0.0))
        _, beta_acc = accelerations(p, geo, R, ZERO3, ZERO3, w, H, body.beta_rate, Q)
        body = integrate(p, geo, R, body, ZERO3, ZERO3, beta_acc)
    assert body.L == L0  # no torque: the world angular momentum is not touched at all
    assert math.fsum(c * c for c in body.q) == pytest.approx(1.0, abs=1e-14)
    if rigid:  # the semi-implicit scheme keeps the energy to first order in dt: 0.3 % over these 2 s
        assert energy(body) == pytest.approx(e0, rel=1e-2)


@settings(max_examples=30, deadline=None)
@given(vec3, vec3, st.floats(0.6, math.pi / 2), st.floats(0.6, math.pi / 2), st.floats(-2.0, 2.0),
       st.floats(-2.0, 2.0))
def test_accelerations_solve_the_body_and_hinge_equations(
    tau: tuple, w: tuple, b1: float, b2: float, bd1: float, bd2: float
) -> None:
    """[[J, A], [A^T, B]] [w_dot; beta_ddot] = [rhs_w; rhs_beta]: the Schur solve's residual, with the
    right-hand sides at zero rates (then rhs_w = tau and rhs_beta = Q)."""
    p = params(gravity_m_s2=0.0)
    geo = arm_geometry(p, (b1, b2), (0.0, 0.0))
    Q = (0.01 * bd1, 0.01 * bd2)
    w_dot, bdd = accelerations(p, geo, rotation(LEVEL), tau, ZERO3, ZERO3, ZERO3, (0.0, 0.0), Q)
    A = np.array([geo.a1, geo.a4]).T
    B12 = -p.m * p.C * float(np.dot(geo.t2, geo.t4))
    M = np.block([[_sym(geo.J), A], [A.T, np.array([[p.b11, B12], [B12, p.b11]])]])
    residual = M @ np.array([*w_dot, *bdd]) - np.array([*tau, *Q])
    assert np.abs(residual).max() < 1e-12 * (1.0 + np.abs([*tau, *Q]).max())
    # a rigid airframe: J w_dot = tau - w x J w (the paper's eq. dynamics)
    pr = params(rigid=True, gravity_m_s2=0.0)
    geo = arm_geometry(pr, UNFOLDED, (0.0, 0.0))
    J = _sym(geo.J)
    H = tuple(J @ np.array(w))
    w_dot, bdd = accelerations(pr, geo, rotation(LEVEL), tau, ZERO3, w, H, (0.0, 0.0), (0.0, 0.0))
    assert bdd == (0.0, 0.0)
    assert J @ np.array(w_dot) == pytest.approx(np.array(tau) - np.cross(w, H), abs=1e-9)


# ------------------------------------------------------------------ IMU


def test_an_imu_off_the_axis_of_a_steady_spin_reads_the_centripetal_acceleration() -> None:
    wz, r = 3.0, 0.1
    a = imu_reading((0.0, 0.0, wz), ZERO3, (0.0, 0.0, -9.81), (r, 0.0, 0.0), (0.0, 0.0), (0.0, 0.0))
    assert a == pytest.approx((-wz * wz * r, 0.0, -9.81))
