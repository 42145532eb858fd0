"""The MAVLink link against a fake autopilot over loopback UDP: both libraries on one socket."""

from __future__ import annotations

import asyncio
import math
import os
import socket
import tty
from collections.abc import Awaitable, Callable

import pytest
from pymavlink.dialects.v20 import common as mavlink

from app.fake_autopilot import FakeAutopilot, free_udp_port
from squeeze_onboard.errors import CommandError, ConfigError
from squeeze_onboard.runtime.bridge import ThreadBridge
from squeeze_onboard.runtime.link import MavlinkLink, UdpTransport, parse_link_url
from squeeze_onboard.runtime.params import LinkParams

DISCOVERY_TIMEOUT_S = 5.0
CONDITION_TIMEOUT_S = 3.0


async def until(condition: object, timeout_s: float, what: str) -> None:
    loop = asyncio.get_running_loop()
    deadline = loop.time() + timeout_s
    while loop.time() < deadline:
        if condition():  # type: ignore[operator]
            return
        await asyncio.sleep(0.005)
    raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")


LinkTest = Callable[[MavlinkLink, FakeAutopilot], Awaitable[None]]


def with_link(body: LinkTest) -> None:
    """Run ``body`` with a started link and a fake autopilot on loopback UDP, then tear both down."""

    async def main() -> None:
        port = free_udp_port()
        link = MavlinkLink(
            LinkParams(url=f"udpin://127.0.0.1:{port}", command_timeout_s=1.0),
            ThreadBridge(asyncio.get_running_loop()),
        )
        px4 = FakeAutopilot(port).start()
        link.start()
        try:
            await body(link, px4)
        finally:
            link.close()
            px4.stop()

    asyncio.run(main())


def test_parse_link_url_accepts_the_three_forms_and_names_bad_ones() -> None:
    assert parse_link_url("udpin://0.0.0.0:14540") == ("udpin", "0.0.0.0", 14540)
    assert parse_link_url("udpout://10.0.0.2:14550") == ("udpout", "10.0.0.2", 14550)
    assert parse_link_url("serial:///dev/ttyS1:921600") == ("serial", "/dev/ttyS1", 921600)
    with pytest.raises(ConfigError, match="serial:///dev/DEVICE:BAUD"):
        parse_link_url("serial:///dev/ttyS1")
    with pytest.raises(ConfigError, match="scheme"):
        parse_link_url("tcp://1.2.3.4:5760")


def test_heartbeat_timesync_and_mavsdk_share_the_socket() -> None:
    async def body(link: MavlinkLink, px4: FakeAutopilot) -> None:
        await until(lambda: link.connected(link.now_s()), DISCOVERY_TIMEOUT_S, "autopilot heartbeat")
        # MAVSDK discovers the autopilot through raw:// bytes fed from our socket ...
        system = await link.autopilot_system(DISCOVERY_TIMEOUT_S)
        assert system is not None
        # ... and its own traffic leaves through the same socket under component 195.
        await until(lambda: px4.messages("HEARTBEAT", 195), CONDITION_TIMEOUT_S, "MAVSDK heartbeat")
        px4.send(px4.mav.timesync_encode(0, 123456789))
        await until(lambda: px4.messages("TIMESYNC", 196), CONDITION_TIMEOUT_S, "TIMESYNC answer")
        answer = px4.messages("TIMESYNC", 196)[0].msg
        assert answer.ts1 == 123456789 and answer.tc1 > 0

    with_link(body)


