"""MAVLink 2 signing on the autopilot link (runtime/signing.py), against the mock's signing links
(mockpx4/signing.py, written from PX4's source), and frames from unexpected system ids."""

from __future__ import annotations

import asyncio
import os
import stat
import threading
import time
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink

from app.fake_autopilot import FakeAutopilot, free_udp_port
from app.test_link import CONDITION_TIMEOUT_S, DISCOVERY_TIMEOUT_S, until, with_link
from squeeze_onboard.cli import main as cli_main
from squeeze_onboard.mockpx4.link import UdpEndpoint
from squeeze_onboard.mockpx4.signing import MockSigning
from squeeze_onboard.runtime.bridge import ThreadBridge
from squeeze_onboard.runtime.link import MavlinkLink
from squeeze_onboard.runtime.params import LinkParams, SigningParams
from squeeze_onboard.runtime.signing import MavlinkSigner, SigningKeyError, Verdict, load_key

MOCK_POLL_S = 0.005


def _key_file(tmp_path: Path, name: str = "key.bin") -> Path:
    path = tmp_path / name
    assert cli_main(["keygen", str(path)]) == 0
    return path


def test_keygen_writes_a_private_32_byte_key_and_load_key_refuses_anything_else(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = _key_file(tmp_path)
    assert stat.S_IMODE(path.stat().st_mode) == 0o600
    assert len(load_key(path)) == 32
    assert cli_main(["keygen", str(path)]) == 1  # never overwritten by accident
    path.chmod(0o644)
    with pytest.raises(SigningKeyError, match=rf"{path}.*mode 0644, expected 0600"):
        load_key(path)
    path.chmod(0o600)
    monkeypatch.setattr(os, "geteuid", lambda: path.stat().st_uid + 1)
    with pytest.raises(SigningKeyError, match="owned by uid"):
        load_key(path)
    monkeypatch.undo()
    short = tmp_path / "short.bin"
    short.write_bytes(b"x" * 16)
    short.chmod(0o600)
    with pytest.raises(SigningKeyError, match="16 bytes, expected 32"):
        load_key(short)
    with pytest.raises(ValueError, match="key_file: required"):
        SigningParams(enabled=True)


def test_signatures_agree_with_pymavlink_and_replays_and_forgeries_are_refused() -> None:
    key = bytes(range(32))
    ours = MavlinkSigner(key, 7, time.time(), frozenset({109}))
    theirs = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    theirs.signing.secret_key = key
    theirs.signing.sign_outgoing = True
    theirs.signing.link_id = 3
    theirs.signing.timestamp = ours.timestamp
    heartbeat = theirs.heartbeat_encode(2, 12, 0, 0, 3)
    frame = heartbeat.pack(theirs)
    assert ours.verify(frame) is Verdict.ACCEPTED
    assert ours.verify(frame) is Verdict.REPLAYED  # the same timestamp again
    forger = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    forger.signing.secret_key = bytes(32 * [1])
    forger.signing.sign_outgoing = True
    forger.signing.timestamp = ours.timestamp + 1000
    forged = heartbeat.pack(forger)
    assert ours.verify(forged) is Verdict.BAD_SIGNATURE
    assert ours.verify(heartbeat.pack(theirs)) is Verdict.ACCEPTED  # the forgery moved no timestamp
    plain = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    assert ours.verify(heartbeat.pack(plain)) is Verdict.UNSIGNED
    assert ours.verify(plain.radio_status_encode(1, 2, 3, 4, 5, 6, 7).pack(plain)) is Verdict.ACCEPTED
    # What we sign, pymavlink with the key accepts (MAVSDK's bytes are signed the same way).
    receiver = mavlink.MAVLink(None)
    receiver.signing.secret_key = key
    command = plain.command_long_encode(1, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)
    signed = ours.sign_frames(heartbeat.pack(plain) + command.pack(plain))
    msgs = receiver.parse_buffer(signed) or []
    assert [m.get_type() for m in msgs] == ["HEARTBEAT", "COMMAND_LONG"]
    assert receiver.signing.goodsig_count == 2


class MockLinkAutopilot:
    """The mock's UDP link (with its signing) and a few PX4 answers: heartbeats, COMMAND_ACK."""

    def __init__(self, app_port: int, signing: MockSigning) -> None:
        remote = ("127.0.0.1", app_port)
        self.endpoint = UdpEndpoint("api", ("127.0.0.1", 0), remote, 1, 1, signing, link_id=2)
        self.signing = signing
        self.received: list[Any] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True, name="mock-link")
        self._mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)

    def __enter__(self) -> MockLinkAutopilot:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join(2.0)
        self.endpoint.close()

    def types(self, component: int | None = None) -> list[str]:
        with self._lock:
            return [m.get_type() for m in self.received if component in (None, m.get_srcComponent())]

    def _run(self) -> None:
        next_beat = 0.0
        while not self._stop.is_set():
            now = time.monotonic()
            out: list[Any] = []
            if now >= next_beat:
                next_beat = now + 0.1
                out.append(self._mav.heartbeat_encode(2, 12, 1, 0, 3))
            for m in self.endpoint.receive():
                with self._lock:
                    self.received.append(m)
                if m.get_type() == "COMMAND_LONG":
                    out.append(self._mav.command_ack_encode(m.command, 0))
            self.endpoint.send(out)
            time.sleep(MOCK_POLL_S)


