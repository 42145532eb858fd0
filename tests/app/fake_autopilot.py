"""A small fake PX4 on loopback UDP for the runtime's unit tests: heartbeats, acks, parameters, TIMESYNC.

It records every message it receives (type, source ids, receive time) so tests assert on what the
other side of the link really got, as MAVSDK's own tests do.
"""

from __future__ import annotations

import contextlib
import socket
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

HEARTBEAT_PERIOD_S = 0.1  # faster than PX4's 1 Hz so tests discover it quickly
TELEMETRY_PERIOD_S = 0.02  # ATTITUDE_QUATERNION and LOCAL_POSITION_NED at 50 Hz, like PX4's onboard link
LAND_DURATION_S = 0.3  # the fake "lands" and disarms this long after MAV_CMD_NAV_LAND
RECV_TIMEOUT_S = 0.05
OFFBOARD_CUSTOM_MODE = 6 << 16


@dataclass
class Received:
    time_s: float
    msg: Any


@dataclass
class FakeAutopilot:
    """Sends to 127.0.0.1:``app_port`` from its own bound port, like PX4 SITL's 14580 -> 14540."""

    app_port: int
    params: dict[str, tuple[float, int]] = field(default_factory=dict)
    send_heartbeats: bool = True
    refuse_params: set[str] = field(default_factory=set)
    received: list[Received] = field(default_factory=list)
    armed: bool = False
    custom_mode: int = 0
    local_position_ned_m: tuple[float, float, float] = (0.0, 0.0, -0.8)
    send_telemetry: bool = True

    def __post_init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(RECV_TIMEOUT_S)
        self.mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        self.parser = mavlink.MAVLink(None)
        self.parser.robust_parsing = True
        self._stop = threading.Event()
        self._disarm_at: float | None = None
        self._lock = threading.Lock()
        self._threads = [
            threading.Thread(target=self._rx, daemon=True, name="fake-px4-rx"),
            threading.Thread(target=self._tx, daemon=True, name="fake-px4-tx"),
        ]

    def start(self) -> FakeAutopilot:
        for t in self._threads:
            t.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(2.0)
        self.sock.close()

    def send(self, msg: Any) -> None:
        with contextlib.suppress(OSError):
            self.sock.sendto(msg.pack(self.mav), ("127.0.0.1", self.app_port))

    def send_raw(self, data: bytes) -> None:
        self.sock.sendto(data, ("127.0.0.1", self.app_port))

    def commands(self, command: int) -> list[Received]:
        return [r for r in self.messages("COMMAND_LONG") if r.msg.command == command]

    def messages(self, msg_type: str, src_component: int | None = None) -> list[Received]:
        with self._lock:
            return [
                r
                for r in self.received
                if r.msg.get_type() == msg_type
                and (src_component is None or r.msg.get_srcComponent() == src_component)
            ]

    def _tx(self) -> None:
        next_hb = 0.0
        boot = time.monotonic()
        while not self._stop.wait(TELEMETRY_PERIOD_S):
            now = time.monotonic()
            if self._disarm_at is not None and now >= self._disarm_at:
                self.armed = False
                self._disarm_at = None
            if self.send_telemetry and self.send_heartbeats:
                ms = int((now - boot) * 1e3)
                self.send(self.mav.attitude_quaternion_encode(ms, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
                self.send(self.mav.local_position_ned_encode(ms, *self.local_position_ned_m, 0.0, 0.0, 0.0))
            if now < next_hb:
                continue
            next_hb = now + HEARTBEAT_PERIOD_S
            if self.send_heartbeats:
                base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (
                    mavlink.MAV_MODE_FLAG_SAFETY_ARMED if self.armed else 0
                )
                self.send(
                    self.mav.heartbeat_encode(
                        mavlink.MAV_TYPE_QUADROTOR,
                        mavlink.MAV_AUTOPILOT_PX4,
                        base,
                        self.custom_mode,
                        mavlink.MAV_STATE_STANDBY,
                    )
                )

    def _rx(self) -> None:
        while not self._stop.is_set():
            try:
                data = self.sock.recv(65536)
            except (TimeoutError, OSError):
                continue
            for msg in self.parser.parse_buffer(data) or []:
                if msg.get_type() == "BAD_DATA":
                    continue
                with self._lock:
                    self.received.append(Received(time.monotonic(), msg))
                self._answer(msg)

    def _answer(self, msg: Any) -> None:
        t = msg.get_type()
        if t == "COMMAND_LONG":
            if msg.command == mavlink.MAV_CMD_DO_SET_MODE:
                self.custom_mode = int(msg.param2) << 16 | int(msg.param3) << 24
            elif msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
                self.armed = msg.param1 == 1.0
            elif msg.command == mavlink.MAV_CMD_NAV_LAND:
                self.custom_mode = 4 << 16 | 6 << 24
                self._disarm_at = time.monotonic() + LAND_DURATION_S
            self.send(
                self.mav.command_ack_encode(
                    msg.command,
                    mavlink.MAV_RESULT_ACCEPTED,
                    0,
                    0,
                    msg.get_srcSystem(),
                    msg.get_srcComponent(),
                )
            )
        elif t in ("PARAM_SET", "PARAM_REQUEST_READ"):
            name = msg.param_id
            if name in self.refuse_params:
                return
            if t == "PARAM_SET":
                self.params[name] = (_from_wire(msg.param_value, msg.param_type), msg.param_type)
            value, ptype = self.params.get(name, (0.0, mavlink.MAV_PARAM_TYPE_REAL32))
            self.send(self.mav.param_value_encode(name.encode(), _to_wire(value, ptype), ptype, 1, 0))


def _to_wire(value: float, ptype: int) -> float:
    if ptype == mavlink.MAV_PARAM_TYPE_INT32:
        return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
    return value


def _from_wire(wire: float, ptype: int) -> float:
    if ptype == mavlink.MAV_PARAM_TYPE_INT32:
        return float(struct.unpack("<i", struct.pack("<f", wire))[0])
    return wire


def wait_for(condition: Callable[[], bool], timeout_s: float, what: str) -> None:
    """Poll ``condition`` until true; AssertionError naming ``what`` after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if condition():
            return
        time.sleep(0.005)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])
