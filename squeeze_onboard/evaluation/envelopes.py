"""Named draw sets (tuning, held-out) and the wide envelope's sampler (issue 25).

* **Draw sets.** Every randomised experiment draws from one named set: ``tuning`` (seed 20201, the old
  nominal seed: flown as often as a decision needs) or ``heldout`` (its own seed, flown once for the
  report, never for a decision; docs/EVALUATION.md, "Tuning and held-out draws"). A set's seed seeds
  its draws and, plus the draw's index, each flight's simulator seed; a job names its set (option
  ``draws``), so a record says which set it belongs to and its key differs between sets.
* **The wide envelope.** ``wide_draws`` draws the world kind (gap or passageway), the opening's width
  (from the vehicle's folded width plus a clearance to its unfolded width, both from config/squeeze.yaml),
  a passage's length, the entrance's distance, the opening's axis turned from the flight line, the
  lateral offset, the approach yaw, the leg speed, wall friction, mocap noise and latency, and the
  control mode. Each quantity has its own random stream (the set's seed and the quantity's name), so
  narrowing one range, or flying one mode only, leaves every other quantity of every draw as it was.
  ``narrow_draws`` are the same with the opening narrower than the folded frame: their correct outcome
  is a safe abort (docs/SAFETY.md, "passage narrower than the folded frame").
* **The flight of a draw.** ``draw_flight`` turns a draw into the overrides of one flight: the world
  (the opening moved, turned, sized; the goal on the flight line past the exit) and the mission a user
  would write for it, the world's own mission file with its leg ending at that goal, its ``entry_enu_m``
  on the flight line at the entrance's distance, the drawn speed and approach yaw.
"""

from __future__ import annotations

import hashlib
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from functools import cache
from pathlib import Path
from typing import Any, Literal

import numpy as np

from squeeze_onboard.errors import ConfigError
from squeeze_onboard.settings.loader import apply_overrides, field_spec, load_yaml_mapping

TUNING_SEED = 20201  # the nominal envelope's seed every adoption so far was judged on
HELDOUT_SEED = 640517  # never used in this repository (nor its history) before it was picked
DrawSetName = Literal["tuning", "heldout"]
DRAW_SET_NAMES: tuple[str, ...] = ("tuning", "heldout")
# A set's flights take the simulator seeds seed .. seed + n - 1: two sets' seeds this far apart never
# share a flight's seed for any run this project can afford (a flight is ~15 s of a core).
MIN_SEED_SEPARATION = 100_000
# Job options naming where a flight's draw came from (part of the key, shown by describe()).
DRAWS_OPTION = "draws"
ENVELOPE_OPTION = "envelope"
EXPECT_OPTION = "expect"
Expect = Literal["through", "abort"]
WORLD_KINDS: tuple[str, ...] = ("gap", "passageway")
STREAM_ID_BYTES = 8  # of a quantity name's SHA-256: the stream's key beside the set's seed


@dataclass(frozen=True, slots=True)
class DrawSet:
    """One named set of randomised draws."""

    seed: int = field_spec(0, min=0, doc="seeds the draws; flight i flies simulator seed seed + i")


@dataclass(frozen=True, slots=True)
class DrawSets:
    """The tuning and the held-out draws; their seeds must differ by MIN_SEED_SEPARATION."""

    # the draws every decision is judged on (20201: the old nominal seed)
    tuning: DrawSet = field(default_factory=lambda: DrawSet(TUNING_SEED))
    # the draws reported once, after a change was adopted on the tuning draws
    heldout: DrawSet = field(default_factory=lambda: DrawSet(HELDOUT_SEED))

    def __post_init__(self) -> None:
        if abs(self.tuning.seed - self.heldout.seed) < MIN_SEED_SEPARATION:
            raise ConfigError(
                f"draws: the tuning seed ({self.tuning.seed}) and the held-out seed ({self.heldout.seed}) "
                f"must be at least {MIN_SEED_SEPARATION} apart, so no flight of one set shares a seed with "
                "the other's"
            )

    def get(self, name: str) -> DrawSet:
        if name == "tuning":
            return self.tuning
        if name == "heldout":
            return self.heldout
        raise ConfigError(f"draw set {name!r}: expected one of {', '.join(DRAW_SET_NAMES)}")


