"""The app's preflight and arming sequence against real PX4 firmware (SITL, the SIH quadrotor).

Needs a PX4 SITL build given by ``PX4_SITL_DIR`` (bin/px4 and etc/); skipped with a message without one.
One PX4 instance at a time, on a free instance number, always stopped. What is asserted is what real
PX4 did: SIH's default airframe (an X quad at +-1 m) refused before any geometry is pushed; indoors
(GPS off) EKF2's ESTIMATOR_STATUS lacking the horizontal flags until vision is fused, while
LOCAL_POSITION_NED keeps coming; arming in Hold refused with PX4's reason (an EVENT), and the
OFFBOARD-then-arm sequence accepted once vision and setpoints stream.
"""

from __future__ import annotations

import asyncio
import math
import time
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path

import pytest

from squeeze_onboard.drivers.mock_sources import MockArmImuSource, MockMocapSource
from squeeze_onboard.errors import ArmingError, PreflightError
from squeeze_onboard.px4sitl.launcher import PX4_SITL_DIR_ENV, Px4NotFoundError, Px4Sitl, find_px4_sitl
from squeeze_onboard.runtime import arming, preflight
from squeeze_onboard.runtime.app import OnboardApp
from squeeze_onboard.runtime.bridge import ThreadBridge, Topic
from squeeze_onboard.runtime.config import AppConfig, load_app_config
from squeeze_onboard.runtime.link import MavlinkLink
from squeeze_onboard.runtime.params import MissionSegment, MissionSpec
from squeeze_onboard.topics import MocapPose

CONFIG = Path(__file__).resolve().parents[2] / "config" / "squeeze.yaml"
BOOT_TIMEOUT_S = 60.0
CONNECT_TIMEOUT_S = 20.0
APP_TIMEOUT_S = 60.0
VISION_PERIOD_S = 0.02  # 50 Hz, as PX4 recommends for vision
SETPOINT_PERIOD_S = 0.05
# Indoors: GPS and magnetometer off, vision for position, velocity, yaw and height (docs/APP.md).
INDOOR = {
    "EKF2_GPS_CTRL": 0,
    "SIM_GPS_USED": 0,
    "EKF2_MAG_TYPE": 5,
    "EKF2_EV_CTRL": 15,
    "EKF2_HGT_REF": 3,
    "COM_RC_IN_MODE": 4,
}

pytestmark = [pytest.mark.integration, pytest.mark.slow]


def _install() -> object:
    try:
        return find_px4_sitl()
    except Px4NotFoundError as exc:
        pytest.skip(f"real PX4 SITL tests need {PX4_SITL_DIR_ENV}: {exc}")


@pytest.fixture
def sih_default() -> Iterator[Px4Sitl]:
    yield from _boot({})


@pytest.fixture
def sih_indoor() -> Iterator[Px4Sitl]:
    config = load_app_config(CONFIG)
    squeeze = {}
    for i, r in enumerate(preflight.expected_rotor_layout(config.vehicle)):
        squeeze |= {f"CA_ROTOR{i}_PX": r.px_m, f"CA_ROTOR{i}_PY": r.py_m, f"CA_ROTOR{i}_KM": r.km_m}
    yield from _boot({**INDOOR, **squeeze})


def _boot(params: dict[str, float]) -> Iterator[Px4Sitl]:
    px4 = Px4Sitl(_install(), "sihsim_quadx", params=params, extra_env={"PX4_SIMULATOR": "sihsim"})  # type: ignore[arg-type]
    try:
        px4.start()
        px4.wait_for_boot(BOOT_TIMEOUT_S)
        yield px4
    finally:
        px4.cleanup()


def _config(px4: Px4Sitl, *extra: str) -> AppConfig:
    return load_app_config(
        CONFIG,
        (
            f"link.url=udpin://127.0.0.1:{px4.ports['api_remote']}",
            "mocap.backend=mock",
            "arm_imu.backend=mock",
            "logging.flight_log=false",
            *extra,
        ),
    )


def test_the_sih_x_quad_is_refused_before_any_geometry_push(sih_default: Px4Sitl) -> None:
    config = _config(sih_default, "preflight.autopilot_timeout_s=20")
    mission = MissionSpec(name="sitl", segments=(MissionSegment(to_enu_m=(0.0, 0.0, 0.8)),), hover_s=0.5)
    sets: list[str] = []

    def link_factory(bridge: ThreadBridge) -> MavlinkLink:
        link = MavlinkLink(config.link, bridge)
        real_set = link.set_param

        async def spy(name: str, value: float, param_type: int, timeout_s: float | None = None) -> None:
            sets.append(name)
            await real_set(name, value, param_type, timeout_s)

        link.set_param = spy  # type: ignore[method-assign]
        return link

    app = OnboardApp(
        config,
        config_path=None,
        mocap=MockMocapSource(config.mocap),
        arm_imu=MockArmImuSource(config.arm_imu),
        link_factory=link_factory,
        mission=mission,
    )
    status = asyncio.run(asyncio.wait_for(app.run(), APP_TIMEOUT_S))
    assert status == 2
    assert "not the SQUEEZE airframe" in app.mission_result, app.mission_result
    # SIH's sihsim_quadx: CA_ROTOR0 at (1, 1) m, KM 0.05 (PX4's defaults for that airframe).
    assert "rotor 0: CA_ROTOR0_PX/PY = (1.000, 1.000) m, KM +0.050 m" in app.mission_result
    assert sets == []  # neither a geometry push nor a parameter write
    assert app.airframe_verified is False


