"""Rigid body + folding arms: equilibria, the hinge's 2nd-order response, conservation laws, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from sim_mechanics import angular_momentum_ned, kinetic_energy_j, spring_energy_j

from squeeze_onboard.errors import ConfigError
from squeeze_onboard.model import VehicleParams, allocation_matrix, mass_properties
from squeeze_onboard.model.rotations import quat_to_euler_zyx, quat_to_rotation
from squeeze_onboard.sim import MotorCommandError, PhysicsParams, SimState, Simulation, load_world
from squeeze_onboard.sim.dynamics.geometry import arm_geometry, readout_geometry
from squeeze_onboard.sim.dynamics.params import kernel_params

AIR_NED_M = (0.0, 0.0, -5.0)  # far above the floor: no ground contact
SWING_BETA_RAD = (0.9, 1.3)
SWING_BETA_RATE_RAD_S = (2.0, -1.0)
SWING_OMEGA_RAD_S = (0.5, -0.3, 1.0)


def _hover_thrust(vehicle: VehicleParams, gravity: float) -> np.ndarray:
    cam = allocation_matrix(vehicle, math.pi / 2, math.pi / 2)
    return np.linalg.solve(cam, [vehicle.total_mass_kg * gravity, 0.0, 0.0, 0.0])


def _swing(vehicle: VehicleParams, physics: PhysicsParams) -> Simulation:
    sim = Simulation(vehicle, physics, load_world("open"))
    sim.reset(AIR_NED_M, 0.3, beta_rad=SWING_BETA_RAD, beta_rate_rad_s=SWING_BETA_RATE_RAD_S,
              omega_frd_rad_s=SWING_OMEGA_RAD_S, velocity_ned_m_s=(0.1, -0.05, 0.0))
    return sim


def _energy(vehicle: VehicleParams, state: SimState) -> float:
    return kinetic_energy_j(vehicle, state) + spring_energy_j(vehicle, state)


def test_hover_thrust_holds_the_vehicle_still(vehicle: VehicleParams, physics: PhysicsParams) -> None:
    sim = Simulation(vehicle, physics, load_world("open"))
    thrust = _hover_thrust(vehicle, physics.gravity_m_s2)
    assert thrust.sum() == pytest.approx(vehicle.total_mass_kg * physics.gravity_m_s2)
    start = sim.reset((0.0, 0.0, -0.8), 0.4, motor_thrust_n=thrust)
    sim.command_motors(thrust)
    end = sim.step(2000)
    assert end.time_s == pytest.approx(2.0)
    assert np.abs(end.position_ned_m - start.position_ned_m).max() < 1e-9
    assert np.abs(end.velocity_ned_m_s).max() < 1e-9
    assert np.abs(end.quat_wxyz - start.quat_wxyz).max() < 1e-9
    assert np.abs(end.omega_frd_rad_s).max() < 1e-9
    assert end.beta_rad == pytest.approx([math.pi / 2] * 2, abs=1e-9)
    assert not end.on_ground and not end.crashed
    # the body accelerometer reads the thrust per unit mass along -z: thrust is normal to the arm plane
    assert end.specific_force_frd_m_s2 == pytest.approx([0.0, 0.0, -physics.gravity_m_s2], abs=1e-9)


def test_less_thrust_than_weight_sinks(vehicle: VehicleParams, physics: PhysicsParams) -> None:
    sim = Simulation(vehicle, physics, load_world("open"))
    thrust = 0.9 * _hover_thrust(vehicle, physics.gravity_m_s2)
    sim.reset((0.0, 0.0, -2.0), 0.0, motor_thrust_n=thrust)
    sim.command_motors(thrust)
    s = sim.step(100)
    # 10 % of g downwards; drag is negligible at these speeds
    assert s.velocity_ned_m_s[2] == pytest.approx(0.1 * physics.gravity_m_s2 * 0.1, rel=1e-2)


def test_motor_lag_is_first_order(vehicle: VehicleParams, physics: PhysicsParams) -> None:
    sim = Simulation(vehicle, physics, load_world("open"))
    sim.reset(AIR_NED_M, 0.0)
    command = np.array([3.0, 2.0, 1.0, 4.0])
    sim.command_motors(command)
    steps = round(vehicle.motor_time_constant_s / sim.dt_s)
    s = sim.step(steps)
    expected = command * (1.0 - math.exp(-steps * sim.dt_s / vehicle.motor_time_constant_s))
    assert s.motor_thrust_n == pytest.approx(expected, rel=1e-9)
    assert s.motor_thrust_n == pytest.approx(0.632 * command, rel=1e-3)


def test_motor_commands_are_clamped_and_validated(vehicle: VehicleParams, physics: PhysicsParams) -> None:
    sim = Simulation(vehicle, physics, load_world("open"))
    sim.reset(AIR_NED_M, 0.0, motor_thrust_n=[1.0, 1.0, 1.0, 1.0])
    sim.command_motors([100.0, 0.01, 0.0, -3.0])
    for bad in ([1.0, 2.0, 3.0], [1.0, float("nan"), 1.0, 1.0], "fast", [1.0, 1.0, 1.0, float("inf")]):
        with pytest.raises(MotorCommandError, match="motor thrust command"):
            sim.command_motors(bad)  # type: ignore[arg-type]
    s = sim.step(2000)  # the last valid command still holds
    assert s.motor_thrust_n == pytest.approx(
        [vehicle.motor_thrust_max_n, vehicle.motor_thrust_min_n, 0.0, 0.0], abs=1e-9)


def test_rests_level_on_the_ground_without_bouncing(vehicle: VehicleParams, physics: PhysicsParams) -> None:
    sim = Simulation(vehicle, physics, load_world("gap"))
    start = sim.state
    assert start.position_ned_m[:2] == pytest.approx([0.0, 0.0])
    heights = [sim.step(10).position_ned_m[2] for _ in range(200)]
    end = sim.state
    assert max(heights) - min(heights) < 1e-6
    assert np.abs(end.velocity_ned_m_s).max() < 1e-6
    assert end.on_ground and not end.crashed
    assert end.quat_wxyz == pytest.approx([1.0, 0.0, 0.0, 0.0], abs=1e-9)
    assert sorted(c.part for c in end.contacts) == ["gear1", "gear2", "gear3", "gear4"]
    weight = sum(-c.force_ned_n[2] for c in end.contacts)
    assert weight == pytest.approx(vehicle.total_mass_kg * physics.gravity_m_s2, rel=1e-6)
    # a reset on the floor restores the same resting pose
    again = sim.reset((0.3, 0.2, 0.0), 0.0)
    assert again.position_ned_m[2] == pytest.approx(start.position_ned_m[2])


@pytest.mark.parametrize(("drop_m", "crash"), [(0.1, False), (1.0, True)])
def test_landing_impact(vehicle: VehicleParams, physics: PhysicsParams, drop_m: float, crash: bool) -> None:
    sim = Simulation(vehicle, physics, load_world("open"))
    rest = sim.rest_height_ned_m()
    sim.reset((0.0, 0.0, rest - drop_m), 0.0)
    max_rebound = -math.inf
    touched = False
    for _ in range(150):
        s = sim.step(10)
        touched = touched or s.on_ground
        if touched:
            max_rebound = max(max_rebound, rest - s.position_ned_m[2])
    assert s.on_ground
    assert s.crashed is crash
    if not crash:
        assert max_rebound < 0.005  # lands and stays down: no bounce higher than 5 mm


def _damped_response(
    x0: float, inertia: float, damping: float, stiffness: float, t: np.ndarray
) -> np.ndarray:
    wn = math.sqrt(stiffness / inertia)
    zeta = damping / (2.0 * math.sqrt(stiffness * inertia))
    wd = wn * math.sqrt(1.0 - zeta**2)
    return x0 * np.exp(-zeta * wn * t) * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t))


@pytest.mark.parametrize("damping", [0.0, 0.003, 0.01])
def test_spring_gives_the_analytic_second_order_response(vehicle: VehicleParams, damping: float) -> None:
    """I beta'' + c beta' + k (beta - 90 deg) = 0 with I = m l^2 (body on a test stand, stops off)."""
    physics = PhysicsParams(hinge_damping_nm_s_rad=damping, hinge_stops=False)
    sim = Simulation(vehicle, physics, load_world("open"), clamped=True)
    x0 = (-math.radians(20.0), math.radians(15.0))
    rest = vehicle.spring_rest_rad
    sim.reset(AIR_NED_M, 0.0, beta_rad=(rest + x0[0], rest + x0[1]))
    times, betas = [], []
    for _ in range(300):
        s = sim.step(5)
        times.append(s.time_s)
        betas.append(s.beta_rad - rest)
    t = np.array(times)
    inertia = vehicle.arm_hinge_inertia_kg_m2
    for i in range(2):
        expected = _damped_response(x0[i], inertia, damping, vehicle.spring_stiffness_nm_rad, t)
        error = np.abs(np.array(betas)[:, i] - expected).max()
        assert error < 0.01 * abs(x0[i]), f"arm {i}: max deviation {error} rad"
    # arm IMU gyros see the fold rate with the signs of topics.ArmImuSample (body held still)
    assert s.arm_gyro_rad_s[0][2] == pytest.approx(s.beta_rate_rad_s[0])
    assert s.arm_gyro_rad_s[1][2] == pytest.approx(-s.beta_rate_rad_s[1])


