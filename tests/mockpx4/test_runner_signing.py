"""MAVLink 2 signing across the simulator's links (issue 24): the runner gives its API and ground-station
links one key (mockpx4/signing.py, as PX4 keeps one for all its mavlink instances), from SETUP_SIGNING on
any link or from ``autopilot.signing_key_file``; with it on, both links refuse and count unsigned, forged
and replayed frames, and sign what they send with their own link id.

The clients here sign with pymavlink's own signing (neither the mock's code nor the app's), and check the
mock's signatures with hashlib from the MAVLink 2 signing spec.
"""

from __future__ import annotations

import hashlib
import os
import socket
import stat
import struct
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mav

from squeeze_onboard import sim_cli
from squeeze_onboard.model.params import VehicleParams
from squeeze_onboard.sim import World
from squeeze_onboard.sim_config import load_sim_config
from squeeze_onboard.simulator.runner import SimRunner

KEY = bytes(range(1, 33))
OTHER_KEY = bytes(range(101, 133))
PARAM = "MPC_XY_VEL_MAX"  # a REAL32 parameter whose change is harmless
TICKS_PER_TRY = 5
TRIES = 200  # 1000 autopilot periods (4 s of sim time): a datagram on loopback arrives well within it
SIGNATURE_LEN = 6
SIGNED_FLAG = 0x01
LINKS = ("api", "gcs")


def _signing_stamp() -> int:
    """The MAVLink 2 signing timestamp now: 10 us units since 2015-01-01 (the spec's epoch)."""
    return int((time.time() - 1420070400) * 100_000)


@pytest.fixture
def key_file(tmp_path: Path) -> Path:
    return tmp_path / "px4" / "mavlink" / "mavlink-signing-key.bin"


def _runner(key_file: Path) -> SimRunner:
    cfg = load_sim_config(
        None,
        [
            "autopilot.api_bind_port=0",
            "autopilot.gcs_bind_port=0",
            f"autopilot.signing_key_file={key_file}",
        ],
    )
    world = World("open", (0.0, 0.0, 0.0), (0.0, 0.0, -1.0), 0.0, ())
    return SimRunner(cfg, VehicleParams(), world, lockstep=True, enable_sensors=False)


class Client:
    """A ground station (255/190) on one of the runner's UDP links; signs with pymavlink given a key."""

    def __init__(self, runner: SimRunner, link: str, link_id: int) -> None:
        self.runner = runner
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        ep = next(ep for _, ep in runner.endpoints if ep.name == link)
        self.target = ep.bound  # type: ignore[attr-defined]
        self.mav = mav.MAVLink(None, srcSystem=255, srcComponent=190)
        self.link_id = link_id

    def frame(self, msg: Any, key: bytes | None) -> bytes:
        if key is None:
            self.mav.signing.sign_outgoing = False
        else:
            self.mav.signing.secret_key = key
            self.mav.signing.link_id = self.link_id
            self.mav.signing.timestamp = max(self.mav.signing.timestamp, _signing_stamp())
            self.mav.signing.sign_outgoing = True
        return bytes(msg.pack(self.mav))

    def send(self, data: bytes) -> None:
        self.sock.sendto(data, self.target)

    def received(self) -> list[bytes]:
        """Whole frames the link sent us so far (one per datagram: the mock sends one frame each)."""
        out = []
        while True:
            try:
                out.append(self.sock.recv(65535))
            except BlockingIOError:
                return out

    def close(self) -> None:
        self.sock.close()


@pytest.fixture
def clients(key_file: Path) -> Iterator[tuple[SimRunner, dict[str, Client]]]:
    with _runner(key_file) as runner:
        made = {name: Client(runner, name, link_id) for link_id, name in enumerate(LINKS, start=3)}
        try:
            yield runner, made
        finally:
            for c in made.values():
                c.close()


def _until(runner: SimRunner, condition: Any, what: str) -> None:
    for _ in range(TRIES):
        if condition():
            return
        runner.advance(TICKS_PER_TRY * runner.tick_s)
    raise AssertionError(f"never: {what}")


def _param_set(value: float) -> Any:
    return mav.MAVLink_param_set_message(1, 1, PARAM.encode(), value, mav.MAV_PARAM_TYPE_REAL32)


def _signed_by(frame: bytes, key: bytes) -> bool:
    return bool(frame[0] == 0xFD and frame[2] & SIGNED_FLAG) and (
        hashlib.sha256(key + frame[:-SIGNATURE_LEN]).digest()[:SIGNATURE_LEN] == frame[-SIGNATURE_LEN:]
    )


def _setup_signing(client: Client, key: bytes, sign_with: bytes | None) -> None:
    setup = mav.MAVLink_setup_signing_message(1, 1, key, _signing_stamp())
    client.send(client.frame(setup, sign_with))


