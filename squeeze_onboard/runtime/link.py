"""The one MAVLink link to the autopilot, shared by MAVSDK and pymavlink (PX4_FACTS: "One transport").

The app owns the UDP socket or serial port. A reader thread hands every received chunk to MAVSDK
(``pass_received_raw_bytes`` on a ``raw://`` connection), mirrors it to the ground station if configured,
and posts it to the event loop, where pymavlink's parser turns it into messages for the app (heartbeat,
TIMESYNC, COMMAND_ACK, PARAM_VALUE, LOCAL_POSITION_NED, ESTIMATOR_STATUS, GPS_GLOBAL_ORIGIN, and PX4's
reasons: EVENT and STATUSTEXT, see ``px4_reports``). MAVSDK's outgoing bytes and pymavlink's streams
(component ``app_component_id``) share one locked write.

What reaches MAVSDK and the app is filtered first, on the event loop (``_on_bytes``): only whole frames
pymavlink could parse, from the autopilot's system id (``target_system_id``; others are counted in
``rx_foreign_system`` and dropped), and, with ``link.signing.enabled``, only frames signed with our key and
not replayed (``rx_unsigned``, ``rx_bad_signature``, ``rx_replayed``). Everything we send, MAVSDK's bytes
included, is signed by our transport before it leaves (runtime/signing.py). The ground station's forward
is the exception: its frames go to the autopilot as they came (a ground station signs its own, with the
same key, or PX4 refuses them), and it receives every frame of the autopilot's that passed the signing
check, whatever its system id.

MAVSDK is used for supervision only (discovery, arm, takeoff, hold, land); its asyncio calls cost
100-250 us and never run in the control loop.
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import os
import socket
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol
from urllib.parse import urlparse

from pymavlink.dialects.v20 import common as mavlink

from squeeze_onboard.errors import CommandError, ConfigError
from squeeze_onboard.runtime.bridge import ReaderThread, ThreadBridge, Topic
from squeeze_onboard.runtime.encoder import Encoder, NonFiniteError, param_value_from_wire
from squeeze_onboard.runtime.lockstep import Channel, foreign_job
from squeeze_onboard.runtime.params import LinkParams
from squeeze_onboard.runtime.px4_reports import EVENT_MSG_ID, ReportLog, decode_event
from squeeze_onboard.runtime.signing import (
    MavlinkSigner,
    Verdict,
    frame_sender,
    is_signed,
    load_key,
    message_ids,
)
from squeeze_onboard.topics import BodyAttitude

log = logging.getLogger(__name__)

READ_TIMEOUT_S = 0.1  # reader threads wake this often to notice the stop event
READ_CHUNK_BYTES = 4096
THREAD_JOIN_TIMEOUT_S = 2.0
PX4_MAIN_MODE_OFFBOARD = 6
PX4_MAIN_MODE_AUTO = 4
PX4_AUTO_SUB_LOITER = 3
PX4_AUTO_SUB_LAND = 6
# PX4's heartbeat says CRITICAL while a failsafe of its own acts (EMERGENCY, FLIGHT_TERMINATION beyond)
PX4_FAILSAFE_STATES = frozenset(
    {mavlink.MAV_STATE_CRITICAL, mavlink.MAV_STATE_EMERGENCY, mavlink.MAV_STATE_FLIGHT_TERMINATION}
)
EVENT_MSG_TYPE = f"UNKNOWN_{EVENT_MSG_ID}"  # pymavlink 2.4 has no EVENT: it hands over the raw frame
MAVLINK_V2_SENDER_COMPONENT_BYTE = 6  # magic, len, flags x2, seq, system id (5), component id (6)
MAV_SEVERITY_ERROR = 3
MAV_SEVERITY_WARNING = 4
SETUP_SIGNING_RESEND_S = 0.5  # SETUP_SIGNING has no ack: resend until the autopilot signs with the key


# PX4's custom modes (px4_custom_mode.h) as MAVProxy and QGroundControl name them
PX4_MAIN_MODE_NAMES = {
    1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 4: "AUTO", 5: "ACRO", 6: "OFFBOARD", 7: "STABILIZED",
    8: "RATTITUDE",
}
PX4_AUTO_SUB_MODE_NAMES = {
    1: "READY", 2: "TAKEOFF", 3: "LOITER", 4: "MISSION", 5: "RTL", 6: "LAND", 8: "FOLLOW_TARGET",
    9: "PRECLAND",
}


def px4_mode_name(main_mode: int, sub_mode: int) -> str:
    """``POSCTL``, ``AUTO_LOITER``, ...; the numbers for a mode PX4 does not define."""
    main = PX4_MAIN_MODE_NAMES.get(main_mode, f"main mode {main_mode}")
    if main_mode != PX4_MAIN_MODE_AUTO:
        return main
    return f"AUTO_{PX4_AUTO_SUB_MODE_NAMES.get(sub_mode, sub_mode)}"


def mav_result_name(result: int) -> str:
    """MAV_RESULT by name (TEMPORARILY_REJECTED, DENIED, ...), the number if unknown."""
    entry = mavlink.enums["MAV_RESULT"].get(result)
    return entry.name.removeprefix("MAV_RESULT_") if entry is not None else f"MAV_RESULT {result}"


class Transport(Protocol):
    def read(self, timeout_s: float) -> bytes: ...
    def write(self, data: bytes) -> None: ...
    def close(self) -> None: ...
    @property
    def description(self) -> str: ...


def parse_link_url(url: str) -> tuple[str, str, int]:
    """('udpin'|'udpout'|'serial', host or device, port or baud) from a link URL; ConfigError if bad."""
    parsed = urlparse(url)
    scheme = parsed.scheme
    if scheme in ("udpin", "udpout", "udp"):
        host = parsed.hostname or ""
        port = parsed.port
        if not host or port is None:
            raise ConfigError(f"link url {url!r}: expected {scheme}://HOST:PORT")
        return ("udpin" if scheme == "udp" else scheme), host, port
    if scheme == "serial":
        path, _, baud = (parsed.netloc + parsed.path).rpartition(":")
        if not path or not baud.isdigit():
            raise ConfigError(f"link url {url!r}: expected serial:///dev/DEVICE:BAUD")
        return "serial", path, int(baud)
    raise ConfigError(f"link url {url!r}: scheme must be udpin, udpout or serial")


class UdpTransport:
    """udpin: bind HOST:PORT and answer the last sender (PX4 SITL style). udpout: send to HOST:PORT."""

    # Each datagram holds whole MAVLink frames (PX4 never splits one across datagrams), so the parser
    # starts every datagram afresh and a corrupt datagram cannot swallow the frames of the next ones.
    frames_align_with_reads = True

    def __init__(self, mode: str, host: str, port: int) -> None:
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._remote: tuple[str, int] | None = None
        if mode == "udpin":
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._sock.bind((host, port))
        else:
            self._sock.bind(("0.0.0.0" if host != "127.0.0.1" else "127.0.0.1", 0))
            self._remote = (host, port)
        self._sock.settimeout(READ_TIMEOUT_S)
        # The loop's sends go through a non-blocking handle on the same socket (a duplicate descriptor:
        # the same port, the link's address): a socket with a timeout polls for room before every send,
        # one more system call and one more release of the GIL per message. A full send buffer falls
        # back to the timed send, so nothing else changes.
        self._send_sock = socket.socket(
            self._sock.family, self._sock.type, self._sock.proto, fileno=os.dup(self._sock.fileno())
        )
        self._send_sock.setblocking(False)
        self._mode = mode
        self.last_sender: tuple[str, int] | None = None
        # Datagrams from anyone but the autopilot once it is known; dropped unparsed (PX4's UDP links
        # lock onto their peer the same way) so a stray sender can neither redirect the link nor break
        # a MAVLink frame of the autopilot's in the parser's buffer.
        self.foreign_datagrams = 0
        self.description = f"{mode}://{host}:{port}"

    @property
    def local_port(self) -> int:
        return int(self._sock.getsockname()[1])

    def read(self, timeout_s: float) -> bytes:
        try:
            data, addr = self._sock.recvfrom(65536)
        except (TimeoutError, BlockingIOError):
            return b""
        except OSError:
            if self._sock.fileno() < 0:
                return b""
            raise
        sender = (addr[0], addr[1])
        if self._remote is not None and sender != self._remote:
            self.foreign_datagrams += 1
            return b""
        self.last_sender = sender
        return data

    def adopt_remote(self, addr: tuple[str, int]) -> None:
        """udpin: answer ``addr`` from now on. Called only for a sender of valid autopilot frames, so a
        stray or hostile datagram cannot redirect the link."""
        if self._mode == "udpin" and addr != self._remote:
            if self._remote is not None:
                log.warning("autopilot moved from %s:%d to %s:%d", *self._remote, *addr)
            self._remote = addr

    def write(self, data: bytes) -> None:
        remote = self._remote
        if remote is None:
            return  # udpin before the autopilot spoke: nobody to talk to yet (as PX4's own udp links)
        try:
            self._send_sock.sendto(data, remote)
        except BlockingIOError:  # the send buffer is full: wait for room (READ_TIMEOUT_S at most)
            with contextlib.suppress(OSError):
                self._sock.sendto(data, remote)
        except OSError:
            pass

    def close(self) -> None:
        self._send_sock.close()
        self._sock.close()


class SerialTransport:
    """A serial port (pyserial), reopened after errors: the link to a Pixhawk TELEM port."""

    def __init__(self, device: str, baud: int, reconnect_period_s: float) -> None:
        import serial  # imported here: only deployments on a UART need pyserial loaded

        self._serial_mod = serial
        self._device = device
        self._baud = baud
        self._reconnect_period_s = reconnect_period_s
        self._port: Any = None
        self._lock = threading.Lock()
        self.description = f"serial://{device}:{baud}"
        self._open()

    def _open(self) -> None:
        try:
            self._port = self._serial_mod.Serial(
                self._device, self._baud, timeout=READ_TIMEOUT_S, write_timeout=0
            )
        except (OSError, self._serial_mod.SerialException) as exc:
            log.warning("serial link %s: cannot open (%s); retrying", self.description, exc)
            self._port = None

    def read(self, timeout_s: float) -> bytes:
        port = self._port
        if port is None:
            time.sleep(self._reconnect_period_s)  # reader thread only: nothing else waits on it
            self._open()
            return b""
        try:
            n = max(1, port.in_waiting)
            return bytes(port.read(min(n, READ_CHUNK_BYTES)))
        except (OSError, self._serial_mod.SerialException) as exc:
            log.warning("serial link %s: read failed (%s); reopening", self.description, exc)
            with contextlib.suppress(Exception):
                port.close()
            self._port = None
            return b""

    def write(self, data: bytes) -> None:
        port = self._port
        if port is None:
            return
        # A full buffer drops this frame; the reader notices a dead port and reopens it.
        with contextlib.suppress(OSError, self._serial_mod.SerialException):
            port.write(data)

    def close(self) -> None:
        if self._port is not None:
            self._port.close()
            self._port = None


def open_transport(url: str, reconnect_period_s: float) -> Transport:
    kind, where, num = parse_link_url(url)
    if kind == "serial":
        return SerialTransport(where, num, reconnect_period_s)
    return UdpTransport(kind, where, num)


@dataclass(frozen=True, slots=True)
class AutopilotStatus:
    """What the autopilot's heartbeat says."""

    timestamp_s: float
    armed: bool
    main_mode: int
    sub_mode: int
    system_status: int