def test_spring_period_matches_sqrt_inertia_over_stiffness(vehicle: VehicleParams) -> None:
    physics = PhysicsParams(hinge_damping_nm_s_rad=0.0, hinge_stops=False)
    sim = Simulation(vehicle, physics, load_world("open"), clamped=True)
    rest = vehicle.spring_rest_rad
    sim.reset(AIR_NED_M, 0.0, beta_rad=(rest - 0.3, rest - 0.3))
    crossings = []
    previous = -0.3
    for _ in range(2000):
        s = sim.step()
        x = s.beta_rad[0] - rest
        if previous < 0.0 <= x:
            crossings.append(s.time_s)
        previous = x
    period = float(np.mean(np.diff(crossings)))
    expected = 2 * math.pi * math.sqrt(vehicle.arm_hinge_inertia_kg_m2 / vehicle.spring_stiffness_nm_rad)
    assert period == pytest.approx(expected, rel=5e-3)


def test_released_folded_arm_returns_to_the_unfolded_stop(
    vehicle: VehicleParams, physics: PhysicsParams
) -> None:
    sim = Simulation(vehicle, physics, load_world("open"), clamped=True)
    folded = vehicle.beta_folded_rad
    sim.reset(AIR_NED_M, 0.0, beta_rad=(folded, folded + 0.2))
    peak = 0.0
    for _ in range(300):
        s = sim.step(10)
        peak = max(peak, float(s.beta_rad.max()))
    assert s.beta_rad == pytest.approx([vehicle.beta_unfolded_rad] * 2, abs=math.radians(0.2))
    assert np.abs(s.beta_rate_rad_s).max() < 1e-3
    # the stop catches the arm arriving at ~13 rad/s: it overshoots 90 deg by a few degrees (spring alone: 61)
    assert peak < vehicle.beta_unfolded_rad + math.radians(4.0)


