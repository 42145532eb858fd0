"""A minimal offboard client for the bridge's tests (the simulator's mocap relay feeds PX4 vision).

It speaks to PX4's onboard link (udpin 14540 + N) with pymavlink only, as a lab's simplest script would:
SET_POSITION_TARGET_LOCAL_NED and the commands to switch to OFFBOARD, arm and land. It shares nothing
with the app (runtime/).
"""

from __future__ import annotations

import contextlib
import math
import socket
import struct
import threading
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

from pymavlink.dialects.v20 import common as mav

from squeeze_onboard.model.params import VehicleParams
from squeeze_onboard.px4sitl.launcher import Px4Install
from squeeze_onboard.px4sitl.params import Px4SitlParams
from squeeze_onboard.px4sitl.runner import Px4SimRunner
from squeeze_onboard.sim.state import SimState
from squeeze_onboard.sim.world import load_world
from squeeze_onboard.sim_config import SimConfig

OFFBOARD_MAIN_MODE = 6
POSITION_YAW_MASK = 2552  # position + yaw (MAVSDK's set_position_ned)
VELOCITY_YAW_MASK = 2503  # velocity + yaw (MAVSDK's set_velocity_ned)
CUSTOM_MODE_FLAG = 1
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400
MAV_CMD_NAV_LAND = 21


class OffboardClient:
    def __init__(self, port: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", port))
        self.sock.setblocking(False)
        self.mav = mav.MAVLink(None, srcSystem=1, srcComponent=mav.MAV_COMP_ID_ONBOARD_COMPUTER)
        self.mav.robust_parsing = True
        self.remote: tuple[str, int] | None = None
        self.heartbeat: Any = None
        self.statustext: list[str] = []
        self.acks: list[tuple[int, int]] = []
        self.t0 = time.monotonic()

    def close(self) -> None:
        self.sock.close()

    def _send(self, msg: Any) -> None:
        if self.remote is not None:
            self.sock.sendto(msg.pack(self.mav), self.remote)

    def poll(self) -> None:
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except BlockingIOError:
                return
            self.remote = addr
            for m in self.mav.parse_buffer(data) or []:
                kind = m.get_type()
                if kind == "HEARTBEAT" and m.get_srcComponent() == 1:
                    self.heartbeat = m
                elif kind == "STATUSTEXT":
                    self.statustext.append(m.text)
                elif kind == "COMMAND_ACK":
                    self.acks.append((m.command, m.result))

    def time_usec(self) -> int:
        return int((time.monotonic() - self.t0) * 1e6)

    def send_setpoint(self, north_m: float, east_m: float, down_m: float, yaw_rad: float = 0.0) -> None:
        nan = float("nan")
        self._send(
            mav.MAVLink_set_position_target_local_ned_message(
                int((time.monotonic() - self.t0) * 1000), 1, 1, mav.MAV_FRAME_LOCAL_NED, POSITION_YAW_MASK,
                north_m, east_m, down_m, nan, nan, nan, nan, nan, nan, yaw_rad, nan,
            )
        )  # fmt: skip

    def send_velocity(
        self, v_north_m_s: float, v_east_m_s: float, v_down_m_s: float, yaw_rad: float = 0.0
    ) -> None:
        nan = float("nan")
        self._send(
            mav.MAVLink_set_position_target_local_ned_message(
                int((time.monotonic() - self.t0) * 1000), 1, 1, mav.MAV_FRAME_LOCAL_NED, VELOCITY_YAW_MASK,
                nan, nan, nan, v_north_m_s, v_east_m_s, v_down_m_s, nan, nan, nan, yaw_rad, nan,
            )
        )  # fmt: skip

    def set_int_param(self, name: str, value: int, setpoint: tuple[float, float, float] | None) -> None:
        """PARAM_SET of an INT32 parameter (its bytes in the float field), sent three times meanwhile."""
        as_float = struct.unpack("<f", struct.pack("<i", value))[0]
        for _ in range(3):
            self._send(mav.MAVLink_param_set_message(1, 1, name.encode(), as_float, mav.MAV_PARAM_TYPE_INT32))
            self.run_for(0.2, setpoint)

    def send_param(self, name: str, value: float) -> None:
        """PARAM_SET of a REAL32 parameter, once (its echo is not waited for)."""
        self._send(mav.MAVLink_param_set_message(1, 1, name.encode(), value, mav.MAV_PARAM_TYPE_REAL32))

    def command(self, command: int, *params: float) -> None:
        p = [*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0][:7]
        self._send(mav.MAVLink_command_long_message(1, 1, command, 0, *p))

    def armed(self) -> bool:
        return self.heartbeat is not None and bool(self.heartbeat.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)

    def main_mode(self) -> int:
        return -1 if self.heartbeat is None else (self.heartbeat.custom_mode >> 16) & 0xFF

    def run_for(
        self, seconds: float, setpoint: tuple[float, float, float] | None, rate_hz: float = 50.0
    ) -> None:
        """Stream a setpoint (if any) at ``rate_hz`` for ``seconds`` of wall time, reading what PX4 says."""
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.poll()
            if setpoint is not None:
                self.send_setpoint(*setpoint)
            time.sleep(1.0 / rate_hz)

    def wait(
        self,
        condition: Callable[[], bool],
        timeout_s: float,
        setpoint: tuple[float, float, float] | None,
        what: str,
    ) -> None:
        end = time.monotonic() + timeout_s
        while not condition():
            if time.monotonic() > end:
                raise AssertionError(f"{what}: not within {timeout_s:g} s; PX4 said {self.statustext[-8:]}")
            self.run_for(0.1, setpoint)


def tilt_rad(s: SimState) -> float:
    _w, x, y, _z = (float(c) for c in s.quat_wxyz)
    return math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (x * x + y * y))))


