"""The autopilot under test: one small client API over the mock (in-process, sim time) and real PX4
SITL (a process, UDP, wall time), so that each conformance scenario is written once.

A scenario sees only ``Harness``: send a MAVLink message, let time pass (``run``), wait for a message,
read and set parameters, send commands and read their ACK and the STATUSTEXTs around it, and keep two
client streams going (external vision at the vehicle's resting pose, offboard setpoints). Time is the
autopilot's: sim seconds on the mock (lockstep, fast), wall seconds on PX4.
"""

from __future__ import annotations

import math
import socket
import struct
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mav

CLIENT_SYSID = 1
CLIENT_COMPID = 196  # a companion computer (MAV_COMP_ID_ONBOARD_COMPUTER2), as the app is
ACK_TIMEOUT_S = 1.5
PARAM_TIMEOUT_S = 2.0
VISION_RATE_HZ = 30.0
SETPOINT_RATE_HZ = 20.0
CLIENT_HEARTBEAT_HZ = 1.0
BOOT_ATTEMPTS = 3
# PX4 custom modes (main << 16 | sub << 24), PX4_FACTS.md
MODE_OFFBOARD = 6 << 16
MODE_HOLD = 4 << 16 | 3 << 24
MODE_LAND = 4 << 16 | 6 << 24
MODE_POSCTL = 3 << 16
_MODE_NAMES = {
    MODE_OFFBOARD: "OFFBOARD",
    MODE_HOLD: "HOLD",
    MODE_LAND: "LAND",
    MODE_POSCTL: "POSCTL",
    2 << 16: "ALTCTL",
    4 << 16 | 5 << 24: "RTL",
    4 << 16 | 2 << 24: "TAKEOFF",
    4 << 16 | 4 << 24: "MISSION",
    4 << 16 | 1 << 24: "AUTO.READY",
    7 << 16: "STABILIZED",
    1 << 16: "MANUAL",
}
RESULT_NAMES = {
    mav.MAV_RESULT_ACCEPTED: "ACCEPTED",
    mav.MAV_RESULT_TEMPORARILY_REJECTED: "TEMPORARILY_REJECTED",
    mav.MAV_RESULT_DENIED: "DENIED",
    mav.MAV_RESULT_UNSUPPORTED: "UNSUPPORTED",
    mav.MAV_RESULT_FAILED: "FAILED",
    mav.MAV_RESULT_IN_PROGRESS: "IN_PROGRESS",
}

# The indoor set-up of docs/APP.md: no GPS, external vision for position, height and yaw.
INDOOR_PARAMS: dict[str, float | int] = {
    "EKF2_GPS_CTRL": 0,
    "SYS_HAS_GPS": 0,
    "EKF2_EV_CTRL": 15,
    "EKF2_HGT_REF": 3,
    "COM_RC_IN_MODE": 4,
}


def mode_name(custom_mode: int) -> str:
    return _MODE_NAMES.get(custom_mode, f"custom_mode {custom_mode}")


@dataclass(frozen=True, slots=True)
class Received:
    time_s: float  # the autopilot's time when the client got it
    msg: Any


@dataclass(frozen=True, slots=True)
class CommandOutcome:
    result: str  # RESULT_NAMES, or "NO_ACK"
    texts: tuple[str, ...]  # STATUSTEXTs between the command and shortly after its ACK


def int32_to_wire(value: int) -> float:
    """PX4's bytewise INT32 encoding in PARAM_SET / PARAM_VALUE's float field."""
    return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])


def wire_to_int32(value: float) -> int:
    return int(struct.unpack("<i", struct.pack("<f", float(value)))[0])


def _name(raw: Any) -> str:
    text = raw.decode("ascii", "replace") if isinstance(raw, bytes | bytearray) else str(raw)
    return text.split("\0", 1)[0]


