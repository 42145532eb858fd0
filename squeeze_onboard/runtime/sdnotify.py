"""systemd's notify protocol (sd_notify(3)): one datagram of ``KEY=VALUE`` lines to $NOTIFY_SOCKET.

Implemented here (no libsystemd binding) because it is a single sendto: an absolute path, or an
abstract socket written with a leading '@'. Without $NOTIFY_SOCKET (not under systemd) every call is a
no-op, so the app runs the same from a shell.
"""

from __future__ import annotations

import os
import socket


class SdNotifier:
    """Sends READY=1, WATCHDOG=1, RELOADING=1, STOPPING=1 and STATUS= to systemd."""

    def __init__(self, address: str | None = None) -> None:
        addr = os.environ.get("NOTIFY_SOCKET", "") if address is None else address
        self._address = "\0" + addr[1:] if addr.startswith("@") else addr
        self._sock: socket.socket | None = None
        if self._address:
            self._sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC)
            # The control loop notifies: a full socket queue must drop the datagram, never block the loop.
            self._sock.setblocking(False)

    @property
    def enabled(self) -> bool:
        return self._sock is not None

    def notify(self, *fields: str) -> bool:
        """Send the fields as one datagram; False if not under systemd or the socket refused it."""
        if self._sock is None:
            return False
        try:
            self._sock.sendto("\n".join(fields).encode(), self._address)
        except OSError:
            # The service manager went away (shutdown) or its queue is full (BlockingIOError): nothing to
            # tell, and the app must not die of it.
            return False
        return True

    def ready(self, status: str = "") -> bool:
        return self.notify("READY=1", *((f"STATUS={status}",) if status else ()))

    def watchdog(self) -> bool:
        return self.notify("WATCHDOG=1")

    def status(self, text: str) -> bool:
        return self.notify(f"STATUS={text}")

    def reloading(self) -> bool:
        return self.notify("RELOADING=1")

    def stopping(self) -> bool:
        return self.notify("STOPPING=1")

    def close(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None


def watchdog_period_s() -> float | None:
    """Half of $WATCHDOG_USEC (systemd's advice), or None if no watchdog is configured for us."""
    usec = os.environ.get("WATCHDOG_USEC", "")
    pid = os.environ.get("WATCHDOG_PID", "")
    if not usec or (pid and pid != str(os.getpid())):
        return None
    try:
        value = int(usec)
    except ValueError:
        return None
    return value / 2e6 if value > 0 else None
