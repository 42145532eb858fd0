"""The navigator (PX4's navigator and the flight tasks of the non-offboard modes): the position-loop
setpoint of the current mode: hold the captured point, take off, land, return. Ending a takeoff (at
the target) or a return (above home) is a mode change it asks the commander for.

A mode entered at speed does not stop dead: Land, Hold and Position (sticks released) carry their
horizontal setpoint along PX4's jerk-limited smoothing (smoothing.py) from the vehicle's position and
velocity to the point captured at entry (Land without a global position: where it began, so it
overshoots and comes back, as real PX4 SITL does), or, with a global position, to the braking stop
point ahead (PX4's preproject_stop_point / calculate_breaking_stop).
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.mockpx4.ekf import EkfOutput
from squeeze_onboard.mockpx4.modes import FlightMode
from squeeze_onboard.mockpx4.parameters import ParamStore
from squeeze_onboard.mockpx4.px4control import PositionSetpoint
from squeeze_onboard.mockpx4.rotations import yaw_of_quat
from squeeze_onboard.mockpx4.smoothing import HorizontalSmoothing, braking_distance_m
from squeeze_onboard.mockpx4.topics import OffboardSetpoint, VehicleStatus

FloatArray = NDArray[np.float64]
_NAN3 = np.full(3, math.nan)
TAKEOFF_REACHED_M = 0.1  # |z - target| at which a takeoff ends in Hold
RTL_ABOVE_HOME_M = 0.2  # horizontal distance to home at which a return starts landing
SETTLED_M, SETTLED_M_S = 1e-3, 1e-3  # the smoothing has reached its target: hold the point itself


def _sp(pos: FloatArray, vel: FloatArray, yaw_rad: float) -> PositionSetpoint:
    return PositionSetpoint(pos, vel, _NAN3.copy(), yaw_rad, math.nan)


class Navigator:
    def __init__(self, params: ParamStore, enter_mode: Callable[[FlightMode, float], None]) -> None:
        self.params = params
        self._enter_mode = enter_mode  # the commander's, for the mode changes the navigator decides
        self._hold_sp: PositionSetpoint | None = None
        self._takeoff_target: FloatArray | None = None
        self._takeoff_yaw = 0.0
        self._takeoff_z_sp = 0.0
        self._smoothing: HorizontalSmoothing | None = None  # the hold's horizontal approach

    def capture_hold(self, est: EkfOutput, preproject: bool) -> None:
        """Hold here (on arming and on every mode entry), reached along PX4's smoothing from the
        vehicle's velocity; ``preproject`` (a global position): hold at the braking stop point ahead."""
        p = est.position_ned_m.copy()
        v = est.velocity_ned_m_s[0:2]
        speed = math.hypot(float(v[0]), float(v[1]))
        target = p[0:2].copy()
        if preproject and speed > 0.0:
            jerk, acc = self.params.get("MPC_JERK_AUTO"), self.params.get("MPC_ACC_HOR")
            target += v * (braking_distance_m(speed, jerk, acc) / speed)
        self._hold_sp = PositionSetpoint(
            np.array([target[0], target[1], p[2]]),
            _NAN3.copy(),
            _NAN3.copy(),
            yaw_of_quat(est.quat_wxyz),
            math.nan,
        )
        self._smoothing = HorizontalSmoothing(p[0:2], v, target) if speed > 0.0 else None

    def start_takeoff(self, est: EkfOutput, base_z_ned_m: float) -> None:
        """Climb MIS_TAKEOFF_ALT above ``base_z_ned_m`` (home) at MPC_TKO_SPEED."""
        p = est.position_ned_m
        self._takeoff_target = np.array([p[0], p[1], base_z_ned_m - self.params.get("MIS_TAKEOFF_ALT")])
        self._takeoff_yaw = yaw_of_quat(est.quat_wxyz)
        self._takeoff_z_sp = float(p[2])

    def cancel_takeoff(self) -> None:
        self._takeoff_target = None

    def setpoint(
        self,
        now_s: float,
        dt_s: float,
        status: VehicleStatus,
        est: EkfOutput,
        offboard: OffboardSetpoint | None,
        home_ned_m: FloatArray,
    ) -> PositionSetpoint | None:
        """The position-loop setpoint of the mode; None = attitude/rate offboard or stabilized."""
        mode = status.mode
        if mode == FlightMode.OFFBOARD:
            return offboard.position if offboard is not None and offboard.kind == "position" else None
        if mode == FlightMode.TAKEOFF and self._takeoff_target is not None:
            return self._takeoff(now_s, dt_s, est)
        if mode == FlightMode.LAND:
            return self._land(status.failsafe, dt_s)
        if mode == FlightMode.RTL:
            return self._return(now_s, est, home_ned_m)
        if mode == FlightMode.ALTCTL:
            hold = self._hold()
            return _sp(
                np.array([math.nan, math.nan, hold.position_ned_m[2]]),
                np.array([0.0, 0.0, math.nan]),
                hold.yaw_rad,
            )
        if mode == FlightMode.STABILIZED:
            return None
        return self._braked_hold(dt_s)  # HOLD, POSCTL (sticks centred: brake, then hold)

    def _hold(self) -> PositionSetpoint:
        hold = self._hold_sp
        assert hold is not None
        return hold

    def _braked_hold(self, dt_s: float) -> PositionSetpoint:
        """The captured hold, its horizontal part on the smoothing's reference (position, velocity and
        acceleration feed-forward) until that has settled on the target."""
        hold = self._hold()
        sm = self._smoothing
        if sm is None:
            return hold
        sm.update(
            dt_s,
            self.params.get("MPC_JERK_AUTO"),
            self.params.get("MPC_ACC_HOR"),
            self.params.get("MPC_XY_VEL_MAX"),
        )
        if (
            float(np.abs(sm.velocity).max()) < SETTLED_M_S
            and float(np.abs(sm.target - sm.position).max()) < SETTLED_M
        ):
            self._smoothing = None
            return hold
        pos = np.array([sm.position[0], sm.position[1], hold.position_ned_m[2]])
        vel = np.array([sm.velocity[0], sm.velocity[1], math.nan])
        acc = np.array([sm.acceleration[0], sm.acceleration[1], math.nan])
        return PositionSetpoint(pos, vel, acc, hold.yaw_rad, math.nan)

    def _takeoff(self, now_s: float, dt_s: float, est: EkfOutput) -> PositionSetpoint:
        target = self._takeoff_target
        assert target is not None
        self._takeoff_z_sp = max(
            float(target[2]), self._takeoff_z_sp - self.params.get("MPC_TKO_SPEED") * dt_s
        )
        if abs(est.position_ned_m[2] - target[2]) < TAKEOFF_REACHED_M:
            # PX4's navigator loiters at the takeoff point once it is reached.
            self._enter_mode(FlightMode.HOLD, now_s)
            self._hold_sp = _sp(target.copy(), _NAN3.copy(), self._takeoff_yaw)
            self._smoothing = None
            return self._hold_sp
        return _sp(
            np.array([target[0], target[1], self._takeoff_z_sp]),
            np.array([math.nan, math.nan, math.nan]),
            self._takeoff_yaw,
        )

    def _land(self, failsafe: bool, dt_s: float) -> PositionSetpoint:
        descend = self.params.get("MPC_LAND_SPEED")
        if failsafe:
            # "Descend": no horizontal position, so level attitude (mc_position_control) and baro height.
            return _sp(_NAN3.copy(), np.array([math.nan, math.nan, descend]), math.nan)
        hold = self._braked_hold(dt_s)
        pos = hold.position_ned_m.copy()
        pos[2] = math.nan
        vel = hold.velocity_ned_m_s.copy()
        vel[2] = descend
        return PositionSetpoint(pos, vel, hold.acceleration_ned_m_s2, hold.yaw_rad, math.nan)

    def _return(self, now_s: float, est: EkfOutput, home: FloatArray) -> PositionSetpoint:
        hold = self._hold()
        target = np.array([home[0], home[1], hold.position_ned_m[2]])
        if float(np.linalg.norm(est.position_ned_m[0:2] - home[0:2])) < RTL_ABOVE_HOME_M:
            self._enter_mode(FlightMode.LAND, now_s)
        return _sp(target, _NAN3.copy(), hold.yaw_rad)
