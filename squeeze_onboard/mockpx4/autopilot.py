"""The mock PX4: its modules wired together, behind the API the simulator and the tests use.

No sockets and no clock here: the I/O shell (mockpx4/link.py, sim_cli.py) hands decoded MAVLink
messages to ``handle_message(link_id, msg, now_s)``, calls ``step(now_s, truth)`` at the loop rate
(it returns the motor thrusts for ``Simulation.command_motors``) and sends what ``drain(link_id)``
returns. PX4 behaviour a client can observe follows /work/shared/PX4_FACTS.md; the deliberate
differences are listed in docs/SIMULATOR.md ("Mock autopilot").

The modules, as PX4 organises them (each a small class; the topics they exchange are in topics.py):
sensors.py (sensors), estimator.py (ekf2, on ekf.py), commander.py (arming, modes, failsafes, home;
mode_requirements.py, failure_detector.py), navigator.py (hold, takeoff, land, return),
mc_position_control.py (mc_pos_control, on px4control.py), mc_rate_control.py (mc_att_control and
mc_rate_control, or the squeeze firmware's loop), control_allocation.py (control_allocator, on
allocator.py), land_detector.py, and the MAVLink module (mavlink_handler.py: mavlink_receiver.py,
mavlink_streams.py, mavlink_parameters.py, mavlink_links.py). One cycle (``step``) runs them in
PX4's order: sensors, estimator, allocator geometry, commander, navigator, position control,
attitude/rate control and allocation, land detector, streams.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.mockpx4.airframe import load_airframe, parse_airframe
from squeeze_onboard.mockpx4.allocator import ControlAllocator
from squeeze_onboard.mockpx4.commander import KILL_MAGIC, Commander, Home
from squeeze_onboard.mockpx4.control_allocation import ControlAllocationModule
from squeeze_onboard.mockpx4.ekf import EkfOutput
from squeeze_onboard.mockpx4.estimator import Estimator
from squeeze_onboard.mockpx4.land_detector import LandDetector
from squeeze_onboard.mockpx4.mavlink_handler import MavlinkHandler
from squeeze_onboard.mockpx4.mavlink_links import MavlinkLinks
from squeeze_onboard.mockpx4.mavlink_streams import STREAM_IDS
from squeeze_onboard.mockpx4.mc_position_control import McPositionControl
from squeeze_onboard.mockpx4.mc_rate_control import McRateControl, idle_outputs
from squeeze_onboard.mockpx4.mode_requirements import VehicleConditions
from squeeze_onboard.mockpx4.modes import FlightMode
from squeeze_onboard.mockpx4.navigator import Navigator
from squeeze_onboard.mockpx4.parameters import ParamStore
from squeeze_onboard.mockpx4.params import AutopilotParams
from squeeze_onboard.mockpx4.px4_params import apply_airframe, apply_boot_params, px4_param_defs
from squeeze_onboard.mockpx4.px4control import RateGains
from squeeze_onboard.mockpx4.sensors import SimulatedSensors, VehicleTruth
from squeeze_onboard.mockpx4.squeeze_fw import SqueezeAttitudeLoop
from squeeze_onboard.mockpx4.thrust_model import ThrustModel
from squeeze_onboard.mockpx4.topics import (
    ActuatorOutputs,
    OffboardSetpoint,
    SensorCombined,
    VehicleLandDetected,
)

FloatArray = NDArray[np.float64]
S_PER_US = 1e-6  # PX4's time parameters in microseconds (EKF2_NOAID_TOUT)

__all__ = ["KILL_MAGIC", "STREAM_IDS", "AutopilotStatus", "MockAutopilot", "VehicleTruth"]


@dataclass(frozen=True, slots=True)
class AutopilotStatus:
    """A snapshot for tests, logs and the CLI."""

    timestamp_s: float
    armed: bool
    mode: FlightMode
    landed_state: int  # MAV_LANDED_STATE
    local_position_valid: bool
    failsafe: bool
    motor_thrust_n: FloatArray


def boot_params(params: AutopilotParams, airframe: str | None) -> tuple[ParamStore, list[str]]:
    """PX4's rcS: defaults, the airframe file's lines, then the PX4_PARAM_* style overrides."""
    store = ParamStore(px4_param_defs())
    messages: list[str] = []
    if params.airframe_file not in ("", "none"):
        path = params.airframe_file
        messages += apply_airframe(store, load_airframe(path), path)
    elif params.airframe_file == "" and airframe is not None:
        messages += apply_airframe(store, parse_airframe(airframe), "airframe")
    apply_boot_params(store, params.px4_params)
    return store, messages


class MockAutopilot:
    """See the module doc. ``firmware`` "px4" flies PX4's cascade; "squeeze" swaps the attitude and
    rate loops for the adaptive controller of eq. (control_tau) fed by SQZGEOM (docs/SQZGEOM.md)."""

    def __init__(
        self,
        params: AutopilotParams,
        *,
        seed: int = 0,
        start_time_s: float = 0.0,
        airframe: str | None = None,
    ) -> None:
        """``airframe``: the text of the airframe file to boot with when ``params.airframe_file`` is ""
        (squeeze-sim passes the SQUEEZE airframe it generates from the vehicle, the one real PX4 boots)."""
        self.p = params
        self.params, self.boot_messages = boot_params(params, airframe)
        self._links = MavlinkLinks()
        self._sensors = SimulatedSensors(params, seed, start_time_s)
        self._estimator = Estimator(params, start_time_s)
        self._allocation = ControlAllocationModule(
            params, self.params, self._links.statustext, start_time_s
        )
        self._pos_control = McPositionControl(self.params, start_time_s)
        self._rate_control = McRateControl(params, self.params, self._allocation, start_time_s)
        self._commander = Commander(params, self.params, self._estimator, self, self._links.statustext)
        self._navigator = Navigator(self.params, self._commander.enter_mode)
        self._land = LandDetector(params, self.params)
        self._outputs = idle_outputs(start_time_s)
        self._last_step_s = start_time_s
        self._mavlink = MavlinkHandler(
            params,
            self.params,
            self._links,
            self,
            self._commander,
            self._estimator,
            self._rate_control.squeeze,
            start_time_s,
        )

    # ------------------------------------------------------------ the cycle
    def handle_message(self, link_id: int, msg: Any, now_s: float) -> None:
        """React to one decoded MAVLink message from a link. Bad content is rejected, never raised."""
        self._mavlink.handle(link_id, msg, now_s)

    def step(self, now_s: float, truth: VehicleTruth) -> FloatArray:
        """One autopilot cycle at sim time ``now_s``: estimate, decide, control. Returns motor thrusts [N]."""
        dt = now_s - self._last_step_s
        if not dt > 0.0:
            dt = 1.0 / self.p.loop_rate_hz
        self._last_step_s = now_s
        imu = self._sensors.sample(now_s, truth)
        noaid_s = S_PER_US * self.params.get_int("EKF2_NOAID_TOUT")
        est = self._estimator.update(now_s, dt, imu, self.params.get_int("EKF2_EV_CTRL"), noaid_s)
        self._allocation.apply_geometry(now_s)
        if self._commander.update(now_s).armed:
            self._outputs = self._control(now_s, dt)
        else:
            self._outputs = idle_outputs(now_s)
            self._pos_control.disarmed()
            self._rate_control.reset()
        self._land.update(now_s, self._commander.status(now_s), est, self._outputs.collective, imu)
        self._mavlink.emit(now_s)
        return self._outputs.motor_thrust_n.copy()

    def _control(self, now_s: float, dt: float) -> ActuatorOutputs:
        est = self._estimator.estimate
        offboard = self._mavlink.receiver.offboard
        status = self._commander.status(now_s)
        sp = self._navigator.setpoint(now_s, dt, status, est, offboard, self._commander.home.position_ned_m)
        status = self._commander.status(now_s)  # the navigator may have ended a takeoff or a return
        att_sp = self._pos_control.update(
            now_s,
            dt,
            est,
            sp,
            offboard if status.mode == FlightMode.OFFBOARD else None,
            landed=self._land.landed,
            landing=status.mode == FlightMode.LAND,
            failsafe=status.failsafe,
            ground_contact=self._land.ground_contact,
        )
        return self._rate_control.update(now_s, dt, est, att_sp, self._land.landed)

    # ------------------------------------------------------------ links
    def add_link(self, name: str) -> int:
        """Register a MAVLink link (UDP peer, serial); returns its id. Streams start at the defaults."""
        return self._mavlink.add_link(name)

    def stream_interval_s(self, link_id: int, msg_id: int) -> float:
        return self._mavlink.stream_interval_s(link_id, msg_id)

    def drain(self, link_id: int) -> list[Any]:
        """Messages to send on a link now (the I/O shell packs and sends them)."""
        return self._mavlink.drain(link_id)

    def statustext(self, severity: int, text: str, now_s: float | None = None) -> None:
        """STATUSTEXT to every link (PX4's mavlink_log); repeats of one text are limited to 1 per second."""
        self._links.statustext(severity, text, now_s)

    # ------------------------------------------------------------ what tests and the CLI read
    @property
    def firmware(self) -> str:
        return self.p.firmware

    @property
    def armed(self) -> bool:
        return self._commander.armed

    @property
    def mode(self) -> FlightMode:
        return self._commander.mode

    @property
    def failsafe(self) -> bool:
        return self._commander.failsafe

    @property
    def flight_terminated(self) -> bool:
        return self._commander.flight_terminated

    @property
    def landed(self) -> bool:
        return self._land.landed

    @property
    def landed_state(self) -> int:
        return self._land.landed_state

    @property
    def estimate(self) -> EkfOutput:
        return self._estimator.estimate

    @property
    def allocator(self) -> ControlAllocator:
        return self._allocation.allocator

    @property
    def thrust_model(self) -> ThrustModel:
        return self._allocation.thrust_model

    @property
    def _squeeze(self) -> SqueezeAttitudeLoop | None:
        return self._rate_control.squeeze

    @property
    def vision_samples_fused(self) -> int:
        return self._estimator.vision_samples_fused

    @property
    def vision_samples_rejected(self) -> int:
        return self._mavlink.receiver.vision_samples_rejected

    @property
    def messages_rejected(self) -> int:
        return self._mavlink.receiver.messages_rejected

    def rate_gains(self) -> RateGains:
        """The rate gains mc_rate_control flies with (parameter changes reach it at most once a second)."""
        return self._rate_control.rate_gains_in_use

    def conditions(self, now_s: float) -> VehicleConditions:
        return self._commander.conditions(now_s)

    def health_failures(self, now_s: float) -> list[str]:
        return self._commander.health_failures(now_s)

    def arming_check_failures(self, now_s: float) -> list[str]:
        return self._commander.arming_check_failures(now_s)

    def status(self, now_s: float) -> AutopilotStatus:
        return AutopilotStatus(
            now_s,
            self.armed,
            self.mode,
            self.landed_state,
            self._estimator.local_position_valid(now_s),
            self.failsafe,
            self._outputs.motor_thrust_n.copy(),
        )

    # ------------------------------------------------------------ CommanderContext
    def offboard_setpoint(self) -> OffboardSetpoint | None:
        return self._mavlink.receiver.offboard

    def land_detected(self) -> VehicleLandDetected:
        return self._land.published(self._last_step_s)

    def geometry_ok(self) -> bool:
        return self._allocation.geometry_ok

    def global_origin_set(self) -> bool:
        return self._mavlink.receiver.origin is not None

    def on_armed(self, now_s: float) -> None:
        est = self._estimator.estimate
        self._land.on_armed(est)
        self._pos_control.reset()
        self._rate_control.reset()
        self._navigator.capture_hold(est, self.global_origin_set())

    def on_disarmed(self) -> None:
        self._navigator.cancel_takeoff()

    def on_mode_entered(self, now_s: float) -> None:
        self._navigator.capture_hold(self._estimator.estimate, self.global_origin_set())
        self._land.on_mode_entered()

    def start_takeoff(self, now_s: float, base_z_ned_m: float) -> None:
        self._navigator.start_takeoff(self._estimator.estimate, base_z_ned_m)

    # ------------------------------------------------------------ StreamSource
    @property
    def collective(self) -> float:
        return self._outputs.collective

    @property
    def imu(self) -> SensorCombined:
        return self._sensors.latest

    @property
    def home(self) -> Home:
        return self._commander.home

    @property
    def global_origin(self) -> tuple[float, float, float] | None:
        return self._mavlink.receiver.origin

    def local_position_valid(self, now_s: float) -> bool:
        return self._estimator.local_position_valid(now_s)

    def global_position_valid(self, now_s: float) -> bool:
        return self._commander.conditions(now_s).global_position_valid

    def prearm_ok(self, now_s: float) -> bool:
        return not self._commander.arming_check_failures(now_s)
