"""Contacts: a beam folds the arm it pushes; a compliant vehicle passes a 0.30 m gap, a rigid one cannot."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from sim_flight import SimpleFlightController

from squeeze_onboard.model import VehicleParams, allocation_matrix, mass_properties
from squeeze_onboard.model.rotations import quat_to_euler_zyx
from squeeze_onboard.sim import PhysicsParams, SimState, Simulation, World, load_world
from squeeze_onboard.sim.world import world_from_mapping

CONTROL_EVERY_STEPS = 4  # 250 Hz control, as the mock autopilot
FLIGHT_SPEED_M_S = 0.5
FLIGHT_TIME_S = 8.0
HEIGHT_M = 0.8
SMALL_CENTRE_M = 0.02  # a centre body this small leaves the arm links exposed between it and the guards
RESTITUTION_MAX = 0.25  # PLA on wood or acrylic: ~0.1-0.2; the old springy contacts gave ~0.96 head-on


def _fly_north(sim: Simulation, vehicle: VehicleParams, world: World) -> list[SimState]:
    """Hover at the world's start, then track a reference moving north at FLIGHT_SPEED_M_S to the goal."""
    controller = SimpleFlightController(vehicle, sim.physics.gravity_m_s2)
    start, goal = np.array(world.start_ned_m), np.array(world.goal_ned_m)
    hover = [vehicle.total_mass_kg * sim.physics.gravity_m_s2 / 4.0] * 4
    s = sim.reset(start, 0.0, motor_thrust_n=hover)
    states = []
    for _ in range(round(FLIGHT_TIME_S / (CONTROL_EVERY_STEPS * sim.dt_s))):
        along = min(FLIGHT_SPEED_M_S * s.time_s, goal[0] - start[0])
        setpoint = start + np.array([along, 0.0, 0.0])
        velocity = np.array([FLIGHT_SPEED_M_S if along < goal[0] - start[0] else 0.0, 0.0, 0.0])
        sim.command_motors(controller.motors(s, setpoint, velocity))
        s = sim.step(CONTROL_EVERY_STEPS)
        states.append(s)
    return states


def test_compliant_vehicle_squeezes_through_the_gap(vehicle: VehicleParams, physics: PhysicsParams) -> None:
    world = load_world("gap")
    states = _fly_north(Simulation(vehicle, physics, world), vehicle, world)
    beam_north = world.beams[0].center_ne_m[0]
    end = states[-1]
    assert end.position_ned_m[0] == pytest.approx(world.goal_ned_m[0], abs=0.05)
    assert not end.crashed
    touched = [s for s in states if any(c.obstacle.startswith("beam") for c in s.contacts)]
    assert touched, "the guards never touched the beams"
    assert {c.part for s in touched for c in s.contacts} <= {"guard2", "guard4"}
    # the beams folded both arms to (nearly) the folded width while the vehicle was between them
    min_beta = min(float(s.beta_rad.min()) for s in states)
    assert min_beta < math.asin((0.15 - vehicle.guard_radius_m) / vehicle.arm_length_m) + 0.02
    assert all(abs(s.position_ned_m[0] - beam_north) < 0.3 for s in touched)
    # after the gap the springs unfold the arms again
    assert end.beta_rad == pytest.approx([vehicle.beta_unfolded_rad] * 2, abs=math.radians(1.0))