def test_rigid_variant_keeps_its_arms(vehicle: VehicleParams, physics: PhysicsParams) -> None:
    sim = Simulation(vehicle, physics, load_world("open"), rigid=True)
    s = sim.reset(AIR_NED_M, 0.0, beta_rad=(1.0, 1.0), beta_rate_rad_s=(3.0, 3.0))
    assert s.beta_rad == pytest.approx([math.pi / 2] * 2)
    s = sim.step(500)
    assert s.beta_rad == pytest.approx([math.pi / 2] * 2)
    assert s.beta_rate_rad_s == pytest.approx([0.0, 0.0])


def test_angular_momentum_is_conserved_with_arms_swinging(
    vehicle: VehicleParams, free_physics: PhysicsParams
) -> None:
    sim = _swing(vehicle, free_physics)
    L0 = angular_momentum_ned(vehicle, sim.state)
    assert np.linalg.norm(L0) > 1e-3
    omega_z = []
    for _ in range(50):
        s = sim.step(100)
        omega_z.append(s.omega_frd_rad_s[2])
        assert np.abs(angular_momentum_ned(vehicle, s) - L0).max() < 1e-12 * np.linalg.norm(L0)
    # the arms really exchange momentum with the body: its rate changes while L does not
    assert max(omega_z) - min(omega_z) > 0.1