@dataclass(frozen=True, slots=True)
class ImuReading:
    """PX4's accelerometer (HIGHRES_IMU): the specific force in the body frame, FRD [m/s^2]."""

    timestamp_s: float
    accel_frd_m_s2: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class LocalPosition:
    """PX4's own estimate (LOCAL_POSITION_NED)."""

    timestamp_s: float
    position_ned_m: tuple[float, float, float]
    velocity_ned_m_s: tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class EstimatorStatus:
    """PX4's ESTIMATOR_STATUS: EKF2's solution flags (ESTIMATOR_STATUS_FLAGS) and accuracies."""

    timestamp_s: float
    time_usec: int  # PX4's own time of the estimate
    flags: int
    pos_horiz_accuracy_m: float
    pos_vert_accuracy_m: float


@dataclass(frozen=True, slots=True)
class GpsOrigin:
    """PX4's GPS_GLOBAL_ORIGIN: the EKF has a global origin (from GNSS, or set by someone)."""

    timestamp_s: float
    latitude_deg: float
    longitude_deg: float
    altitude_m: float


def _drop_partial_frame(parser: mavlink.MAVLink) -> None:
    """Forget a partly received frame: what ``MAVLink.__init__`` sets (pymavlink has no public reset)."""
    parser.buf = bytearray()
    parser.buf_index = 0
    parser.expected_length = mavlink.HEADER_LEN_V1 + 2
    parser.have_prefix_error = False