async def _connected_link(px4: Px4Sitl, config: AppConfig) -> tuple[MavlinkLink, list[asyncio.Task[None]]]:
    link = MavlinkLink(config.link, ThreadBridge(asyncio.get_running_loop()), use_mavsdk=False)
    link.start()
    tasks = [asyncio.create_task(_heartbeats(link))]
    await preflight.wait_until(
        lambda: link.connected(time.monotonic()), CONNECT_TIMEOUT_S, time.monotonic, "PX4"
    )
    await link.request_message_rate(
        preflight.MSG_ID_ESTIMATOR_STATUS, config.preflight.estimator_status_rate_hz
    )
    return link, tasks


async def _heartbeats(link: MavlinkLink) -> None:
    while True:
        link.send_heartbeat()
        await asyncio.sleep(1.0)


def _still_pose(now_s: float) -> MocapPose:
    """SIH's vehicle waits on the ground at its origin, facing north."""
    return MocapPose(now_s, 0, math.nan, (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), True, 1)


async def _vision(link: MavlinkLink, mocap: Topic[MocapPose], config: AppConfig) -> None:
    lp = config.link
    while True:
        pose = _still_pose(time.monotonic())
        mocap.publish(pose, pose.timestamp_s)
        link.send(
            link.encoder.odometry(
                int(pose.timestamp_s * 1e6),
                pose.position_ned_m,
                pose.quat_ned_frd_wxyz,
                lp.vision_position_std_m,
                lp.vision_attitude_std_rad,
            )
        )
        await asyncio.sleep(VISION_PERIOD_S)


async def _setpoints(link: MavlinkLink) -> None:
    while True:
        link.send(link.encoder.position_target(link.time_boot_ms(), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0))
        await asyncio.sleep(SETPOINT_PERIOD_S)


def test_indoors_px4_is_waited_for_refuses_hold_and_arms_in_offboard(sih_indoor: Px4Sitl) -> None:
    config = _config(
        sih_indoor,
        "preflight.estimate_timeout_s=4",
        "preflight.arm_attempts=2",
        "preflight.arm_retry_period_s=0.5",
    )

    async def scenario() -> None:
        link, tasks = await _connected_link(sih_indoor, config)
        mocap: Topic[MocapPose] = Topic("mocap")
        try:
            # The SQUEEZE layout pushed at boot passes the airframe check on real PX4.
            assert await preflight.check_airframe(link, config) == []
            # No vision yet: PX4 streams LOCAL_POSITION_NED, but EKF2 has no horizontal solution.
            mocap.publish(_still_pose(time.monotonic()), time.monotonic())
            with pytest.raises(PreflightError) as no_vision:
                await preflight.wait_for_estimate(link, mocap, config, time.monotonic, time.monotonic())
            assert link.local_position.latest is not None
            assert "lacks horizontal velocity, horizontal position (relative)" in str(no_vision.value)
            # Arming in Hold (no global position indoors) is refused, with PX4's reason.
            with pytest.raises(ArmingError) as hold:
                await arming.arm(link, time.monotonic, config.preflight)
            assert "TEMPORARILY_REJECTED: Arming denied: Resolve system health failures first" in str(
                hold.value
            )
            # PX4's failing checks, from its health report (EVENTs; no STATUSTEXT without a GCS)
            assert "No heading reference" in str(hold.value), [r.text for r in link.reports.since(0.0)]
            assert "No valid global position estimate" in str(hold.value)
            # Vision fused: the estimate becomes valid and agrees with mocap (position and heading).
            tasks.append(asyncio.create_task(_vision(link, mocap, config)))
            long_wait = replace(config, preflight=replace(config.preflight, estimate_timeout_s=30.0))
            await preflight.wait_for_estimate(link, mocap, long_wait, time.monotonic, time.monotonic())
            # Setpoints, then OFFBOARD, then arm: accepted (the indoor sequence).
            tasks.append(asyncio.create_task(_setpoints(link)))
            await asyncio.sleep(config.preflight.offboard_prestream_s)
            await arming.enter_offboard(link, time.monotonic, config.preflight)
            await arming.arm(link, time.monotonic, config.preflight)
            status = link.status.latest
            assert status is not None and status.value.armed and status.value.main_mode == 6
        finally:
            for t in tasks:
                t.cancel()
            link.close()

    asyncio.run(asyncio.wait_for(scenario(), APP_TIMEOUT_S * 2))