def test_rigid_vehicle_is_stopped_by_the_gap(vehicle: VehicleParams, physics: PhysicsParams) -> None:
    world = load_world("gap")
    # the touch point below is a flat ring's
    flat_rings = dataclasses.replace(physics, guard_band_height_m=0.0)
    states = _fly_north(Simulation(vehicle, flat_rings, world, rigid=True), vehicle, world)
    beam = world.beams[0]
    face = beam.center_ne_m[0] - beam.half_size_ne_m[0]
    inner_edge = abs(beam.center_ne_m[1]) - beam.half_size_ne_m[1]
    # the guards (reach l + r = 0.205 m > 0.15 m) meet the beams' inner south corners
    touch = face - math.sqrt(vehicle.guard_radius_m**2 - (inner_edge - vehicle.arm_length_m) ** 2)
    end = states[-1]
    farthest = max(s.position_ned_m[0] for s in states)
    assert farthest < touch + 0.02
    assert end.position_ned_m[0] == pytest.approx(touch, abs=0.005)
    assert any(c.obstacle.startswith("beam") for c in end.contacts)
    assert not end.crashed


def test_compliant_vehicle_passes_the_passageway(vehicle: VehicleParams, physics: PhysicsParams) -> None:
    world = load_world("passageway")
    states = _fly_north(Simulation(vehicle, physics, world), vehicle, world)
    assert states[-1].position_ned_m[0] == pytest.approx(world.goal_ned_m[0], abs=0.05)
    inside = [s for s in states if any(c.obstacle.startswith("wall") for c in s.contacts)]
    assert len(inside) * CONTROL_EVERY_STEPS * physics.dt_s > 1.0  # rubbing along the walls for > 1 s
    assert not states[-1].crashed


def _single_beam_world(east_m: float) -> World:
    return world_from_mapping({
        "name": "one_beam",
        "start_enu_m": [0.0, 0.0, HEIGHT_M],
        "goal_enu_m": [0.0, 1.0, HEIGHT_M],
        "obstacles": [{"name": "post", "shape": "cylinder", "radius_m": 0.02,
                       "center_enu_m": [east_m, 0.5], "height_m": 1.5}],
    })


def test_a_beam_pushing_on_one_guard_folds_that_arm_and_yaws_the_body(
    vehicle: VehicleParams, physics: PhysicsParams
) -> None:
    # a post in line with arm 4's guard (east side, yaw 0): it hits the guard's front
    world = _single_beam_world(east_m=vehicle.arm_length_m + 0.03)
    states = _fly_north(Simulation(vehicle, physics, world), vehicle, world)
    hits = [s for s in states if s.contacts]
    assert hits and {c.part for s in hits for c in s.contacts} == {"guard4"}
    beta2_min = min(float(s.beta_rad[1]) for s in states)
    beta1_min = min(float(s.beta_rad[0]) for s in states)
    assert beta2_min < math.radians(70.0)  # arm 4 folded back
    assert beta1_min > beta2_min + math.radians(10.0)  # arm 2 only swings with the body's yaw
    # the contact force acts behind-right of the CG: it yaws the nose towards the post (+yaw, east)
    # (the test's simple controller may spin the vehicle afterwards: the first clear yaw is the contact's)
    yaws = [quat_to_euler_zyx(s.quat_wxyz)[2] for s in states]
    first_clear_yaw = next(y for y in yaws if abs(y) > math.radians(1.0))
    assert first_clear_yaw > 0.0
    # every contact force pushes the vehicle away from the post (plus friction along its surface)
    post = world.obstacles[0]
    for s in hits:
        for c in s.contacts:
            away = np.array(c.point_ned_m[:2]) - np.array(post.center_ne_m)
            assert np.dot(away, c.force_ned_n[:2]) > 0.0


