"""OptiTrack Motive over NatNet: the ``natnet`` client library driven from one named thread.

``NatNetMocapSource`` owns a ``natnet.NatNetClient`` and calls its ``update_sync`` from the thread
"natnet-mocap" whenever one of the client's sockets is readable (or every ``poll_interval_s``, which
also paces the unicast keep-alives the library sends). It does not use the library's ``run_async``:
those threads die on the first malformed datagram, whereas here a parse error is counted, logged
and the next datagram is read.

On connect it requests the model definitions and, if configured by name, resolves the rigid body's
streaming id from them (re-requesting until found). Each data frame with that body becomes one
``topics.MocapPose``: position and attitude converted once to NED / FRD (frames/optitrack.py), the
receive time from the injected clock, Motive's own latency (transmit minus mid-exposure stamps over
``motive_clock_hz``) and its tracking-valid flag. An untracked body is published with
``tracking_valid`` false and NaN pose so nobody can fly on it. Frames whose number does not increase
(duplicates, reordering) are dropped. The client reconnects (NAT_CONNECT again) when a stray
datagram changes the protocol version the library parses with, and when no pose came for
``reconnect_after_stale_s`` (a restarted Motive may have forgotten its unicast clients).

Two guards sit between the network and the library (``_GuardedNatNetClient``, a subclass that replaces
only the library's socket factory and its message entry point):

* **Source address**: both sockets drop every datagram whose sender is not ``server_address`` before the
  library sees it (counted ``foreign_datagrams``), so a host on the mocap network can neither feed poses
  nor switch the parser's protocol version with a fake NAT_SERVERINFO. Multicast frames come from
  Motive's own address too, so the rule holds in both transmission types.
* **Bounded parsing**: natnet 0.3.0 reads a float array of a count taken from the datagram by building
  a ``struct`` format of that many characters (a count of 2^32 from a force plate costs gigabytes and
  minutes), and reads strings past the end of the datagram without error (a marker count of 2^32 spins
  for hours). The guarded buffer refuses both at the end of the datagram (a ``ValueError``, counted
  ``parse_errors`` like any malformed datagram), found by tools/fuzz.py.
"""

from __future__ import annotations

import logging
import math
import select
import socket
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from natnet import NatNetClient
from natnet.packet_buffer import PacketBuffer

from squeeze_onboard.drivers.base import ChannelMonitor, Clock, ConsumedCallback, PoseCallback, SourceHealth
from squeeze_onboard.drivers.params import MocapParams
from squeeze_onboard.frames.optitrack import motive_position_to_ned, motive_quat_xyzw_to_ned_wxyz
from squeeze_onboard.topics import MocapPose

log = logging.getLogger(__name__)

_JOIN_TIMEOUT_S = 5.0
_LOG_EVERY_N_ERRORS = 100  # after the first few, log one parse error in this many
_FIRST_ERRORS_LOGGED = 3
_REORDER_WINDOW_FRAMES = 1000  # a step back larger than this (8 s at 120 Hz) is a restart, not a reorder
_NAN3 = (math.nan, math.nan, math.nan)
_NAN4 = (math.nan, math.nan, math.nan, math.nan)