def test_param_set_waits_for_the_echo_and_reports_a_missing_one() -> None:
    async def body(link: MavlinkLink, px4: FakeAutopilot) -> None:
        await link.set_param("EKF2_EV_CTRL", 15, mavlink.MAV_PARAM_TYPE_INT32)
        assert px4.params["EKF2_EV_CTRL"] == (15.0, mavlink.MAV_PARAM_TYPE_INT32)
        await link.set_param("CA_ROTOR1_PX", 0.1234, mavlink.MAV_PARAM_TYPE_REAL32)
        assert await link.get_param("CA_ROTOR1_PX") == (pytest.approx(0.1234), mavlink.MAV_PARAM_TYPE_REAL32)
        px4.refuse_params.add("COM_OF_LOSS_T")
        with pytest.raises(CommandError, match="COM_OF_LOSS_T: no PARAM_VALUE echo"):
            await link.set_param("COM_OF_LOSS_T", 0.5, mavlink.MAV_PARAM_TYPE_REAL32)

    with_link(body)


def test_set_mode_sends_do_set_mode_and_reads_the_ack() -> None:
    async def body(link: MavlinkLink, px4: FakeAutopilot) -> None:
        await link.set_mode(6)
        assert px4.custom_mode == 6 << 16

    with_link(body)


def test_non_finite_values_never_reach_the_socket() -> None:
    async def body(link: MavlinkLink, px4: FakeAutopilot) -> None:
        await until(lambda: link.connected(link.now_s()), DISCOVERY_TIMEOUT_S, "autopilot heartbeat")
        enc = link.encoder
        assert not link.send_built(lambda: enc.position_target(0, (0.0, math.nan, 0.0), (0, 0, 0), 0.0), "sp")
        assert not link.send_built(lambda: enc.attitude_target(0, (1.0, 0, 0, 0), math.inf), "att")
        assert not link.send_built(lambda: enc.odometry(0, (0, 0, 0), (math.nan, 0, 0, 0), 0.01, 0.01), "ev")
        assert link.send_built(lambda: enc.position_target(0, (1.0, 2.0, -0.8), (0, 0, 0), 0.5), "sp")
        await until(lambda: px4.messages("SET_POSITION_TARGET_LOCAL_NED"), CONDITION_TIMEOUT_S, "setpoint")
        got = px4.messages("SET_POSITION_TARGET_LOCAL_NED")
        assert len(got) == 1 and (got[0].msg.x, got[0].msg.y, got[0].msg.z) == (1.0, 2.0, pytest.approx(-0.8))
        assert link.stats.tx_refused_non_finite == 3

    with_link(body)


def test_garbage_on_the_link_is_counted_and_survived() -> None:
    async def body(link: MavlinkLink, px4: FakeAutopilot) -> None:
        await until(lambda: link.connected(link.now_s()), DISCOVERY_TIMEOUT_S, "heartbeat")
        px4.send_raw(bytes(range(256)) * 4 + b"\xfd\x09\x00\x00\x00\x01\x01\x00\x00\x00garbage")
        # Garbage from another sender must not redirect our replies away from the autopilot (udpin).
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as stray:
            for _ in range(20):
                stray.sendto(bytes(range(97)), ("127.0.0.1", px4.app_port))
        await until(lambda: link.stats.rx_bad > 0, CONDITION_TIMEOUT_S, "garbage counted")
        transport = link._transport  # the datagram filter lives in the UDP transport
        await until(lambda: transport.foreign_datagrams == 20, CONDITION_TIMEOUT_S, "stray datagrams dropped")
        # A corrupt datagram from the autopilot itself (a frame start claiming 255 bytes) must not swallow
        # the whole frames of the next datagram: its heartbeat is parsed at once.
        enc = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
        heartbeat = enc.heartbeat_encode(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_PX4, 1, 7 << 16, mavlink.MAV_STATE_STANDBY
        ).pack(enc)
        px4_address = px4.sock.getsockname()
        link._on_bytes(b"\xfd\xff" + bytes(20), px4_address)
        link._on_bytes(heartbeat, px4_address)
        latest = link.status.latest
        assert latest is not None and latest.value.main_mode == 7
        await link.set_mode(4, 3)
        assert px4.custom_mode == (4 << 16 | 3 << 24)

    with_link(body)