@contextlib.contextmanager
def px4_on_our_physics(
    install: Px4Install,
    log_dir: Path | None = None,
    px4_params: dict[str, float | int] | None = None,
) -> Iterator[tuple[Px4SimRunner, OffboardClient, list[BaseException]]]:
    """Real PX4 (none_squeeze) on squeeze-sim's open world, the mocap relay as its vision, the physics on
    a thread of its own (PX4's clock runs on its sensor steps), and a client on the onboard link; the
    list collects what the physics thread raised. ``log_dir``: PX4's folder (its ULogs) goes there."""
    runner = Px4SimRunner(
        SimConfig(), Px4SitlParams(vision_relay_hz=50.0), VehicleParams(), load_world("open"), install,
        enable_sensors=False, log_dir=log_dir, px4_params=px4_params,
    )  # fmt: skip
    stop = threading.Event()
    errors: list[BaseException] = []

    def physics() -> None:
        try:
            runner.run(None, stop.is_set)
        except BaseException as exc:  # reported by the caller
            errors.append(exc)

    thread = threading.Thread(target=physics, name="sim", daemon=True)
    client = OffboardClient(runner.px4.ports["api_remote"])
    try:
        runner.start()
        thread.start()
        yield runner, client, errors
    finally:
        stop.set()
        if thread.is_alive():
            thread.join(10.0)
        client.close()
        runner.close()


def hover_in_offboard(
    runner: Px4SimRunner, client: OffboardClient, hover_s: float = 5.0
) -> tuple[float, float, float]:
    """Boot, stream a hover setpoint 0.8 m up, take OFFBOARD, arm, hover ``hover_s``; the setpoint."""
    runner.px4.wait_for_boot(Px4SitlParams().boot_timeout_s)
    g = runner.state.position_ned_m.copy()
    hover = (float(g[0]), float(g[1]), float(g[2]) - 0.8)
    client.wait(lambda: client.heartbeat is not None, 20.0, None, "PX4 heartbeat on the onboard link")
    client.run_for(3.0, hover)

    def offboard() -> bool:
        client.command(MAV_CMD_DO_SET_MODE, CUSTOM_MODE_FLAG, OFFBOARD_MAIN_MODE)
        return client.main_mode() == OFFBOARD_MAIN_MODE

    def arm() -> bool:
        client.command(MAV_CMD_COMPONENT_ARM_DISARM, 1.0)
        return client.armed()

    client.wait(offboard, 30.0, hover, "OFFBOARD accepted")
    client.wait(arm, 30.0, hover, "armed in OFFBOARD")
    client.run_for(hover_s, hover)
    return hover