def test_held_guard_against_wall_folds_by_the_spring_law(vehicle: VehicleParams) -> None:
    """Quasi-static: the beam's moment about the hinge equals the spring torque k (90 deg - beta)."""
    physics = PhysicsParams(contact_friction=0.0)
    world = world_from_mapping({
        "name": "wall_east",
        "obstacles": [{"name": "wall", "kind": "wall", "center_enu_m": [0.18, 0.0], "size_enu_m": [0.02, 2.0],
                       "height_m": 2.0}],
    })
    sim = Simulation(vehicle, physics, world, clamped=True)
    s = sim.reset((0.0, 0.0, -1.0), 0.0)
    s = sim.step(3000)
    contact = [c for c in s.contacts if c.part == "guard4"]
    assert len(contact) == 1
    assert float(np.abs(s.beta_rate_rad_s).max()) < 1e-4
    force = np.array(contact[0].force_ned_n)
    assert force[1] < 0.0 and abs(force[0]) < 1e-9  # pure normal force, westwards
    # arm 4 folded until its guard's reach equals the wall distance (plus the penetration)
    reach = vehicle.arm_length_m * math.sin(s.beta_rad[1]) + vehicle.guard_radius_m
    assert reach == pytest.approx(0.17 + contact[0].penetration_m, abs=1e-9)
    # the moment of that force about the hinge axis (the fixed geometric centre) is the spring torque
    hinge = s.position_ned_m - mass_properties(vehicle, *s.beta_rad).cg_m  # level, yaw 0: q = NED axes
    assert hinge == pytest.approx([0.0, 0.0, -1.0 - mass_properties(vehicle, 1.5707963, 1.5707963).cg_m[2]],
                                  abs=1e-6)
    arm = np.array(contact[0].point_ned_m) - hinge
    moment_z = arm[0] * force[1] - arm[1] * force[0]
    spring = vehicle.spring_stiffness_nm_rad * (vehicle.spring_rest_rad - s.beta_rad[1])
    assert moment_z == pytest.approx(spring, rel=1e-3)
    assert s.beta_rad[0] == pytest.approx(vehicle.beta_unfolded_rad, abs=1e-6)


def test_near_wall_thrust_loss_pulls_the_vehicle_down(vehicle: VehicleParams) -> None:
    world = load_world("passageway")
    wall = world.walls[0]
    half_width = abs(wall.center_ne_m[1]) - wall.half_size_ne_m[1]
    beta = math.asin((half_width - vehicle.guard_radius_m) / vehicle.arm_length_m)
    hover = np.linalg.solve(allocation_matrix(vehicle, beta, beta),
                            [vehicle.total_mass_kg * 9.81, 0.0, 0.0, 0.0])
    sink = {}
    for loss in (0.0, 0.2):
        # frictionless walls: the pressed guards' friction would otherwise carry the lost thrust
        sim = Simulation(vehicle, PhysicsParams(wall_thrust_loss=loss, contact_friction=0.0), world)
        sim.reset((wall.center_ne_m[0], 0.0, -HEIGHT_M), 0.0, beta_rad=(beta, beta), motor_thrust_n=hover)
        sim.command_motors(hover)
        sink[loss] = sim.step(200).velocity_ned_m_s[2]
    assert abs(sink[0.0]) < 0.02
    assert sink[0.2] > sink[0.0] + 0.1  # two of four rotors lose thrust: the vehicle sinks


def test_tunnelling_through_an_obstacle_is_a_crash(vehicle: VehicleParams, physics: PhysicsParams) -> None:
    world = _single_beam_world(east_m=0.0)
    sim = Simulation(vehicle, physics, world)
    post = world.obstacles[0]
    # the front guard's centre placed inside the post
    s = sim.reset((post.center_ne_m[0] - vehicle.arm_length_m, 0.0, -HEIGHT_M), 0.0)
    s = sim.step(1)
    assert s.crashed