def _assert_link_guarded(runner: SimRunner, name: str, client: Client, value: float) -> None:
    """Unsigned, forged and replayed PARAM_SETs on link ``name`` are refused and counted, a signed one is
    applied; what the link sends is signed with the key under its own link id."""
    signing, params = runner.signing, runner.autopilot.params
    c = signing.counters
    unsigned, forged, replayed = c.unsigned, c.bad_signature, c.replayed
    kept = params.get(PARAM)
    client.send(client.frame(_param_set(value), None))
    _until(runner, lambda: signing.counters.unsigned == unsigned + 1, f"unsigned PARAM_SET on {name}")
    client.send(client.frame(_param_set(value), OTHER_KEY))
    _until(runner, lambda: signing.counters.bad_signature == forged + 1, f"forgery on {name}")
    assert params.get(PARAM) == kept, f"{name}: a refused PARAM_SET was applied"
    genuine = client.frame(_param_set(value), KEY)
    client.send(genuine)
    _until(runner, lambda: params.get(PARAM) == pytest.approx(value), f"signed PARAM_SET on {name}")
    params.set(PARAM, kept)
    client.send(genuine)  # the same frame again: a replay
    _until(runner, lambda: signing.counters.replayed == replayed + 1, f"replay on {name}")
    assert params.get(PARAM) == kept, f"{name}: a replayed PARAM_SET was applied"
    _until(runner, lambda: bool(client.received()), f"frames on {name}")  # those from before the key gone
    runner.advance(0.5)
    frames = client.received()
    assert frames and all(_signed_by(f, KEY) for f in frames), f"{name} sent unsigned or mis-signed frames"
    link_ids = {f[-13] for f in frames}  # the signature block: link id, timestamp (6), signature (6)
    assert link_ids == {LINKS.index(name)}, f"{name} signed with link ids {link_ids}"


@pytest.mark.parametrize("provisioned_on", LINKS)
def test_a_key_set_on_one_link_guards_both_and_refuses_unsigned_forged_and_replayed(
    provisioned_on: str, clients: tuple[SimRunner, dict[str, Client]], key_file: Path
) -> None:
    runner, by_link = clients
    signing = runner.signing
    assert not signing.active and runner.info()["signing"] == {"active": False, "key_file": str(key_file)}
    _setup_signing(by_link[provisioned_on], KEY, None)  # the first key, unsigned, as PX4 takes it
    _until(runner, lambda: signing.active, "the key taken")
    assert signing.key == KEY and runner.info()["signing"]["active"]
    # kept as PX4 keeps it: key then timestamp, owner-only
    assert key_file.read_bytes()[:32] == KEY and len(key_file.read_bytes()) == 32 + 8
    assert stat.S_IMODE(os.stat(key_file).st_mode) == 0o600
    for n, (name, client) in enumerate(by_link.items()):
        _assert_link_guarded(runner, name, client, 1.0 + n)
    # HEARTBEAT is one of the few PX4 takes unsigned (a radio or a GCS that is not provisioned)
    accepted = signing.counters.accepted
    by_link["gcs"].send(by_link["gcs"].frame(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3), None))
    _until(runner, lambda: signing.counters.accepted > accepted, "the unsigned heartbeat")


def test_once_signing_is_on_only_a_signed_setup_signing_changes_the_key(
    clients: tuple[SimRunner, dict[str, Client]],
) -> None:
    runner, by_link = clients
    signing = runner.signing
    _setup_signing(by_link["api"], KEY, None)
    _until(runner, lambda: signing.active, "the key taken")
    _setup_signing(by_link["gcs"], OTHER_KEY, None)  # an intruder's key, unsigned, on the other link
    _until(runner, lambda: signing.counters.unsigned == 1, "the unsigned SETUP_SIGNING refused")
    _setup_signing(by_link["gcs"], OTHER_KEY, OTHER_KEY)  # signed with its own key: a forgery
    _until(runner, lambda: signing.counters.bad_signature == 1, "the self-signed SETUP_SIGNING refused")
    assert signing.key == KEY
    _setup_signing(by_link["gcs"], OTHER_KEY, KEY)  # the key's holder changes it, from any link
    _until(runner, lambda: signing.key == OTHER_KEY, "the new key")


def test_a_restarted_simulator_signs_from_its_key_file(key_file: Path) -> None:
    key_file.parent.mkdir(parents=True)
    key_file.write_bytes(KEY + struct.pack("<Q", _signing_stamp()))
    with _runner(key_file) as runner:
        assert runner.signing.active and runner.signing.key == KEY
        api = Client(runner, "api", 7)
        try:
            api.send(api.frame(_param_set(4.5), None))
            _until(runner, lambda: runner.signing.counters.unsigned == 1, "the unsigned PARAM_SET refused")
            api.send(api.frame(_param_set(4.5), KEY))
            _until(runner, lambda: runner.autopilot.params.get(PARAM) == pytest.approx(4.5), "signed set")
            runner.advance(0.5)
            frames = api.received()
            assert frames and all(_signed_by(f, KEY) for f in frames)
        finally:
            api.close()


def test_squeeze_sim_reports_the_signing_verdicts_on_exit(
    key_file: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    key_file.parent.mkdir(parents=True)
    key_file.write_bytes(KEY + struct.pack("<Q", _signing_stamp()))
    argv = ["--lockstep", "--duration", "0.2", "--no-sensors", "--no-log", "--api-port", "0", "--no-gcs"]
    assert sim_cli.main([*argv, "--set", f"autopilot.signing_key_file={key_file}"]) == 0
    out = capsys.readouterr().out
    assert "; signing: 0 accepted, refused 0 unsigned, 0 badly signed, 0 replayed, 0 SETUP_SIGNING" in out
    assert sim_cli.main(argv) == 0  # no key, nothing refused: no signing figures
    assert "signing:" not in capsys.readouterr().out