@dataclass(frozen=True, slots=True)
class WideEnvelope:
    """The wide envelope of issue 25. Ranges are [low, high], drawn uniformly, in the unit of the key
    each sets (``*_deg`` keys take degrees: the world's and the mission's edge)."""

    flights_full: int = field_spec(400, min=0, doc="the issue's goal: >= 400 held-out flights")
    flights_quick: int = field_spec(0, min=0, doc="CI flies none")
    paper_flights_full: int = field_spec(
        0, min=0, doc="the first this many draws flown again with the paper's set-up, side by side"
    )
    paper_flights_quick: int = field_spec(0, min=0, doc="CI flies none")
    candidate_flights_full: int = field_spec(
        0, min=0, doc="with flights.candidate set, the first this many draws fly the improvement plus it"
    )
    worlds: tuple[str, ...] = field_spec(WORLD_KINDS, doc="world kinds drawn uniformly: gap, passageway")
    modes: tuple[str, ...] = field_spec(
        ("px4", "attitude", "squeeze-firmware"),
        doc="control modes drawn uniformly; one mode (e.g. [px4]) flies a per-mode set of the same draws",
    )
    width_over_folded_m: float = field_spec(
        0.005,
        unit="m",
        min=0.0,
        doc="the narrowest opening is the vehicle's folded width plus this (the issue: + 5 mm); the widest "
        "is its unfolded width",
    )
    length_m: tuple[float, float] = field_spec(
        (0.3, 1.5), unit="m", min=0.0, min_exclusive=True, doc="a passage's length (a gap: its beams')"
    )
    entrance_distance_m: tuple[float, float] = field_spec(
        (0.5, 1.5),
        unit="m",
        min=0.0,
        min_exclusive=True,
        doc="start to the opening's entrance, along the line",
    )
    axis_yaw_deg: tuple[float, float] = field_spec(
        (-10.0, 10.0), unit="deg", min=-60.0, max=60.0, doc="the opening's axis turned from the flight line"
    )
    lateral_offset_m: tuple[float, float] = field_spec(
        (-0.08, 0.08), unit="m", doc="the opening's centre moved across the flight line"
    )
    approach_yaw_deg: tuple[float, float] = field_spec(
        (-10.0, 10.0), unit="deg", min=-180.0, max=180.0, doc="the nose turned from the flight's direction"
    )
    speed_m_s: tuple[float, float] = field_spec(
        (0.3, 1.0), unit="m/s", min=0.01, max=5.0, doc="the leg's speed (mission segments.*.speed_m_s)"
    )
    friction: tuple[float, float] = field_spec(
        (0.1, 0.6), min=0.0, max=2.0, doc="wall friction (physics.contact_friction)"
    )
    mocap_noise_m: tuple[float, float] = field_spec(
        (0.0003, 0.005),
        unit="m",
        min=0.0,
        doc="mocap position noise (sensors.natnet.position_noise_std_m): the simulator's default to 5 mm",
    )
    mocap_latency_s: tuple[float, float] = field_spec(
        (0.004, 0.05),
        unit="s",
        min=0.0,
        doc="mocap latency (sensors.natnet.latency_s): the simulator's default to 50 ms",
    )
    goal_beyond_exit_m: float = field_spec(
        1.2,
        unit="m",
        min=0.0,
        min_exclusive=True,
        doc="the goal on the flight line this far past the opening's exit: the paper's passageway "
        "(exit at y = 1.8 m, target at 3.0 m)",
    )
    narrow_flights_full: int = field_spec(20, min=0, doc="draws narrower than the folded frame (abort)")
    narrow_flights_quick: int = field_spec(0, min=0, doc="CI flies none")
    narrow_below_folded_m: tuple[float, float] = field_spec(
        (0.01, 0.08),
        unit="m",
        min=0.0,
        min_exclusive=True,
        doc="how much narrower than the folded width a narrow draw's opening is (the fault matrix flies "
        "0.08 m: 0.20 m for the 0.28 m frame)",
    )

    def __post_init__(self) -> None:
        # every drawn quantity has its [low, high] here, but the width (from the vehicle's widths)
        for name in (*(q for q in DRAW_QUANTITIES if q != "width_m"), "narrow_below_folded_m"):
            low, high = getattr(self, name)
            if high < low:
                raise ConfigError(f"wide.{name}: [low, high] with high >= low, got [{low}, {high}]")
        unknown = [w for w in self.worlds if w not in WORLD_KINDS]
        if unknown or not self.worlds:
            raise ConfigError(f"wide.worlds: a non-empty list of {', '.join(WORLD_KINDS)}, got {self.worlds}")
        if not self.modes:
            raise ConfigError("wide.modes: at least one control mode")


@dataclass(frozen=True, slots=True)
class VehicleWidths:
    """The widths the wide envelope's openings are drawn between [m] (config/squeeze.yaml's vehicle)."""

    folded_m: float
    unfolded_m: float


# A draw's numbers (WideDraw's fields besides index, world and mode): a trial's point, and what an
# analysis of the draws reads (tools/why_fail.py).
DRAW_QUANTITIES = (
    "width_m",
    "length_m",
    "entrance_distance_m",
    "axis_yaw_deg",
    "lateral_offset_m",
    "approach_yaw_deg",
    "speed_m_s",
    "friction",
    "mocap_noise_m",
    "mocap_latency_s",
)


