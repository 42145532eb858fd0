"""One control step of the onboard app: from the latest inputs to the setpoint of the configured mode.

Pure apart from the objects it holds (no I/O, no clock: ``now_s`` is passed in). The app calls
``step(...)`` and sends what it returns; a ``None`` setpoint means "send nothing" (an input is stale or
the reference is not active), which is how PX4's offboard-loss failsafe gets its chance.

Modes (``control.mode``):
* px4 and squeeze-firmware: position + velocity + acceleration (the mission's feed-forwards) + yaw, the
  yaw from the admittance, eq. (admittance);
* attitude: the onboard P-PID position loop and desired attitude, thrust in newtons mapped to PX4's
  normalised thrust through the documented thrust model (model/thrust_model.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from squeeze_onboard.control.admittance import YawAdmittance
from squeeze_onboard.control.params import ControlParams
from squeeze_onboard.control.position import PositionController
from squeeze_onboard.errors import SqueezeError
from squeeze_onboard.model import MassProperties, VehicleParams, mass_properties
from squeeze_onboard.model.rotations import quat_to_rotation, rotation_to_quat, wrap_pi, yaw_of_quat
from squeeze_onboard.model.thrust_model import ThrustModel
from squeeze_onboard.runtime.mission import Reference
from squeeze_onboard.runtime.params import MissionSpec, OffboardParams
from squeeze_onboard.topics import ArmAngles, MocapPose


class MissingInputError(SqueezeError, ValueError):
    """A step needs an input it does not have (attitude mode without a velocity estimate): no setpoint."""


@dataclass(frozen=True, slots=True)
class Setpoint:
    """What one step sends (NED; quaternion body FRD -> NED). Attitude fields are NaN in px4 mode."""

    timestamp_s: float
    position_ned_m: tuple[float, float, float]
    velocity_ned_m_s: tuple[float, float, float]
    yaw_rad: float
    quat_ned_frd_wxyz: tuple[float, float, float, float] | None
    thrust_normalised: float | None
    input_time_s: float  # receive time of the oldest input it was computed from
    acceleration_ned_m_s2: tuple[float, float, float] = (0.0, 0.0, 0.0)  # the reference's feed-forward


@dataclass(frozen=True, slots=True)
class StepOutput:
    timestamp_s: float
    setpoint: Setpoint | None
    yaw_rad: float
    yaw_d_rad: float
    admittance_on: bool
    beta_rad: tuple[float, float]
    props: MassProperties


def arm_folds_rad(beta_rad: tuple[float, float], unfolded_rad: float) -> tuple[float, float]:
    """(arm 2 = left, arm 4 = right) fold from the unfolded angle [rad]: the contact signal."""
    return (abs(beta_rad[0] - unfolded_rad), abs(beta_rad[1] - unfolded_rad))


class AdmittanceSwitch:
    """When eq. (admittance) drives the yaw set-point: always, per leg, on contact (arm fold) or never."""

    def __init__(self, spec: MissionSpec) -> None:
        self.spec = spec
        self._contact_until = -math.inf

    def engaged(
        self, now_s: float, ref: Reference, beta_rad: tuple[float, float], unfolded_rad: float
    ) -> bool:
        policy = self.spec.admittance
        if ref.phase in ("takeoff", "done") or policy == "off":
            return False
        if policy == "always":
            return True
        if policy == "segment":
            return ref.leg_admittance
        if max(arm_folds_rad(beta_rad, unfolded_rad)) > self.spec.contact_fold_rad:
            self._contact_until = now_s + self.spec.contact_hold_s
        return now_s <= self._contact_until


class ControlStep:
    """Holds the admittance, the attitude-mode controllers and the last outputs; see the module doc."""

    def __init__(
        self, vehicle: VehicleParams, control: ControlParams, offboard: OffboardParams, mission: MissionSpec
    ) -> None:
        self.vehicle = vehicle
        self.control = control
        adm = control.admittance
        self.admittance = YawAdmittance(adm.m_psi_s2, adm.d_psi_s, adm.k_psi)
        self.switch = AdmittanceSwitch(mission)
        self.thrust_model = ThrustModel.from_vehicle(
            vehicle, offboard.thr_mdl_fac, offboard.motor_curve_factor
        )
        self.nominal = mass_properties(vehicle, vehicle.beta_unfolded_rad, vehicle.beta_unfolded_rad)
        self.position_controller: PositionController | None = None
        if control.mode == "attitude":
            self.position_controller = PositionController(
                control.position, vehicle.total_mass_kg, self.thrust_model.max_total_thrust_n
            )
        self._engaged = False
        self._yaw_sp = math.nan
        self._last_leg = -2
        self._last_time_s: float | None = None
        self._props_cache: tuple[tuple[float, float], MassProperties] | None = None
        # The last angle of each arm from a fresh IMU: a stale arm holds it (never the unfolded default,
        # whose allocation on a folded frame can give pitch of the wrong sign).
        self._held_beta_rad = [vehicle.beta_unfolded_rad, vehicle.beta_unfolded_rad]
        self._nominal_dt_s = 1.0 / offboard.rate_hz

    def reset(self) -> None:
        """Forget the position loop's memory (integrators), e.g. when offboard control begins."""
        if self.position_controller is not None:
            self.position_controller.reset()

    def set_admittance_gains(self, m: float, d: float, k: float) -> None:
        self.admittance.set_gains(m, d, k)

    def mass_properties(self, beta_rad: tuple[float, float]) -> MassProperties:
        cached = self._props_cache
        if cached is not None and cached[0] == beta_rad:
            return cached[1]
        props = mass_properties(self.vehicle, beta_rad[0], beta_rad[1])
        self._props_cache = (beta_rad, props)
        return props

    def step(
        self,
        now_s: float,
        pose: MocapPose,
        arms: ArmAngles | None,
        arm_valid: tuple[bool, bool],
        ref: Reference | None,
        velocity_ned_m_s: np.ndarray | tuple[float, float, float] | None,
    ) -> StepOutput:
        """One step. ``arms`` None or an arm not valid: that arm holds its last valid angle (unfolded
        before the first). Attitude mode without ``velocity_ned_m_s`` raises MissingInputError."""
        dt = 0.0 if self._last_time_s is None else max(0.0, now_s - self._last_time_s)
        self._last_time_s = now_s
        unfolded = self.vehicle.beta_unfolded_rad
        held = self._held_beta_rad
        if arms is not None:
            if arm_valid[0]:
                held[0] = arms.beta1_rad
            if arm_valid[1]:
                held[1] = arms.beta2_rad
        beta = (held[0], held[1])
        props = self.mass_properties(beta)
        yaw = yaw_of_quat(pose.quat_ned_frd_wxyz)
        if ref is None:
            self._engaged = False
            return StepOutput(now_s, None, yaw, math.nan, False, beta, props)
        if ref.leg_index != self._last_leg:
            # A new leg flies with its own heading; the admittance re-engages from the current yaw.
            self._last_leg = ref.leg_index
            self._yaw_sp = ref.heading_rad
            self._engaged = False
        engaged = self.switch.engaged(now_s, ref, beta, unfolded)
        spec = self.switch.spec
        if engaged and not self._engaged:
            self.admittance.reset(self._bounded(yaw, ref.heading_rad, spec.max_yaw_deviation_rad))
        if engaged:
            psi_d = self.admittance.update(yaw, dt)
            bounded = self._bounded(psi_d, ref.heading_rad, spec.max_yaw_deviation_rad)
            if bounded != psi_d:
                # Saturate the admittance's state too, so it does not wind up beyond the bound.
                self.admittance.reset(bounded)
            self._yaw_sp = bounded
        elif spec.yaw_return_rate_rad_s > 0.0 and not math.isnan(self._yaw_sp):
            # Back to the leg's heading at a bounded rate, never a jump (the arms are clear by now).
            error = wrap_pi(ref.heading_rad - self._yaw_sp)
            step = spec.yaw_return_rate_rad_s * dt
            self._yaw_sp += max(-step, min(step, error))
        # Without a return rate the last admittance yaw is held until the next leg.
        self._engaged = engaged
        yaw_sp = self._yaw_sp
        acceleration = ref.acceleration_ned_m_s2
        quat_sp: tuple[float, float, float, float] | None = None
        thrust_sp: float | None = None
        if self.control.mode == "attitude":
            quat_sp, thrust_sp = self._attitude(
                now_s, pose, ref, yaw_sp, props, velocity_ned_m_s, dt, acceleration
            )
        setpoint = Setpoint(
            now_s,
            ref.position_ned_m,
            ref.velocity_ned_m_s,
            wrap_pi(yaw_sp),
            quat_sp,
            thrust_sp,
            pose.timestamp_s
            if arms is None
            else min(pose.timestamp_s, arms.timestamp_s)
            if arm_valid[0] and arm_valid[1]
            else pose.timestamp_s,
            acceleration,
        )
        return StepOutput(now_s, setpoint, yaw, yaw_sp, engaged, beta, props)

    @staticmethod
    def _bounded(yaw_rad: float, heading_rad: float, max_deviation_rad: float) -> float:
        """``yaw_rad`` moved into [heading - max, heading + max] (the shortest way round)."""
        deviation = wrap_pi(yaw_rad - heading_rad)
        if abs(deviation) <= max_deviation_rad:
            return yaw_rad
        return heading_rad + math.copysign(max_deviation_rad, deviation)

    def _attitude(
        self,
        now_s: float,
        pose: MocapPose,
        ref: Reference,
        yaw_sp: float,
        props: MassProperties,
        velocity_ned_m_s: np.ndarray | tuple[float, float, float] | None,
        dt: float,
        acceleration_ned_m_s2: tuple[float, float, float],
    ) -> tuple[tuple[float, float, float, float], float]:
        """P-PID position loop and desired attitude (control/position.py); thrust N -> PX4's 0..1."""
        if self.position_controller is None:
            raise RuntimeError("control.mode attitude needs a position controller")
        if velocity_ned_m_s is None:
            # Zero velocity would damp a vehicle that moves as if it stood still: send nothing instead.
            raise MissingInputError("attitude mode: no velocity estimate, no setpoint")
        R = quat_to_rotation(np.asarray(pose.quat_ned_frd_wxyz))
        vel = np.asarray(velocity_ned_m_s, dtype=float)
        b1d = np.array([math.cos(yaw_sp), math.sin(yaw_sp), 0.0])
        out = self.position_controller.update(
            np.asarray(pose.position_ned_m),
            vel,
            R,
            np.asarray(ref.position_ned_m),
            b1d,
            dt if dt > 0.0 else self._nominal_dt_s,
            velocity_feedforward_ned_m_s=np.asarray(ref.velocity_ned_m_s),
            acceleration_feedforward_ned_m_s2=np.asarray(acceleration_ned_m_s2),
        )
        q = rotation_to_quat(out.R_d)
        return (float(q[0]), float(q[1]), float(q[2]), float(q[3])), self.thrust_model.normalized(
            out.thrust_n
        )
