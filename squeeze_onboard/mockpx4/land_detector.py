"""The land detector (PX4's land_detector, MulticopterLandDetector simplified): takeoff when the
collective is up and the vehicle rose or climbs; ground contact after its criteria held a third of
``land_detect_time_s`` (PX4's first stage: no vertical or horizontal movement beyond LNDMC_Z_VEL_MAX /
LNDMC_XY_VEL_MAX, and low thrust or a descent that has stopped); landed after the land criteria held
for ``land_detect_time_s``. With ground contact PX4's position loop sets its horizontal thrust to zero
(PX4 user guide, "Land Detector"): a frame on the floor is not pushed along it after a drifting
estimate."""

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
GROUND_CONTACT_SHARE = 1.0 / 3.0  # PX4: ground contact, maybe landed, landed, a third of the time each
LOW_THRUST_SHARE = 0.3  # PX4: low thrust is below THR_MIN + 0.3 (hover - THR_MIN)
ONE_G_TOLERANCE = 0.05  # of g: the accelerometer reads 1 g at rest (failsafe criterion)


class LandDetector:
    def __init__(self, p: AutopilotParams, params: ParamStore) -> None:
        self.p = p
        self.params = params
        self.landed = True
        self.landed_state = mav.MAV_LANDED_STATE_ON_GROUND
        self._landed_since_s = math.nan  # landed after having flown, since
        self._criteria_since_s = math.nan  # the land criteria hold since
        self._contact_since_s = math.nan  # the ground-contact criteria hold since
        self.ground_contact = True
        self._was_airborne = False
        self._arm_position_ned = np.zeros(3)

    def published(self, now_s: float) -> VehicleLandDetected:
        return VehicleLandDetected(
            now_s,
            self.landed,
            self.landed_state,
            self._landed_since_s,
            self._was_airborne,
            self.ground_contact,
        )

    def on_armed(self, est: EkfOutput) -> None:
        self._was_airborne = False
        self._arm_position_ned = est.position_ned_m.copy()

    def on_mode_entered(self) -> None:
        self._criteria_since_s = math.nan  # the new mode's criteria start over
        self._contact_since_s = math.nan

    def update(
        self, now_s: float, status: VehicleStatus, est: EkfOutput, collective: float, imu: SensorCombined
    ) -> VehicleLandDetected:
        if not status.armed:
            self.landed = True
            self._landed_since_s = math.nan
            self.landed_state = mav.MAV_LANDED_STATE_ON_GROUND
            self._criteria_since_s = math.nan
            self.ground_contact = True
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
                self.ground_contact = False
                self._contact_since_s = math.nan
        else:
            self._update_ground_contact(now_s, status, est, collective, hover)
            self._update_landed(now_s, status, est, collective, imu, hover)
        self.landed_state = self._landed_state(status.mode)
        return self.published(now_s)

    def _update_landed(
        self,
        now_s: float,
        status: VehicleStatus,
        est: EkfOutput,
        collective: float,
        imu: SensorCombined,
        hover: float,
    ) -> None:
        if not self._land_criteria(status, est, collective, imu, hover):
            self._criteria_since_s = math.nan
            return
        if math.isnan(self._criteria_since_s):
            self._criteria_since_s = now_s
        if now_s - self._criteria_since_s >= self.p.land_detect_time_s:
            self.landed = True
            self._landed_since_s = now_s
            self._criteria_since_s = math.nan

    def _low_speed(self, est: EkfOutput) -> bool:
        v = est.velocity_ned_m_s
        return abs(v[2]) < self.params.get("LNDMC_Z_VEL_MAX") and float(
            np.linalg.norm(v[0:2])
        ) < self.params.get("LNDMC_XY_VEL_MAX")

    def _update_ground_contact(
        self, now_s: float, status: VehicleStatus, est: EkfOutput, collective: float, hover: float
    ) -> None:
        thr_min = self.params.get("MPC_THR_MIN")
        low_thrust = collective < thr_min + LOW_THRUST_SHARE * (hover - thr_min)
        descent_stopped = status.mode == FlightMode.LAND  # a descent set, and no vertical movement
        if self._low_speed(est) and (low_thrust or descent_stopped):
            if math.isnan(self._contact_since_s):
                self._contact_since_s = now_s
            self.ground_contact = (
                now_s - self._contact_since_s >= GROUND_CONTACT_SHARE * self.p.land_detect_time_s
            )
        else:
            self._contact_since_s = math.nan
            self.ground_contact = False

    def _land_criteria(
        self, status: VehicleStatus, est: EkfOutput, collective: float, imu: SensorCombined, hover: float
    ) -> bool:
        v = est.velocity_ned_m_s
        low_speed = self._low_speed(est)
        if status.failsafe:
            # Horizontal velocity is dead-reckoned garbage: baro vertical speed and a 1 g accelerometer.
            f = float(np.linalg.norm(imu.accel_frd_m_s2))
            return (
                abs(v[2]) < self.params.get("LNDMC_Z_VEL_MAX")
                and abs(f - ONE_G_M_S2) < ONE_G_TOLERANCE * ONE_G_M_S2
            )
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
