"""Who took the vehicle out of OFFBOARD (runtime/app.py ``_takeover_verdict``) and PX4's mode names
(runtime/link.py ``px4_mode_name``); the flight that yields is tests/app/test_gcs_mavproxy.py."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as mavlink

from squeeze_onboard.runtime.app import _takeover_verdict
from squeeze_onboard.runtime.link import AutopilotStatus, px4_mode_name

# px4_custom_mode.h: main modes, and AUTO's sub modes
MANUAL, POSCTL, AUTO, OFFBOARD, STABILIZED = 1, 3, 4, 6, 7
LOITER, RTL, LAND = 3, 5, 6


@pytest.mark.parametrize(
    ("main", "sub", "name"),
    [
        (MANUAL, 0, "MANUAL"),
        (POSCTL, 0, "POSCTL"),
        (OFFBOARD, 0, "OFFBOARD"),
        (STABILIZED, 0, "STABILIZED"),
        (AUTO, LOITER, "AUTO_LOITER"),
        (AUTO, RTL, "AUTO_RTL"),
        (AUTO, LAND, "AUTO_LAND"),
        (POSCTL, 3, "POSCTL"),  # a sub mode means something only under AUTO
    ],
)
def test_px4_mode_names_are_px4s(main: int, sub: int, name: str) -> None:
    assert px4_mode_name(main, sub) == name


def test_a_mode_px4_does_not_define_is_named_by_its_numbers() -> None:
    assert px4_mode_name(42, 0) == "main mode 42"
    assert px4_mode_name(AUTO, 77) == "AUTO_77"


def _status(main: int, sub: int, system_status: int) -> AutopilotStatus:
    return AutopilotStatus(
        timestamp_s=1.0, armed=True, main_mode=main, sub_mode=sub, system_status=system_status
    )


@pytest.mark.parametrize(
    "system_status",
    [mavlink.MAV_STATE_CRITICAL, mavlink.MAV_STATE_EMERGENCY, mavlink.MAV_STATE_FLIGHT_TERMINATION],
)
def test_px4_flagging_its_own_failsafe_is_px4s_takeover(system_status: int) -> None:
    verdict = _takeover_verdict(_status(AUTO, LAND, system_status))
    assert verdict == "aborted: PX4's failsafe took over (mode AUTO_LAND)"


@pytest.mark.parametrize("system_status", [mavlink.MAV_STATE_ACTIVE, mavlink.MAV_STATE_STANDBY])
@pytest.mark.parametrize(("main", "sub", "name"), [(POSCTL, 0, "POSCTL"), (AUTO, LOITER, "AUTO_LOITER")])
def test_a_mode_change_without_a_failsafe_is_the_pilots(
    system_status: int, main: int, sub: int, name: str
) -> None:
    verdict = _takeover_verdict(_status(main, sub, system_status))
    assert verdict == f"aborted: the pilot took over (mode {name})"
    assert verdict.startswith("aborted")  # an abort's exit status (3), never a success