def test_gcs_forwarding_mirrors_both_directions() -> None:
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(CONDITION_TIMEOUT_S)
    gcs_port = gcs.getsockname()[1]

    async def main() -> None:
        port = free_udp_port()
        params = LinkParams(url=f"udpin://127.0.0.1:{port}", gcs_forward_url=f"udpout://127.0.0.1:{gcs_port}")
        link = MavlinkLink(params, ThreadBridge(asyncio.get_running_loop()), use_mavsdk=False)
        px4 = FakeAutopilot(port).start()
        link.start()
        try:
            await until(lambda: link.connected(link.now_s()), DISCOVERY_TIMEOUT_S, "autopilot heartbeat")
            parser = mavlink.MAVLink(None)
            data, app_addr = await asyncio.to_thread(gcs.recvfrom, 65536)
            kinds = {m.get_type() for m in parser.parse_buffer(data) or []}
            assert kinds & {"HEARTBEAT", "ATTITUDE_QUATERNION", "LOCAL_POSITION_NED"}
            # The ground station's command reaches the autopilot through the app.
            qgc = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
            gcs.sendto(qgc.command_long_encode(1, 1, 512, 0, 148, 0, 0, 0, 0, 0, 0).pack(qgc), app_addr)
            await until(lambda: px4.commands(512), CONDITION_TIMEOUT_S, "forwarded command")
            assert px4.commands(512)[0].msg.get_srcSystem() == 255
        finally:
            link.close()
            px4.stop()

    try:
        asyncio.run(main())
    finally:
        gcs.close()


def test_serial_link_over_a_pty() -> None:
    master, slave = os.openpty()
    tty.setraw(master)
    px4 = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)

    async def main() -> None:
        link = MavlinkLink(
            LinkParams(url=f"serial://{os.ttyname(slave)}:921600"),
            ThreadBridge(asyncio.get_running_loop()),
            use_mavsdk=False,
        )
        link.start()
        try:
            hb = px4.heartbeat_encode(2, 12, 1, 0, 3).pack(px4)
            os.write(master, b"\x00garbage\xfd\x09half a frame")  # the parser must resync after this
            for _ in range(5):
                os.write(master, hb)
            await until(lambda: link.connected(link.now_s()), CONDITION_TIMEOUT_S, "heartbeat over the pty")
            link.send_heartbeat()
            parser = mavlink.MAVLink(None)
            got: list[str] = []

            def read() -> None:
                while not got:
                    got.extend(m.get_type() for m in parser.parse_buffer(os.read(master, 4096)) or [])

            await asyncio.wait_for(asyncio.to_thread(read), CONDITION_TIMEOUT_S)
            assert "HEARTBEAT" in got
        finally:
            link.close()

    try:
        asyncio.run(main())
    finally:
        os.close(master)
        os.close(slave)


class _FullSendBuffer:
    """A send handle whose buffer is full: every non-blocking send would block."""

    def sendto(self, data: bytes, address: tuple[str, int]) -> int:
        raise BlockingIOError(11, "Resource temporarily unavailable")

    def close(self) -> None:
        pass


def test_udp_sends_go_out_from_the_link_port_and_wait_for_room_when_the_buffer_is_full() -> None:
    sink = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sink.bind(("127.0.0.1", 0))
    sink.settimeout(CONDITION_TIMEOUT_S)
    transport = UdpTransport("udpout", "127.0.0.1", sink.getsockname()[1])
    try:
        transport.write(b"fast")
        data, sender = sink.recvfrom(100)
        assert data == b"fast" and sender[1] == transport.local_port  # the port the reader listens on
        transport._send_sock.close()
        transport._send_sock = _FullSendBuffer()  # type: ignore[assignment]
        transport.write(b"timed")  # through the socket with the timeout, as every send went before
        assert sink.recvfrom(100) == (b"timed", sender)
    finally:
        transport.close()
        sink.close()
