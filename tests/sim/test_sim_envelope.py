"""The approach envelope (issue 5): lateral offset within 5 cm, approach yaw within 10 deg, 0.3 to 1.0 m/s.

The compliant vehicle, flown by the in-test pilot (tests/sim/sim_flight.py: PD/PID + the paper's yaw
admittance), passes the passageway and the 0.30 m gap from every corner and midpoint of that envelope:
it gets beyond the obstacle without a crash and its arms spring back to 90 deg. The rigid vehicle of the
same size never passes the gap. The full grid is ``slow``; three representative cases always run.
"""

from __future__ import annotations

import math
from typing import Any

import pytest
from sim_flight import fly_through

from squeeze_onboard.model import VehicleParams
from squeeze_onboard.sim import PhysicsParams, Simulation, load_world

OFFSETS_M = (-0.05, -0.02, 0.0, 0.02, 0.05)
YAWS_DEG = (-10.0, 0.0, 10.0)
SPEEDS_M_S = (0.3, 1.0)
WORLDS = ("passageway", "gap")
# always run: off-centre and yawed entries into both worlds, slow and fast
FAST_CASES = {("passageway", 0.02, 10.0, 1.0), ("gap", -0.05, -10.0, 0.3), ("passageway", 0.05, 0.0, 0.3)}
FAST_RIGID_CASE = (0.02, 0.0, 1.0)
RIGID_MAX_PAST_M = 0.05
RIGID_STUCK_WINDOW_S = 1.5  # a rigid vehicle at the beams is stuck for good: no need to wait for a grind


def _grid(worlds: tuple[str, ...]) -> list[Any]:
    cases = []
    for world in worlds:
        for speed in SPEEDS_M_S:
            for offset in OFFSETS_M:
                for yaw in YAWS_DEG:
                    key = (world, offset, yaw, speed)
                    marks = () if key in FAST_CASES else (pytest.mark.slow,)
                    case_id = f"{world}-{offset:+.2f}m-{yaw:+.0f}deg-{speed}ms"
                    cases.append(pytest.param(*key, marks=marks, id=case_id))
    return cases


def _rigid_grid() -> list[Any]:
    cases = []
    for speed in SPEEDS_M_S:
        for offset in OFFSETS_M:
            for yaw in YAWS_DEG:
                marks = () if (offset, yaw, speed) == FAST_RIGID_CASE else (pytest.mark.slow,)
                case_id = f"{offset:+.2f}m-{yaw:+.0f}deg-{speed}ms"
                cases.append(pytest.param(offset, yaw, speed, marks=marks, id=case_id))
    return cases


@pytest.mark.parametrize(("world_name", "offset_m", "yaw_deg", "speed_m_s"), _grid(WORLDS))
def test_compliant_vehicle_passes_from_anywhere_in_the_envelope(
    vehicle: VehicleParams, physics: PhysicsParams, world_name: str, offset_m: float, yaw_deg: float,
    speed_m_s: float,
) -> None:
    sim = Simulation(vehicle, physics, load_world(world_name))
    result = fly_through(sim, lateral_offset_m=offset_m, yaw_rad=math.radians(yaw_deg), speed_m_s=speed_m_s)
    assert result.touched, "the vehicle never touched the obstacle: the case tests nothing"
    assert not result.crashed
    assert result.past_obstacle_m > 0.3, f"stuck {result.past_obstacle_m:+.2f} m from the obstacle's far end"
    assert result.min_beta_rad < math.radians(70.0), "the arms never folded"
    assert result.arms_back, f"arms not back at 90 deg: {result.states[-1].beta_rad}"
    assert result.passed


@pytest.mark.parametrize(("offset_m", "yaw_deg", "speed_m_s"), _rigid_grid())
def test_rigid_vehicle_never_passes_the_gap(
    vehicle: VehicleParams, physics: PhysicsParams, offset_m: float, yaw_deg: float, speed_m_s: float
) -> None:
    world = load_world("gap")
    sim = Simulation(vehicle, physics, world, rigid=True)
    result = fly_through(sim, lateral_offset_m=offset_m, yaw_rad=math.radians(yaw_deg), speed_m_s=speed_m_s,
                         stuck_window_s=RIGID_STUCK_WINDOW_S)
    assert result.touched
    # held at the beams (a yawed, tilted rigid vehicle can wedge its front guard between them, but
    # its CG never gets clear of their far faces)
    assert result.past_obstacle_m < RIGID_MAX_PAST_M
    assert not result.passed