class NatNetMocapSource:
    """``MocapSource`` over NatNet (see module doc)."""

    def __init__(self, params: MocapParams, *, clock: Clock = time.monotonic) -> None:
        self._p = params
        self._clock = clock
        self._monitor = ChannelMonitor(
            1, stale_timeout_s=params.stale_timeout_s, rate_window_s=params.rate_window_s,
            rate_min_hz=params.expected_rate_min_hz, rate_max_hz=params.expected_rate_max_hz,
        )
        self._lock = threading.Lock()
        self._counts: dict[str, int] = dict.fromkeys(
            ("connects", "connect_failures", "frames_received", "parse_errors", "body_missing",
             "untracked", "invalid_pose", "out_of_order", "protocol_changes", "callback_errors",
             "modeldef_requests", "stale_events", "stale_reconnects", "frame_number_resets",
             "foreign_datagrams"), 0)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._on_pose: PoseCallback | None = None
        self._on_consumed: ConsumedCallback | None = None
        self._connected = False
        self._body_id: int | None = params.rigid_body_id if params.rigid_body_id >= 0 else None
        self._last_frame_number: int | None = None
        self._stale_reported = False

    # -- lifecycle --------------------------------------------------------------------------------
    def start(self, on_pose: PoseCallback, on_consumed: ConsumedCallback | None = None) -> None:
        """Publish poses through ``on_pose``; ``on_consumed(n)`` after each batch of n datagrams read."""
        if self._thread is not None:
            raise RuntimeError("NatNetMocapSource already started")
        self._on_pose = on_pose
        self._on_consumed = on_consumed
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="natnet-mocap", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(_JOIN_TIMEOUT_S)
            if self._thread.is_alive():
                log.error("natnet-mocap thread did not stop within %.1f s", _JOIN_TIMEOUT_S)
            self._thread = None
        self._on_pose = None

    @property
    def rigid_body_id(self) -> int | None:
        """The streaming id in use (None until resolved from the model definitions)."""
        return self._body_id

    def health(self, now_s: float | None = None) -> SourceHealth:
        now = self._clock() if now_s is None else now_s
        ages, rates, stale, rate_ok, samples = self._monitor.snapshot(now)
        with self._lock:
            counts = tuple(sorted(self._counts.items()))
        return SourceHealth(
            timestamp_s=now, connected=self._connected, channels_age_s=ages, channels_rate_hz=rates,
            channels_stale=stale, rate_ok=rate_ok, samples_published=samples, counters=counts,
        )

    def _count(self, name: str, n: int = 1) -> int:
        with self._lock:
            self._counts[name] += n
            return self._counts[name]

    # -- the client thread ------------------------------------------------------------------------
    def _make_client(self) -> NatNetClient:
        p = self._p
        client = _GuardedNatNetClient(
            server_ip_address=p.server_address, local_ip_address=p.local_address,
            multicast_address=p.multicast_address, command_port=p.command_port,
            data_port=p.data_port, use_multicast=p.multicast,
            on_foreign=self._on_foreign_datagram,
        )
        client.on_data_frame_received_event.handlers.append(self._on_frame)
        client.on_data_description_received_event.handlers.append(self._on_descriptions)
        return client

    def _run(self) -> None:
        while not self._stop.is_set():
            client = self._make_client()
            try:
                client.connect(timeout=self._p.connect_timeout_s)
            except Exception as exc:  # TimeoutError, socket errors, natnet's own errors
                self._count("connect_failures")
                log.warning("NatNet server %s:%d did not answer (%s); retrying",
                            self._p.server_address, self._p.command_port, type(exc).__name__)
                client.shutdown()
                self._stop.wait(self._p.reconnect_backoff_s)
                continue
            self._count("connects")
            self._connected = True
            # a restarted Motive may renumber frames and bodies: learn both again
            self._last_frame_number = None
            if self._p.rigid_body_id < 0:
                self._body_id = None
            version = client.protocol_version
            log.info("NatNet connected: %s, NatNet %s", client.server_info, version)
            try:
                self._serve(client, version)
            finally:
                self._connected = False
                client.shutdown()

    def _serve(self, client: NatNetClient, version: Any) -> None:
        sockets = _client_sockets(client)
        last_request = -math.inf
        last_received = sum(getattr(sock, "received", 0) for sock in sockets)
        connected_at = self._clock()
        while not self._stop.is_set():
            now = self._clock()
            if self._body_id is None and now - last_request >= self._p.modeldef_retry_s:
                last_request = now
                self._count("modeldef_requests")
                try:
                    client.request_modeldef()
                except OSError as exc:
                    log.warning("NatNet model definition request failed: %s", exc)
            if sockets:
                try:
                    select.select(sockets, [], [], self._p.poll_interval_s)
                except (OSError, ValueError):
                    return  # a socket closed under us: reconnect
            else:
                self._stop.wait(self._p.poll_interval_s)
            try:
                client.update_sync()
            except Exception as exc:  # a malformed datagram: the library raises whatever it hit
                n = self._count("parse_errors")
                if n <= _FIRST_ERRORS_LOGGED or n % _LOG_EVERY_N_ERRORS == 0:
                    log.warning("NatNet datagram rejected (%s: %s); %d so far", type(exc).__name__, exc, n)
            received = sum(getattr(sock, "received", 0) for sock in sockets)
            if received != last_received and self._on_consumed is not None:
                self._on_consumed(received - last_received)
            last_received = received
            if client.protocol_version is None or client.protocol_version != version:
                self._count("protocol_changes")
                log.warning("NatNet protocol version changed to %s by a stray packet; reconnecting",
                            client.protocol_version)
                return
            if self._check_stale(connected_at):
                self._count("stale_reconnects")
                log.warning("NatNet: no pose for %.1f s; reconnecting", self._p.reconnect_after_stale_s)
                return

    def _check_stale(self, connected_at: float) -> bool:
        """Log the stream going stale (once per episode); True when it is time to reconnect."""
        now = self._clock()
        age = self._monitor.age(0, now)
        stale = age > self._p.stale_timeout_s
        if stale and self._monitor.samples and not self._stale_reported:
            self._count("stale_events")
            log.warning("NatNet stream stale: no pose for more than %.3f s", self._p.stale_timeout_s)
        self._stale_reported = stale
        silent_for = min(age, now - connected_at)
        return silent_for > self._p.reconnect_after_stale_s

    def _on_foreign_datagram(self, addr: tuple[str, int]) -> None:
        n = self._count("foreign_datagrams")
        if n <= _FIRST_ERRORS_LOGGED or n % _LOG_EVERY_N_ERRORS == 0:
            log.warning("NatNet datagram from %s:%d dropped: only %s is the server; %d so far",
                        addr[0], addr[1], self._p.server_address, n)

    # -- library callbacks (run in this thread, inside update_sync) --------------------------------
    def _on_descriptions(self, descriptions: Any) -> None:
        if self._body_id is not None:
            return
        for body in getattr(descriptions, "rigid_bodies", ()):
            if body.name == self._p.rigid_body_name:
                self._body_id = int(body.id_num)
                log.info("NatNet rigid body %r has id %d", body.name, self._body_id)
                return
        names = [b.name for b in getattr(descriptions, "rigid_bodies", ())]
        log.warning("NatNet: no rigid body named %r among %s", self._p.rigid_body_name, names)

    def _on_frame(self, frame: Any) -> None:
        now = self._clock()
        self._count("frames_received")
        if self._body_id is None:
            return
        body = next((b for b in frame.rigid_bodies if b.id_num == self._body_id), None)
        if body is None:
            self._count("body_missing")
            return
        frame_number = int(frame.prefix.frame_number)
        last = self._last_frame_number
        if last is not None and frame_number <= last:
            if last - frame_number <= _REORDER_WINDOW_FRAMES:
                self._count("out_of_order")
                return
            self._count("frame_number_resets")  # Motive restarted or its timeline was rewound
        self._last_frame_number = frame_number
        pose = self._to_pose(now, frame_number, body, frame.suffix)
        self._monitor.record(0, now)
        callback = self._on_pose
        if callback is None:
            return
        try:
            callback(pose)
        except Exception:  # a consumer bug must not kill the reader
            self._count("callback_errors")
            log.exception("mocap pose callback raised")

    def _to_pose(self, now: float, frame_number: int, body: Any, suffix: Any) -> MocapPose:
        latency = math.nan
        exposure = getattr(suffix, "stamp_camera_mid_exposure", None)
        transmit = getattr(suffix, "stamp_transmit", None)
        if exposure is not None and transmit is not None and transmit >= exposure:
            latency = (transmit - exposure) / self._p.motive_clock_hz
        valid = body.tracking_valid is not False  # None: a protocol before 2.6 has no flag
        position: tuple[float, float, float] = _NAN3
        quat: tuple[float, float, float, float] = _NAN4
        if not valid:
            self._count("untracked")
        else:
            try:
                pos = motive_position_to_ned(np.asarray(body.pos, dtype=float))
                q = motive_quat_xyzw_to_ned_wxyz(np.asarray(body.rot, dtype=float))
                if not (np.all(np.isfinite(pos)) and np.all(np.isfinite(q))):
                    raise ValueError("non-finite pose")
                position = (float(pos[0]), float(pos[1]), float(pos[2]))
                quat = (float(q[0]), float(q[1]), float(q[2]), float(q[3]))
            except ValueError:
                self._count("invalid_pose")
                valid = False
        return MocapPose(
            timestamp_s=now, frame_number=frame_number, capture_latency_s=latency,
            position_ned_m=position, quat_ned_frd_wxyz=quat, tracking_valid=valid,
            rigid_body_id=int(body.id_num),
        )