@dataclass(frozen=True, slots=True)
class WideDraw:
    """One draw of the wide (or the narrow) envelope; lengths [m], angles [deg], as in ``WideEnvelope``."""

    index: int
    world: str
    mode: str
    width_m: float
    length_m: float  # a gap: its beams' depth (not drawn)
    entrance_distance_m: float
    axis_yaw_deg: float
    lateral_offset_m: float
    approach_yaw_deg: float
    speed_m_s: float
    friction: float
    mocap_noise_m: float
    mocap_latency_s: float

    def point(self) -> tuple[tuple[str, float], ...]:
        """The draw's numbers as a trial's point (sorted (name, value) pairs); the world kind and the mode
        are the job's ``world`` and ``mode``."""
        return tuple(sorted((n, float(getattr(self, n))) for n in DRAW_QUANTITIES))


def stream(seed: int, name: str) -> np.random.Generator:
    """The random stream of quantity ``name`` in the set seeded ``seed``: independent of every other
    quantity's, and the same on every machine (the name's SHA-256, not Python's salted hash)."""
    digest = hashlib.sha256(name.encode("utf-8")).digest()[:STREAM_ID_BYTES]
    return np.random.default_rng([seed, int.from_bytes(digest, "big")])


def _uniform(seed: int, name: str, bounds: tuple[float, float], n: int) -> list[float]:
    low, high = bounds
    return [float(v) for v in stream(seed, name).uniform(low, high, n)]


def _choice(seed: int, name: str, options: tuple[str, ...], n: int) -> list[str]:
    return [options[int(i)] for i in stream(seed, name).integers(0, len(options), n)]


def _draws(
    env: WideEnvelope, seed: int, n: int, width_bounds: tuple[float, float], prefix: str
) -> list[WideDraw]:
    def u(name: str, bounds: tuple[float, float]) -> list[float]:
        return _uniform(seed, prefix + name, bounds, n)

    worlds = _choice(seed, prefix + "world", env.worlds, n)
    modes = _choice(seed, prefix + "mode", env.modes, n)
    width = u("width_m", width_bounds)
    length = u("length_m", env.length_m)
    entrance = u("entrance_distance_m", env.entrance_distance_m)
    axis = u("axis_yaw_deg", env.axis_yaw_deg)
    lateral = u("lateral_offset_m", env.lateral_offset_m)
    yaw = u("approach_yaw_deg", env.approach_yaw_deg)
    speed = u("speed_m_s", env.speed_m_s)
    friction = u("friction", env.friction)
    noise = u("mocap_noise_m", env.mocap_noise_m)
    latency = u("mocap_latency_s", env.mocap_latency_s)
    gap_depth = world_spec("gap")["gap"]["beam_depth_m"]
    return [
        WideDraw(
            index=i,
            world=worlds[i],
            mode=modes[i],
            width_m=width[i],
            length_m=length[i] if worlds[i] == "passageway" else float(gap_depth),
            entrance_distance_m=entrance[i],
            axis_yaw_deg=axis[i],
            lateral_offset_m=lateral[i],
            approach_yaw_deg=yaw[i],
            speed_m_s=speed[i],
            friction=friction[i],
            mocap_noise_m=noise[i],
            mocap_latency_s=latency[i],
        )
        for i in range(n)
    ]


def wide_width_bounds(env: WideEnvelope, widths: VehicleWidths) -> tuple[float, float]:
    """[folded width + the clearance, unfolded width] [m]."""
    low = widths.folded_m + env.width_over_folded_m
    if low > widths.unfolded_m:
        raise ConfigError(
            f"wide.width_over_folded_m: the folded width {widths.folded_m} m plus "
            f"{env.width_over_folded_m} m is wider than the unfolded {widths.unfolded_m} m"
        )
    return (low, widths.unfolded_m)


def narrow_width_bounds(env: WideEnvelope, widths: VehicleWidths) -> tuple[float, float]:
    """[folded - the most, folded - the least] [m] of ``narrow_below_folded_m``."""
    low, high = widths.folded_m - env.narrow_below_folded_m[1], widths.folded_m - env.narrow_below_folded_m[0]
    if low <= 0.0:
        raise ConfigError(f"wide.narrow_below_folded_m: {env.narrow_below_folded_m} leaves no opening")
    return (low, high)


def wide_draws(env: WideEnvelope, seed: int, n: int, widths: VehicleWidths) -> list[WideDraw]:
    """The first ``n`` draws of the wide envelope in the set seeded ``seed``."""
    return _draws(env, seed, n, wide_width_bounds(env, widths), "wide.")


