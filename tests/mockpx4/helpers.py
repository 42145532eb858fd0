"""Shared helpers of the mock-autopilot tests: a stand-in vehicle (no physics engine needed for the
protocol tests), message construction as a client would send it, and condition waits."""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from pymavlink.dialects.v20 import common as mav

from squeeze_onboard.mockpx4.autopilot import MockAutopilot
from squeeze_onboard.mockpx4.params import AutopilotParams
from squeeze_onboard.model.params import GRAVITY_M_S2
from squeeze_onboard.model.rotations import quat_to_euler_zyx
from squeeze_onboard.sim.state import SimState

LOOP_DT_S = 1.0 / 250.0
CLIENT_SYSID = 255
CLIENT_COMPID = 190
_PACKER = mav.MAVLink(None, srcSystem=CLIENT_SYSID, srcComponent=CLIENT_COMPID)
_PARSER = mav.MAVLink(None)


def from_client(msg: Any) -> Any:
    """The message as the autopilot receives it: packed by a GCS (255/190) and parsed back."""
    data = msg.pack(_PACKER)
    return _PARSER.decode(bytearray(data))


def resting_state(
    position_ned_m: tuple[float, float, float] = (0.0, 0.0, -0.07), time_s: float = 0.0
) -> SimState:
    """A stand-in vehicle at rest, level, facing north."""

    def ro(values: Any) -> np.ndarray:
        arr = np.array(values, dtype=float)
        arr.setflags(write=False)
        return arr

    return SimState(
        time_s=time_s,
        position_ned_m=ro(position_ned_m),
        velocity_ned_m_s=ro((0.0, 0.0, 0.0)),
        quat_wxyz=ro((1.0, 0.0, 0.0, 0.0)),
        omega_frd_rad_s=ro((0.0, 0.0, 0.0)),
        beta_rad=ro((math.pi / 2, math.pi / 2)),
        beta_rate_rad_s=ro((0.0, 0.0)),
        motor_thrust_n=ro((0.0,) * 4),
        specific_force_frd_m_s2=ro((0.0, 0.0, -GRAVITY_M_S2)),
        arm_gyro_rad_s=ro(((0.0,) * 3,) * 2),
        arm_specific_force_m_s2=ro(((0.0, 0.0, -GRAVITY_M_S2),) * 2),
        contacts=(),
        on_ground=True,
        crashed=False,
    )


def vision_of(state: SimState, t_s: float) -> Any:
    roll, pitch, yaw = quat_to_euler_zyx(state.quat_wxyz)
    p = state.position_ned_m
    return from_client(
        mav.MAVLink_vision_position_estimate_message(int(t_s * 1e6), p[0], p[1], p[2], roll, pitch, yaw)
    )


def command(cmd: int, *params: float) -> Any:
    p = list(params) + [0.0] * (7 - len(params))
    return from_client(mav.MAVLink_command_long_message(1, 1, cmd, 0, *p))


LAB_ORIGIN = (334213000, -1119313000, 360000)  # lat, lon [1e-7 deg], alt [mm]: the paper's lab


def origin_message() -> Any:
    """SET_GPS_GLOBAL_ORIGIN: with it EKF2 has a global position from vision, so Hold and Takeoff run."""
    return from_client(mav.MAVLink_set_gps_global_origin_message(1, *LAB_ORIGIN, 0))


def settled(params: AutopilotParams | None = None) -> AutopilotParams:
    """The protocol tests start from a settled estimator: no EKF2 start-up period (tests/conformance
    covers it against real PX4)."""
    return dataclasses.replace(params or AutopilotParams(), ev_startup_s=0.0)


def squeeze_airframe() -> str:
    """The SQUEEZE airframe squeeze-sim boots the mock (and real PX4) with, for the default vehicle."""
    from squeeze_onboard.model.params import VehicleParams
    from squeeze_onboard.px4sitl.airframe import airframe_text
    from squeeze_onboard.px4sitl.params import Px4SitlParams

    return airframe_text(VehicleParams(), Px4SitlParams())


class Bench:
    """A MockAutopilot on a stand-in vehicle at rest, driven with sim time by hand; the client set the
    global origin (``origin=True``) as an indoor set-up that flies Hold and Takeoff does."""

    def __init__(self, params: AutopilotParams | None = None, origin: bool = True) -> None:
        self.ap = MockAutopilot(settled(params), seed=1, airframe=squeeze_airframe())
        self.link = self.ap.add_link("test")
        if origin:
            self.ap.handle_message(self.link, origin_message(), 0.0)
        self.t = 0.0
        self.state = resting_state()
        self.received: list[Any] = []

    def send(self, msg: Any) -> None:
        self.ap.handle_message(self.link, msg, self.t)

    def run(self, duration_s: float, vision: bool = True) -> None:
        end = self.t + duration_s - 1e-9
        while self.t < end:
            if vision:
                self.send(vision_of(self.state, self.t))
            self.ap.step(self.t, self.state)
            self.received.extend(self.ap.drain(self.link))
            self.t += LOOP_DT_S

    def take(self, mtype: str) -> list[Any]:
        out = [m for m in self.received if m.get_type() == mtype]
        self.received = [m for m in self.received if m.get_type() != mtype]
        return out

    def ack(self, msg: Any) -> Any:
        """Send a command and return its COMMAND_ACK (the autopilot answers within the same cycle)."""
        self.send(msg)
        self.received.extend(self.ap.drain(self.link))
        acks = self.take("COMMAND_ACK")
        assert len(acks) == 1, acks
        return acks[0]


def wait_until(predicate: Callable[[], bool], timeout_s: float, what: str, poll_s: float = 0.02) -> None:
    deadline = time.monotonic() + timeout_s
    while not predicate():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(poll_s)
