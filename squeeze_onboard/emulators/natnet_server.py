"""An OptiTrack Motive NatNet server on loopback: the mocap the onboard app sees in simulation.

It speaks NatNet bitstream 3.1 (Motive 2.1 to 2.3; newer Motive can be told to stream 3.1), the
layout that the ``natnet`` 0.3.0 client library and the NatNet SDK's PacketClient parse
(docs/NATNET.md gives the byte layout):

- command port: NAT_CONNECT -> NAT_SERVERINFO ("Motive", server 2.3, NatNet 3.1, clock frequency,
  data port, multicast flag and group); NAT_REQUEST_MODELDEF -> NAT_MODELDEF (one marker set and one
  rigid body description: name, id, parent -1, marker offsets); NAT_REQUEST_FRAMEOFDATA -> the latest
  frame; NAT_REQUEST (string command) -> NAT_RESPONSE int32 0; NAT_KEEPALIVE keeps a unicast client;
  NAT_DISCONNECT drops it; any other id -> NAT_UNRECOGNIZED_REQUEST.
- data: NAT_FRAMEOFDATA at ``rate_hz``, to the multicast group:data_port, or (unicast) to the address
  each client's commands come from: in unicast the natnet client binds its data socket to an
  ephemeral port it tells nobody, so its command socket is the only place it can receive frames.

Frames carry the rigid body pose in Motive's Y-up frame (frames/optitrack.py), tracking-valid flag,
mean marker error, and the suffix's timestamp and high-resolution stamps (mid-exposure, data
received, transmit) from which a client computes Motive's latency. Noise, latency, dropouts,
outages and occlusion are configurable and seeded (emulators/params.py).

Non-blocking throughout: ``tick(sim_time_s, state)`` samples and sends what is due; ``poll()``
answers commands. Neither ever waits on the network.
"""

from __future__ import annotations

import contextlib
import math
import socket
import struct
import time
from collections import deque
from dataclasses import dataclass
from types import TracebackType

import numpy as np

from squeeze_onboard.emulators.params import NatNetEmulationParams, in_windows
from squeeze_onboard.frames.optitrack import ned_position_to_motive, ned_wxyz_to_motive_quat_xyzw
from squeeze_onboard.model.geometry import mass_properties
from squeeze_onboard.model.params import VehicleParams
from squeeze_onboard.model.rotations import quat_multiply, quat_normalize, quat_to_rotation
from squeeze_onboard.sim.state import SimState

# NatNet message ids (NatNetTypes.h)
NAT_CONNECT = 0
NAT_SERVERINFO = 1
NAT_REQUEST = 2
NAT_RESPONSE = 3
NAT_REQUEST_MODELDEF = 4
NAT_MODELDEF = 5
NAT_REQUEST_FRAMEOFDATA = 6
NAT_FRAMEOFDATA = 7
NAT_MESSAGESTRING = 8
NAT_DISCONNECT = 9
NAT_KEEPALIVE = 10
NAT_UNRECOGNIZED_REQUEST = 100

NATNET_VERSION = (3, 1, 0, 0)
SERVER_VERSION = (2, 3, 0, 0)  # Motive 2.3 streams NatNet 3.1 natively
APP_NAME = "Motive"
MAX_NAME_LENGTH = 256
DATASET_MARKERSET = 0
DATASET_RIGIDBODY = 1
RB_PARAM_TRACKING_VALID = 0x01
NO_PARENT_ID = -1
MAX_PACKET_BYTES = 65503  # NatNet's MAX_PACKETSIZE: one UDP datagram
_MAX_COMMANDS_PER_POLL = 256  # bounds poll() so a flood cannot stall the simulation loop
_HEADER = struct.Struct("<HH")
_MULTICAST_TTL = 1

# Marker offsets of the asset, in the body FRD frame at the rigid-body origin [m]: an asymmetric set
# on the centre piece, so orientation is unambiguous (only the model definition carries them).
MARKER_OFFSETS_FRD_M = np.array(
    [[0.045, 0.0, -0.035], [-0.03, 0.035, -0.035], [-0.03, -0.025, -0.035], [0.0, 0.0, -0.06]]
)
MEAN_MARKER_ERROR_M = 0.0002  # what Motive reports for a well-calibrated volume


def _packet(message_id: int, payload: bytes) -> bytes:
    return _HEADER.pack(message_id, len(payload)) + payload


