"""Non-blocking MAVLink 2 transports for the mock: UDP (PX4 SITL style) and serial / pseudo-terminal.

Each endpoint owns one pymavlink ``MAVLink`` object (parser state and its own sequence numbers, as
PX4 keeps one per link) and never blocks: ``receive()`` returns whatever messages have arrived,
``send(msgs)`` packs and writes them, dropping what the OS will not take (UDP semantics; a serial
line that is not being read drops too, like a full PX4 TX buffer).

Signing (mockpx4/signing.py) sits in the framer, as in PX4's mavlink module: refused frames never reach
the autopilot, SETUP_SIGNING is taken by the link itself, and outgoing frames are signed once a key is
set. Pass one ``MockSigning`` to all endpoints of an autopilot to share its key, as PX4 does; without
one each endpoint has its own, without a key until SETUP_SIGNING gives it one.
"""

from __future__ import annotations

import contextlib
import errno
import os
import socket
import tty
from typing import Any, Protocol

from pymavlink.dialects.v20 import common as mav

from squeeze_onboard.mockpx4.signing import SETUP_SIGNING_ID, MockSigning

_MAX_DATAGRAM = 65535
_MAX_READS_PER_POLL = 256  # bound the work per loop so a flood cannot stall the physics


class _Framer:
    """pymavlink encoder/decoder pair for one link."""

    def __init__(
        self, system_id: int, component_id: int, signing: MockSigning | None = None, link_id: int = 0
    ) -> None:
        self.mav = mav.MAVLink(None, srcSystem=system_id, srcComponent=component_id)
        self._parser = mav.MAVLink(None)  # no key: signatures are judged by ``signing``, not pymavlink
        self._parser.robust_parsing = True  # a corrupt frame is skipped (PX4 counts it), never raised
        self.signing = signing if signing is not None else MockSigning()
        self.link_id = link_id
        self.bad_frames = 0

    def decode(self, data: bytes) -> list[Any]:
        msgs = self._parser.parse_buffer(data) or []
        good = []
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                self.bad_frames += 1
                continue
            frame = bytes(m.get_msgbuf())
            if not self.signing.judge(frame):
                continue
            if m.get_msgId() == SETUP_SIGNING_ID:  # the link's own business, never passed on
                self.signing.setup_signing(frame, bytes(m.secret_key), int(m.initial_timestamp))
                continue
            good.append(m)
        return good

    def encode(self, msg: Any) -> bytes:
        signing = self.mav.signing
        if self.signing.key is not None:
            signing.secret_key = self.signing.key
            signing.sign_outgoing = True
            signing.link_id = self.link_id
            signing.timestamp = self.signing.next_timestamp()
        else:
            signing.sign_outgoing = False
        data: bytes = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        return data


class MavlinkEndpoint(Protocol):
    name: str

    def receive(self) -> list[Any]: ...

    def send(self, msgs: list[Any]) -> int: ...

    def fileno(self) -> int: ...

    def close(self) -> None: ...

    def describe(self) -> dict[str, Any]: ...