def test_cg_moves_uniformly_while_the_geometric_centre_does_not(
    vehicle: VehicleParams, free_physics: PhysicsParams
) -> None:
    sim = _swing(vehicle, free_physics)
    s0 = sim.state
    centres = []
    for _ in range(20):
        s = sim.step(100)
        expected = s0.position_ned_m + s0.velocity_ned_m_s * s.time_s
        assert s.position_ned_m == pytest.approx(expected, abs=1e-12)
        R = quat_to_rotation(s.quat_wxyz)
        cg_q = mass_properties(vehicle, *s.beta_rad).cg_m
        centres.append(s.position_ned_m - R @ cg_q - s0.velocity_ned_m_s * s.time_s)
    drift = np.ptp(np.array(centres), axis=0)
    assert drift.max() > 1e-3  # the hinge point (geometric centre) wobbles as the arms swing


def test_free_swing_energy_drift_is_bounded_and_shrinks_with_the_step(vehicle: VehicleParams) -> None:
    worst = {}
    for rate in (1000.0, 4000.0):
        physics = PhysicsParams(step_rate_hz=rate, gravity_m_s2=0.0, hinge_damping_nm_s_rad=0.0,
                                hinge_stops=False, drag_coeff_n_s2_m2=0.0, angular_drag_nm_s_rad=0.0)
        sim = _swing(vehicle, physics)
        e0 = _energy(vehicle, sim.state)
        errors = []
        for _ in range(100):
            errors.append(abs(_energy(vehicle, sim.step(round(rate / 20))) - e0) / e0)
        first, second = max(errors[:50]), max(errors[50:])
        assert max(first, second) < 0.01
        assert second < 2.0 * first  # bounded oscillation, not a growing drift
        worst[rate] = max(errors)
    # a first-order integrator of the right equations: 4x smaller step, ~4x smaller error
    assert worst[4000.0] < 0.35 * worst[1000.0]


def test_rigid_tumble_conserves_momentum_and_energy(
    vehicle: VehicleParams, free_physics: PhysicsParams
) -> None:
    sim = Simulation(vehicle, free_physics, load_world("open"), rigid=True)
    s = sim.reset(AIR_NED_M, 0.0, omega_frd_rad_s=(3.0, 0.2, 1.0))
    L0, e0 = angular_momentum_ned(vehicle, s), _energy(vehicle, s)
    s = sim.step(3000)
    assert np.abs(angular_momentum_ned(vehicle, s) - L0).max() < 1e-12
    assert _energy(vehicle, s) == pytest.approx(e0, rel=0.02)
    assert np.linalg.norm(s.quat_wxyz) == pytest.approx(1.0, abs=1e-12)
    R = quat_to_rotation(s.quat_wxyz)
    assert np.abs(R.T @ R - np.eye(3)).max() < 1e-12


def _assert_same(a: SimState, b: SimState) -> None:
    for name in SimState.__slots__:
        va, vb = getattr(a, name), getattr(b, name)
        if isinstance(va, np.ndarray):
            assert np.array_equal(va, vb), name
        else:
            assert va == vb, name


def test_same_inputs_give_bit_identical_runs(vehicle: VehicleParams, physics: PhysicsParams) -> None:
    world = load_world("gap")
    runs = []
    for _ in range(2):
        sim = Simulation(vehicle, physics, world, seed=7)
        sim.reset(world.start_ned_m, 0.05, motor_thrust_n=_hover_thrust(vehicle, physics.gravity_m_s2))
        sim.set_external_wrench(force_ned_n=(3.0, 0.2, 0.0))
        states = []
        for i in range(30):
            sim.command_motors(_hover_thrust(vehicle, physics.gravity_m_s2) * (1.0 + 0.01 * (i % 3)))
            states.append(sim.step(50))
        runs.append(states)
    assert any(s.contacts for s in runs[0])  # the run did hit the beams
    for a, b in zip(*runs, strict=True):
        _assert_same(a, b)