def test_centre_body_touches_a_post_between_the_arms(vehicle: VehicleParams, physics: PhysicsParams) -> None:
    post_radius = 0.01
    # a thin post 0.055 m from the geometric centre, between the front and the right arm (ENU x east, y north)
    world = world_from_mapping({
        "name": "post",
        "obstacles": [{"name": "post", "shape": "cylinder", "radius_m": post_radius,
                       "center_enu_m": [0.0389, 0.0389], "height_m": 2.0}],
    })
    sim = Simulation(vehicle, physics, world, clamped=True)
    s = sim.reset((0.0, 0.0, -1.0), 0.0)
    s = sim.step(1)
    assert [c.part for c in s.contacts] == ["center"]
    contact = s.contacts[0]
    depth = vehicle.center_diameter_m / 2 + post_radius - math.hypot(0.0389, 0.0389)
    assert contact.penetration_m == pytest.approx(depth, rel=1e-3)
    away = -np.array([0.0389, 0.0389]) / math.hypot(0.0389, 0.0389)
    force = np.array(contact.force_ned_n)
    assert force[:2] / np.linalg.norm(force) == pytest.approx(away, abs=1e-9)
    assert np.linalg.norm(force) == pytest.approx(physics.contact_stiffness_n_m * depth, rel=1e-3)


def test_a_post_between_guard_and_centre_body_slides_along_the_arm_link_and_folds_it(
    physics: PhysicsParams,
) -> None:
    """A thin post against arm 4's link, just ahead of it (a small centre body exposes the link): the
    link takes it, the force acts at the contact point and its moment about the hinge folds the arm."""
    vehicle = VehicleParams(center_diameter_m=SMALL_CENTRE_M)
    link_r = physics.arm_link_radius_m
    along = 0.03  # from the hinge, between the centre disc's edge and the guard ring, in the front notch
    post_r = 0.004
    # arm 4 points east (ENU x) at yaw 0; the post sits north of it (ENU y), overlapping the link by 2 mm
    world = world_from_mapping({
        "name": "notch",
        "obstacles": [{"name": "post", "shape": "cylinder", "radius_m": post_r,
                       "center_enu_m": [along, link_r + post_r - 0.002], "height_m": 2.0}],
    })
    sim = Simulation(vehicle, physics, world, clamped=True)
    sim.reset((0.0, 0.0, -1.0 + vehicle.arm_height_m), 0.0)
    s = sim.step(1)
    assert [c.part for c in s.contacts] == ["arm4"], s.contacts
    c = s.contacts[0]
    assert c.penetration_m == pytest.approx(0.002, abs=1e-6)
    force = np.array(c.force_ned_n)
    assert force[0] < 0.0 and abs(force[1]) < 1e-9  # pushed back (south), normal to the link
    assert c.point_ned_m[1] == pytest.approx(along, abs=1e-6)
    s = sim.step(20)
    assert s.beta_rad[1] < vehicle.beta_unfolded_rad - 1e-3  # arm 4 folds back
    assert s.beta_rad[0] == pytest.approx(vehicle.beta_unfolded_rad, abs=1e-9)


@pytest.mark.parametrize("yaw_rad", [0.0, -math.pi / 2])
def test_hits_on_walls_are_not_bouncy(vehicle: VehicleParams, yaw_rad: float) -> None:
    """Restitution of a guard thrown at a wall is low (PLA on wood or acrylic), whichever guard hits:
    the front guard (yaw 0) or arm 4's guard on its hinge (yaw -90 deg)."""
    world = world_from_mapping({
        "name": "wall", "obstacles": [{"name": "wall", "kind": "wall", "center_enu_m": [0.0, 0.5],
                                       "size_enu_m": [2.0, 0.02], "height_m": 2.0}],
    })
    sim = Simulation(vehicle, PhysicsParams(gravity_m_s2=0.0, contact_friction=0.0), world)
    wall_face = world.obstacles[0].min_ned_m[0]
    reach = vehicle.arm_length_m + vehicle.guard_radius_m
    approach_m_s = 0.5
    sim.reset((wall_face - reach - 0.01, 0.0, -1.0), yaw_rad, velocity_ned_m_s=(approach_m_s, 0.0, 0.0))
    touched = False
    for _ in range(400):
        s = sim.step(1)
        touched = touched or bool(s.contacts)
        if touched and not s.contacts:
            break
    assert touched and not s.contacts and not s.crashed
    rebound = -float(s.velocity_ned_m_s[0])
    assert abs(rebound) / approach_m_s < RESTITUTION_MAX