@dataclass(slots=True)
class LinkStats:
    rx_bytes: int = 0
    rx_messages: int = 0
    rx_bad: int = 0
    tx_bytes: int = 0
    tx_messages: int = 0
    tx_refused_non_finite: int = 0
    timesync_answered: int = 0
    rx_foreign_system: int = 0  # frames from a system id other than the autopilot's: dropped
    rx_unsigned: int = 0  # signing on: frames without a signature (and not in accept_unsigned)
    rx_bad_signature: int = 0  # signing on: signed with another key, or altered
    rx_replayed: int = 0  # signing on: right key, timestamp not newer than the stream's last
    tx_unsignable: int = 0  # signing on: frames we could not sign (MAVLink 1, unknown id): not sent


class MavlinkLink:
    """Owns the transport, the pymavlink parser and encoder, and the MAVSDK instance on ``raw://``."""

    def __init__(
        self,
        params: LinkParams,
        bridge: ThreadBridge,
        clock: Callable[[], float] = time.monotonic,
        transport: Transport | None = None,
        use_mavsdk: bool = True,
    ) -> None:
        self.params = params
        self._bridge = bridge
        self._clock = clock
        self._transport = (
            transport if transport is not None else open_transport(params.url, params.reconnect_period_s)
        )
        self._write_lock = threading.Lock()
        self.signer: MavlinkSigner | None = None
        if params.signing.enabled:
            from pathlib import Path

            self.signer = MavlinkSigner(
                load_key(Path(params.signing.key_file)),
                params.signing.link_id,
                time.time(),  # the signing timestamp is wall-clock time, then only grows
                message_ids(params.signing.accept_unsigned, "link.signing.accept_unsigned"),
            )
        self._refusals_logged: set[str] = set()
        self._provisioning = False  # until the autopilot signs with our key: adopt its unsigned frames
        self.autopilot_signs = False  # a frame of the autopilot's, signed with our key, was accepted
        self._parser = mavlink.MAVLink(None)
        self._parser.robust_parsing = True
        self.encoder = Encoder(
            params.system_id, params.app_component_id, params.target_system_id, params.target_component_id
        )
        self.stats = LinkStats()
        self.status: Topic[AutopilotStatus] = Topic("autopilot_status")
        self.local_position: Topic[LocalPosition] = Topic("local_position")
        self.attitude: Topic[BodyAttitude] = Topic("autopilot_attitude")
        self.imu: Topic[ImuReading] = Topic("autopilot_imu")
        self.estimator_status: Topic[EstimatorStatus] = Topic("estimator_status")
        self.gps_origin: Topic[GpsOrigin] = Topic("gps_origin")
        self.reports = ReportLog()
        self._handlers: dict[str, list[Callable[[Any], None]]] = {}
        self._ack_waiters: dict[int, list[asyncio.Future[int]]] = {}
        self._param_waiters: dict[str, list[asyncio.Future[tuple[float, int]]]] = {}
        self._threads: list[ReaderThread] = []
        self._gcs: UdpTransport | None = None
        self._mavsdk: Any = None
        self._mavsdk_system: Any = None
        self._use_mavsdk = use_mavsdk
        self._boot_s = clock()
        self._was_connected = False
        self.on_connection_change: Callable[[bool], None] | None = None

    # ---------------------------------------------------------------- lifecycle
    def start(self) -> None:
        if self._use_mavsdk:
            self._start_mavsdk()
        if self.params.gcs_forward_url:
            kind, host, port = parse_link_url(self.params.gcs_forward_url)
            if kind != "udpout":
                raise ConfigError(f"link.gcs_forward_url {self.params.gcs_forward_url!r}: must be udpout://")
            self._gcs = UdpTransport("udpout", host, port)
            self._threads.append(ReaderThread("mavlink-gcs-rx", self._gcs_reader))
        self._threads.append(ReaderThread("mavlink-rx", self._reader))
        for t in self._threads:
            t.start()

    def close(self) -> None:
        for t in self._threads:
            t.stop_event.set()
        for t in self._threads:
            t.stop(THREAD_JOIN_TIMEOUT_S)
        if self._mavsdk is not None:
            self._mavsdk.destroy()
            self._mavsdk = None
        self._transport.close()
        if self._gcs is not None:
            self._gcs.close()

    def _start_mavsdk(self) -> None:
        from mavsdk.mavsdk import Configuration, Mavsdk

        config = Configuration.create_manual(self.params.system_id, self.params.mavsdk_component_id, True)
        self._mavsdk = Mavsdk(config)
        # Subscribe before adding the connection, or MAVSDK's first bytes are lost (PX4_FACTS).
        self._mavsdk.subscribe_raw_bytes_to_be_sent(self._write)
        self._mavsdk.add_any_connection("raw://")

    async def autopilot_system(self, timeout_s: float) -> Any:
        """MAVSDK's asyncio System of the autopilot, or None on timeout (discovery runs in MAVSDK)."""
        if self._mavsdk is None:
            return None
        if self._mavsdk_system is None:
            from mavsdk.asyncio.system import System as AsyncSystem

            loop = asyncio.get_running_loop()
            fut: asyncio.Future[Any] = loop.create_future()

            def on_result(raw: Any) -> None:
                self._bridge.post(lambda: None if fut.done() else fut.set_result(raw))

            handle = self._mavsdk.first_autopilot_async(timeout_s, on_result)
            try:
                with foreign_job(loop):
                    raw = await fut
            finally:
                self._mavsdk.cancel_first_autopilot(handle)
            if raw is None:
                return None
            self._mavsdk_system = AsyncSystem(raw)
        return self._mavsdk_system

    # ---------------------------------------------------------------- threads
    def _reader(self, stop: threading.Event) -> None:
        while not stop.is_set():
            data = self._transport.read(READ_TIMEOUT_S)
            if not data:
                continue
            sender = getattr(self._transport, "last_sender", None)
            self._bridge.post(self._on_bytes, data, sender, channel=Channel.MAVLINK)
            self._bridge.consumed(Channel.MAVLINK, 1)

    def _gcs_reader(self, stop: threading.Event) -> None:
        assert self._gcs is not None
        while not stop.is_set():
            data = self._gcs.read(READ_TIMEOUT_S)
            if data:
                self._write_raw(data)  # as the ground station signed it (or not: then PX4 refuses it)

    def _write(self, data: bytes) -> None:
        """Everything the app and MAVSDK send: signed first when signing is on."""
        if self.signer is not None:
            before = self.signer.unsignable
            data = self.signer.sign_frames(data)
            self.stats.tx_unsignable += self.signer.unsignable - before
            if not data:
                return
        self._write_raw(data)

    def _write_raw(self, data: bytes) -> None:
        with self._write_lock:
            self._transport.write(data)

    # ---------------------------------------------------------------- loop side
    def now_s(self) -> float:
        return self._clock()

    def time_boot_ms(self) -> int:
        return int((self._clock() - self._boot_s) * 1e3)

    def send(self, data: bytes) -> None:
        self.stats.tx_bytes += len(data)
        self.stats.tx_messages += 1
        self._write(data)

    def send_built(self, build: Callable[[], bytes], what: str) -> bool:
        """Encode and send; a NonFiniteError drops the message (counted, logged) and returns False."""
        try:
            data = build()
        except NonFiniteError as exc:
            self.stats.tx_refused_non_finite += 1
            if self.stats.tx_refused_non_finite <= 5 or self.stats.tx_refused_non_finite % 100 == 0:
                log.error("%s not sent (%d so far): %s", what, self.stats.tx_refused_non_finite, exc)
            return False
        self.send(data)
        return True

    def on_message(self, msg_type: str, handler: Callable[[Any], None]) -> None:
        self._handlers.setdefault(msg_type, []).append(handler)

    def _on_bytes(self, data: bytes, sender: tuple[str, int] | None = None) -> None:
        self.stats.rx_bytes += len(data)
        if getattr(self._transport, "frames_align_with_reads", False):
            _drop_partial_frame(self._parser)
        try:
            messages = self._parser.parse_buffer(data) or []
        except Exception as exc:  # pymavlink raises bare MAVError on some corrupt inputs even when robust
            self.stats.rx_bad += 1
            log.debug("unparseable MAVLink bytes: %s", exc)
            return
        accepted: list[tuple[str, Any]] = []
        to_gcs = bytearray()
        to_mavsdk = bytearray()
        for msg in messages:
            msg_type = msg.get_type()
            if msg_type == "BAD_DATA":
                self.stats.rx_bad += 1
                continue
            frame = bytes(msg.get_msgbuf())
            sys_id, comp_id = frame_sender(frame)
            from_autopilot = (sys_id, comp_id) == (
                self.params.target_system_id,
                self.params.target_component_id,
            )
            if self._provisioning and from_autopilot and sender is not None:
                self._adopt(sender)  # the autopilot does not sign yet: answer it all the same
            if self.signer is not None and not self._signature_ok(frame, msg_type):
                continue
            to_gcs += frame
            if sys_id != self.params.target_system_id:
                self.stats.rx_foreign_system += 1
                self._log_refusal_once("foreign_system", f"{msg_type} from system {sys_id}")
                continue
            self.stats.rx_messages += 1
            if from_autopilot:
                if sender is not None:
                    self._adopt(sender)
                if self.signer is not None and is_signed(frame):
                    self.autopilot_signs = True
            to_mavsdk += frame
            accepted.append((msg_type, msg))
        if self._gcs is not None and to_gcs:
            self._gcs.write(bytes(to_gcs))
        if self._mavsdk is not None and to_mavsdk:
            self._mavsdk.pass_received_raw_bytes(bytes(to_mavsdk))
        for msg_type, msg in accepted:
            self._dispatch(msg_type, msg)

    def _adopt(self, sender: tuple[str, int]) -> None:
        adopt = getattr(self._transport, "adopt_remote", None)
        if adopt is not None:
            adopt(sender)

    def _signature_ok(self, frame: bytes, msg_type: str) -> bool:
        """Signing on: the frame carries our key's signature and a new timestamp; counted if not."""
        assert self.signer is not None
        verdict = self.signer.verify(frame)
        if verdict is Verdict.ACCEPTED:
            return True
        if verdict is Verdict.UNSIGNED:
            self.stats.rx_unsigned += 1
        elif verdict is Verdict.BAD_SIGNATURE:
            self.stats.rx_bad_signature += 1
        else:
            self.stats.rx_replayed += 1
        sys_id, comp_id = frame_sender(frame)
        self._log_refusal_once(verdict.value, f"{msg_type} from {sys_id}/{comp_id}")
        return False

    def _log_refusal_once(self, kind: str, example: str) -> None:
        """One warning per kind of refused frame (the counters in ``stats`` keep the totals)."""
        if kind not in self._refusals_logged:
            self._refusals_logged.add(kind)
            log.warning("MAVLink refused (%s), first: %s; further ones are only counted", kind, example)

    def _dispatch(self, msg_type: str, msg: Any) -> None:
        now = self._clock()
        from_autopilot = (
            msg.get_srcSystem() == self.params.target_system_id
            and msg.get_srcComponent() == self.params.target_component_id
        )
        if msg_type == "HEARTBEAT" and from_autopilot:
            custom = int(msg.custom_mode)
            self.status.publish(
                AutopilotStatus(
                    now,
                    bool(msg.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED),
                    (custom >> 16) & 0xFF,
                    (custom >> 24) & 0xFF,
                    int(msg.system_status),
                ),
                now,
            )
        elif msg_type == "TIMESYNC" and from_autopilot:
            if msg.tc1 == 0 and self.params.answer_timesync:
                self.send(self.encoder.timesync(round(self._clock() * 1e9), msg.ts1))
                self.stats.timesync_answered += 1
        elif msg_type == "COMMAND_ACK" and from_autopilot:
            for fut in self._ack_waiters.pop(int(msg.command), []):
                if not fut.done():
                    fut.set_result(int(msg.result))
        elif msg_type == "PARAM_VALUE" and from_autopilot:
            name = msg.param_id.rstrip("\0") if isinstance(msg.param_id, str) else msg.param_id
            for pfut in self._param_waiters.pop(name, []):
                if not pfut.done():
                    pfut.set_result((param_value_from_wire(msg.param_value, msg.param_type), msg.param_type))
        elif msg_type == "LOCAL_POSITION_NED" and from_autopilot:
            self.local_position.publish(
                LocalPosition(now, (msg.x, msg.y, msg.z), (msg.vx, msg.vy, msg.vz)), now
            )
        elif msg_type == "ATTITUDE_QUATERNION" and from_autopilot:
            self.attitude.publish(
                BodyAttitude(
                    now, (msg.q1, msg.q2, msg.q3, msg.q4), (msg.rollspeed, msg.pitchspeed, msg.yawspeed)
                ),
                now,
            )
        elif msg_type == "HIGHRES_IMU" and from_autopilot:
            self.imu.publish(ImuReading(now, (msg.xacc, msg.yacc, msg.zacc)), now)
        elif msg_type == "ESTIMATOR_STATUS" and from_autopilot:
            self.estimator_status.publish(
                EstimatorStatus(
                    now, int(msg.time_usec), int(msg.flags), msg.pos_horiz_accuracy, msg.pos_vert_accuracy
                ),
                now,
            )
        elif msg_type == "GPS_GLOBAL_ORIGIN" and from_autopilot:
            self.gps_origin.publish(
                GpsOrigin(now, msg.latitude * 1e-7, msg.longitude * 1e-7, msg.altitude * 1e-3), now
            )
        elif msg_type == "STATUSTEXT" and from_autopilot:
            text = msg.text if isinstance(msg.text, str) else bytes(msg.text).decode(errors="replace")
            report = self.reports.add_statustext(
                int(msg.severity), text, int(getattr(msg, "id", 0)), int(getattr(msg, "chunk_seq", 0)), now
            )
            if report is not None:
                _log_report(report.level, report.text)
        elif msg_type == EVENT_MSG_TYPE:
            # pymavlink fills no header for a message it does not know: the sender is in the raw frame.
            frame = bytes(msg.get_msgbuf())
            event = decode_event(frame) if self._from_autopilot_frame(frame) else None
            if event is not None:
                report = self.reports.add_event(event, now)
                if report is not None:
                    _log_report(report.level, report.text)
        for handler in self._handlers.get(msg_type, ()):
            handler(msg)

    def _from_autopilot_frame(self, frame: bytes) -> bool:
        """A raw MAVLink 2 frame's sender (system, component at bytes 5 and 6) is the autopilot."""
        return (
            len(frame) > MAVLINK_V2_SENDER_COMPONENT_BYTE
            and frame[MAVLINK_V2_SENDER_COMPONENT_BYTE - 1] == self.params.target_system_id
            and frame[MAVLINK_V2_SENDER_COMPONENT_BYTE] == self.params.target_component_id
        )

    # ---------------------------------------------------------------- health
    def connected(self, now_s: float) -> bool:
        return self.status.age_s(now_s) <= self.params.heartbeat_timeout_s

    def check_connection(self, now_s: float) -> bool:
        """Edge-detect link loss and return; called by the supervisor at ~10 Hz."""
        up = self.connected(now_s)
        if up != self._was_connected:
            self._was_connected = up
            if up:
                log.info("autopilot link up (%s)", self._transport.description)
            else:
                log.warning("autopilot link lost: no heartbeat for %.1f s", self.params.heartbeat_timeout_s)
            if self.on_connection_change is not None:
                self.on_connection_change(up)
        return up

    def send_heartbeat(self) -> None:
        self.send(self.encoder.heartbeat())

    # ---------------------------------------------------------------- signing
    async def provision_signing(self, timeout_s: float | None = None) -> None:
        """Give the autopilot our key with SETUP_SIGNING (id 256) and wait until it signs with it.

        PX4 (mavlink_sign_control.cpp) takes a first key unsigned on any link, a new key only signed with
        its current one (we sign everything, so re-sending our own key is harmless), never while armed;
        it keeps the key and timestamp in ``mavlink/mavlink-signing-key.bin`` and sends no ack: the proof
        is its next frame, signed with our key. CommandError if armed or if that never comes.
        """
        signer = self.signer
        if signer is None:
            raise CommandError("SETUP_SIGNING: link.signing.enabled is false")
        status = self.status.latest
        if status is not None and status.value.armed:
            raise CommandError("SETUP_SIGNING: the autopilot is armed (PX4 refuses key changes in flight)")
        timeout = self.params.signing.provision_timeout_s if timeout_s is None else timeout_s
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout
        self.autopilot_signs = False
        self._provisioning = True
        try:
            while loop.time() < deadline:
                self.send(self.encoder.setup_signing(signer.key, signer.timestamp))
                resend_at = loop.time() + SETUP_SIGNING_RESEND_S
                while loop.time() < min(resend_at, deadline):
                    if self.autopilot_signs:
                        log.info("autopilot signs with our key (link id %d)", signer.link_id)
                        return
                    await asyncio.sleep(0.02)
        finally:
            self._provisioning = False
        raise CommandError(
            f"SETUP_SIGNING: no frame signed with our key from the autopilot within {timeout:.1f} s"
        )

    # ---------------------------------------------------------------- commands and parameters
    async def command(self, command: int, params: list[float], timeout_s: float | None = None) -> int:
        """COMMAND_LONG from the app's component, resent like MAVSDK; returns MAV_RESULT or raises."""
        timeout = self.params.command_timeout_s if timeout_s is None else timeout_s
        attempts = 4
        loop = asyncio.get_running_loop()
        for _ in range(attempts):
            fut: asyncio.Future[int] = loop.create_future()
            self._ack_waiters.setdefault(command, []).append(fut)
            self.send(self.encoder.command_long(command, params))
            try:
                result = await asyncio.wait_for(fut, timeout / attempts)
            except TimeoutError:
                continue
            if result == mavlink.MAV_RESULT_IN_PROGRESS:
                continue
            return result
        raise CommandError(f"command {command}: no COMMAND_ACK within {timeout:.1f} s")

    async def request_message_rate(self, message_id: int, rate_hz: float) -> None:
        """MAV_CMD_SET_MESSAGE_INTERVAL (best effort: a refusal is logged, not fatal)."""
        try:
            result = await self.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, [message_id, 1e6 / rate_hz])
        except CommandError as exc:
            log.warning("message %d at %.0f Hz: %s", message_id, rate_hz, exc)
            return
        if result != mavlink.MAV_RESULT_ACCEPTED:
            log.warning("message %d at %.0f Hz refused (MAV_RESULT %d)", message_id, rate_hz, result)

    async def request_message(self, message_id: int) -> int:
        """MAV_CMD_REQUEST_MESSAGE: the MAV_RESULT (PX4 answers DENIED when it has nothing to send)."""
        return await self.command(mavlink.MAV_CMD_REQUEST_MESSAGE, [message_id])

    async def set_mode(self, main_mode: int, sub_mode: int = 0) -> None:
        result = await self.request_mode(main_mode, sub_mode)
        if result != mavlink.MAV_RESULT_ACCEPTED:
            raise CommandError(f"mode change to {main_mode}/{sub_mode} refused ({mav_result_name(result)})")

    async def request_mode(self, main_mode: int, sub_mode: int = 0) -> int:
        """MAV_CMD_DO_SET_MODE (PX4 custom mode); the MAV_RESULT. CommandError without an ack."""
        status = self.status.latest
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if status is not None and status.value.armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return await self.command(mavlink.MAV_CMD_DO_SET_MODE, [base, main_mode, sub_mode])

    async def get_param(self, name: str, timeout_s: float | None = None) -> tuple[float, int]:
        timeout = self.params.command_timeout_s if timeout_s is None else timeout_s
        loop = asyncio.get_running_loop()
        for _ in range(3):
            fut: asyncio.Future[tuple[float, int]] = loop.create_future()
            self._param_waiters.setdefault(name, []).append(fut)
            self.send(self.encoder.param_request_read(name))
            try:
                return await asyncio.wait_for(fut, timeout / 3)
            except TimeoutError:
                continue
        raise CommandError(f"parameter {name}: no PARAM_VALUE within {timeout:.1f} s")

    async def set_param(
        self, name: str, value: float, param_type: int, timeout_s: float | None = None
    ) -> None:
        """PARAM_SET and wait for the echo with the same value (as MAVSDK does); raises CommandError."""
        timeout = self.params.command_timeout_s if timeout_s is None else timeout_s
        loop = asyncio.get_running_loop()
        last: tuple[float, int] | None = None
        for _ in range(3):
            fut: asyncio.Future[tuple[float, int]] = loop.create_future()
            self._param_waiters.setdefault(name, []).append(fut)
            self.send(self.encoder.param_set(name, value, param_type))
            try:
                last = await asyncio.wait_for(fut, timeout / 3)
            except TimeoutError:
                continue
            echoed, echoed_type = last
            if echoed_type == param_type and _same_value(echoed, value, param_type):
                return
        if last is None:
            raise CommandError(f"parameter {name}: no PARAM_VALUE echo within {timeout:.1f} s")
        raise CommandError(f"parameter {name}: set to {value!r} but the autopilot echoed {last[0]!r}")


def _log_report(level: int, text: str) -> None:
    if level <= MAV_SEVERITY_ERROR:
        log.error("autopilot: %s", text)
    elif level == MAV_SEVERITY_WARNING:
        log.warning("autopilot: %s", text)
    else:
        log.info("autopilot: %s", text)


def _same_value(a: float, b: float, param_type: int) -> bool:
    if param_type == mavlink.MAV_PARAM_TYPE_INT32:
        return int(a) == int(b)
    # REAL32 on the wire: compare at float32 precision.
    import struct

    return bool(struct.pack("<f", a) == struct.pack("<f", b))