@settings(max_examples=60, deadline=None)
@given(st.floats(0.4, math.pi / 2), st.floats(0.4, math.pi / 2))
def test_inner_geometry_equals_mass_properties(b1: float, b2: float) -> None:
    """The step's J(beta) (unrolled) and the readout's (mass by mass) are eq. (moi) about eq. (cg)."""
    vehicle = VehicleParams()
    p = kernel_params(vehicle, PhysicsParams(), rigid=False, clamped=False)
    props = mass_properties(vehicle, b1, b2)
    for geo in (arm_geometry(p, (b1, b2), (0.0, 0.0)), readout_geometry(p, (b1, b2), (0.0, 0.0))):
        inertia, inverse = _sym(geo.J), _sym(geo.Ji)
        assert np.array(geo.c) == pytest.approx(props.cg_m, abs=1e-15)
        assert inertia == pytest.approx(props.inertia_kg_m2, rel=1e-12, abs=1e-15)
        assert inverse @ props.inertia_kg_m2 == pytest.approx(np.eye(3), abs=1e-9)


def _sym(s: tuple[float, ...]) -> np.ndarray:
    xx, xy, xz, yy, yz, zz = s
    return np.array([[xx, xy, xz], [xy, yy, yz], [xz, yz, zz]])


@settings(max_examples=30, deadline=None)
@given(st.floats(0.5, math.pi / 2), st.floats(0.5, math.pi / 2), st.floats(-3, 3), st.floats(-3, 3),
       st.floats(-2, 2), st.floats(-2, 2), st.floats(-2, 2))
def test_inner_loop_body_rate_matches_independent_momentum(
    b1: float, b2: float, bd1: float, bd2: float, wx: float, wy: float, wz: float
) -> None:
    """The inner loop's J(beta), A(beta) (inline code) reproduce the model's angular momentum."""
    vehicle = VehicleParams()
    physics = PhysicsParams(gravity_m_s2=0.0, drag_coeff_n_s2_m2=0.0, angular_drag_nm_s_rad=0.0)
    sim = Simulation(vehicle, physics, load_world("open"))
    s = sim.reset(AIR_NED_M, 0.2, beta_rad=(b1, b2), beta_rate_rad_s=(bd1, bd2), omega_frd_rad_s=(wx, wy, wz))
    L0 = angular_momentum_ned(vehicle, s)
    s = sim.step(1)
    assert angular_momentum_ned(vehicle, s) == pytest.approx(L0, abs=1e-12)


def test_reset_rejects_non_finite_input(vehicle: VehicleParams, physics: PhysicsParams) -> None:
    sim = Simulation(vehicle, physics, load_world("open"))
    before = sim.state
    with pytest.raises(ValueError, match="position_ned_m"):
        sim.reset((0.0, float("nan"), -1.0), 0.0)
    with pytest.raises(ValueError, match="beta_rad"):
        sim.reset((0.0, 0.0, -1.0), 0.0, beta_rad=(1.0,))
    with pytest.raises(ValueError, match="quat_wxyz"):
        sim.reset((0.0, 0.0, -1.0), 0.0, quat_wxyz=(0.0, 0.0, 0.0, 0.0))
    assert sim.state is before


def test_arm_imus_read_gravity_at_rest_and_rates_in_a_spin(
    vehicle: VehicleParams, physics: PhysicsParams
) -> None:
    sim = Simulation(vehicle, physics, load_world("open"))
    s = sim.step(500)
    assert s.arm_specific_force_m_s2 == pytest.approx(np.tile([0.0, 0.0, -physics.gravity_m_s2], (2, 1)),
                                                      abs=1e-6)
    assert s.arm_gyro_rad_s == pytest.approx(np.zeros((2, 3)), abs=1e-9)
    # a free yaw spin of the rigid variant: each arm IMU feels the centripetal pull towards the CG
    free = PhysicsParams(gravity_m_s2=0.0, drag_coeff_n_s2_m2=0.0, angular_drag_nm_s_rad=0.0)
    sim = Simulation(vehicle, free, load_world("open"), rigid=True)
    sim.reset(AIR_NED_M, 0.0, omega_frd_rad_s=(0.0, 0.0, 2.0))
    s = sim.step(10)
    cg = mass_properties(vehicle, math.pi / 2, math.pi / 2).cg_m
    for i, side in enumerate((-1.0, 1.0)):
        assert s.arm_gyro_rad_s[i] == pytest.approx([0.0, 0.0, 2.0], abs=1e-9)
        radial = side * free.arm_imu_fraction * vehicle.arm_length_m - cg[1]
        assert s.arm_specific_force_m_s2[i] == pytest.approx([0.0, -4.0 * radial, 0.0], abs=1e-6)