def test_a_box_corner_against_an_arm_link_pushes_normal_to_the_link(physics: PhysicsParams) -> None:
    """A wall end's corner meeting the (yawed) link from ahead: closest point of segment and box, so the
    force is normal to the link, not to a box face, and acts where the corner touches."""
    vehicle = VehicleParams(center_diameter_m=SMALL_CENTRE_M)  # expose the link
    link_r = physics.arm_link_radius_m
    along, overlap, yaw = 0.03, 0.002, 0.3
    link_dir = np.array([-math.sin(yaw), math.cos(yaw)])  # arm 4 (body +y) in NED north, east
    ahead = np.array([math.cos(yaw), math.sin(yaw)])  # the link's normal on the nose side
    corner = along * link_dir + (link_r - overlap) * ahead  # NED north, east
    size_e, size_n = 0.01, 0.02  # a wall end, short enough to miss the front guard
    # the box's south-west corner (ENU x east, y north) is the corner; the box lies north-east of it
    world = world_from_mapping({
        "name": "corner",
        "obstacles": [{"name": "wall", "kind": "wall", "size_enu_m": [size_e, size_n], "height_m": 2.0,
                       "center_enu_m": [corner[1] + size_e / 2, corner[0] + size_n / 2]}],
    })
    sim = Simulation(vehicle, physics, world, clamped=True)
    s = sim.reset((0.0, 0.0, -1.0 + vehicle.arm_height_m), yaw)
    s = sim.step(1)
    links = [c for c in s.contacts if c.part == "arm4"]
    assert [c.part for c in s.contacts] == ["arm4"], s.contacts
    c = links[0]
    assert c.penetration_m == pytest.approx(overlap, abs=1e-9)
    force = np.array(c.force_ned_n[:2])
    assert force / np.linalg.norm(force) == pytest.approx(-ahead, abs=1e-9)
    assert np.array(c.point_ned_m[:2]) == pytest.approx(corner + overlap * ahead, abs=1e-9)


def test_a_thin_wall_through_an_arm_link_is_a_crash(vehicle: VehicleParams, physics: PhysicsParams) -> None:
    # a 4 mm sheet crossing arm 4's link between the centre disc and the guard: the link went through it
    world = world_from_mapping({
        "name": "sheet",
        "obstacles": [{"name": "sheet", "kind": "wall", "size_enu_m": [0.004, 0.2], "height_m": 2.0,
                       "center_enu_m": [0.03, 0.0]}],
    })
    for link_radius, crash in ((physics.arm_link_radius_m, True), (0.0, False)):
        sim = Simulation(vehicle, dataclasses.replace(physics, arm_link_radius_m=link_radius), world)
        sim.reset((0.0, 0.0, -1.0), 0.0)
        assert sim.step(1).crashed is crash  # without links nothing else of the vehicle is inside it


