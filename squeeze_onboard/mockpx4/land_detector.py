"""The land detector (PX4's land_detector, MulticopterLandDetector simplified): takeoff when the
collective is up and the vehicle rose or climbs; landed after the land criteria held for
``land_detect_time_s``."""

from __future__ import annotations

import math

import numpy as np
from pymavlink.dialects.v20 import common as mav

from squeeze_onboard.mockpx4.constants import ONE_G_M_S2
from squeeze_onboard.mockpx4.ekf import EkfOutput
from squeeze_onboard.mockpx4.modes import FlightMode
from squeeze_onboard.mockpx4.parameters import ParamStore
from squeeze_onboard.mockpx4.params import AutopilotParams
from squeeze_onboard.mockpx4.topics import SensorCombined, VehicleLandDetected, VehicleStatus

TAKEOFF_CLIMB_M_S = 0.3  # climb rate that counts as a takeoff (with the collective up)
LAND_VZ_MAX_M_S = 0.15  # vertical speed below which the vehicle may be landed
LAND_VXY_MAX_M_S = 0.3  # horizontal speed below which the vehicle may be landed
ONE_G_TOLERANCE = 0.05  # of g: the accelerometer reads 1 g at rest (failsafe criterion)


class LandDetector:
    def __init__(self, p: AutopilotParams, params: ParamStore) -> None:
        self.p = p
        self.params = params
        self.landed = True
        self.landed_state = mav.MAV_LANDED_STATE_ON_GROUND
        self._landed_since_s = math.nan  # landed after having flown, since
        self._criteria_since_s = math.nan  # the land criteria hold since
        self._was_airborne = False
        self._arm_position_ned = np.zeros(3)

    def published(self, now_s: float) -> VehicleLandDetected:
        return VehicleLandDetected(
            now_s, self.landed, self.landed_state, self._landed_since_s, self._was_airborne
        )

    def on_armed(self, est: EkfOutput) -> None:
        self._was_airborne = False
        self._arm_position_ned = est.position_ned_m.copy()

    def on_mode_entered(self) -> None:
        self._criteria_since_s = math.nan  # the new mode's criteria start over

    def update(
        self, now_s: float, status: VehicleStatus, est: EkfOutput, collective: float, imu: SensorCombined
    ) -> VehicleLandDetected:
        if not status.armed:
            self.landed = True
            self._landed_since_s = math.nan
            self.landed_state = mav.MAV_LANDED_STATE_ON_GROUND
            self._criteria_since_s = math.nan
            return self.published(now_s)
        hover = self.params.get("MPC_THR_HOVER")
        if self.landed:
            height = self._arm_position_ned[2] - est.position_ned_m[2]
            if collective > 0.5 * hover and (
                height > self.p.takeoff_detect_height_m
                or est.velocity_ned_m_s[2] < -TAKEOFF_CLIMB_M_S
                or status.failsafe
            ):
                self.landed = False
                self._was_airborne = True
                self._landed_since_s = math.nan
        elif self._land_criteria(status, est, collective, imu, hover):
            if math.isnan(self._criteria_since_s):
                self._criteria_since_s = now_s
            if now_s - self._criteria_since_s >= self.p.land_detect_time_s:
                self.landed = True
                self._landed_since_s = now_s
                self._criteria_since_s = math.nan
        else:
            self._criteria_since_s = math.nan
        self.landed_state = self._landed_state(status.mode)
        return self.published(now_s)

    @staticmethod
    def _land_criteria(
        status: VehicleStatus, est: EkfOutput, collective: float, imu: SensorCombined, hover: float
    ) -> bool:
        v = est.velocity_ned_m_s
        low_speed = abs(v[2]) < LAND_VZ_MAX_M_S and float(np.linalg.norm(v[0:2])) < LAND_VXY_MAX_M_S
        if status.failsafe:
            # Horizontal velocity is dead-reckoned garbage: baro vertical speed and a 1 g accelerometer.
            f = float(np.linalg.norm(imu.accel_frd_m_s2))
            return abs(v[2]) < LAND_VZ_MAX_M_S and abs(f - ONE_G_M_S2) < ONE_G_TOLERANCE * ONE_G_M_S2
        if status.mode == FlightMode.LAND:
            return low_speed
        return low_speed and collective < 0.3 * hover

    def _landed_state(self, mode: FlightMode) -> int:
        if self.landed:
            return mav.MAV_LANDED_STATE_ON_GROUND
        if mode == FlightMode.LAND:
            return mav.MAV_LANDED_STATE_LANDING
        if mode == FlightMode.TAKEOFF:
            return mav.MAV_LANDED_STATE_TAKEOFF
        return mav.MAV_LANDED_STATE_IN_AIR
