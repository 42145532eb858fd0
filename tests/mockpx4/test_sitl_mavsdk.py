"""An unmodified MAVSDK 4 client flies squeeze-sim (a subprocess, real UDP on loopback) like PX4 SITL:
health and telemetry, arm, takeoff, an offboard position square, land; asserted on the ground truth.

The external vision reaches the mock as the app would send it: the test reads the sim's emulated Motive
over NatNet (with the app's NatNet driver) and forwards each pose with MAVSDK's Mocap plugin as
VISION_POSITION_ESTIMATE. That forwarding is test scaffolding standing in for the app."""

from __future__ import annotations

import asyncio
import contextlib
import math
import time
from collections.abc import Awaitable, Callable
from pathlib import Path

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError
from mavsdk.asyncio.plugins.mocap import (
    AngleBody,
    Covariance,
    MocapAsync,
    PositionBody,
    VisionPositionEstimate,
)
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
from mavsdk.asyncio.plugins.param import ParamAsync
from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync

from tests.mockpx4.sitl import VisionBridge, min_distance_to, read_truth, squeeze_sim

pytestmark = [pytest.mark.integration, pytest.mark.slow]

CONNECT_TIMEOUT_S = 10.0
HEALTH_TIMEOUT_S = 10.0
TAKEOFF_TIMEOUT_S = 10.0
LEG_TIMEOUT_S = 8.0
LAND_TIMEOUT_S = 12.0
VISION_PERIOD_S = 1.0 / 50.0
TAKEOFF_ALT_M = 1.5
CORNER_TOLERANCE_M = 0.2
SQUARE_NE_M = ((1.0, 0.0), (1.0, 1.0), (0.0, 1.0), (0.0, 0.0))


async def _wait_for(
    what: str, timeout_s: float, check: Callable[[], Awaitable[bool]], poll_s: float = 0.1
) -> None:
    deadline = time.monotonic() + timeout_s
    while not await check():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        await asyncio.sleep(poll_s)


async def _fly(port: int, bridge: VisionBridge) -> dict[str, object]:
    seen: dict[str, object] = {}
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await mavsdk.first_autopilot(CONNECT_TIMEOUT_S)
        assert system is not None, "MAVSDK found no autopilot"
        telemetry, action = TelemetryAsync(system), ActionAsync(system)
        offboard, mocap, param = OffboardAsync(system), MocapAsync(system), ParamAsync(system)

        async def forward_vision() -> None:
            while True:
                pose = bridge.latest()
                if pose is not None:
                    (n, e, d), (r, p, y) = pose
                    await mocap.set_vision_position_estimate(
                        VisionPositionEstimate(
                            int(time.monotonic() * 1e6),
                            PositionBody(n, e, d),
                            AngleBody(r, p, y),
                            Covariance([math.nan]),
                            0,
                        )
                    )
                await asyncio.sleep(VISION_PERIOD_S)

        vision = asyncio.create_task(forward_vision(), name="vision-forwarding")
        try:

            async def healthy() -> bool:
                h = await telemetry.health()
                # indoors PX4 is not "armable" in Hold (no global position): local position is what counts
                return bool(h.is_local_position_ok and h.is_gyrometer_calibration_ok)

            await _wait_for("health: local position ok", HEALTH_TIMEOUT_S, healthy)
            # MAVSDK's parameter client: ints go bytewise for PX4; a set counts only once echoed.
            await param.set_param_int("COM_OBL_RC_ACT", 4)
            seen["com_obl_rc_act"] = await param.get_param_int("COM_OBL_RC_ACT")
            await param.set_param_float("MPC_LAND_SPEED", 0.8)
            seen["mpc_land_speed"] = await param.get_param_float("MPC_LAND_SPEED")
            seen["home_ok"] = (await telemetry.health()).is_home_position_ok
            seen["flight_mode_before"] = await telemetry.flight_mode()
            ground_down = (await telemetry.position_velocity_ned()).position.down_m
            down = ground_down - TAKEOFF_ALT_M
            # As on real PX4 indoors (tests/px4sitl/test_mavsdk_px4.py): no global position, so no arming
            # in Hold and no Takeoff mode; a setpoint, OFFBOARD, then arm.
            try:
                await action.arm()
                seen["armed_in_hold"] = True
            except ActionError:
                seen["armed_in_hold"] = False
            await offboard.set_position_ned(PositionNedYaw(0.0, 0.0, down, 0.0))
            await offboard.start()

            async def armed() -> bool:  # EKF2's vision start-up may refuse the first tries, as on PX4
                try:
                    await action.arm()
                except ActionError:
                    return False
                return True

            await _wait_for("armed in OFFBOARD", HEALTH_TIMEOUT_S, armed, poll_s=0.5)

            async def climbed() -> bool:
                pv = await telemetry.position_velocity_ned()
                return abs(pv.position.down_m - down) < 0.15

            await _wait_for("the climb in OFFBOARD", TAKEOFF_TIMEOUT_S, climbed)
            seen["in_air_flying"] = await telemetry.in_air()
            seen["landed_state_flying"] = await telemetry.landed_state()
            for north, east in SQUARE_NE_M:
                await offboard.set_position_ned(PositionNedYaw(north, east, down, 0.0))

                async def at_corner(n: float = north, e: float = east) -> bool:
                    p = (await telemetry.position_velocity_ned()).position
                    return math.dist((p.north_m, p.east_m, p.down_m), (n, e, down)) < CORNER_TOLERANCE_M

                await _wait_for(f"corner ({north}, {east})", LEG_TIMEOUT_S, at_corner)
            seen["flight_mode_offboard"] = await telemetry.flight_mode()
            await offboard.stop()
            await action.land()

            async def disarmed() -> bool:
                return not await telemetry.armed() and not await telemetry.in_air()

            await _wait_for("landing and auto-disarm", LAND_TIMEOUT_S, disarmed)
            seen["landed_state_end"] = await telemetry.landed_state()
        finally:
            vision.cancel()
            with contextlib.suppress(asyncio.CancelledError):
                await vision
    return seen


def test_mavsdk_flies_a_square(tmp_path: Path) -> None:
    with squeeze_sim(tmp_path) as sim, VisionBridge(sim.info["natnet"]) as bridge:
        seen = asyncio.run(_fly(sim.client_port, bridge))
        assert sim.stop() == 0
    assert seen["com_obl_rc_act"] == 4 and seen["mpc_land_speed"] == pytest.approx(0.8)
    assert seen["home_ok"] is False and seen["armed_in_hold"] is False  # indoors, as real PX4
    assert seen["flight_mode_before"] == FlightMode.HOLD
    assert seen["in_air_flying"] is True and seen["landed_state_flying"] == LandedState.IN_AIR
    assert seen["flight_mode_offboard"] == FlightMode.OFFBOARD
    assert seen["landed_state_end"] == LandedState.ON_GROUND
    rows = read_truth(sim.ground_truth_csv)
    ground = rows[0]["down_m"]
    down = ground - TAKEOFF_ALT_M
    for north, east in SQUARE_NE_M:
        assert min_distance_to(rows, north, east, down) < CORNER_TOLERANCE_M + 0.05, (north, east)
    assert min(r["down_m"] for r in rows) > down - 0.3  # no big overshoot above the square's altitude
    assert rows[-1]["on_ground"] == 1.0 and max(r["crashed"] for r in rows) == 0.0
    assert rows[-1]["down_m"] == pytest.approx(ground, abs=0.03)