# level and lowered: the band pressed along its whole height (16-18 mm deep); raised: a light touch (4 mm)
@pytest.mark.parametrize("roll_deg", [0.0, 10.0, -15.0])
def test_a_tilted_guard_band_reaches_a_wall_by_half_its_height_times_the_tilt(
    vehicle: VehicleParams, roll_deg: float
) -> None:
    """A guard band of height H rolled by phi reaches sideways H/2 |sin(phi)| further than the flat
    circle (which narrows when it tilts), and its contact moves from the mid-plane towards the rim the
    tilt brings nearer, so a level squeeze has no roll moment and a tilted one is pushed back level."""
    band_m = 0.02
    world = world_from_mapping({
        "name": "wall_east",
        "obstacles": [{"name": "wall", "kind": "wall", "center_enu_m": [0.2, 0.0], "size_enu_m": [0.02, 2.0],
                       "height_m": 2.0}],
    })
    phi = math.radians(roll_deg)
    quat = (math.cos(phi / 2.0), math.sin(phi / 2.0), 0.0, 0.0)  # roll about body x: right side down if > 0
    touches = {}
    for band in (0.0, band_m):
        physics = PhysicsParams(contact_friction=0.0, guard_band_height_m=band)
        sim = Simulation(vehicle, physics, world, rigid=True, clamped=True)
        s = sim.reset((0.0, 0.0, -1.0), 0.0, quat_wxyz=quat)
        s = sim.step(1)
        (touches[band],) = [c for c in s.contacts if c.part == "guard4"]
    flat, banded = touches[0.0], touches[band_m]
    extra_reach_m = band_m / 2.0 * abs(math.sin(phi))
    assert banded.penetration_m - flat.penetration_m == pytest.approx(extra_reach_m, abs=1e-9)
    # along the band's axis (NED z down, cos(phi) of it vertical): the upper rim of the lowered (right,
    # roll > 0) guard is the nearer one, the lower rim of a raised guard
    shift_m = (banded.point_ned_m[2] - flat.point_ned_m[2]) / math.cos(phi)
    if roll_deg == 0.0:
        assert shift_m == pytest.approx(0.0, abs=1e-12)
        return
    towards_rim_m = -math.copysign(1.0, roll_deg) * shift_m
    assert 0.0 < towards_rim_m <= band_m / 2.0
    slope = abs(math.sin(phi))
    if banded.penetration_m < slope * band_m:  # a light touch: a triangle of pressure at the rim
        assert towards_rim_m == pytest.approx(band_m / 2.0 - banded.penetration_m / slope / 3.0, abs=1e-9)
    else:  # pressed along the whole height: the centroid stays near the mid-plane
        assert towards_rim_m < 0.1 * band_m
    # the force is normal to the wall: its roll moment about the guard's centre turns the guard back level
    moment_x = -(banded.point_ned_m[2] - flat.point_ned_m[2]) * banded.force_ned_n[1]
    assert math.copysign(1.0, moment_x) == -math.copysign(1.0, roll_deg)


def _turned(point_ne: np.ndarray, angle_rad: float) -> np.ndarray:
    """A horizontal vector (north, east) turned by ``angle_rad`` (+ clockwise seen from above)."""
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    return np.array([c * point_ne[0] - s * point_ne[1], s * point_ne[0] + c * point_ne[1]])


def _box_scene(vehicle: VehicleParams, physics: PhysicsParams, centre_ne: np.ndarray,
               size_ne: tuple[float, float], vehicle_yaw_rad: float, turn_rad: float, steps: int) -> list:
    """The vehicle at the origin and one wall box, the whole scene turned by ``turn_rad`` about the
    vehicle: the box's centre turned, the box itself yawed by it, the vehicle's heading turned too."""
    c = _turned(centre_ne, turn_rad)
    world = world_from_mapping({
        "name": "turned",
        "obstacles": [{"name": "wall", "kind": "wall", "size_enu_m": [size_ne[1], size_ne[0]],
                       "height_m": 2.0, "center_enu_m": [float(c[1]), float(c[0])],
                       "yaw_deg": math.degrees(turn_rad)}],
    })
    sim = Simulation(vehicle, physics, world, clamped=True)
    sim.reset((0.0, 0.0, -1.0 + vehicle.arm_height_m), vehicle_yaw_rad + turn_rad)
    return sorted(sim.step(steps).contacts, key=lambda k: k.part)


