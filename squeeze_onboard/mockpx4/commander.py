"""The commander (PX4's commander): arming and its checks, mode selection and the mode rules
(mode_requirements), the failsafes (offboard loss, no local position, the attitude failure detector),
auto-disarm, and home. It decides; the navigator, the controllers and the land detector act, told
through ``CommanderContext`` (arming, disarming, a mode entered, a takeoff started)."""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

import numpy as np
from numpy.typing import NDArray
from pymavlink.dialects.v20 import common as mav

from squeeze_onboard.mockpx4.estimator import Estimator
from squeeze_onboard.mockpx4.failure_detector import FailureDetector, FailureDetectorParams
from squeeze_onboard.mockpx4.mode_requirements import (
    ARM_DENIED,
    HPOS_UNSTABLE,
    NO_HEADING,
    VehicleConditions,
    failsafe_fallback,
    mode_failures,
    needs_local_position,
)
from squeeze_onboard.mockpx4.modes import OFFBOARD_LOSS_ACTIONS, SELECTABLE_MODES, FlightMode
from squeeze_onboard.mockpx4.parameters import ParamStore
from squeeze_onboard.mockpx4.params import AutopilotParams
from squeeze_onboard.mockpx4.px4_params import FLIGHTTERM_DISABLED
from squeeze_onboard.mockpx4.rotations import quat_to_euler_zyx
from squeeze_onboard.mockpx4.topics import OffboardSetpoint, VehicleLandDetected, VehicleStatus

FloatArray = NDArray[np.float64]
Tell = Callable[..., None]  # statustext(severity, text, now_s=None)
KILL_MAGIC = 21196.0  # MAV_CMD_COMPONENT_ARM_DISARM param2 forcing disarm (PX4 and MAVSDK)
MAX_TILT_TO_ARM_DEG = 60.0
OFFBOARD_LOSS_TERMINATE = 6  # COM_OBL_RC_ACT


class CommanderContext(Protocol):
    """What the commander reads from the other modules, and whom it tells what it decided."""

    def offboard_setpoint(self) -> OffboardSetpoint | None: ...
    def land_detected(self) -> VehicleLandDetected: ...
    def geometry_ok(self) -> bool: ...
    def global_origin_set(self) -> bool: ...
    def on_armed(self, now_s: float) -> None: ...
    def on_disarmed(self) -> None: ...
    def on_mode_entered(self, now_s: float) -> None: ...
    def start_takeoff(self, now_s: float, base_z_ned_m: float) -> None: ...


class Home:
    """The home position (local NED), set on the first arming or the first HOME_POSITION."""

    def __init__(self) -> None:
        self.position_ned_m = np.zeros(3)
        self.valid = False

    def set_once(self, position_ned_m: FloatArray) -> None:
        if not self.valid:
            self.position_ned_m = position_ned_m.copy()
            self.valid = True