def _client_sockets(client: NatNetClient) -> list[socket.socket]:
    """The client's sockets, to wait on them instead of spinning (natnet 0.3.0 keeps them private;
    without them we fall back to polling every ``poll_interval_s``)."""
    found = []
    for name in ("_NatNetClient__data_socket", "_NatNetClient__command_socket"):
        sock = getattr(client, name, None)
        if isinstance(sock, socket.socket):
            found.append(sock)
    return found


class _BoundedPacketBuffer(PacketBuffer):
    """natnet's PacketBuffer, refusing reads past the end of the datagram before they cost anything."""

    def _remaining(self) -> int:
        return len(self.data) - self.pointer

    def read_string(self, max_length: int | None = None, static_length: bool = False) -> str:
        if self._remaining() <= 0:
            raise ValueError("NatNet string read past the end of the datagram")
        return str(super().read_string(max_length, static_length))

    def read_float32_array(self, count: int) -> tuple[float, ...]:
        if count < 0 or 4 * count > self._remaining():
            raise ValueError(f"NatNet array of {count} floats does not fit the {self._remaining()} "
                             "bytes left in the datagram")
        return tuple(super().read_float32_array(count))


class _SourceFilteredSocket(socket.socket):
    """A UDP socket whose ``recvfrom`` (the only call the library reads with) drops other senders."""

    def __init__(self, allowed_host: str, on_foreign: Callable[[tuple[str, int]], None]) -> None:
        super().__init__(socket.AF_INET, socket.SOCK_DGRAM, socket.IPPROTO_UDP)
        self._allowed_host = allowed_host
        self._on_foreign = on_foreign
        self.received = 0  # datagrams from the server (read by the one reader thread)

    def recvfrom(self, bufsize: int, flags: int = 0) -> tuple[bytes, Any]:
        while True:  # raises BlockingIOError once the queue is empty, as the library expects
            data, addr = super().recvfrom(bufsize, flags)
            if addr[0] == self._allowed_host:
                self.received += 1
                return data, addr
            self._on_foreign((str(addr[0]), int(addr[1])))


