"""What each flight mode needs before PX4 lets the vehicle arm in it or switch to it while armed.

After PX4's commander (ModeUtil/mode_requirements and the health-and-arming checks): Hold, Return,
Takeoff and Mission need a global position; Position, Altitude, Stabilized and Manual need manual
control input (RC or joystick, absent here); Offboard needs a fresh setpoint and, for position
setpoints, a local position. Seen on PX4 SITL (tests/conformance): disarmed, every mode can be
*selected*; arming then fails with these reasons; armed, a switch whose needs are unmet is answered
ACCEPTED and does not happen. The texts are PX4's event messages (its events metadata).
"""

from __future__ import annotations

from dataclasses import dataclass

from squeeze_onboard.mockpx4.modes import FlightMode

NO_GLOBAL_POSITION = "Navigation error: No valid global position estimate"
NO_MANUAL_CONTROL = "No manual control input"
NO_OFFBOARD_SIGNAL = "No offboard signal"
OFFBOARD_NO_LOCAL_POSITION = "Offboard requires local position"
HPOS_UNSTABLE = "Horizontal position unstable"
NO_HEADING = "No heading reference"
ARM_DENIED = "Arming denied: Resolve system health failures first"

_NEEDS_GLOBAL = frozenset({FlightMode.HOLD, FlightMode.RTL, FlightMode.TAKEOFF, FlightMode.MISSION})
_NEEDS_MANUAL = frozenset(
    {FlightMode.POSCTL, FlightMode.ALTCTL, FlightMode.STABILIZED, FlightMode.MANUAL, FlightMode.ACRO}
)


@dataclass(frozen=True, slots=True)
class VehicleConditions:
    """The commander's view of the estimator and the links (PX4: vehicle_status_flags)."""

    timestamp_s: float
    local_position_valid: bool
    global_position_valid: bool
    manual_control_present: bool
    offboard_signal_fresh: bool
    offboard_wants_position: bool  # the last offboard setpoint controls position/velocity/acceleration


_NEEDS_LOCAL = frozenset(
    {
        FlightMode.HOLD,
        FlightMode.RTL,
        FlightMode.TAKEOFF,
        FlightMode.MISSION,
        FlightMode.POSCTL,
        FlightMode.LAND,
    }
)


def needs_local_position(mode: FlightMode, c: VehicleConditions) -> bool:
    """Whether losing the local position takes ``mode`` away (PX4's failsafe then descends): Offboard
    only while its setpoints control position or velocity (attitude and rate setpoints fly on)."""
    return mode in _NEEDS_LOCAL or (mode is FlightMode.OFFBOARD and c.offboard_wants_position)


def mode_failures(mode: FlightMode, c: VehicleConditions) -> list[str]:
    """The reasons ``mode`` cannot run now (empty = it can)."""
    failures = []
    if mode in _NEEDS_GLOBAL and not c.global_position_valid:
        failures.append(NO_GLOBAL_POSITION)
    if mode in _NEEDS_MANUAL and not c.manual_control_present:
        failures.append(NO_MANUAL_CONTROL)
    if mode is FlightMode.OFFBOARD:
        if not c.offboard_signal_fresh:
            failures.append(NO_OFFBOARD_SIGNAL)
        elif c.offboard_wants_position and not c.local_position_valid:
            failures.append(OFFBOARD_NO_LOCAL_POSITION)
    if mode is FlightMode.LAND and not c.local_position_valid:
        failures.append(OFFBOARD_NO_LOCAL_POSITION.replace("Offboard", "Land"))
    return failures


def failsafe_fallback(wanted: FlightMode | None, c: VehicleConditions) -> FlightMode | None:
    """The mode a failsafe action really takes: PX4 falls back to Land when the wanted mode cannot run,
    and to a descent (None here, handled by the caller) when Land cannot either."""
    if wanted is not None and not mode_failures(wanted, c):
        return wanted
    if c.local_position_valid:
        return FlightMode.LAND
    return None
