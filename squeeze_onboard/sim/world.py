"""Worlds for the simulator: the arena's obstacles, start and goal, loaded from config/worlds/*.yaml.

World files are written in the paper's arena coordinates, ENU (x east, y north, z up), and converted
once, here, with ``frames.optitrack.enu_position_to_ned``. The floor is the z_ned = 0 plane.

A file may describe its obstacles with a parametric ``gap`` (two beams) or ``passageway`` (two walls)
section, so widths and positions are one override away (``gap.width_m=0.35``), and/or list them
explicitly under ``obstacles``. Obstacles are vertical prisms (boxes or cylinders) standing on a base
height; their top faces are not modelled as contact surfaces (see docs/SIMULATOR.md). A box may be turned
about its vertical axis (``yaw_deg``), and a gap's or a passageway's axis turned from the flight line
(``axis_yaw_deg``): the beams or walls turn with it. Angles are NED headings, + clockwise seen from above.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from squeeze_onboard.errors import ConfigError
from squeeze_onboard.frames.optitrack import enu_position_to_ned
from squeeze_onboard.settings.loader import apply_overrides, build_dataclass, field_spec, load_yaml_mapping

WORLDS_DIR = Path(__file__).resolve().parents[2] / "config" / "worlds"
WORLD_SCHEMA_VERSION = 1
# An opening's axis turned further than this from the flight line is no longer "a gap ahead": the
# parametric sections refuse it (an explicit obstacle may take any yaw).
MAX_AXIS_YAW_DEG = 60.0


@dataclass(frozen=True, slots=True)
class ObstacleSpec:
    """One explicit obstacle of a world file (arena ENU coordinates)."""

    name: str = field_spec(doc="unique name, reported in contacts")
    shape: Literal["box", "cylinder"] = field_spec("box", doc="cross-section")
    kind: Literal["beam", "wall"] = field_spec("beam", doc="what it represents (reporting only)")
    center_enu_m: tuple[float, float] = field_spec((0.0, 0.0), unit="m",
                                                   doc="x (east), y (north) of the cross-section centre")
    size_enu_m: tuple[float, float] = field_spec((0.04, 0.04), unit="m", min=0.0, min_exclusive=True,
                                                 doc="box extents along x and y")
    radius_m: float = field_spec(0.02, unit="m", min=0.0, min_exclusive=True, doc="cylinder radius")
    base_height_m: float = field_spec(0.0, unit="m", min=0.0, doc="height of the bottom above the floor")
    height_m: float = field_spec(0.9, unit="m", min=0.0, min_exclusive=True, doc="vertical extent")
    yaw_rad: float = field_spec(0.0, unit="rad", degrees=True, min=-180.0, max=180.0,
                                doc="box turned about its centre: its y side points this far from north "
                                    "(+ clockwise seen from above, towards x); cylinders ignore it")


@dataclass(frozen=True, slots=True)
class GapSpec:
    """Two vertical beams left and right of a gap (paper section V-B)."""

    width_m: float = field_spec(0.30, unit="m", min=0.0, min_exclusive=True,
                                doc="clear width between the beams' inner faces (paper: 30 cm)")
    beam_width_m: float = field_spec(0.04, unit="m", min=0.0, min_exclusive=True,
                                     doc="beam extent along x (paper Fig. caption: 0.04 m)")
    beam_depth_m: float = field_spec(0.04, unit="m", min=0.0, min_exclusive=True,
                                     doc="beam extent along y, the flight direction; square section assumed")
    height_m: float = field_spec(0.90, unit="m", min=0.0, min_exclusive=True,
                                 doc="beam height (paper: 90 cm)")
    y_m: float = field_spec(0.5, unit="m", doc="north position of the beams' centres (paper: y = 0.5 m)")
    center_x_m: float = field_spec(0.0, unit="m", doc="east position of the gap's centre")
    axis_yaw_rad: float = field_spec(0.0, unit="rad", degrees=True, min=-MAX_AXIS_YAW_DEG,
                                     max=MAX_AXIS_YAW_DEG,
                                     doc="the direction through the gap turned this far from north about the "
                                         "gap's centre (+ clockwise seen from above); the beams turn with it")


@dataclass(frozen=True, slots=True)
class PassagewaySpec:
    """Two parallel walls along y (paper section V-C)."""

    width_m: float = field_spec(0.29, unit="m", min=0.0, min_exclusive=True,
                                doc="clear width between the walls (paper: 29 cm)")
    length_m: float = field_spec(1.0, unit="m", min=0.0, min_exclusive=True, doc="wall length (paper: 1 m)")
    start_y_m: float = field_spec(0.8, unit="m", doc="north position of the entrance (paper: 80 cm)")
    wall_thickness_m: float = field_spec(0.01, unit="m", min=0.0, min_exclusive=True,
                                         doc="acrylic sheet; thicker than real so no guard tunnels through")
    height_m: float = field_spec(1.5, unit="m", min=0.0, min_exclusive=True,
                                 doc="not in the paper: well above the 0.8 m flight height")
    center_x_m: float = field_spec(0.0, unit="m", doc="east position of the passage's centre line")
    axis_yaw_rad: float = field_spec(0.0, unit="rad", degrees=True, min=-MAX_AXIS_YAW_DEG,
                                     max=MAX_AXIS_YAW_DEG,
                                     doc="the passage's axis turned this far from north about the entrance's "
                                         "centre (+ clockwise seen from above: the exit moves towards x)")


@dataclass(frozen=True, slots=True)
class WorldFile:
    """Schema of config/worlds/*.yaml."""

    schema_version: int = field_spec(WORLD_SCHEMA_VERSION, min=WORLD_SCHEMA_VERSION, max=WORLD_SCHEMA_VERSION)
    name: str = field_spec("world", doc="world name")
    description: str = field_spec("", doc="one line for humans")
    start_enu_m: tuple[float, float, float] = field_spec((0.0, 0.0, 0.8), unit="m",
                                                         doc="hover start in arena ENU (paper: (0, 0, 0.8))")
    goal_enu_m: tuple[float, float, float] = field_spec((0.0, 1.5, 0.8), unit="m", doc="goal in arena ENU")
    start_yaw_rad: float = field_spec(0.0, unit="rad", degrees=True, min=-180.0, max=180.0,
                                      doc="NED heading at the start, 0 = north = arena +y")
    gap: GapSpec | None = field_spec(None, doc="two beams (optional)")  # noqa: RUF009 - None is immutable
    passageway: PassagewaySpec | None = field_spec(None, doc="two walls (optional)")  # noqa: RUF009
    obstacles: tuple[ObstacleSpec, ...] = field_spec((), doc="explicit obstacles (optional)")


@dataclass(frozen=True, slots=True)
class Obstacle:
    """A vertical prism in NED: spans z in [z_top_ned_m, z_bottom_ned_m] (z_top is the more negative)."""

    name: str
    kind: str  # "beam" or "wall"
    shape: str  # "box" or "cylinder"
    center_ne_m: tuple[float, float]  # north, east of the cross-section centre
    # box half extents along its own axes (unturned: north and east; cylinder: radius, radius)
    half_size_ne_m: tuple[float, float]
    radius_m: float  # cylinder radius (box: 0)
    z_top_ned_m: float
    z_bottom_ned_m: float
    yaw_rad: float = 0.0  # a box's first axis points this far from north (+ towards east); cylinder: 0

    @property
    def half_extent_ne_m(self) -> tuple[float, float]:
        """Half extents of the bounding box along north and east [m] (a turned box's are larger)."""
        hn, he = self.half_size_ne_m
        if self.yaw_rad == 0.0:
            return (hn, he)
        c, s = abs(math.cos(self.yaw_rad)), abs(math.sin(self.yaw_rad))
        return (c * hn + s * he, s * hn + c * he)

    @property
    def min_ned_m(self) -> tuple[float, float, float]:
        """Lower corner of the bounding box (north, east, down) [m]."""
        n, e = self.center_ne_m
        hn, he = self.half_extent_ne_m
        return (n - hn, e - he, self.z_top_ned_m)

    @property
    def max_ned_m(self) -> tuple[float, float, float]:
        """Upper corner of the bounding box (north, east, down) [m]."""
        n, e = self.center_ne_m
        hn, he = self.half_extent_ne_m
        return (n + hn, e + he, self.z_bottom_ned_m)

    def to_local_ne_m(self, north_m: float, east_m: float) -> tuple[float, float]:
        """A point in the box's own axes, relative to its centre [m] (unturned: north, east)."""
        dn = north_m - self.center_ne_m[0]
        de = east_m - self.center_ne_m[1]
        if self.yaw_rad == 0.0:
            return (dn, de)
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return (c * dn + s * de, -s * dn + c * de)

    def corners_ne_m(self) -> tuple[tuple[float, float], ...]:
        """The box's four corners (north, east) [m], counter-clockwise seen from above in ENU."""
        n, e = self.center_ne_m
        hn, he = self.half_size_ne_m
        c, s = math.cos(self.yaw_rad), math.sin(self.yaw_rad)
        return tuple((n + c * a - s * b, e + s * a + c * b)
                     for a, b in ((-hn, -he), (-hn, he), (hn, he), (hn, -he)))

    def signed_distance_m(self, north_m: float, east_m: float) -> float:
        """Horizontal signed distance from a point to the cross-section (negative inside) [m]."""
        dn, de = self.to_local_ne_m(north_m, east_m)
        if self.shape == "cylinder":
            return math.hypot(dn, de) - self.radius_m
        qn = abs(dn) - self.half_size_ne_m[0]
        qe = abs(de) - self.half_size_ne_m[1]
        outside = math.hypot(max(qn, 0.0), max(qe, 0.0))
        return outside + min(max(qn, qe), 0.0)


@dataclass(frozen=True, slots=True)
class World:
    """A loaded world: NED start and goal, obstacles (the floor z_ned = 0 is implicit)."""

    name: str
    start_ned_m: tuple[float, float, float]
    goal_ned_m: tuple[float, float, float]
    start_yaw_rad: float
    obstacles: tuple[Obstacle, ...]

    @property
    def beams(self) -> tuple[Obstacle, ...]:
        return tuple(o for o in self.obstacles if o.kind == "beam")

    @property
    def walls(self) -> tuple[Obstacle, ...]:
        return tuple(o for o in self.obstacles if o.kind == "wall")


def _ned3(enu: tuple[float, float, float]) -> tuple[float, float, float]:
    n, e, d = enu_position_to_ned(np.array(enu, dtype=float))
    return (float(n), float(e), float(d))


def _from_spec(spec: ObstacleSpec) -> Obstacle:
    x, y = spec.center_enu_m
    n, e, _ = _ned3((x, y, 0.0))
    # ENU x (east) extent is the NED east extent and ENU y (north) the NED north extent.
    half = (spec.size_enu_m[1] / 2.0, spec.size_enu_m[0] / 2.0)
    if spec.shape == "cylinder":
        half = (spec.radius_m, spec.radius_m)
    return Obstacle(
        name=spec.name,
        kind=spec.kind,
        shape=spec.shape,
        center_ne_m=(n, e),
        half_size_ne_m=half,
        radius_m=spec.radius_m if spec.shape == "cylinder" else 0.0,
        z_top_ned_m=-(spec.base_height_m + spec.height_m),
        z_bottom_ned_m=-spec.base_height_m,
        yaw_rad=spec.yaw_rad if spec.shape == "box" else 0.0,
    )


def _along_across_enu(axis_yaw_rad: float, pivot_enu_m: tuple[float, float], along_m: float,
                      across_m: float) -> tuple[float, float]:
    """ENU (x, y) of the point ``along_m`` along an axis turned ``axis_yaw_rad`` from north (+ towards x)
    and ``across_m`` to its right (towards x when unturned), from ``pivot_enu_m``."""
    if axis_yaw_rad == 0.0:  # exact: the unturned worlds keep their floats bit for bit
        return (pivot_enu_m[0] + across_m, pivot_enu_m[1] + along_m)
    c, s = math.cos(axis_yaw_rad), math.sin(axis_yaw_rad)
    return (pivot_enu_m[0] + s * along_m + c * across_m, pivot_enu_m[1] + c * along_m - s * across_m)


def _gap_obstacles(gap: GapSpec) -> list[ObstacleSpec]:
    offset = gap.width_m / 2.0 + gap.beam_width_m / 2.0
    return [
        ObstacleSpec(name=f"beam_{side}", shape="box", kind="beam",
                     center_enu_m=_along_across_enu(gap.axis_yaw_rad, (gap.center_x_m, gap.y_m), 0.0,
                                                    sign * offset),
                     size_enu_m=(gap.beam_width_m, gap.beam_depth_m), height_m=gap.height_m,
                     yaw_rad=gap.axis_yaw_rad)
        for side, sign in (("west", -1.0), ("east", 1.0))
    ]


def _passageway_obstacles(p: PassagewaySpec) -> list[ObstacleSpec]:
    offset = p.width_m / 2.0 + p.wall_thickness_m / 2.0
    return [
        ObstacleSpec(name=f"wall_{side}", shape="box", kind="wall",
                     center_enu_m=_along_across_enu(p.axis_yaw_rad, (p.center_x_m, p.start_y_m),
                                                    p.length_m / 2.0, sign * offset),
                     size_enu_m=(p.wall_thickness_m, p.length_m), height_m=p.height_m,
                     yaw_rad=p.axis_yaw_rad)
        for side, sign in (("west", -1.0), ("east", 1.0))
    ]


def world_from_mapping(data: dict[str, object], source: str = "world") -> World:
    """Validate a world mapping (see ``WorldFile``) and build the NED ``World``."""
    try:
        spec = build_dataclass(WorldFile, data)
    except ConfigError as exc:
        raise ConfigError(f"{source}: {exc}") from exc
    specs: list[ObstacleSpec] = []
    if spec.gap is not None:
        specs += _gap_obstacles(spec.gap)
    if spec.passageway is not None:
        specs += _passageway_obstacles(spec.passageway)
    specs += list(spec.obstacles)
    names = [s.name for s in specs]
    duplicates = sorted({n for n in names if names.count(n) > 1})
    if duplicates:
        raise ConfigError(f"{source}: obstacle names must be unique, repeated: {', '.join(duplicates)}")
    if spec.start_enu_m[2] < 0.0 or spec.goal_enu_m[2] < 0.0:
        raise ConfigError(f"{source}: start_enu_m and goal_enu_m must be above the floor (z >= 0)")
    return World(
        name=spec.name,
        start_ned_m=_ned3(spec.start_enu_m),
        goal_ned_m=_ned3(spec.goal_enu_m),
        start_yaw_rad=spec.start_yaw_rad,
        obstacles=tuple(_from_spec(s) for s in specs),
    )


def load_world(name_or_path: str | Path, overrides: Sequence[str] = ()) -> World:
    """Load a world by name (``open``, ``gap``, ``passageway`` in config/worlds/) or file path.

    ``overrides`` are ``key.path=value`` strings applied before validation, e.g. ``gap.width_m=0.35``.
    """
    text = str(name_or_path)
    path = Path(text)
    if not (path.suffix in (".yaml", ".yml") or path.is_file()):
        path = WORLDS_DIR / f"{text}.yaml"
        if not path.exists():
            known = ", ".join(sorted(p.stem for p in WORLDS_DIR.glob("*.yaml")))
            raise ConfigError(f"world {text!r}: no such world (known: {known}) and no such file")
    data = apply_overrides(load_yaml_mapping(path), list(overrides))
    return world_from_mapping(data, source=str(path))
