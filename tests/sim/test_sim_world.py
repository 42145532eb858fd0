"""Worlds from YAML (ENU arena coordinates -> NED), overrides, and precise errors for bad files."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from squeeze_onboard.errors import ConfigError
from squeeze_onboard.sim import PhysicsParams, load_world
from squeeze_onboard.sim.world import WORLDS_DIR

REPO = Path(__file__).resolve().parents[2]


def test_the_three_worlds_exist_and_load() -> None:
    assert sorted(p.stem for p in WORLDS_DIR.glob("*.yaml")) == ["gap", "open", "passageway"]
    assert load_world("open").obstacles == ()


def test_gap_world_matches_the_paper_in_ned() -> None:
    world = load_world("gap")
    assert world.start_ned_m == (0.0, 0.0, -0.8)  # ENU (0, 0, 0.8)
    assert world.goal_ned_m == (1.5, 0.0, -0.8)  # ENU (0, 1.5, 0.8): north
    beams = sorted(world.beams, key=lambda b: b.center_ne_m[1])
    assert [b.name for b in beams] == ["beam_west", "beam_east"]
    for beam in beams:
        assert beam.center_ne_m[0] == pytest.approx(0.5)  # y = 0.5 m north
        assert beam.half_size_ne_m == pytest.approx((0.02, 0.02))
        assert beam.z_top_ned_m == pytest.approx(-0.9) and beam.z_bottom_ned_m == 0.0
    # 0.30 m clear between the inner faces, centred on x = 0
    assert beams[0].center_ne_m[1] + 0.02 == pytest.approx(-0.15)
    assert beams[1].center_ne_m[1] - 0.02 == pytest.approx(0.15)
    assert beams[0].signed_distance_m(0.5, 0.0) == pytest.approx(0.15)
    assert beams[1].min_ned_m == pytest.approx((0.48, 0.15, -0.9))
    assert beams[1].max_ned_m == pytest.approx((0.52, 0.19, 0.0))


def test_passageway_world_matches_the_paper_in_ned() -> None:
    world = load_world("passageway")
    assert world.goal_ned_m == (3.0, 0.0, -0.8)
    walls = sorted(world.walls, key=lambda w: w.center_ne_m[1])
    for wall in walls:
        assert wall.center_ne_m[0] - wall.half_size_ne_m[0] == pytest.approx(0.8)  # entrance at y = 0.8
        assert 2 * wall.half_size_ne_m[0] == pytest.approx(1.0)
    clear = (walls[1].center_ne_m[1] - walls[1].half_size_ne_m[1]) - (walls[0].center_ne_m[1]
                                                                     + walls[0].half_size_ne_m[1])
    assert clear == pytest.approx(0.29)


def test_overrides_move_and_widen_the_gap() -> None:
    world = load_world("gap", ["gap.width_m=0.40", "gap.y_m=1.0", "gap.center_x_m=0.2"])
    east = max(world.beams, key=lambda b: b.center_ne_m[1])
    west = min(world.beams, key=lambda b: b.center_ne_m[1])
    assert east.center_ne_m[1] - west.center_ne_m[1] - 0.04 == pytest.approx(0.40)
    assert (east.center_ne_m[1] + west.center_ne_m[1]) / 2 == pytest.approx(0.2)  # x east -> NED east
    assert east.center_ne_m[0] == pytest.approx(1.0)  # y north -> NED north


def test_a_world_file_by_path_with_explicit_obstacles(tmp_path: Path) -> None:
    path = tmp_path / "posts.yaml"
    path.write_text(
        "schema_version: 1\nname: posts\nstart_enu_m: [1.0, 2.0, 0.5]\n"
        "obstacles:\n"
        "  - {name: a, shape: cylinder, radius_m: 0.05, center_enu_m: [0.3, 0.6], height_m: 2.0}\n"
        "  - {name: b, shape: box, size_enu_m: [0.1, 0.2], center_enu_m: [-0.3, 0.6], base_height_m: 0.5}\n"
    )
    world = load_world(path)
    assert world.start_ned_m == (2.0, 1.0, -0.5)
    a, b = world.obstacles
    assert a.shape == "cylinder" and a.center_ne_m == (0.6, 0.3) and a.radius_m == 0.05
    assert a.signed_distance_m(0.6, 0.3) == pytest.approx(-0.05)
    assert b.half_size_ne_m == pytest.approx((0.1, 0.05))  # ENU x extent is NED east
    assert (b.z_top_ned_m, b.z_bottom_ned_m) == pytest.approx((-1.4, -0.5))


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["gap.widht_m=0.3"], r"gap\.widht_m: unknown key"),
        (["gap.width_m=-0.3"], r"gap\.width_m: must be > 0"),
        (["schema_version=2"], r"schema_version: must be <= 1"),
        (["start_enu_m=[0, 0]"], r"start_enu_m: expected a list of 3 values"),
        (["obstacles=[{name: beam_east}]"], r"unique.*beam_east"),
        (["goal_enu_m=[0, 1, -1]"], r"above the floor"),
    ],
)
def test_bad_world_files_name_what_is_wrong(overrides: list[str], message: str) -> None:
    with pytest.raises(ConfigError, match=message):
        load_world("gap", overrides)


def test_unknown_world_lists_the_known_ones() -> None:
    with pytest.raises(ConfigError, match="known: gap, open, passageway"):
        load_world("tunnel")


def test_sim_yaml_physics_section_is_the_defaults() -> None:
    assert PhysicsParams.from_yaml(REPO / "config" / "sim.yaml") == PhysicsParams()
    text = (REPO / "config" / "sim.yaml").read_text()
    assert text.startswith("#") and "schema_version: 1" in text
    assert "# --- autopilot and sensors sections below ---" in text


def test_physics_rejects_a_step_rate_below_500_hz(tmp_path: Path) -> None:
    path = tmp_path / "sim.yaml"
    path.write_text("schema_version: 1\nphysics:\n  step_rate_hz: 250\n")
    with pytest.raises(ConfigError, match=r"physics\.step_rate_hz: must be >= 500"):
        PhysicsParams.from_yaml(path)


def _inner_face_offsets(world, pivot_ne, axis_yaw_rad):
    """Each wall's (along, across) coordinates of its corners relative to the pivot on the axis."""
    c, s = math.cos(axis_yaw_rad), math.sin(axis_yaw_rad)
    out = {}
    for wall in world.walls:
        pts = [((n - pivot_ne[0]) * c + (e - pivot_ne[1]) * s, -(n - pivot_ne[0]) * s + (e - pivot_ne[1]) * c)
               for n, e in wall.corners_ne_m()]
        out[wall.name] = pts
    return out