def test_a_signed_session_against_the_mock_refuses_unsigned_forged_and_replayed(tmp_path: Path) -> None:
    key_file = _key_file(tmp_path)
    signing = MockSigning(key_file=tmp_path / "mock" / "mavlink" / "mavlink-signing-key.bin")

    async def main() -> None:
        app_port = free_udp_port()
        with MockLinkAutopilot(app_port, signing) as px4:
            params = LinkParams(
                url=f"udpin://127.0.0.1:{app_port}",
                command_timeout_s=1.0,
                signing=SigningParams(enabled=True, key_file=str(key_file), link_id=5, provision=True),
            )
            link = MavlinkLink(params, ThreadBridge(asyncio.get_running_loop()))
            link.start()
            try:
                assert not link.connected(link.now_s())
                await link.provision_signing(5.0)  # the mock (no key yet) takes ours, then signs with it
                assert signing.key == load_key(key_file)
                assert signing.key_file is not None and signing.key_file.read_bytes()[:32] == signing.key
                await until(lambda: link.connected(link.now_s()), DISCOVERY_TIMEOUT_S, "signed heartbeat")
                # MAVSDK's own bytes, signed by our transport, are accepted by the mock.
                await until(lambda: "HEARTBEAT" in px4.types(195), DISCOVERY_TIMEOUT_S, "MAVSDK heartbeat")
                assert await link.command(mavlink.MAV_CMD_REQUEST_MESSAGE, [148]) == 0
                assert signing.counters.unsigned == 0 and signing.counters.bad_signature == 0
                # Unsigned, forged and replayed frames sent to the mock from the app's address are refused.
                sock = link._transport._sock  # type: ignore[attr-defined]
                target = px4.endpoint.bound
                plain = mavlink.MAVLink(None, srcSystem=1, srcComponent=196)
                command = plain.command_long_encode(1, 1, 31000, 0, 0, 0, 0, 0, 0, 0, 0)
                sock.sendto(command.pack(plain), target)
                await until(lambda: signing.counters.unsigned == 1, CONDITION_TIMEOUT_S, "unsigned refused")
                assert link.signer is not None
                signed = link.signer.sign_frames(command.pack(plain))
                sock.sendto(signed, target)
                sock.sendto(signed, target)
                await until(lambda: signing.counters.replayed == 1, CONDITION_TIMEOUT_S, "replay refused")
                forger = MavlinkSigner(bytes(range(32)), 5, time.time() + 10, frozenset())
                sock.sendto(forger.sign_frames(command.pack(plain)), target)
                await until(lambda: signing.counters.bad_signature == 1, CONDITION_TIMEOUT_S, "forgery")
                assert px4.types().count("COMMAND_LONG") >= 2  # our request, and the signed 31000 once
                # Toward the app: unsigned, forged and replayed autopilot frames are refused and counted.
                sender = px4.endpoint.bound
                beat = plain.heartbeat_encode(2, 12, 1, 0, 3)
                px4_plain = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
                unsigned_before = link.stats.rx_unsigned  # the mock's heartbeats before it had the key
                link._on_bytes(beat.pack(px4_plain), sender)
                assert link.stats.rx_unsigned == unsigned_before + 1
                link._on_bytes(forger.sign_frames(beat.pack(px4_plain)), sender)
                assert link.stats.rx_bad_signature == 1
                px4_signer = MavlinkSigner(signing.key, 9, time.time() + 5, frozenset())
                replayable = px4_signer.sign_frames(beat.pack(px4_plain))
                link._on_bytes(replayable, sender)
                link._on_bytes(replayable, sender)
                assert link.stats.rx_replayed == 1
            finally:
                link.close()

    asyncio.run(main())


def test_frames_from_unexpected_system_ids_are_ignored_and_counted() -> None:
    async def body(link: MavlinkLink, px4: FakeAutopilot) -> None:
        await until(lambda: link.connected(link.now_s()), DISCOVERY_TIMEOUT_S, "heartbeat")
        intruder = mavlink.MAVLink(None, srcSystem=42, srcComponent=1)
        seen: list[int] = []
        link.on_message("HEARTBEAT", lambda m: seen.append(m.get_srcSystem()))
        for _ in range(5):
            px4.send_raw(intruder.heartbeat_encode(2, 12, 1, 9 << 16, 3).pack(intruder))
        await until(lambda: link.stats.rx_foreign_system == 5, CONDITION_TIMEOUT_S, "foreign frames counted")
        assert 42 not in seen
        latest = link.status.latest
        assert latest is not None and latest.value.main_mode != 9

    with_link(body)