def narrow_draws(env: WideEnvelope, seed: int, n: int, widths: VehicleWidths) -> list[WideDraw]:
    """The first ``n`` draws narrower than the folded frame (their own streams)."""
    return _draws(env, seed, n, narrow_width_bounds(env, widths), "narrow.")


# --- the flight of a draw ------------------------------------------------------------------------------
def _config_dir() -> Path:
    return Path(__file__).resolve().parents[2] / "config"


@cache
def world_spec(kind: str) -> Mapping[str, Any]:
    """config/worlds/KIND.yaml as a mapping (read once)."""
    return load_yaml_mapping(_config_dir() / "worlds" / f"{kind}.yaml")


@cache
def mission_spec(kind: str) -> Mapping[str, Any]:
    """config/missions/KIND.yaml as a mapping (read once)."""
    return load_yaml_mapping(_config_dir() / "missions" / f"{kind}.yaml")


def _vec(values: tuple[float, ...]) -> str:
    return "[" + ", ".join(f"{v:.6g}" for v in values) + "]"


def draw_world_overrides(draw: WideDraw) -> list[str]:
    """The simulator's ``world.*`` overrides of a draw's opening (without its goal)."""
    start = world_spec(draw.world).get("start_enu_m", (0.0, 0.0, 0.0))
    entrance_y = float(start[1]) + draw.entrance_distance_m
    if draw.world == "passageway":
        return [
            f"world.passageway.width_m={draw.width_m:.6g}",
            f"world.passageway.length_m={draw.length_m:.6g}",
            f"world.passageway.start_y_m={entrance_y:.6g}",
            f"world.passageway.center_x_m={float(start[0]) + draw.lateral_offset_m:.6g}",
            f"world.passageway.axis_yaw_deg={draw.axis_yaw_deg:.6g}",
        ]
    return [
        f"world.gap.width_m={draw.width_m:.6g}",
        f"world.gap.y_m={entrance_y + draw.length_m / 2.0:.6g}",  # the beams' centre: half their depth in
        f"world.gap.center_x_m={float(start[0]) + draw.lateral_offset_m:.6g}",
        f"world.gap.axis_yaw_deg={draw.axis_yaw_deg:.6g}",
    ]


def draw_exit_north_m(draw: WideDraw) -> float:
    """The north of the draw's opening's far end (its obstacles' bounding box) [m]."""
    from squeeze_onboard.sim.world import world_from_mapping

    edits = [o.removeprefix("world.") for o in draw_world_overrides(draw)]
    world = world_from_mapping(apply_overrides(world_spec(draw.world), edits), source=f"{draw.world} draw")
    return max(o.max_ned_m[0] for o in world.obstacles)


def draw_flight(draw: WideDraw, env: WideEnvelope) -> tuple[list[str], list[str]]:
    """(app overrides, sim overrides) that fly ``draw``: the world of the draw, and the world's mission
    written for it as a user would (one leg along the flight line to the goal, the entrance on the line)."""
    mission = mission_spec(draw.world)
    legs = mission.get("segments") or []
    if len(legs) != 1:
        raise ConfigError(
            f"config/missions/{draw.world}.yaml: the wide envelope writes a one-leg mission, "
            f"found {len(legs)} legs"
        )
    start = tuple(float(v) for v in mission.get("start_enu_m", (0.0, 0.0, 0.0)))
    height = start[2]
    goal_y = draw_exit_north_m(draw) + env.goal_beyond_exit_m
    entrance_y = start[1] + draw.entrance_distance_m
    goal = (start[0], goal_y, height)
    app = [
        f"mission:segments.0.to_enu_m={_vec(goal)}",
        f"mission:segments.0.entry_enu_m={_vec((start[0], entrance_y, height))}",
        f"mission:segments.*.speed_m_s={draw.speed_m_s:.6g}",
        f"mission:segments.*.heading_offset_deg={draw.approach_yaw_deg:.6g}",
    ]
    sim = [
        *draw_world_overrides(draw),
        f"world.goal_enu_m={_vec(goal)}",
        f"world.start_yaw_deg={draw.approach_yaw_deg:.6g}",
        f"physics.contact_friction={draw.friction:.6g}",
        f"sensors.natnet.position_noise_std_m={draw.mocap_noise_m:.6g}",
        f"sensors.natnet.latency_s={draw.mocap_latency_s:.6g}",
    ]
    return app, sim


def vehicle_widths(vehicle: Any) -> VehicleWidths:
    """The folded and unfolded widths of a ``model.VehicleParams`` [m]."""
    if not math.isfinite(vehicle.folded_width_m) or not math.isfinite(vehicle.full_width_m):
        raise ConfigError("vehicle: folded_width_m and full_width_m must be finite")
    return VehicleWidths(float(vehicle.folded_width_m), float(vehicle.full_width_m))
