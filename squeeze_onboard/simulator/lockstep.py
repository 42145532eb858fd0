"""The simulator's end of the lockstep clock (docs/LOCKSTEP.md, wire format in protocol/lockstep.py).

``LockstepServer`` binds one UDP socket on loopback. While no app is attached the simulator runs on
the wall clock as it always does (a vehicle's physics does not stop when its computer dies); once an
app says HELLO, every autopilot period ends with a TICK (sim time, the next period's time, and the
cumulative amounts sent to the app on each channel since it attached) and the next period starts only
after the app's ACK. The app detaches with BYE, or by dying: while waiting, the server checks every
``poll_s`` whether the process that said HELLO still lives, and gives up on an app that has not
answered for ``ack_timeout_s`` (wall clock; logged).
"""

from __future__ import annotations

import contextlib
import logging
import os
import select
import socket
import time
from dataclasses import dataclass

from squeeze_onboard.protocol.lockstep import (
    Channels,
    Control,
    Kind,
    LockstepProtocolError,
    Tick,
    decode,
    encode_tick,
)

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class LockstepStats:
    attaches: int
    detaches: int
    ticks_acked: int
    ack_timeouts: int
    protocol_errors: int


class LockstepServer:
    """See the module doc. ``sent_now()`` gives the cumulative totals on each channel (never reset)."""

    def __init__(self, host: str, port: int, *, ack_timeout_s: float, poll_s: float) -> None:
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.bind((host, port))
        except OSError as exc:
            self._sock.close()
            why = f"lockstep clock: cannot bind UDP {host}:{port}: {exc.strerror}"
            raise OSError(exc.errno, why) from exc
        self._sock.setblocking(False)
        self._ack_timeout_s = ack_timeout_s
        self._poll_s = poll_s
        self._app: tuple[str, int] | None = None
        self._app_pid = 0
        self._baseline = Channels()
        self._attaches = 0
        self._detaches = 0
        self._acked = 0
        self._ack_timeouts = 0
        self._protocol_errors = 0

    @property
    def port(self) -> int:
        return int(self._sock.getsockname()[1])

    @property
    def attached(self) -> bool:
        return self._app is not None

    def stats(self) -> LockstepStats:
        return LockstepStats(self._attaches, self._detaches, self._acked, self._ack_timeouts,
                             self._protocol_errors)

    def poll(self, sent_now: Channels) -> None:
        """Handle what arrived without waiting: a HELLO attaches (counting from ``sent_now``)."""
        for msg, addr in self._receive():
            self._handle(msg, addr, sent_now)

    def exchange(self, number: int, time_s: float, next_time_s: float, sent_now: Channels) -> bool:
        """Send TICK and wait for its ACK; False if the app detached (BYE, died, timed out) instead."""
        app = self._app
        if app is None:
            return False
        b = self._baseline
        sent = Channels(
            sent_now.natnet_datagrams - b.natnet_datagrams,
            sent_now.arm_imu_bytes - b.arm_imu_bytes,
            sent_now.mavlink_datagrams - b.mavlink_datagrams,
        )
        packet = encode_tick(Tick(number, round(time_s * 1e9), round(next_time_s * 1e9), sent))
        with contextlib.suppress(OSError):
            self._sock.sendto(packet, app)
        deadline = time.monotonic() + self._ack_timeout_s
        while self._app is not None:
            readable, _, _ = select.select([self._sock], [], [], self._poll_s)
            if readable:
                for msg, addr in self._receive():
                    if isinstance(msg, Control) and msg.kind is Kind.ACK and addr == app:
                        if msg.value == number:
                            self._acked += 1
                            return True
                    else:
                        self._handle(msg, addr, sent_now)
            elif not _alive(self._app_pid):
                self._detach(f"the app (pid {self._app_pid}) is gone")
            elif time.monotonic() > deadline:
                self._ack_timeouts += 1
                self._detach(f"no answer to tick {number} for {self._ack_timeout_s:.0f} s")
        return False

    def close(self) -> None:
        self._sock.close()

    def _receive(self) -> list[tuple[Tick | Control, tuple[str, int]]]:
        out: list[tuple[Tick | Control, tuple[str, int]]] = []
        while True:
            try:
                data, addr = self._sock.recvfrom(256)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:
                continue  # ICMP from an app that left: the next read has the rest
            try:
                out.append((decode(data), (str(addr[0]), int(addr[1]))))
            except LockstepProtocolError as exc:
                self._protocol_errors += 1
                log.warning("lockstep clock: datagram from %s:%d refused: %s", addr[0], addr[1], exc)

    def _handle(self, msg: Tick | Control, addr: tuple[str, int], sent_now: Channels) -> None:
        if not isinstance(msg, Control):
            return
        if msg.kind is Kind.HELLO:
            if self._app is not None and self._app != addr:
                self._detach("another app attached")
            self._app = addr
            self._app_pid = msg.value
            self._baseline = sent_now
            self._attaches += 1
            log.info("lockstep clock: app pid %d attached from %s:%d", msg.value, *addr)
        elif msg.kind is Kind.BYE and addr == self._app:
            self._detach("the app said BYE")

    def _detach(self, why: str) -> None:
        log.info("lockstep clock: app detached (%s); the simulation follows the wall clock", why)
        self._app = None
        self._app_pid = 0
        self._detaches += 1


def _alive(pid: int) -> bool:
    if pid <= 0:
        return True  # no pid given: only the timeout can tell
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    # A zombie (exited, not yet reaped by its parent) still answers kill(0): read its state.
    with contextlib.suppress(OSError), open(f"/proc/{pid}/stat", encoding="ascii") as fh:
        return fh.read().rsplit(")", 1)[-1].split()[0] != "Z"
    return True
