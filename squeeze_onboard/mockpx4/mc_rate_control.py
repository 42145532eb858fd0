"""The multicopter attitude- and rate-control modules with their allocation (PX4's mc_att_control,
mc_rate_control and control_allocator in one cycle): an AttitudeSetpoint into ActuatorOutputs. The
"squeeze" firmware swaps both loops for squeeze_fw.SqueezeAttitudeLoop (eq. control_tau, SQZGEOM)."""

from __future__ import annotations

import math

import numpy as np

from squeeze_onboard.mockpx4.control_allocation import ControlAllocationModule
from squeeze_onboard.mockpx4.ekf import EkfOutput
from squeeze_onboard.mockpx4.parameters import ParameterUpdateSubscription, ParamStore
from squeeze_onboard.mockpx4.params import AutopilotParams
from squeeze_onboard.mockpx4.px4_params import ROTOR_COUNT
from squeeze_onboard.mockpx4.px4control import AttitudeControl, AttitudeGains, RateControl, RateGains
from squeeze_onboard.mockpx4.squeeze_fw import SqueezeAttitudeLoop
from squeeze_onboard.mockpx4.topics import ActuatorOutputs, AttitudeSetpoint


def idle_outputs(now_s: float) -> ActuatorOutputs:
    return ActuatorOutputs(now_s, np.zeros(ROTOR_COUNT), np.zeros(ROTOR_COUNT), 0.0)


class McRateControl:
    def __init__(
        self,
        p: AutopilotParams,
        params: ParamStore,
        allocation: ControlAllocationModule,
        boot_s: float = 0.0,
    ) -> None:
        self.params = params
        self.allocation = allocation
        self._att_ctl = AttitudeControl()
        self._rate_ctl = RateControl()
        self.squeeze = self._build_squeeze_loop(p) if p.firmware == "squeeze" else None
        # mc_att_control and mc_rate_control each re-read their gains when their parameter_update
        # subscription lets them (at most once a second, parameters.ParameterUpdateSubscription)
        self._attitude_update = ParameterUpdateSubscription(params, boot_s)
        self._rate_update = ParameterUpdateSubscription(params, boot_s)
        self._attitude_gains = self._read_attitude_gains()
        self._rate_gains = self._read_rate_gains()

    def _build_squeeze_loop(self, p: AutopilotParams) -> SqueezeAttitudeLoop:
        """The squeeze firmware's nominal layout is the airframe's CA_ROTOR* (PX4 parameters, as data)."""
        g = self.params.get
        positions = np.array([[g(f"CA_ROTOR{i}_P{a}") for a in "XYZ"] for i in range(ROTOR_COUNT)])
        km = np.array([g(f"CA_ROTOR{i}_KM") for i in range(ROTOR_COUNT)])
        return SqueezeAttitudeLoop(p, positions, km, p.motor_thrust_idle_n, p.motor_thrust_max_n)

    def reset(self) -> None:
        self._rate_ctl.reset()
        self.allocation.reset()

    @property
    def rate_gains_in_use(self) -> RateGains:
        """The rate gains as the module last read them (what the next cycle uses, if no update is due)."""
        return self._rate_gains

    def attitude_gains(self, now_s: float) -> AttitudeGains:
        if self._attitude_update.updated(now_s):
            self._attitude_gains = self._read_attitude_gains()
        return self._attitude_gains

    def rate_gains(self, now_s: float) -> RateGains:
        """MC_*RATE_* with K folded in: PX4's K*(P, I, D) form."""
        if self._rate_update.updated(now_s):
            self._rate_gains = self._read_rate_gains()
        return self._rate_gains

    def _read_attitude_gains(self) -> AttitudeGains:
        g = self.params.get
        return AttitudeGains(
            g("MC_ROLL_P"),
            g("MC_PITCH_P"),
            g("MC_YAW_P"),
            g("MC_YAW_WEIGHT"),
            (
                math.radians(g("MC_ROLLRATE_MAX")),
                math.radians(g("MC_PITCHRATE_MAX")),
                math.radians(g("MC_YAWRATE_MAX")),
            ),
        )

    def _read_rate_gains(self) -> RateGains:
        g = self.params.get
        axes = ("ROLL", "PITCH", "YAW")
        k = [g(f"MC_{a}RATE_K") for a in axes]

        def trio(suffix: str, scale: bool = True) -> tuple[float, float, float]:
            vals = [g(f"MC_{a}RATE_{suffix}") * (k[i] if scale else 1.0) for i, a in enumerate(axes)]
            return vals[0], vals[1], vals[2]

        return RateGains(
            trio("P"),
            trio("I"),
            trio("D"),
            trio("FF", scale=False),  # PX4 scales P, I and D by K, not the feed-forward
            (g("MC_RR_INT_LIM"), g("MC_PR_INT_LIM"), g("MC_YR_INT_LIM")),
        )

    def update(
        self, now_s: float, dt_s: float, est: EkfOutput, sp: AttitudeSetpoint, landed: bool
    ) -> ActuatorOutputs:
        model = self.allocation.thrust_model
        if self.squeeze is not None:
            motors = self.squeeze.update(
                now_s,
                est,
                sp.quat_wxyz,
                sp.body_rates_rad_s,
                sp.yaw_rate_rad_s,
                model.thrust_n(sp.thrust),
                landed,
                dt_s,
            )
            u = np.array([model.normalized(ROTOR_COUNT * f) for f in motors])
            return ActuatorOutputs(now_s, motors, u, sp.thrust)
        rates_sp = sp.body_rates_rad_s
        if rates_sp is None:
            rates_sp = self._att_ctl.update(
                self.attitude_gains(now_s), est.quat_wxyz, sp.quat_wxyz, sp.yaw_rate_rad_s
            )
        positive, negative = self.allocation.saturation
        torque = self._rate_ctl.update(
            self.rate_gains(now_s),
            est.omega_frd_rad_s,
            rates_sp,
            dt_s,
            landed=landed,
            saturation_positive=positive,
            saturation_negative=negative,
        )
        if landed and sp.thrust <= 0.0:
            torque = np.zeros(3)
        u = self.allocation.allocate(torque, sp.thrust)
        return ActuatorOutputs(now_s, np.array([model.motor_thrust_n(float(x)) for x in u]), u, sp.thrust)
