"""A small fake PX4 on loopback UDP for the runtime's unit tests: heartbeats, acks, parameters, TIMESYNC.

It records every message it receives (type, source ids, receive time) so tests assert on what the
other side of the link really got, as MAVSDK's own tests do.

Where it matters to the app it behaves as real PX4 SITL did (main, 2026), written from what SITL did,
not from the app's code: it flies the airframe its CA_ROTOR* parameters describe (the SQUEEZE one by
default, numbers written out here), streams ESTIMATOR_STATUS (flags 495: what SITL reported indoors
with vision fused) and LOCAL_POSITION_NED whether or not the estimate is valid, refuses to arm outside
OFFBOARD or without a setpoint in the last COM_OF_LOSS_T (TEMPORARILY_REJECTED and the EVENT "Arming
denied: Resolve system health failures first"), and accepts OFFBOARD while disarmed.
"""

from __future__ import annotations

import contextlib
import math
import socket
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mavlink
from pymavlink.generator.mavcrc import x25crc

HEARTBEAT_PERIOD_S = 0.1  # faster than PX4's 1 Hz so tests discover it quickly
ESTIMATOR_STATUS_PERIOD_S = 0.2  # what the app asks for (PX4's default on the onboard link is 1 Hz)
ESTIMATOR_FLAGS_VISION = 495  # SITL indoors with vision fused: attitude, velocities, positions, at rest
OFFBOARD_LOSS_S = 1.0  # PX4's COM_OF_LOSS_T default
EVENT_ARM_DENIED = 1 << 24 | 133277  # "Arming denied: Resolve system health failures first"
EVENT_MSG_ID = 410
EVENT_CRC_EXTRA_FIELDS = (  # EVENT's fields in wire order (for its CRC extra byte)
    ("uint32_t", "id", 0),
    ("uint32_t", "event_time_boot_ms", 0),
    ("uint16_t", "sequence", 0),
    ("uint8_t", "destination_component", 0),
    ("uint8_t", "destination_system", 0),
    ("uint8_t", "log_levels", 0),
    ("uint8_t", "arguments", 40),
)
# The SQUEEZE airframe as its PX4 parameters: the paper's motors 1..4 as rotors 0..3, unfolded, from
# the CG [m]; KM = -+0.016 m (motors 1 and 3 spin one way, 2 and 4 the other).
SQUEEZE_AIRFRAME: dict[str, tuple[float, int]] = {
    "CA_ROTOR_COUNT": (4.0, mavlink.MAV_PARAM_TYPE_INT32),
    **{
        f"CA_ROTOR{i}_{k}": (v, mavlink.MAV_PARAM_TYPE_REAL32)
        for i, (px, py, km) in enumerate(
            ((0.125, 0.0, -0.016), (0.0, -0.125, 0.016), (-0.125, 0.0, -0.016), (0.0, 0.125, 0.016))
        )
        for k, v in (("PX", px), ("PY", py), ("KM", km))
    },
}
# PX4 SIH's default airframe (sihsim_quadx) as SITL reported it: an X quad at +-1 m.
SIH_QUADX_AIRFRAME: dict[str, tuple[float, int]] = {
    "CA_ROTOR_COUNT": (4.0, mavlink.MAV_PARAM_TYPE_INT32),
    **{
        f"CA_ROTOR{i}_{k}": (v, mavlink.MAV_PARAM_TYPE_REAL32)
        for i, (px, py, km) in enumerate(
            ((1.0, 1.0, 0.05), (-1.0, -1.0, 0.05), (1.0, -1.0, -0.05), (-1.0, 1.0, -0.05))
        )
        for k, v in (("PX", px), ("PY", py), ("KM", km))
    },
}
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
    params: dict[str, tuple[float, int]] = field(default_factory=lambda: dict(SQUEEZE_AIRFRAME))
    send_heartbeats: bool = True
    estimator_flags: int = ESTIMATOR_FLAGS_VISION
    arm_refusals: int = 0  # refuse this many arm requests that would otherwise be accepted
    arm_outside_offboard: bool = False  # PX4 indoors (no global position) arms only in OFFBOARD
    refuse_params: set[str] = field(default_factory=set)
    received: list[Received] = field(default_factory=list)
    armed: bool = False
    custom_mode: int = 0
    system_status: int = mavlink.MAV_STATE_STANDBY  # the heartbeat's; PX4 says CRITICAL in a failsafe
    local_position_ned_m: tuple[float, float, float] = (0.0, 0.0, -0.8)
    attitude_wxyz: tuple[float, float, float, float] = (1.0, 0.0, 0.0, 0.0)  # ATTITUDE_QUATERNION's q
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
        self._last_setpoint_s = -math.inf
        self._event_seq = 0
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

    def send_event(self, event_id: int, log_level: int) -> None:
        """An EVENT (410) as PX4 sends it; pymavlink has no EVENT, so the frame is built here."""
        payload = struct.pack("<IIHBBB", event_id, 0, self._event_seq, 0, 0, log_level | log_level << 4)
        payload = payload.rstrip(b"\0") or b"\0"  # MAVLink 2 trims trailing zero bytes
        self._event_seq += 1
        header = struct.pack(
            "<BBBBBBBHB", 0xFD, len(payload), 0, 0, self._event_seq & 0xFF, 1, 1, EVENT_MSG_ID & 0xFFFF, 0
        )
        crc = x25crc(header[1:] + payload)
        crc.accumulate(bytes([_crc_extra("EVENT", EVENT_CRC_EXTRA_FIELDS)]))
        self.send_raw(header + payload + struct.pack("<H", crc.crc))

    def _tx(self) -> None:
        next_hb = 0.0
        next_est = 0.0
        boot = time.monotonic()
        while not self._stop.wait(TELEMETRY_PERIOD_S):
            now = time.monotonic()
            if self._disarm_at is not None and now >= self._disarm_at:
                self.armed = False
                self._disarm_at = None
            if self.send_telemetry and self.send_heartbeats:
                ms = int((now - boot) * 1e3)
                self.send(self.mav.attitude_quaternion_encode(ms, *self.attitude_wxyz, 0.0, 0.0, 0.0))
                self.send(self.mav.local_position_ned_encode(ms, *self.local_position_ned_m, 0.0, 0.0, 0.0))
                if now >= next_est:
                    next_est = now + ESTIMATOR_STATUS_PERIOD_S
                    self.send(
                        self.mav.estimator_status_encode(
                            int((now - boot) * 1e6), self.estimator_flags, 0, 0, 0, 0, 0, 0, 0.01, 0.01
                        )
                    )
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
                        self.system_status,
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
                if msg.get_type() in ("SET_POSITION_TARGET_LOCAL_NED", "SET_ATTITUDE_TARGET"):
                    self._last_setpoint_s = time.monotonic()
                self._answer(msg)

    def _arm_refused(self) -> bool:
        in_offboard = self.custom_mode == OFFBOARD_CUSTOM_MODE
        fresh = time.monotonic() - self._last_setpoint_s <= OFFBOARD_LOSS_S
        if not ((in_offboard and fresh) or self.arm_outside_offboard):
            return True
        if self.arm_refusals > 0:
            self.arm_refusals -= 1
            return True
        return False

    def _answer(self, msg: Any) -> None:
        t = msg.get_type()
        if t == "COMMAND_LONG":
            result = mavlink.MAV_RESULT_ACCEPTED
            if msg.command == mavlink.MAV_CMD_DO_SET_MODE:
                self.custom_mode = int(msg.param2) << 16 | int(msg.param3) << 24
            elif msg.command == mavlink.MAV_CMD_COMPONENT_ARM_DISARM:
                if msg.param1 == 1.0 and not self.armed and self._arm_refused():
                    result = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
                    self.send_event(EVENT_ARM_DENIED, 2)  # critical
                else:
                    self.armed = msg.param1 == 1.0
            elif msg.command == mavlink.MAV_CMD_NAV_LAND:
                self.custom_mode = 4 << 16 | 6 << 24
                self._disarm_at = time.monotonic() + LAND_DURATION_S
            self.send(
                self.mav.command_ack_encode(
                    msg.command,
                    result,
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


def _crc_extra(name: str, fields: tuple[tuple[str, str, int], ...]) -> int:
    """MAVLink's CRC extra byte of a message definition (its name and its fields in wire order)."""
    crc = x25crc((name + " ").encode())
    for ftype, fname, array_len in fields:
        crc.accumulate((ftype + " " + fname + " ").encode())
        if array_len:
            crc.accumulate(bytes([array_len]))
    return (crc.crc & 0xFF) ^ (crc.crc >> 8)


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