class UdpEndpoint:
    """Binds ``bind``; sends to ``remote`` until a peer talks, then to the first peer that talked.

    PX4's UDP links do the same: the first (local) sender becomes the link's partner and stays it.
    """

    def __init__(
        self,
        name: str,
        bind: tuple[str, int],
        remote: tuple[str, int],
        system_id: int,
        component_id: int,
        signing: MockSigning | None = None,
        link_id: int = 0,
    ) -> None:
        self.name = name
        self._framer = _Framer(system_id, component_id, signing, link_id)
        self.signing = self._framer.signing
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind(bind)
        except OSError as exc:
            self._sock.close()
            raise OSError(
                exc.errno, f"MAVLink {name} link: cannot bind UDP {bind[0]}:{bind[1]}: {exc.strerror}"
            ) from exc
        self._sock.setblocking(False)
        self.remote = remote
        self.peer: tuple[str, int] | None = None
        self.sent_bytes = 0
        self.sent_datagrams = 0
        self.dropped = 0

    @property
    def bound(self) -> tuple[str, int]:
        host, port = self._sock.getsockname()[:2]
        return str(host), int(port)

    def fileno(self) -> int:
        return self._sock.fileno()

    def receive(self) -> list[Any]:
        out: list[Any] = []
        for _ in range(_MAX_READS_PER_POLL):
            try:
                data, addr = self._sock.recvfrom(_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                continue  # ICMP port unreachable from an earlier send: the peer is not up yet
            if self.peer is None:
                self.peer = (str(addr[0]), int(addr[1]))
            out.extend(self._framer.decode(data))
        return out

    def send(self, msgs: list[Any]) -> int:
        target = self.peer or self.remote
        sent = 0
        for m in msgs:
            data = self._framer.encode(m)
            try:
                self._sock.sendto(data, target)
                sent += 1
                self.sent_bytes += len(data)
                self.sent_datagrams += 1
            except (BlockingIOError, InterruptedError, ConnectionRefusedError):
                self.dropped += 1
            except OSError as exc:
                if exc.errno not in (errno.ECONNREFUSED, errno.ENOBUFS, errno.EAGAIN):
                    raise
                self.dropped += 1
        return sent

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self._sock.close()

    def describe(self) -> dict[str, Any]:
        host, port = self.bound
        return {
            "type": "udp",
            "bind_host": host,
            "bind_port": port,
            "remote_host": self.remote[0],
            "remote_port": self.remote[1],
        }


class SerialEndpoint:
    """MAVLink over a pseudo-terminal (``device='pty'``: the mock creates it) or a real serial device."""

    def __init__(
        self,
        name: str,
        device: str,
        baud: int,
        system_id: int,
        component_id: int,
        signing: MockSigning | None = None,
        link_id: int = 0,
    ) -> None:
        self.name = name
        self._framer = _Framer(system_id, component_id, signing, link_id)
        self.signing = self._framer.signing
        self._serial: Any = None
        self._master_fd: int | None = None
        self._slave_fd: int | None = None
        self.dropped = 0
        if device == "pty":
            master, slave = os.openpty()
            tty.setraw(slave)
            os.set_blocking(master, False)
            self._master_fd, self._slave_fd = master, slave
            self.path = os.ttyname(slave)
        else:
            import serial  # pyserial; only needed for real devices

            try:
                self._serial = serial.Serial(device, baud, timeout=0, write_timeout=0)
            except (serial.SerialException, ValueError) as exc:
                raise OSError(
                    errno.ENODEV, f"MAVLink serial link: cannot open {device} at {baud}: {exc}"
                ) from exc
            self.path = device

    def fileno(self) -> int:
        if self._master_fd is not None:
            return self._master_fd
        return int(self._serial.fileno())

    def receive(self) -> list[Any]:
        out: list[Any] = []
        for _ in range(_MAX_READS_PER_POLL):
            try:
                if self._master_fd is not None:
                    data = os.read(self._master_fd, 4096)
                else:
                    data = self._serial.read(4096)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break  # EIO: nobody has the pty open
            if not data:
                break
            out.extend(self._framer.decode(data))
        return out

    def send(self, msgs: list[Any]) -> int:
        sent = 0
        for m in msgs:
            data = self._framer.encode(m)
            try:
                n = (
                    os.write(self._master_fd, data)
                    if self._master_fd is not None
                    else self._serial.write(data)
                )
            except (BlockingIOError, InterruptedError, OSError):
                self.dropped += 1
                continue
            if n != len(data):
                self.dropped += 1
            sent += 1
        return sent

    def close(self) -> None:
        for fd in (self._master_fd, self._slave_fd):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master_fd = self._slave_fd = None
        if self._serial is not None:
            with contextlib.suppress(Exception):
                self._serial.close()

    def describe(self) -> dict[str, Any]:
        return {"type": "serial", "path": self.path}
