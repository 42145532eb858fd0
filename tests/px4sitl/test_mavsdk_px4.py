"""An unmodified MAVSDK client flies real PX4 SITL on our physics (squeeze-sim --autopilot px4-sitl).

The simulator's mocap relay feeds PX4 vision, as a lab's relay would; the client does what a ground
station script does indoors. What real PX4 requires shows here: without a global position it refuses to
arm in Hold, so the client streams a setpoint, starts OFFBOARD, then arms.
"""

from __future__ import annotations

import asyncio
import contextlib
import csv
import json
import math
import subprocess
import sys
import time
from collections.abc import Awaitable, Callable
from pathlib import Path

import pytest
from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
from mavsdk.asyncio.plugins.action import ActionAsync, ActionError
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw
from mavsdk.asyncio.plugins.telemetry import FlightMode, TelemetryAsync

from squeeze_onboard.px4sitl.launcher import Px4Install

pytestmark = [pytest.mark.integration, pytest.mark.slow]

INFO_TIMEOUT_S = 30.0
HEALTH_TIMEOUT_S = 30.0
LEG_TIMEOUT_S = 15.0
LAND_TIMEOUT_S = 30.0
HEIGHT_M = 0.8
CORNER_TOLERANCE_M = 0.15
SQUARE_NE_M = ((1.0, 0.0), (1.0, 1.0), (0.0, 0.0))


async def _wait_for(what: str, timeout_s: float, check: Callable[[], Awaitable[bool]]) -> None:
    deadline = time.monotonic() + timeout_s
    while not await check():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        await asyncio.sleep(0.1)


async def _fly(port: int) -> dict[str, object]:
    seen: dict[str, object] = {}
    config = Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER)
    async with Mavsdk(config) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await mavsdk.first_autopilot(INFO_TIMEOUT_S)
        assert system is not None, "MAVSDK found no autopilot"
        telemetry, action, offboard = TelemetryAsync(system), ActionAsync(system), OffboardAsync(system)

        async def estimator_ready() -> bool:
            h = await telemetry.health()
            return bool(
                h.is_local_position_ok and h.is_gyrometer_calibration_ok and h.is_accelerometer_calibration_ok
            )

        await _wait_for("local position and sensors ok", HEALTH_TIMEOUT_S, estimator_ready)
        seen["global_position_ok"] = (await telemetry.health()).is_global_position_ok
        try:
            await action.arm()
            seen["armed_in_hold"] = True
        except ActionError as exc:
            seen["armed_in_hold"] = False
            seen["hold_refusal"] = str(exc)
        ground = (await telemetry.position_velocity_ned()).position
        down = ground.down_m - HEIGHT_M
        await offboard.set_position_ned(PositionNedYaw(ground.north_m, ground.east_m, down, 0.0))
        await offboard.start()

        async def in_offboard() -> bool:
            return await telemetry.flight_mode() == FlightMode.OFFBOARD

        await _wait_for("OFFBOARD", 5.0, in_offboard)

        async def armed() -> bool:  # EKF2 may still be settling on the first vision: PX4 refuses, retry
            try:
                await action.arm()
            except ActionError:
                return False
            return True

        await _wait_for("armed in OFFBOARD", HEALTH_TIMEOUT_S, armed)
        for north, east in SQUARE_NE_M:
            await offboard.set_position_ned(PositionNedYaw(north, east, down, 0.0))

            async def at_corner(n: float = north, e: float = east) -> bool:
                p = (await telemetry.position_velocity_ned()).position
                return math.dist((p.north_m, p.east_m, p.down_m), (n, e, down)) < CORNER_TOLERANCE_M

            await _wait_for(f"corner ({north}, {east})", LEG_TIMEOUT_S, at_corner)
        await action.land()

        async def disarmed() -> bool:
            return not await telemetry.armed()

        await _wait_for("landing and auto-disarm", LAND_TIMEOUT_S, disarmed)
        seen["down_m"] = down
    return seen


def test_mavsdk_flies_a_square_on_real_px4(px4_install: Px4Install, tmp_path: Path) -> None:
    info_file = tmp_path / "info.json"
    cmd = [
        sys.executable, "-m", "squeeze_onboard.sim_cli", "--autopilot", "px4-sitl", "--px4-dir",
        str(px4_install.root), "--world", "open", "--no-sensors", "--info-file", str(info_file),
        "--log-dir", str(tmp_path), "--set", "px4_sitl.vision_relay_hz=50", "--quiet",
    ]  # fmt: skip
    sim = subprocess.Popen(cmd, stdout=(tmp_path / "sim.log").open("wb"), stderr=subprocess.STDOUT)
    try:
        deadline = time.monotonic() + INFO_TIMEOUT_S
        while not info_file.exists():
            assert sim.poll() is None, (tmp_path / "sim.log").read_text()
            assert time.monotonic() < deadline, "squeeze-sim wrote no info file"
            time.sleep(0.1)
        info = json.loads(info_file.read_text())
        seen = asyncio.run(_fly(info["mavlink"]["api"]["remote_port"]))
    finally:
        sim.terminate()
        with contextlib.suppress(subprocess.TimeoutExpired):
            sim.wait(15)
        if sim.poll() is None:
            sim.kill()
    assert seen["global_position_ok"] is False
    assert seen["armed_in_hold"] is False, "real PX4 indoors refuses to arm in Hold"
    with (tmp_path / "ground_truth.csv").open() as f:
        rows = [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]
    down = float(seen["down_m"])  # type: ignore[arg-type]
    for north, east in SQUARE_NE_M:
        closest = min(math.dist((r["north_m"], r["east_m"], r["down_m"]), (north, east, down)) for r in rows)
        assert closest < CORNER_TOLERANCE_M + 0.05, (north, east, closest)
    assert max(r["crashed"] for r in rows) == 0.0 and rows[-1]["on_ground"] == 1.0