class Harness:
    """Backend-independent client logic; subclasses move bytes and time (``_exchange``)."""

    name = "?"

    def __init__(self) -> None:
        self.log: list[Received] = []
        self._packer = mav.MAVLink(None, srcSystem=CLIENT_SYSID, srcComponent=CLIENT_COMPID)
        self._parser = mav.MAVLink(None)
        self._parser.robust_parsing = True
        self._streams: dict[str, tuple[float, Callable[[float], Any], float]] = {}
        self.add_stream("heartbeat", CLIENT_HEARTBEAT_HZ, self._client_heartbeat)
        self.vision_position_ned_m = (0.0, 0.0, 0.0)
        self.vision_yaw_rad = 0.0

    # ---------------------------------------------------------- backend
    def now_s(self) -> float:
        raise NotImplementedError

    def _exchange(self, duration_s: float) -> None:
        """Let ``duration_s`` of autopilot time pass, delivering what was sent and logging what came."""
        raise NotImplementedError

    def _write(self, data: bytes) -> None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    # ---------------------------------------------------------- wire
    def send(self, msg: Any) -> None:
        self._write(msg.pack(self._packer))

    def _receive_bytes(self, data: bytes) -> None:
        for m in self._parser.parse_buffer(data) or []:
            if m.get_type() != "BAD_DATA" and m.get_srcComponent() == 1:
                self.log.append(Received(self.now_s(), m))

    # ---------------------------------------------------------- streams
    def add_stream(self, key: str, rate_hz: float, factory: Callable[[float], Any]) -> None:
        self._streams[key] = (1.0 / rate_hz, factory, -math.inf)

    def remove_stream(self, key: str) -> None:
        self._streams.pop(key, None)

    def _serve_streams(self) -> None:
        now = self.now_s()
        for key, (period, factory, last) in list(self._streams.items()):
            if now - last >= period - 1e-9:
                self._streams[key] = (period, factory, now)
                msg = factory(now)
                if msg is not None:
                    self.send(msg)

    def _client_heartbeat(self, now_s: float) -> Any:
        return mav.MAVLink_heartbeat_message(
            mav.MAV_TYPE_ONBOARD_CONTROLLER, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0, 3
        )

    def start_vision(self) -> None:
        """ODOMETRY (estimator VISION, LOCAL_NED / BODY_FRD) at the resting pose, 30 Hz."""

        def odometry(now_s: float) -> Any:
            x, y, z = self.vision_position_ned_m
            yaw = self.vision_yaw_rad
            q = [math.cos(yaw / 2.0), 0.0, 0.0, math.sin(yaw / 2.0)]
            cov = [math.nan] + [0.0] * 20
            return mav.MAVLink_odometry_message(
                int(now_s * 1e6),
                mav.MAV_FRAME_LOCAL_NED,
                mav.MAV_FRAME_BODY_FRD,
                x,
                y,
                z,
                q,
                math.nan,
                math.nan,
                math.nan,
                math.nan,
                math.nan,
                math.nan,
                cov,
                cov,
                0,
                mav.MAV_ESTIMATOR_TYPE_VISION,
                100,
            )

        self.add_stream("vision", VISION_RATE_HZ, odometry)

    def stop_vision(self) -> None:
        self.remove_stream("vision")

    def start_setpoints(self, position_ned_m: tuple[float, float, float], yaw_rad: float = 0.0) -> None:
        """SET_POSITION_TARGET_LOCAL_NED (position + yaw, mask 2552), 20 Hz."""

        def setpoint(now_s: float) -> Any:
            return mav.MAVLink_set_position_target_local_ned_message(
                int(now_s * 1000) & 0xFFFFFFFF,
                1,
                1,
                mav.MAV_FRAME_LOCAL_NED,
                2552,
                *position_ned_m,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                0.0,
                yaw_rad,
                0.0,
            )

        self.add_stream("setpoint", SETPOINT_RATE_HZ, setpoint)

    def stop_setpoints(self) -> None:
        self.remove_stream("setpoint")

    # ---------------------------------------------------------- time
    def run(self, duration_s: float) -> None:
        self._exchange(duration_s)

    def wait(self, predicate: Callable[[Any], bool], timeout_s: float, since_s: float | None = None) -> Any:
        """The first message (logged after ``since_s``, default now) with ``predicate``; None at timeout."""
        start = self.now_s() if since_s is None else since_s
        deadline = self.now_s() + timeout_s
        seen = 0
        while True:
            for r in self.log[seen:]:
                if r.time_s >= start and predicate(r.msg):
                    return r.msg
            seen = len(self.log)
            if self.now_s() >= deadline:
                return None
            self._exchange(min(0.02, max(deadline - self.now_s(), 0.001)))

    def messages(self, mtype: str, since_s: float = -math.inf) -> list[Any]:
        return [r.msg for r in self.log if r.time_s >= since_s and r.msg.get_type() == mtype]

    def texts(self, since_s: float = -math.inf) -> list[str]:
        """What the autopilot told: STATUSTEXT, and on PX4 its events and console (see Px4Harness)."""
        return [_name(m.text) for m in self.messages("STATUSTEXT", since_s)] + self._extra_texts(since_s)

    def _extra_texts(self, since_s: float) -> list[str]:
        return []

    def heartbeat(self, timeout_s: float = 2.0) -> Any:
        return self.wait(lambda m: m.get_type() == "HEARTBEAT", timeout_s)

    # ---------------------------------------------------------- parameters
    def param(self, name: str) -> tuple[float, int] | None:
        """(value, MAV_PARAM_TYPE) of a parameter (INT32 decoded), None if the autopilot does not answer."""
        t0 = self.now_s()
        self.send(mav.MAVLink_param_request_read_message(1, 1, name.encode(), -1))
        m = self.wait(
            lambda m: m.get_type() == "PARAM_VALUE" and _name(m.param_id) == name, PARAM_TIMEOUT_S, t0
        )
        if m is None:
            return None
        if m.param_type == mav.MAV_PARAM_TYPE_INT32:
            return float(wire_to_int32(m.param_value)), int(m.param_type)
        return float(m.param_value), int(m.param_type)

    def param_set(self, name: str, value: float, param_type: int, target_system: int = 1) -> Any:
        """PARAM_SET as MAVSDK sends it; returns the PARAM_VALUE echo or None."""
        wire = int32_to_wire(int(value)) if param_type == mav.MAV_PARAM_TYPE_INT32 else float(value)
        t0 = self.now_s()
        self.send(mav.MAVLink_param_set_message(target_system, 1, name.encode(), wire, param_type))
        return self.wait(
            lambda m: m.get_type() == "PARAM_VALUE" and _name(m.param_id) == name, PARAM_TIMEOUT_S, t0
        )

    # ---------------------------------------------------------- commands
    def command(self, command: int, *params: float, settle_s: float = 0.3) -> CommandOutcome:
        p = list(params) + [0.0] * (7 - len(params))
        t0 = self.now_s()
        self.send(mav.MAVLink_command_long_message(1, 1, command, 0, *p))
        ack = self.wait(lambda m: m.get_type() == "COMMAND_ACK" and m.command == command, ACK_TIMEOUT_S, t0)
        self.run(settle_s)
        result = "NO_ACK" if ack is None else RESULT_NAMES.get(ack.result, str(ack.result))
        return CommandOutcome(result, tuple(self.texts(t0)))

    def arm(self) -> CommandOutcome:
        return self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1.0)

    def disarm(self, force: bool = False) -> CommandOutcome:
        return self.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 0.0, 21196.0 if force else 0.0)

    def set_mode(self, custom_mode: int) -> CommandOutcome:
        main, sub = (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF
        return self.command(mav.MAV_CMD_DO_SET_MODE, mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)

    def armed(self) -> bool:
        hb = self.heartbeat()
        return bool(hb is not None and hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)

    def mode(self) -> str:
        hb = self.heartbeat()
        return "no heartbeat" if hb is None else mode_name(int(hb.custom_mode))

    def request_message(self, msg_id: int) -> None:
        self.send(
            mav.MAVLink_command_long_message(1, 1, mav.MAV_CMD_REQUEST_MESSAGE, 0, msg_id, 0, 0, 0, 0, 0, 0)
        )

    def set_interval(self, msg_id: int, rate_hz: float) -> None:
        self.send(
            mav.MAVLink_command_long_message(
                1, 1, mav.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 1e6 / rate_hz, 0, 0, 0, 0, 0
            )
        )


class Px4Harness(Harness):
    """Real PX4 SITL (SIH quadrotor) through ``squeeze_onboard.px4sitl.launcher``, on its onboard link."""

    name = "px4"
    BOOT_TIMEOUT_S = 60.0
    LINK_TIMEOUT_S = 20.0

    def __init__(self, params: Mapping[str, float | int] | None = None) -> None:
        super().__init__()
        self._events: list[tuple[float, str]] = []
        self._console: list[tuple[float, str]] = []
        self._events_metadata: dict[int, str] | None = None
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setblocking(False)
        self._t0 = time.monotonic()
        self._px4 = self._boot(dict(params or {}))
        try:
            if self.heartbeat(self.LINK_TIMEOUT_S) is None:
                raise RuntimeError(f"no PX4 heartbeat on UDP {self._px4.ports['api_remote']}")
        except BaseException:
            self.close()
            raise

    def _boot(self, params: dict[str, float | int]) -> Any:
        """Start PX4 on a free instance; another user's PX4 can take an instance between our check and
        its start ("PX4 server already running"): then try the next one."""
        from squeeze_onboard.px4sitl.launcher import Px4Sitl, Px4SitlError, find_px4_sitl

        install = find_px4_sitl()
        first = 0
        for _attempt in range(BOOT_ATTEMPTS):
            px4 = Px4Sitl(
                install,
                "sihsim_quadx",
                first_instance=first,
                extra_env={"PX4_SIMULATOR": "sihsim"},
                params=params,
            )
            try:
                self._sock.close()
                self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                self._sock.setblocking(False)
                self._sock.bind(("127.0.0.1", px4.ports["api_remote"]))
                self._peer = ("127.0.0.1", px4.ports["api_bind"])
                px4.start()
                px4.wait_for_boot(self.BOOT_TIMEOUT_S)
                return px4
            except (Px4SitlError, OSError):
                px4.cleanup()
                first = px4.instance + 1
        raise RuntimeError(f"PX4 SITL did not boot in {BOOT_ATTEMPTS} attempts")

    def _extra_texts(self, since_s: float) -> list[str]:
        """PX4 main tells arming and mode refusals as events (MAVLink EVENT, decoded with the build's
        etc/extras/all_events.json.xz) and prints health failures on its console ("Preflight Fail: ...")."""
        texts = [t for ts, t in self._events if ts >= since_s]
        for ts, line in self._console_lines():
            if ts >= since_s and ("WARN" in line or "ERROR" in line or "INFO  [commander]" in line):
                texts.append(line.split("] ", 1)[-1].strip())
        return texts

    def _console_lines(self) -> list[tuple[float, str]]:
        lines = self._px4.log_text().splitlines()
        for line in lines[len(self._console) :]:
            self._console.append((self.now_s(), line))
        return self._console

    def _decode_events(self, data: bytes) -> None:
        i = 0
        while True:
            i = data.find(b"\xfd", i)
            if i < 0 or i + 14 > len(data):
                return
            length = data[i + 1]
            msg_id = data[i + 7] | data[i + 8] << 8 | data[i + 9] << 16
            if msg_id == 410 and length >= 4:
                payload = data[i + 10 : i + 10 + length] + bytes(4)
                event_id = struct.unpack("<I", payload[:4])[0]
                text = self._event_texts().get(event_id)
                if text is not None:
                    self._events.append((self.now_s(), text))
            i += 1

    def _event_texts(self) -> dict[int, str]:
        if self._events_metadata is None:
            import json
            import lzma

            path = self._px4.install.etc_dir / "extras" / "all_events.json.xz"
            table: dict[int, str] = {}
            if path.is_file():
                doc = json.loads(lzma.decompress(path.read_bytes()))
                for comp_id, comp in doc.get("components", {}).items():
                    for group in comp.get("event_groups", {}).values():
                        for sub_id, ev in group.get("events", {}).items():
                            table[int(comp_id) << 24 | int(sub_id)] = str(ev.get("message", ""))
            self._events_metadata = table
        return self._events_metadata

    def console_since(self, line_index: int) -> list[str]:
        return self._px4.log_text().splitlines()[line_index:]

    def console_length(self) -> int:
        return len(self._px4.log_text().splitlines())

    def now_s(self) -> float:
        return time.monotonic() - self._t0

    def _write(self, data: bytes) -> None:
        self._sock.sendto(data, self._peer)

    def _exchange(self, duration_s: float) -> None:
        end = self.now_s() + duration_s
        while True:
            self._serve_streams()
            while True:
                try:
                    data = self._sock.recv(65535)
                except BlockingIOError:
                    break
                self._receive_bytes(data)
                self._decode_events(data)
            left = end - self.now_s()
            if left <= 0.0:
                return
            time.sleep(min(left, 0.005))

    def close(self) -> None:
        self._sock.close()
        if getattr(self, "_px4", None) is not None:
            self._px4.cleanup()


class MockHarness(Harness):
    """The mock PX4 in-process on the physics (open world, vehicle at rest), driven in sim time; the
    bytes go through pymavlink's packer and parser both ways, as over a link."""

    name = "mock"
    TICK_S = 1.0 / 250.0

    def __init__(self, params: Mapping[str, float | int] | None = None) -> None:
        from squeeze_onboard.mockpx4.autopilot import MockAutopilot
        from squeeze_onboard.mockpx4.params import AutopilotParams
        from squeeze_onboard.model.params import VehicleParams
        from squeeze_onboard.sim import PhysicsParams, Simulation, World

        super().__init__()
        boot = tuple(f"{k}={v}" for k, v in (params or {}).items())
        # The same layering as the PX4 side: PX4 defaults, an airframe, the scenario's PX4_PARAM_*.
        from squeeze_onboard.px4sitl.airframe import airframe_text, geometry_only
        from squeeze_onboard.px4sitl.params import Px4SitlParams

        airframe = airframe_text(VehicleParams(), Px4SitlParams())
        # PX4 SITL's SIH boots its own quad airframe, which sets no EKF2/commander parameter: the mock
        # boots the SQUEEZE geometry alone (the airframe's CA_*, THR_MDL_FAC, MPC_THR_HOVER lines)
        self.ap = MockAutopilot(AutopilotParams(px4_params=boot), seed=7, airframe=geometry_only(airframe))
        self.link = self.ap.add_link("conformance")
        world = World("open", (0.0, 0.0, 0.0), (0.0, 0.0, -1.0), 0.0, ())
        self.sim = Simulation(VehicleParams(), PhysicsParams(), world)
        self._steps = max(1, round(self.TICK_S / self.sim.dt_s))
        self._ap_parser = mav.MAVLink(None)
        self._out_packer = mav.MAVLink(None, srcSystem=1, srcComponent=1)
        p = self.sim.state.position_ned_m
        self.vision_position_ned_m = (float(p[0]), float(p[1]), float(p[2]))

    def now_s(self) -> float:
        return float(self.sim.time_s)

    def _write(self, data: bytes) -> None:
        for m in self._ap_parser.parse_buffer(data) or []:
            self.ap.handle_message(self.link, m, self.now_s())

    def _exchange(self, duration_s: float) -> None:
        end = self.now_s() + duration_s - 1e-9
        while True:
            self._serve_streams()
            self.sim.command_motors(self.ap.step(self.now_s(), self.sim.state))
            self.sim.step(self._steps)
            out = self.ap.drain(self.link)
            if out:
                self._receive_bytes(b"".join(m.pack(self._out_packer) for m in out))
            if self.now_s() >= end:
                return

    def close(self) -> None:
        pass


def px4_available() -> bool:
    import os

    return bool(os.environ.get("PX4_SITL_DIR"))


def open_backend(name: str, params: Mapping[str, float | int] | None = None) -> Harness:
    return MockHarness(params) if name == "mock" else Px4Harness(params)