@pytest.mark.parametrize("turn_deg", [10.0, -10.0, 37.0])
@pytest.mark.parametrize("scene", ["guard_on_side_wall", "wall_end_on_link"])
def test_contacts_on_a_turned_wall_are_the_unturned_contacts_turned(
    physics: PhysicsParams, scene: str, turn_deg: float
) -> None:
    """A turned box is the same wall seen from a turned vehicle: turning the whole scene turns every
    contact point and force and keeps every penetration (the kernel tests a turned box in its own axes)."""
    if scene == "guard_on_side_wall":
        vehicle = VehicleParams()
        # a long wall along north whose inner face is 1.5 cm inside arm 4's guard (east at yaw 0)
        face_e = vehicle.arm_length_m + vehicle.guard_radius_m - 0.015
        centre, size, yaw0 = np.array([0.0, face_e + 0.005]), (1.0, 0.01), 0.0
        parts = {"guard4"}
    else:  # the wall end of test_a_box_corner_against_an_arm_link_pushes_normal_to_the_link
        vehicle = VehicleParams(center_diameter_m=SMALL_CENTRE_M)
        yaw0, along, overlap = 0.3, 0.03, 0.002
        link_r = physics.arm_link_radius_m
        corner = along * np.array([-math.sin(yaw0), math.cos(yaw0)]) + (link_r - overlap) * np.array(
            [math.cos(yaw0), math.sin(yaw0)])
        size = (0.02, 0.01)  # (north, east)
        centre = corner + np.array([size[0] / 2, size[1] / 2])
        parts = {"arm4"}
    base = _box_scene(vehicle, physics, centre, size, yaw0, 0.0, 1)
    assert {c.part for c in base} >= parts, base
    turn = math.radians(turn_deg)
    turned = _box_scene(vehicle, physics, centre, size, yaw0, turn, 1)
    assert [c.part for c in turned] == [c.part for c in base]
    for a, b in zip(base, turned, strict=True):
        assert b.penetration_m == pytest.approx(a.penetration_m, abs=1e-9)
        point = _turned(np.array(a.point_ned_m[:2]), turn)
        assert np.array(b.point_ned_m[:2]) == pytest.approx(point, abs=1e-9)
        assert b.point_ned_m[2] == pytest.approx(a.point_ned_m[2], abs=1e-9)
        force = _turned(np.array(a.force_ned_n[:2]), turn)
        assert np.array(b.force_ned_n[:2]) == pytest.approx(force, abs=1e-7)
        assert b.force_ned_n[2] == pytest.approx(a.force_ned_n[2], abs=1e-7)
    # and after a while of contact the arm folds the same way in both
    fold_base = _box_scene(vehicle, physics, centre, size, yaw0, 0.0, 20)
    fold_turned = _box_scene(vehicle, physics, centre, size, yaw0, turn, 20)
    assert [c.part for c in fold_turned] == [c.part for c in fold_base]


def test_a_guard_through_a_turned_wall_is_a_crash(vehicle: VehicleParams, physics: PhysicsParams) -> None:
    """Tunnelling is judged in the turned box's own axes: a guard centre inside the turned wall crashes,
    one just outside its turned face (though inside its axis-aligned bounding box) does not."""
    turn = math.radians(20.0)
    reach = vehicle.arm_length_m  # arm 4's guard centre, east of the hinge at yaw 0
    for offset, crashed in ((0.0, True), (0.03, False)):
        # a thin wall along the turned axis through arm 4's guard centre, moved ``offset`` off it
        centre = _turned(np.array([0.0, reach]), turn) + offset * np.array([-math.sin(turn), math.cos(turn)])
        world = world_from_mapping({
            "name": "through",
            "obstacles": [{"name": "wall", "kind": "wall", "size_enu_m": [0.01, 0.4], "height_m": 2.0,
                           "center_enu_m": [float(centre[1]), float(centre[0])], "yaw_deg": 20.0}],
        })
        wall = world.obstacles[0]
        guard = _turned(np.array([0.0, reach]), turn)
        lo, hi = wall.min_ned_m, wall.max_ned_m
        assert lo[0] <= guard[0] <= hi[0]  # inside the bounding box along north either way
        sim = Simulation(vehicle, physics, world, clamped=True)
        sim.reset((0.0, 0.0, -1.0 + vehicle.arm_height_m), turn)
        assert sim.step(1).crashed is crashed
