"""sd_notify over a real AF_UNIX datagram socket, as systemd listens on $NOTIFY_SOCKET."""

from __future__ import annotations

import os
import socket
from pathlib import Path

import pytest

from squeeze_onboard.runtime.sdnotify import SdNotifier, watchdog_period_s

RECV_TIMEOUT_S = 2.0


@pytest.fixture
def listener(tmp_path: Path) -> socket.socket:
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind(str(tmp_path / "notify"))
    sock.settimeout(RECV_TIMEOUT_S)
    yield sock
    sock.close()


def test_ready_watchdog_and_status_arrive_as_datagrams(
    listener: socket.socket, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("NOTIFY_SOCKET", listener.getsockname())
    n = SdNotifier()
    assert n.enabled
    assert n.ready("flying")
    assert listener.recv(4096) == b"READY=1\nSTATUS=flying"
    assert n.watchdog()
    assert listener.recv(4096) == b"WATCHDOG=1"
    assert n.reloading() and listener.recv(4096) == b"RELOADING=1"
    n.close()


def test_abstract_socket_address(monkeypatch: pytest.MonkeyPatch) -> None:
    name = f"squeeze-test-{os.getpid()}"
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM)
    sock.bind("\0" + name)
    sock.settimeout(RECV_TIMEOUT_S)
    try:
        monkeypatch.setenv("NOTIFY_SOCKET", "@" + name)
        assert SdNotifier().stopping()
        assert sock.recv(4096) == b"STOPPING=1"
    finally:
        sock.close()


def test_without_systemd_every_call_is_a_no_op(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("NOTIFY_SOCKET", raising=False)
    n = SdNotifier()
    assert not n.enabled and not n.watchdog()


def test_a_vanished_socket_does_not_raise(tmp_path: Path) -> None:
    assert not SdNotifier(str(tmp_path / "gone")).ready()


def test_watchdog_period_is_half_of_watchdog_usec(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("WATCHDOG_USEC", "2000000")
    monkeypatch.setenv("WATCHDOG_PID", str(os.getpid()))
    assert watchdog_period_s() == 1.0
    monkeypatch.setenv("WATCHDOG_PID", "1")  # meant for another process
    assert watchdog_period_s() is None
    monkeypatch.delenv("WATCHDOG_USEC")
    assert watchdog_period_s() is None