class Commander:
    def __init__(
        self, p: AutopilotParams, params: ParamStore, estimator: Estimator, ctx: CommanderContext, tell: Tell
    ) -> None:
        self.p = p
        self.params = params
        self._estimator = estimator
        self._ctx = ctx
        self._tell = tell
        self.home = Home()
        self._failure_detector = FailureDetector()
        self.armed = False
        self.mode = FlightMode.HOLD
        self._user_mode = FlightMode.HOLD  # the last mode a client selected (PX4's user intention)
        self._mode_by_failsafe = False
        self.failsafe = False
        self.flight_terminated = False
        self._arm_time_s = -math.inf
        self._health_reported: set[str] = set()

    def status(self, now_s: float) -> VehicleStatus:
        return VehicleStatus(now_s, self.armed, self.mode, self.failsafe)

    # ------------------------------------------------------------ checks
    def conditions(self, now_s: float) -> VehicleConditions:
        off = self._ctx.offboard_setpoint()
        lpos = self._estimator.local_position_valid(now_s)
        return VehicleConditions(
            now_s,
            local_position_valid=lpos,
            # no GNSS is simulated: global only from a client-set origin (SET_GPS_GLOBAL_ORIGIN)
            global_position_valid=self._ctx.global_origin_set() and lpos,
            manual_control_present=False,  # no RC or joystick
            offboard_signal_fresh=self.offboard_fresh(now_s),
            offboard_wants_position=off is not None and off.kind == "position",
        )

    def offboard_fresh(self, now_s: float) -> bool:
        sp = self._ctx.offboard_setpoint()
        return sp is not None and now_s - sp.timestamp_s <= self.params.get("COM_OF_LOSS_T")

    def health_failures(self, now_s: float) -> list[str]:
        """PX4's health checks (estimator, attitude, termination), independent of the mode."""
        failures = []
        est = self._estimator
        ev_ctrl = self.params.get_int("EKF2_EV_CTRL")
        if (ev_ctrl & 8 and not est.vision_fresh(now_s)) or (
            not ev_ctrl & 8 and not self.params.get_int("SYS_HAS_MAG")
        ):
            failures.append(NO_HEADING)
        if est.xy_valid(now_s) and now_s - est.ev_session_start_s < self.p.ev_startup_s:
            failures.append(HPOS_UNSTABLE)  # EKF2's start-up after vision begins (seen on SITL, ~1 s)
        roll, pitch, _ = quat_to_euler_zyx(est.estimate.quat_wxyz)
        if max(abs(roll), abs(pitch)) > math.radians(MAX_TILT_TO_ARM_DEG):
            failures.append("Attitude not level")
        if self.flight_terminated:
            failures.append("Flight termination active")
        if not self._ctx.geometry_ok():
            failures.append("Control allocation: rotor geometry (CA_ROTOR*) unusable")
        return failures

    def arming_check_failures(self, now_s: float) -> list[str]:
        """PX4-style preflight checks for arming in the current mode; empty when the vehicle may arm."""
        failures = self.health_failures(now_s) + mode_failures(self.mode, self.conditions(now_s))
        if not self._ctx.land_detected().landed:
            failures.append("vehicle not landed")
        return failures

    # ------------------------------------------------------------ commands
    def handle_command(self, command: int, p: tuple[float, ...], now_s: float) -> int | None:
        """A vehicle command's MAV_RESULT, or None when it is not the commander's."""
        if command == mav.MAV_CMD_COMPONENT_ARM_DISARM:
            if p[0] >= 0.5:
                return self.try_arm(now_s)
            return self.try_disarm(now_s, forced=abs(p[1] - KILL_MAGIC) < 0.5)
        if command == mav.MAV_CMD_DO_FLIGHTTERMINATION:
            if p[0] >= 0.5:
                self.disarm(now_s, "flight termination")
            return mav.MAV_RESULT_ACCEPTED
        if command == mav.MAV_CMD_NAV_TAKEOFF:
            return self.try_takeoff(now_s)
        if command == mav.MAV_CMD_NAV_LAND:
            return self.try_set_mode(FlightMode.LAND, now_s)
        if command == mav.MAV_CMD_NAV_RETURN_TO_LAUNCH:
            return self.try_set_mode(FlightMode.RTL, now_s)
        if command == mav.MAV_CMD_DO_SET_MODE:
            if not int(p[0]) & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return mav.MAV_RESULT_UNSUPPORTED
            try:
                mode = FlightMode.from_main_sub(int(p[1]), int(p[2]))
            except ValueError:
                return mav.MAV_RESULT_UNSUPPORTED
            return self.try_set_mode(mode, now_s)
        if command == mav.MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
            return mav.MAV_RESULT_DENIED
        return None

    def try_arm(self, now_s: float) -> int:
        if self.armed:
            return mav.MAV_RESULT_ACCEPTED
        failures = self.arming_check_failures(now_s)
        if failures:
            for reason in failures:
                self._tell(mav.MAV_SEVERITY_CRITICAL, f"Preflight Fail: {reason}")
            self._tell(mav.MAV_SEVERITY_CRITICAL, ARM_DENIED)
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        self.armed = True
        self._failure_detector.reset()
        self.failsafe = False
        self._arm_time_s = now_s
        self.home.set_once(self._estimator.estimate.position_ned_m)
        self._ctx.on_armed(now_s)
        self._tell(mav.MAV_SEVERITY_INFO, "Armed by external command")
        return mav.MAV_RESULT_ACCEPTED

    def try_disarm(self, now_s: float, forced: bool) -> int:
        if not self.armed:
            return mav.MAV_RESULT_ACCEPTED
        if not self._ctx.land_detected().landed and not forced:
            self._tell(mav.MAV_SEVERITY_CRITICAL, "Disarming denied: not landed")
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        self.disarm(now_s, "kill" if forced else "external command")
        return mav.MAV_RESULT_ACCEPTED

    def disarm(self, now_s: float, why: str) -> None:
        if self.armed:
            self._tell(mav.MAV_SEVERITY_INFO, f"Disarmed by {why}")
        self.armed = False
        self.failsafe = False
        self._ctx.on_disarmed()
        if self._mode_by_failsafe:
            # PX4's failsafe ends with the disarm: the mode returns to what the client had selected.
            self.mode = self._user_mode
            self._mode_by_failsafe = False
        elif self.mode in (FlightMode.LAND, FlightMode.TAKEOFF, FlightMode.RTL):
            self.mode = self._user_mode = FlightMode.HOLD

    def try_takeoff(self, now_s: float) -> int:
        if not self.armed:
            self._tell(mav.MAV_SEVERITY_CRITICAL, "Takeoff denied: disarmed")
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        if not self._estimator.local_position_valid(now_s):
            self._tell(mav.MAV_SEVERITY_CRITICAL, "Takeoff denied: no local position")
            return mav.MAV_RESULT_TEMPORARILY_REJECTED
        p = self._estimator.estimate.position_ned_m
        base_z = self.home.position_ned_m[2] if self.home.valid else p[2]
        self._ctx.start_takeoff(now_s, float(base_z))
        self.mode = FlightMode.TAKEOFF
        return mav.MAV_RESULT_ACCEPTED

    def try_set_mode(self, mode: FlightMode, now_s: float) -> int:
        if mode not in SELECTABLE_MODES:
            return mav.MAV_RESULT_UNSUPPORTED
        if mode == self.mode:
            return mav.MAV_RESULT_ACCEPTED
        if mode == FlightMode.TAKEOFF:
            return self.try_takeoff(now_s)
        if self.armed:
            failures = mode_failures(mode, self.conditions(now_s))
            if mode == FlightMode.OFFBOARD and failures:
                # PX4_FACTS: armed, OFFBOARD without a fresh setpoint is TEMPORARILY_REJECTED.
                self._tell(mav.MAV_SEVERITY_CRITICAL, f"Switching to Offboard denied: {failures[0]}")
                return mav.MAV_RESULT_TEMPORARILY_REJECTED
            if failures:
                # Seen on PX4 SITL: the command is ACCEPTED, the mode does not change, the reason is told.
                self._tell(
                    mav.MAV_SEVERITY_CRITICAL, f"Switching to mode '{mode.name}' is currently not possible"
                )
                self._tell(mav.MAV_SEVERITY_CRITICAL, failures[0])
                return mav.MAV_RESULT_ACCEPTED
        # Disarmed, PX4 lets a client select any mode; arming then checks what the mode needs.
        self.enter_mode(mode, now_s)
        self._user_mode = mode
        self._mode_by_failsafe = False
        return mav.MAV_RESULT_ACCEPTED

    def enter_mode(self, mode: FlightMode, now_s: float) -> None:
        self.mode = mode
        self._ctx.on_mode_entered(now_s)

    # ------------------------------------------------------------ the cycle
    def update(self, now_s: float) -> VehicleStatus:
        """One cycle after the estimator: failure detection, health reports, failsafes, auto-disarm."""
        self._detect_failures(now_s)
        self._report_health_changes(now_s)
        self._offboard_loss(now_s)
        self._position_loss(now_s)
        if self.armed:
            self._auto_disarm(now_s)
        return self.status(now_s)

    def _offboard_loss(self, now_s: float) -> None:
        # PX4's failsafe state machine acts only while armed; disarmed, OFFBOARD just cannot arm.
        if not (self.mode == FlightMode.OFFBOARD and self.armed and not self.offboard_fresh(now_s)):
            return
        action = self.params.get_int("COM_OBL_RC_ACT")
        wanted = OFFBOARD_LOSS_ACTIONS.get(action)
        self._tell(mav.MAV_SEVERITY_CRITICAL, "Failsafe activated", now_s)
        if wanted is None:
            self._mode_by_failsafe = True
            self.disarm(
                now_s, "offboard loss: " + ("terminate" if action == OFFBOARD_LOSS_TERMINATE else "disarm")
            )
            return
        # Position/Altitude/Stabilized need RC, Hold/Return a global position: PX4 falls back to Land,
        # or to a descent without a local position.
        target = failsafe_fallback(wanted, self.conditions(now_s))
        self.enter_mode(target or FlightMode.LAND, now_s)
        self._mode_by_failsafe = True
        if target is None:
            self.failsafe = True

    def _position_loss(self, now_s: float) -> None:
        est = self._estimator.estimate
        lpos = est.xy_valid and est.z_valid
        landed = self._ctx.land_detected().landed
        flying_on_position = needs_local_position(self.mode, self.conditions(now_s))
        if self.armed and not landed and not lpos and not self.failsafe and flying_on_position:
            # Without a position estimate PX4 can only descend: the "Land (descend)" failsafe. A mode
            # that needs none (Offboard on attitude setpoints, Stabilized) flies on.
            self.failsafe = True
            self._tell(mav.MAV_SEVERITY_CRITICAL, "Failsafe: no local position, descending", now_s)
            self.enter_mode(FlightMode.LAND, now_s)
            self._mode_by_failsafe = True
        if self.failsafe and lpos and landed:
            self.failsafe = False

    def _auto_disarm(self, now_s: float) -> None:
        land = self._ctx.land_detected()
        delay_land = self.params.get("COM_DISARM_LAND")
        delay_pre = self.params.get("COM_DISARM_PRFLT")
        if (
            land.landed
            and land.was_airborne
            and delay_land > 0.0
            and math.isfinite(land.landed_since_s)
            and now_s - land.landed_since_s > delay_land
        ):
            self.disarm(now_s, "landing")
        elif (
            land.landed
            and not land.was_airborne
            and delay_pre > 0.0
            and now_s - self._arm_time_s > delay_pre
            and self.mode != FlightMode.TAKEOFF
        ):
            self.disarm(now_s, "auto preflight disarming")

    def _report_health_changes(self, now_s: float) -> None:
        """PX4 reports a health failure when it appears ("Preflight Fail: ..."), not only on arming."""
        failures = set(self.health_failures(now_s))
        for reason in sorted(failures - self._health_reported):
            self._tell(mav.MAV_SEVERITY_WARNING, f"Preflight Fail: {reason}", now_s)
        self._health_reported = failures

    def _detect_failures(self, now_s: float) -> None:
        """PX4's failure detector (attitude); termination only with CBRK_FLIGHTTERM released."""
        if not self.armed:
            return
        g = self.params.get
        roll, pitch, _ = quat_to_euler_zyx(self._estimator.estimate.quat_wxyz)
        fd = FailureDetectorParams(
            math.radians(g("FD_FAIL_R")),
            math.radians(g("FD_FAIL_P")),
            g("FD_FAIL_R_TTRI"),
            g("FD_FAIL_P_TTRI"),
        )
        if not self._failure_detector.update(now_s, roll, pitch, fd):
            return
        self._tell(mav.MAV_SEVERITY_EMERGENCY, "Attitude failure detected", now_s)
        if self.params.get_int("CBRK_FLIGHTTERM") != FLIGHTTERM_DISABLED:
            self.flight_terminated = True
            self._tell(mav.MAV_SEVERITY_EMERGENCY, "Flight termination active", now_s)
            self.disarm(now_s, "flight termination")