def test_a_rolled_vehicle_leans_on_a_guard_and_tips_over_when_pushed_harder(
    vehicle: VehicleParams, physics: PhysicsParams
) -> None:
    def roll_with(torque_nm: float) -> SimState:
        sim = Simulation(vehicle, physics, load_world("open"))
        sim.step(100)
        sim.set_external_wrench(torque_frd_nm=(torque_nm, 0.0, 0.0))
        return sim.step(2000)

    # 1.2 N m lifts the left feet but cannot lift the CG over the right guard's rim: it leans on it
    leaning = roll_with(1.2)
    assert {c.part for c in leaning.contacts} == {"gear1", "gear4", "guard4"} or \
        {c.part for c in leaning.contacts} == {"gear2", "gear3", "guard4"}
    roll = quat_to_euler_zyx(leaning.quat_wxyz)[0]
    assert math.radians(10.0) < roll < physics.crash_tilt_rad
    assert not leaning.crashed
    # 3 N m flips it
    assert roll_with(3.0).crashed


def test_a_rotor_larger_than_its_guard_is_a_config_error(vehicle: VehicleParams) -> None:
    with pytest.raises(ConfigError, match="rotor_radius_m"):
        Simulation(vehicle, PhysicsParams(rotor_radius_m=0.1), load_world("open"))


def test_rotor_torque_on_the_arm_option_deflects_arm_4(vehicle: VehicleParams) -> None:
    thrust = 2.5
    for on_arm in (False, True):
        physics = PhysicsParams(rotor_torque_on_arm=on_arm, hinge_damping_nm_s_rad=0.02)  # settles in 3 s
        sim = Simulation(vehicle, physics, load_world("open"), clamped=True)
        sim.reset(AIR_NED_M, 0.0, motor_thrust_n=[thrust] * 4)
        s = sim.step(3000)
        drag_torque = vehicle.yaw_moment_coeff_m * thrust  # (-1)^i c_tau f: +z on arms 2 and 4
        if on_arm:
            # +z on arm 4 folds it (beta2 grows towards -z) against the spring; arm 2 is pushed into its stop
            expected = vehicle.spring_rest_rad - drag_torque / vehicle.spring_stiffness_nm_rad
            assert s.beta_rad[1] == pytest.approx(expected, abs=1e-6)
            assert s.beta_rad[0] == pytest.approx(
                vehicle.beta_unfolded_rad
                + drag_torque / (physics.stop_stiffness_nm_rad + vehicle.spring_stiffness_nm_rad), abs=1e-7)
        else:
            assert s.beta_rad == pytest.approx([vehicle.spring_rest_rad] * 2, abs=1e-12)


def test_lying_upside_down_is_a_crash(vehicle: VehicleParams, physics: PhysicsParams) -> None:
    sim = Simulation(vehicle, physics, load_world("open"))
    # dropped upside down from 5 cm: it lands on its guards, feet up
    upside_down = (0.0, 1.0, 0.0, 0.0)  # 180 deg about body x
    s = sim.reset((0.0, 0.0, -0.05 - vehicle.guard_radius_m), 0.0, quat_wxyz=upside_down)
    assert s.quat_wxyz == pytest.approx(upside_down)
    s = sim.step(1000)
    assert s.on_ground and s.crashed
    assert {c.part for c in s.contacts} <= {"guard1", "guard2", "guard3", "guard4"}
