"""PX4 flight modes and their MAVLink encoding (HEARTBEAT.custom_mode, MAV_CMD_DO_SET_MODE).

``custom_mode = main_mode << 16 | sub_mode << 24`` (px4_custom_mode.h); see docs/SIMULATOR.md.
"""

from __future__ import annotations

import enum

# MAV_MODE_FLAG bits PX4 sets in HEARTBEAT.base_mode.
MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MODE_FLAG_STABILIZE_ENABLED = 16
MODE_FLAG_GUIDED_ENABLED = 8
MODE_FLAG_AUTO_ENABLED = 4
MODE_FLAG_MANUAL_INPUT_ENABLED = 64
MODE_FLAG_SAFETY_ARMED = 128


class MainMode(enum.IntEnum):
    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7


class AutoSubMode(enum.IntEnum):
    READY = 1
    TAKEOFF = 2
    LOITER = 3
    MISSION = 4
    RTL = 5
    LAND = 6


class FlightMode(enum.Enum):
    """The modes the mock flies; value = (main mode, sub mode)."""

    MANUAL = (MainMode.MANUAL, 0)
    ALTCTL = (MainMode.ALTCTL, 0)
    POSCTL = (MainMode.POSCTL, 0)
    STABILIZED = (MainMode.STABILIZED, 0)
    ACRO = (MainMode.ACRO, 0)
    OFFBOARD = (MainMode.OFFBOARD, 0)
    TAKEOFF = (MainMode.AUTO, AutoSubMode.TAKEOFF)
    HOLD = (MainMode.AUTO, AutoSubMode.LOITER)
    MISSION = (MainMode.AUTO, AutoSubMode.MISSION)
    RTL = (MainMode.AUTO, AutoSubMode.RTL)
    LAND = (MainMode.AUTO, AutoSubMode.LAND)

    @property
    def custom_mode(self) -> int:
        main, sub = self.value
        return int(main) << 16 | int(sub) << 24

    @classmethod
    def from_custom_mode(cls, custom_mode: int) -> FlightMode:
        main = (custom_mode >> 16) & 0xFF
        sub = (custom_mode >> 24) & 0xFF
        return cls.from_main_sub(main, sub)

    @classmethod
    def from_main_sub(cls, main: int, sub: int) -> FlightMode:
        """Mode for a (main, sub) pair; AUTO needs a sub mode, other main modes ignore it (as PX4)."""
        try:
            main_mode = MainMode(main)
        except ValueError:
            raise ValueError(f"unknown PX4 main mode {main}") from None
        if main_mode is not MainMode.AUTO:
            return cls((main_mode, 0))
        try:
            sub_mode = AutoSubMode(sub)
        except ValueError:
            raise ValueError(f"unknown PX4 AUTO sub mode {sub}") from None
        for mode in cls:
            if mode.value == (main_mode, sub_mode):
                return mode
        raise ValueError(f"PX4 AUTO sub mode {sub_mode.name} is not flown by the mock")


# Modes the mock can switch to: the ones needing manual sticks are refused (there is no RC), as PX4
# refuses them without RC or with COM_RC_IN_MODE = 4 (stick input disabled).
SELECTABLE_MODES = frozenset(
    {
        FlightMode.POSCTL,
        FlightMode.ALTCTL,
        FlightMode.OFFBOARD,
        FlightMode.TAKEOFF,
        FlightMode.HOLD,
        FlightMode.LAND,
        FlightMode.RTL,
    }
)

# COM_OBL_RC_ACT: what PX4 does after offboard setpoint loss.
OFFBOARD_LOSS_ACTIONS: dict[int, FlightMode | None] = {
    0: FlightMode.POSCTL,
    1: FlightMode.ALTCTL,
    2: FlightMode.STABILIZED,
    3: FlightMode.RTL,
    4: FlightMode.LAND,
    5: FlightMode.HOLD,
    6: None,  # terminate: handled as a kill
    7: None,  # disarm
}


def base_mode(armed: bool) -> int:
    """HEARTBEAT.base_mode as PX4 sends it (custom mode enabled, +128 armed)."""
    return MODE_FLAG_CUSTOM_MODE_ENABLED | (MODE_FLAG_SAFETY_ARMED if armed else 0)
