"""The arming sequence real PX4 accepts indoors: setpoints streaming, then OFFBOARD, then arm.

Seen on PX4 SITL (main, 2026) with GPS off and vision fused: an arm request in Hold is refused
(TEMPORARILY_REJECTED, "Arming denied: Resolve system health failures first"; Hold wants a global
position), while in OFFBOARD, with setpoints streaming, the same vehicle arms. For a few seconds after
vision starts PX4 may still refuse ("No heading reference", "Horizontal position unstable"), so each
request is retried a bounded number of times; every refusal is logged with PX4's result and reasons
(EVENT / STATUSTEXT, ``px4_reports``), and the last one ends the attempt with an ``ArmingError`` that
carries them. A request counts only once PX4's heartbeat shows its effect.
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Awaitable, Callable

from pymavlink.dialects.v20 import common as mavlink

from squeeze_onboard.errors import ArmingError, CommandError
from squeeze_onboard.runtime.link import PX4_MAIN_MODE_OFFBOARD, MavlinkLink, mav_result_name
from squeeze_onboard.runtime.params import PreflightParams

log = logging.getLogger(__name__)


class LinkLostError(ArmingError):
    """The link went down while a request PX4 had accepted waited for its heartbeat to show it."""


POLL_S = 0.02
# PX4 heartbeats at 1 Hz: an accepted request shows in the heartbeat within about a second; MAVSDK
# gives a mode switch about 3 s to show.
CONFIRM_TIMEOUT_S = 3.5
# PX4 SITL sent the EVENT that says why ("Arming denied: ...") just after its COMMAND_ACK, not before.
REASON_WAIT_S = 0.2


async def _confirmed(
    link: MavlinkLink, clock: Callable[[], float], since_s: float, check: Callable[[], bool]
) -> bool:
    deadline = clock() + CONFIRM_TIMEOUT_S
    while clock() < deadline:
        if not link.connected(clock()):
            raise LinkLostError("the autopilot link was lost while waiting for PX4's heartbeat")
        status = link.status.latest
        if status is not None and status.timestamp_s > since_s and check():
            return True
        await asyncio.sleep(POLL_S)
    return False


async def _request(
    link: MavlinkLink,
    clock: Callable[[], float],
    params: PreflightParams,
    what: str,
    send: Callable[[], Awaitable[int]],
    done: Callable[[], bool],
    on_accepted: Callable[[], None] | None = None,
) -> None:
    """Send ``send()`` until ``done()`` shows in a heartbeat after an accepted answer, at most
    ``arm_attempts`` times ``arm_retry_period_s`` apart; ArmingError with PX4's last reasons."""
    last = ""
    for attempt in range(1, params.arm_attempts + 1):
        t0 = clock()
        try:
            result = await send()
        except CommandError as exc:
            outcome = str(exc)
        else:
            outcome = mav_result_name(int(result))
            if result == mavlink.MAV_RESULT_ACCEPTED:
                if on_accepted is not None:
                    on_accepted()
                if await _confirmed(link, clock, t0, done):
                    log.info("%s: done (attempt %d)", what, attempt)
                    return
                outcome = "ACCEPTED, but PX4's heartbeat never showed it"
        await asyncio.sleep(REASON_WAIT_S)
        reasons = link.reports.refusal_reasons(t0)
        last = outcome + (": " + "; ".join(reasons) if reasons else "")
        log.warning("%s refused (attempt %d of %d): %s", what, attempt, params.arm_attempts, last)
        if attempt < params.arm_attempts:
            await asyncio.sleep(params.arm_retry_period_s)
    raise ArmingError(f"PX4 refused to {what} {params.arm_attempts} times; last: {last}")


async def enter_offboard(link: MavlinkLink, clock: Callable[[], float], params: PreflightParams) -> None:
    """Ask for OFFBOARD (setpoints must already stream) until PX4's heartbeat shows it."""

    def in_offboard() -> bool:
        status = link.status.latest
        return status is not None and status.value.main_mode == PX4_MAIN_MODE_OFFBOARD

    await _request(
        link,
        clock,
        params,
        "switch to OFFBOARD",
        lambda: link.request_mode(PX4_MAIN_MODE_OFFBOARD),
        in_offboard,
    )


async def arm(
    link: MavlinkLink,
    clock: Callable[[], float],
    params: PreflightParams,
    on_accepted: Callable[[], None] | None = None,
) -> None:
    """MAV_CMD_COMPONENT_ARM_DISARM until PX4's heartbeat shows the vehicle armed; ``on_accepted`` is
    called as soon as PX4 accepts (from then on the vehicle may be armed, whatever the link does)."""

    def armed() -> bool:
        status = link.status.latest
        return status is not None and status.value.armed

    await _request(
        link,
        clock,
        params,
        "arm",
        lambda: link.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, [1.0]),
        armed,
        on_accepted,
    )
