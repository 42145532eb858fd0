"""MAVLink signing against real PX4 SITL (SIH): the app provisions its key with SETUP_SIGNING, PX4 then
signs what it sends and ignores unsigned commands and parameter writes, while signed ones work; the key
survives a PX4 restart. Needs ``PX4_SITL_DIR`` (skips with a message without it); one PX4 at a time.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from squeeze_onboard.px4sitl.launcher import Px4Install, Px4Sitl
from squeeze_onboard.runtime.bridge import ThreadBridge
from squeeze_onboard.runtime.link import MavlinkLink
from squeeze_onboard.runtime.params import LinkParams, SigningParams
from squeeze_onboard.runtime.signing import write_key

pytestmark = [pytest.mark.integration, pytest.mark.slow]

BOOT_TIMEOUT_S = 60.0
CONNECT_TIMEOUT_S = 20.0
PROVISION_TIMEOUT_S = 15.0
NO_EFFECT_WINDOW_S = 2.0  # an unsigned request gets no answer within this (a signed one in < 0.1 s)
PX4_KEY_FILE = Path("mavlink") / "mavlink-signing-key.bin"  # in PX4's working directory (SITL)
PARAM = "MPC_XY_CRUISE"  # a harmless float parameter of the SIH quad [m/s]


@pytest.fixture
def sih(px4_install: Px4Install) -> Iterator[Px4Sitl]:
    px4 = Px4Sitl(px4_install, "sihsim_quadx", extra_env={"PX4_SIMULATOR": "sihsim"})
    try:
        px4.start()
        px4.wait_for_boot(BOOT_TIMEOUT_S)
        yield px4
    finally:
        px4.cleanup()


async def _until(condition: Any, timeout_s: float, what: str) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return
        await asyncio.sleep(0.02)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def _link(px4: Px4Sitl, key_file: Path) -> MavlinkLink:
    params = LinkParams(
        url=f"udpin://127.0.0.1:{px4.ports['api_remote']}",
        command_timeout_s=3.0,
        signing=SigningParams(enabled=True, key_file=str(key_file), link_id=3, provision=True),
    )
    link = MavlinkLink(params, ThreadBridge(asyncio.get_running_loop()), use_mavsdk=False)
    link.start()
    return link


def test_px4_takes_the_key_signs_with_it_and_ignores_unsigned_requests(sih: Px4Sitl, tmp_path: Path) -> None:
    key_file = tmp_path / "signing.key"
    write_key(key_file)

    async def main() -> None:
        link = _link(sih, key_file)
        acks: list[int] = []
        link.on_message("COMMAND_ACK", lambda m: acks.append(int(m.command)))
        try:
            await link.provision_signing(PROVISION_TIMEOUT_S)
            assert link.signer is not None
            stored = (sih.work_dir / PX4_KEY_FILE).read_bytes()
            assert len(stored) == 40 and stored[:32] == link.signer.key  # key, then the timestamp
            assert (sih.work_dir / PX4_KEY_FILE).stat().st_mode & 0o777 == 0o600
            await _until(lambda: link.connected(link.now_s()), CONNECT_TIMEOUT_S, "signed heartbeat")
            unsigned_before = link.stats.rx_unsigned
            await asyncio.sleep(NO_EFFECT_WINDOW_S)
            assert link.stats.rx_unsigned == unsigned_before  # everything PX4 sends now is signed
            assert link.stats.rx_messages > 0

            # A signed PARAM_SET works; an unsigned one (same socket, same ids) changes nothing.
            await link.set_param(PARAM, 4.5, mavlink.MAV_PARAM_TYPE_REAL32)
            plain = mavlink.MAVLink(None, srcSystem=1, srcComponent=196)
            unsigned_set = plain.param_set_encode(1, 1, PARAM.encode(), 3.5, mavlink.MAV_PARAM_TYPE_REAL32)
            link._write_raw(unsigned_set.pack(plain))
            await asyncio.sleep(NO_EFFECT_WINDOW_S)
            value, _ = await link.get_param(PARAM)
            assert value == pytest.approx(4.5)

            # An unsigned COMMAND_LONG gets no COMMAND_ACK; the same command signed does.
            version = mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION
            request = plain.command_long_encode(1, 1, mavlink.MAV_CMD_REQUEST_MESSAGE, 0, version, *[0] * 6)
            link._write_raw(request.pack(plain))
            await asyncio.sleep(NO_EFFECT_WINDOW_S)
            assert mavlink.MAV_CMD_REQUEST_MESSAGE not in acks
            result = await link.request_message(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
            assert result == mavlink.MAV_RESULT_ACCEPTED
            assert "MAVLink signing key accepted" in sih.log_text()
        finally:
            link.close()

        # The key survives a restart: a new app session is signed to at once, without provisioning.
        sih.stop()
        rebooted = Px4Sitl(sih.install, "sihsim_quadx", work_dir=sih.work_dir, extra_env=sih.extra_env)
        try:
            rebooted.start()
            rebooted.wait_for_boot(BOOT_TIMEOUT_S)
            again = _link(rebooted, key_file)
            try:
                await _until(lambda: again.connected(again.now_s()), CONNECT_TIMEOUT_S, "signed heartbeat")
                assert again.autopilot_signs
                result = await again.request_message(mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
                assert result == mavlink.MAV_RESULT_ACCEPTED
            finally:
                again.close()
        finally:
            rebooted.cleanup()  # stops it; the directory is the fixture's to remove

    asyncio.run(main())