class _GuardedNatNetClient(NatNetClient):
    """``NatNetClient`` with the source-address filter and the bounded buffer (see the module doc).

    natnet 0.3.0 keeps its socket factory and message entry point private (name-mangled); the two
    overrides below have the mangled names, so the library's own calls reach them.
    """

    def __init__(self, *, on_foreign: Callable[[tuple[str, int]], None], **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self._allowed_host = _resolve(kwargs.get("server_ip_address", "127.0.0.1"))
        self._on_foreign = on_foreign

    def _NatNetClient__create_socket(self, addr: str = "", port: int = 0) -> socket.socket:  # noqa: N802
        sock = _SourceFilteredSocket(self._allowed_host, self._on_foreign)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)  # as the library: several clients
        try:
            sock.bind((addr, port))
        except OSError:
            sock.close()
            raise
        sock.settimeout(0.0)
        return sock

    def _NatNetClient__process_message(self, buffer: PacketBuffer) -> None:  # noqa: N802
        bounded = _BoundedPacketBuffer(bytes(buffer.data))
        NatNetClient._NatNetClient__process_message(self, bounded)


def _resolve(host: str) -> str:
    """The dotted address datagrams from ``host`` carry (the config normally gives the address)."""
    try:
        return socket.gethostbyname(host)
    except OSError:
        return host