def _cstr(text: str) -> bytes:
    return text.encode("utf-8") + b"\0"


@dataclass(slots=True)
class NatNetServerCounters:
    frames_sampled: int = 0
    frames_sent: int = 0  # frames put on the wire (one per destination counts once)
    datagrams_sent: int = 0
    frames_dropped_random: int = 0
    frames_skipped_outage: int = 0
    frames_untracked: int = 0
    send_errors: int = 0  # a send failed (buffer full, no route): the frame is lost, like UDP
    commands_received: int = 0
    replies_sent: int = 0
    bad_commands: int = 0  # too short, size field inconsistent, or undecodable
    unknown_commands: int = 0
    clients_dropped: int = 0


@dataclass(frozen=True, slots=True)
class _PendingFrame:
    release_time_s: float
    frame_number: int
    packet: bytes


class NatNetServer:
    """Emulated Motive (see module doc). Use as a context manager or call ``close()``."""

    def __init__(self, params: NatNetEmulationParams, *, vehicle: VehicleParams | None = None) -> None:
        if params.rigid_body_origin == "unfolded_cg" and vehicle is None:
            raise ValueError("rigid_body_origin 'unfolded_cg' needs the vehicle parameters (vehicle=...)")
        self._p = params
        self._vehicle = vehicle
        self._unfolded_cg_q = (
            mass_properties(vehicle, math.pi / 2, math.pi / 2).cg_m if vehicle is not None else None
        )
        self._rng = np.random.default_rng(params.seed)
        self.counters = NatNetServerCounters()
        self._clients: dict[tuple[str, int], float] = {}  # address -> last heard (monotonic s)
        self._queue: deque[_PendingFrame] = deque()
        self._next_frame: int | None = None
        self._last_packet: bytes | None = None
        self._last_pose: tuple[np.ndarray, np.ndarray] | None = None  # for frozen_windows_s
        self._still_pose: tuple[np.ndarray, np.ndarray] | None = None  # for still_windows_s: the true pose
        self._command_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._data_sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._command_sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._command_sock.bind((params.local_address, params.command_port))
            self._command_sock.setblocking(False)
            if params.multicast:
                self._data_sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF,
                                           socket.inet_aton(params.local_address))
                self._data_sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
                self._data_sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, _MULTICAST_TTL)
                self._data_sock.bind((params.local_address, 0))
            else:
                self._data_sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                self._data_sock.bind((params.local_address, params.data_port))
            self._data_sock.setblocking(False)
        except OSError:
            self.close()
            raise

    # -- lifecycle --------------------------------------------------------------------------------
    @property
    def command_port(self) -> int:
        return int(self._command_sock.getsockname()[1])

    @property
    def data_port(self) -> int:
        """The port clients join in multicast (unicast frames leave from this port)."""
        if self._p.multicast:
            return self._p.data_port
        return int(self._data_sock.getsockname()[1])

    @property
    def clients(self) -> tuple[tuple[str, int], ...]:
        """Unicast subscribers: the addresses NAT_CONNECT / keep-alives came from."""
        return tuple(self._clients)

    def close(self) -> None:
        for sock in (self._command_sock, self._data_sock):
            with contextlib.suppress(OSError):
                sock.close()

    def __enter__(self) -> NatNetServer:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # -- command port -----------------------------------------------------------------------------
    def poll(self, now_s: float | None = None) -> int:
        """Answer every pending command (bounded per call); returns how many datagrams were read."""
        now = time.monotonic() if now_s is None else now_s
        handled = 0
        while handled < _MAX_COMMANDS_PER_POLL:
            try:
                data, addr = self._command_sock.recvfrom(MAX_PACKET_BYTES)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                # e.g. ECONNREFUSED reported for an earlier send to a closed client: not fatal
                self.counters.send_errors += 1
                continue
            handled += 1
            self._handle_command(data, (str(addr[0]), int(addr[1])), now)
        stale = [a for a, seen in self._clients.items() if now - seen > self._p.client_timeout_s]
        for addr in stale:
            del self._clients[addr]
            self.counters.clients_dropped += 1
        return handled

    def _handle_command(self, data: bytes, addr: tuple[str, int], now: float) -> None:
        self.counters.commands_received += 1
        if len(data) < _HEADER.size:
            self.counters.bad_commands += 1
            return
        message_id, size = _HEADER.unpack_from(data)
        if size != len(data) - _HEADER.size:
            self.counters.bad_commands += 1
            return
        if message_id == NAT_CONNECT:
            self._clients[addr] = now
            self._reply(self._server_info_packet(), addr)
        elif message_id == NAT_KEEPALIVE:
            self._touch(addr, now)  # only NAT_CONNECT subscribes: a restarted server forgets clients
        elif message_id == NAT_REQUEST_MODELDEF:
            self._touch(addr, now)
            self._reply(self._modeldef_packet(), addr)
        elif message_id == NAT_REQUEST_FRAMEOFDATA:
            self._touch(addr, now)
            if self._last_packet is not None:
                self._reply(self._last_packet, addr)
        elif message_id == NAT_REQUEST:
            self._touch(addr, now)
            self._reply(_packet(NAT_RESPONSE, struct.pack("<i", 0)), addr)
        elif message_id == NAT_DISCONNECT:
            self._clients.pop(addr, None)
        else:
            self.counters.unknown_commands += 1
            self._reply(_packet(NAT_UNRECOGNIZED_REQUEST, b""), addr)

    def _touch(self, addr: tuple[str, int], now: float) -> None:
        if addr in self._clients:
            self._clients[addr] = now

    def _reply(self, packet: bytes, addr: tuple[str, int]) -> None:
        try:
            self._command_sock.sendto(packet, addr)
            self.counters.replies_sent += 1
        except OSError:
            self.counters.send_errors += 1

    def _server_info_packet(self) -> bytes:
        p = self._p
        name = APP_NAME.encode("utf-8").ljust(MAX_NAME_LENGTH, b"\0")
        # sSender_Server: sSender (name, app version, NatNet version), then clock frequency,
        # data port, multicast flag and group (NatNet 3.0 and later)
        payload = (
            name
            + bytes(SERVER_VERSION)
            + bytes(NATNET_VERSION)
            + struct.pack("<QH?", round(p.motive_clock_hz), self.data_port, p.multicast)
            + socket.inet_aton(p.multicast_address)
        )
        return _packet(NAT_SERVERINFO, payload)

    def _modeldef_packet(self) -> bytes:
        p = self._p
        n = len(MARKER_OFFSETS_FRD_M)
        marker_set = (
            struct.pack("<I", DATASET_MARKERSET)
            + _cstr(p.rigid_body_name)
            + struct.pack("<I", n)
            + b"".join(_cstr(f"Marker{i + 1}") for i in range(n))
        )
        offsets_motive = [ned_position_to_motive(m) for m in MARKER_OFFSETS_FRD_M]
        rigid_body = (
            struct.pack("<I", DATASET_RIGIDBODY)
            + _cstr(p.rigid_body_name)
            + struct.pack("<ii3f", p.rigid_body_id, NO_PARENT_ID, 0.0, 0.0, 0.0)
            + struct.pack("<I", n)
            + b"".join(struct.pack("<3f", *m) for m in offsets_motive)
            + b"".join(struct.pack("<i", i + 1) for i in range(n))  # active labels (passive: ids)
        )
        return _packet(NAT_MODELDEF, struct.pack("<I", 2) + marker_set + rigid_body)

    # -- data stream ------------------------------------------------------------------------------
    def tick(self, sim_time_s: float, state: SimState) -> int:
        """Sample every frame due by ``sim_time_s`` from ``state`` and send those whose latency has
        passed; returns the number of frames sent in this call."""
        p = self._p
        if self._next_frame is None:
            self._next_frame = math.ceil(sim_time_s * p.rate_hz - 1e-9)
        while self._next_frame / p.rate_hz <= sim_time_s + 1e-12:
            frame_number = self._next_frame
            self._next_frame += 1
            self._sample(frame_number, frame_number / p.rate_hz, state)
        sent = 0
        while self._queue and self._queue[0].release_time_s <= sim_time_s:
            pending = self._queue.popleft()
            self._last_packet = pending.packet
            if self._send_frame(pending.packet):
                sent += 1
        return sent

    def _rigid_body_pose_ned(self, state: SimState) -> tuple[np.ndarray, np.ndarray]:
        q = quat_normalize(np.asarray(state.quat_wxyz, dtype=float))
        position = np.asarray(state.position_ned_m, dtype=float)
        if self._unfolded_cg_q is not None and self._vehicle is not None:
            beta1, beta2 = (float(b) for b in state.beta_rad)
            cg_q = mass_properties(self._vehicle, beta1, beta2).cg_m
            # the rigid body is fixed to the centre piece; the CG moves when arms fold (eq. cg)
            position = position + quat_to_rotation(q) @ (self._unfolded_cg_q - cg_q)
        return position, q

    def _sample(self, frame_number: int, t_s: float, state: SimState) -> None:
        p = self._p
        self.counters.frames_sampled += 1
        # draw every random number every frame so a given seed yields the same faults in every run
        position_noise = self._rng.normal(0.0, p.position_noise_std_m, 3)
        attitude_noise = self._rng.normal(0.0, p.attitude_noise_std_rad, 3)
        latency_s = p.latency_s + self._rng.uniform(0.0, p.latency_jitter_s)
        dropped = self._rng.random() < p.dropout_probability
        if in_windows(t_s, p.outage_windows_s):
            self.counters.frames_skipped_outage += 1
            return
        if dropped:
            self.counters.frames_dropped_random += 1
            return
        tracked = not in_windows(t_s, p.untracked_windows_s)
        if tracked:
            position, q = self._rigid_body_pose_ned(state)
            if not in_windows(t_s, p.still_windows_s) or self._still_pose is None:
                self._still_pose = (position, q)
            position, q = self._still_pose
            if in_windows(t_s, p.jump_windows_s):
                position = position + np.asarray(p.jump_offset_ned_m, dtype=float)
            q_noisy = quat_normalize(quat_multiply(q, np.array([1.0, *(0.5 * attitude_noise)])))
            origin_ned = position + position_noise
            if in_windows(t_s, p.frozen_windows_s) and self._last_pose is not None:
                # the solver repeats its last solution, measurement noise and all: not stale by age
                origin_ned, q_noisy = self._last_pose
            else:
                self._last_pose = (origin_ned, q_noisy)
            R = quat_to_rotation(q_noisy)
            markers = [ned_position_to_motive(origin_ned + R @ m) for m in MARKER_OFFSETS_FRD_M]
            pos_motive = ned_position_to_motive(origin_ned)
            quat_motive = ned_wxyz_to_motive_quat_xyzw(q_noisy)
            rb_params = RB_PARAM_TRACKING_VALID
            marker_error_m = MEAN_MARKER_ERROR_M
        else:
            self.counters.frames_untracked += 1
            # Motive keeps the body in the frame with the valid bit clear and no usable pose
            markers = [np.zeros(3) for _ in MARKER_OFFSETS_FRD_M]
            pos_motive = np.zeros(3)
            quat_motive = np.zeros(4)
            rb_params = 0
            marker_error_m = 0.0
        clock = p.motive_clock_hz
        # Motive's three stamps: mid-exposure, camera data received (half way), transmit
        stamps = (round(t_s * clock), round((t_s + 0.5 * latency_s) * clock),
                  round((t_s + latency_s) * clock))
        parts = [
            struct.pack("<I", frame_number),
            struct.pack("<I", 1),  # marker sets: the rigid body's own
            _cstr(p.rigid_body_name),
            struct.pack("<I", len(markers)),
            b"".join(struct.pack("<3f", *m) for m in markers),
            struct.pack("<I", 0),  # unlabeled ("other") markers
            struct.pack("<I", 1),  # rigid bodies
            struct.pack("<i3f4ffH", p.rigid_body_id, *pos_motive, *quat_motive, marker_error_m, rb_params),
            struct.pack("<I", 0),  # skeletons
            struct.pack("<I", 0),  # labeled markers (their streaming is off)
            struct.pack("<I", 0),  # force plates
            struct.pack("<I", 0),  # devices
            # suffix: timecode, subframe, timestamp [s], mid-exposure / received / transmit stamps,
            # frame params, end-of-data tag
            struct.pack("<IId3QHi", 0, 0, t_s, *stamps, 0, 0),
        ]
        packet = _packet(NAT_FRAMEOFDATA, b"".join(parts))
        self._queue.append(_PendingFrame(t_s + latency_s, frame_number, packet))

    def _send_frame(self, packet: bytes) -> bool:
        if self._p.multicast:
            destinations = [(self._p.multicast_address, self._p.data_port)]
        else:
            destinations = list(self._clients)
        ok = False
        for dest in destinations:
            try:
                self._data_sock.sendto(packet, dest)
                self.counters.datagrams_sent += 1
                ok = True
            except OSError:
                self.counters.send_errors += 1
        if ok:
            self.counters.frames_sent += 1
        return ok