@pytest.mark.parametrize("axis_yaw_deg", [10.0, -10.0, 35.0])
def test_a_turned_passageway_keeps_its_walls_along_the_turned_axis(axis_yaw_deg: float) -> None:
    width, length, thick, entrance, offset = 0.31, 1.2, 0.01, 0.9, 0.05
    world = load_world("passageway", [f"passageway.axis_yaw_deg={axis_yaw_deg}",
                                      f"passageway.width_m={width}", f"passageway.length_m={length}",
                                      f"passageway.start_y_m={entrance}", f"passageway.center_x_m={offset}"])
    yaw = math.radians(axis_yaw_deg)
    assert all(w.yaw_rad == pytest.approx(yaw) for w in world.walls)
    pivot = (entrance, offset)  # the entrance's centre (NED north, east) stays where it was
    corners = _inner_face_offsets(world, pivot, yaw)
    for name, sign in (("wall_west", -1.0), ("wall_east", 1.0)):
        along = sorted(a for a, _ in corners[name])
        across = sorted(sign * b for _, b in corners[name])
        # in the axis' frame each wall runs from the entrance to entrance + length ...
        assert along == pytest.approx([0.0, 0.0, length, length], abs=1e-12)
        # ... with its inner face width / 2 from the axis and its outer face one thickness further
        faces = [width / 2, width / 2, width / 2 + thick, width / 2 + thick]
        assert across == pytest.approx(faces, abs=1e-12)
    # points on the axis are width / 2 from both walls; a point beyond a wall's inner face is inside it
    c, s = math.cos(yaw), math.sin(yaw)
    for along in (0.05, 0.6, 1.15):
        n, e = pivot[0] + c * along, pivot[1] + s * along
        for wall in world.walls:
            assert wall.signed_distance_m(n, e) == pytest.approx(width / 2, abs=1e-12)
        east = next(w for w in world.walls if w.name == "wall_east")
        inside = width / 2 + thick / 2  # across the axis, to the right (east when unturned)
        assert east.signed_distance_m(n - s * inside, e + c * inside) == pytest.approx(-thick / 2, abs=1e-12)
    # the bounding boxes cover the turned walls
    for wall in world.walls:
        lo, hi = wall.min_ned_m, wall.max_ned_m
        for n, e in wall.corners_ne_m():
            assert lo[0] - 1e-12 <= n <= hi[0] + 1e-12 and lo[1] - 1e-12 <= e <= hi[1] + 1e-12
    assert min(w.min_ned_m[0] for w in world.walls) < entrance  # a turned entrance's far corner is nearer


def test_a_turned_gap_turns_its_beams_about_its_centre() -> None:
    world = load_world("gap", ["gap.axis_yaw_deg=10", "gap.center_x_m=0.02"])
    yaw = math.radians(10.0)
    west, east = sorted(world.beams, key=lambda b: b.center_ne_m[1])
    mid = ((west.center_ne_m[0] + east.center_ne_m[0]) / 2, (west.center_ne_m[1] + east.center_ne_m[1]) / 2)
    assert mid == pytest.approx((0.5, 0.02))
    # the line between the beams' centres is perpendicular to the turned axis
    dn, de = east.center_ne_m[0] - west.center_ne_m[0], east.center_ne_m[1] - west.center_ne_m[1]
    assert dn * math.cos(yaw) + de * math.sin(yaw) == pytest.approx(0.0, abs=1e-12)
    assert math.hypot(dn, de) == pytest.approx(0.30 + 0.04)
    assert all(b.yaw_rad == pytest.approx(yaw) for b in world.beams)


def test_an_unturned_world_is_unchanged_by_a_zero_axis_yaw() -> None:
    assert load_world("passageway", ["passageway.axis_yaw_deg=0"]) == load_world("passageway")
    with pytest.raises(ConfigError, match="axis_yaw"):
        load_world("passageway", ["passageway.axis_yaw_deg=75"])
