"""The multicopter position-control module (PX4's mc_pos_control shell, with the offboard attitude and
rate setpoints PX4 routes around it): the mode's position setpoint, or offboard's attitude/rates, into
an AttitudeSetpoint. The control law is px4control.PositionControl."""

from __future__ import annotations

import math

import numpy as np

from squeeze_onboard.mockpx4.ekf import EkfOutput
from squeeze_onboard.mockpx4.parameters import ParameterUpdateSubscription, ParamStore
from squeeze_onboard.mockpx4.px4control import (
    PositionControl,
    PositionGains,
    PositionSetpoint,
    thrust_to_attitude,
)
from squeeze_onboard.mockpx4.rotations import yaw_of_quat
from squeeze_onboard.mockpx4.topics import AttitudeSetpoint, OffboardSetpoint

TAKEOFF_INTENT_M = 0.05  # a setpoint this far up (or this fast, [m/s], [m/s^2]) ends the ground idle
_UP = np.array([0.0, 0.0, -1.0])


def wants_to_stay_on_ground(sp: PositionSetpoint, z_ned_m: float, landing: bool) -> bool:
    """PX4's smooth-takeoff logic: on the ground the motors idle until a setpoint asks to go up."""
    if landing:
        return True
    up_pos = math.isfinite(sp.position_ned_m[2]) and sp.position_ned_m[2] < z_ned_m - TAKEOFF_INTENT_M
    up_vel = math.isfinite(sp.velocity_ned_m_s[2]) and sp.velocity_ned_m_s[2] < -TAKEOFF_INTENT_M
    up_acc = math.isfinite(sp.acceleration_ned_m_s2[2]) and sp.acceleration_ned_m_s2[2] < -TAKEOFF_INTENT_M
    return not (up_pos or up_vel or up_acc)


class McPositionControl:
    def __init__(self, params: ParamStore, boot_s: float = 0.0) -> None:
        self.params = params
        self._pos_ctl = PositionControl()
        self.collective = 0.0  # the last cycle's collective thrust, kept by offboard without thrust
        # re-read when mc_pos_control's parameter_update subscription lets (at most once a second)
        self._parameter_update = ParameterUpdateSubscription(params, boot_s)
        self._gains = self._read_gains()

    def reset(self) -> None:
        self._pos_ctl.reset()

    def disarmed(self) -> None:
        self.collective = 0.0
        self._pos_ctl.reset()

    def gains(self, now_s: float) -> PositionGains:
        """MPC_*, as the module last read them (parameters.ParameterUpdateSubscription)."""
        if self._parameter_update.updated(now_s):
            self._gains = self._read_gains()
        return self._gains

    def _read_gains(self) -> PositionGains:
        g = self.params.get
        return PositionGains(
            g("MPC_XY_P"),
            g("MPC_Z_P"),
            g("MPC_XY_VEL_P_ACC"),
            g("MPC_XY_VEL_I_ACC"),
            g("MPC_XY_VEL_D_ACC"),
            g("MPC_Z_VEL_P_ACC"),
            g("MPC_Z_VEL_I_ACC"),
            g("MPC_Z_VEL_D_ACC"),
            g("MPC_XY_VEL_MAX"),
            g("MPC_Z_VEL_MAX_UP"),
            g("MPC_Z_VEL_MAX_DN"),
            math.radians(g("MPC_TILTMAX_AIR")),
            g("MPC_THR_HOVER"),
            g("MPC_THR_MIN"),
            g("MPC_THR_MAX"),
        )

    def update(
        self,
        now_s: float,
        dt_s: float,
        est: EkfOutput,
        sp: PositionSetpoint | None,
        offboard: OffboardSetpoint | None,
        *,
        landed: bool,
        landing: bool,
        failsafe: bool,
        ground_contact: bool = False,
    ) -> AttitudeSetpoint:
        """``sp`` from the navigator (None: no position loop); ``offboard`` only in OFFBOARD mode."""
        if sp is not None:
            out = self._position(
                now_s, dt_s, est, sp, landed=landed, landing=landing, failsafe=failsafe or ground_contact
            )
        else:
            out = self._direct(now_s, est, offboard, landed)
        self.collective = out.thrust
        return out

    def _position(
        self,
        now_s: float,
        dt_s: float,
        est: EkfOutput,
        sp: PositionSetpoint,
        *,
        landed: bool,
        landing: bool,
        failsafe: bool,
    ) -> AttitudeSetpoint:
        yaw_now = yaw_of_quat(est.quat_wxyz)
        if landed and wants_to_stay_on_ground(sp, est.position_ned_m[2], landing):
            self._pos_ctl.reset()
            q_sp, _ = thrust_to_attitude(_UP.copy(), yaw_now)
            return AttitudeSetpoint(now_s, q_sp, 0.0, None, 0.0)
        thr = self._pos_ctl.update(self.gains(now_s), sp, est.position_ned_m, est.velocity_ned_m_s, dt_s)
        if failsafe:
            # "Descend" (no horizontal position) or ground contact (PX4 then drops the horizontal
            # thrust so as not to push the frame along the floor): level attitude
            thr[0:2] = 0.0
        yaw_sp = sp.yaw_rad if math.isfinite(sp.yaw_rad) else yaw_now
        yaw_rate_sp = 0.0
        if math.isfinite(sp.yaw_rate_rad_s):
            yaw_rate_sp = sp.yaw_rate_rad_s
        q_sp, thrust = thrust_to_attitude(thr, yaw_sp)
        return AttitudeSetpoint(now_s, q_sp, yaw_rate_sp, None, thrust)

    def _direct(
        self, now_s: float, est: EkfOutput, off: OffboardSetpoint | None, landed: bool
    ) -> AttitudeSetpoint:
        if off is not None and off.kind == "attitude":
            assert off.quat_wxyz is not None and off.body_rates_rad_s is not None
            thrust = off.thrust if math.isfinite(off.thrust) else self.collective
            return AttitudeSetpoint(now_s, off.quat_wxyz, float(off.body_rates_rad_s[2]), None, thrust)
        if off is not None and off.kind == "rates":
            assert off.body_rates_rad_s is not None
            thrust = off.thrust if math.isfinite(off.thrust) else self.collective
            return AttitudeSetpoint(now_s, est.quat_wxyz, 0.0, off.body_rates_rad_s, thrust)
        # Stabilized with centred sticks: level at hover thrust.
        q_sp, _ = thrust_to_attitude(_UP.copy(), yaw_of_quat(est.quat_wxyz))
        return AttitudeSetpoint(now_s, q_sp, 0.0, None, 0.0 if landed else self.params.get("MPC_THR_HOVER"))
