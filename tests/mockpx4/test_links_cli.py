"""Transports (UDP peer learning, pty), the runner's lockstep API, the CLI's config errors and info file."""

from __future__ import annotations

import contextlib
import json
import os
import socket
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mav

from squeeze_onboard import sim_cli
from squeeze_onboard.mockpx4.link import SerialEndpoint, UdpEndpoint
from squeeze_onboard.model.params import VehicleParams
from squeeze_onboard.sim import World
from squeeze_onboard.sim_config import SimConfig, load_sim_config
from squeeze_onboard.simulator.runner import SimRunner
from tests.mockpx4.helpers import wait_until

IO_TIMEOUT_S = 2.0
REPO_ROOT = Path(__file__).resolve().parents[2]


def _heartbeat() -> object:
    return mav.MAVLink_heartbeat_message(2, 12, 1, 0, 3, 3)


def test_udp_endpoint_replies_to_the_peer_that_talked() -> None:
    with (
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as default_remote,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as peer,
    ):
        default_remote.bind(("127.0.0.1", 0))
        peer.bind(("127.0.0.1", 0))
        peer.settimeout(IO_TIMEOUT_S)
        default_remote.settimeout(IO_TIMEOUT_S)
        ep = UdpEndpoint("api", ("127.0.0.1", 0), default_remote.getsockname(), 1, 1)
        try:
            ep.send([_heartbeat()])
            assert default_remote.recv(1024)[0] == 0xFD  # MAVLink 2 frame
            gcs = mav.MAVLink(None, srcSystem=255, srcComponent=190)
            peer.sendto(_heartbeat().pack(gcs) + b"\x00garbage", ep.bound)
            got: list[object] = []
            wait_until(lambda: bool(got.extend(ep.receive()) or got), IO_TIMEOUT_S, "the peer's heartbeat")
            assert got[0].get_srcSystem() == 255  # type: ignore[attr-defined]
            ep.send([_heartbeat()])
            parsed = mav.MAVLink(None).parse_buffer(peer.recv(1024))
            assert parsed and parsed[0].get_type() == "HEARTBEAT"
        finally:
            ep.close()


def test_pty_endpoint_speaks_mavlink() -> None:
    ep = SerialEndpoint("serial", "pty", 921600, 1, 1)
    fd = os.open(ep.path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    try:
        ep.send([_heartbeat()])
        buf = b""

        def read() -> bool:
            nonlocal buf
            with contextlib.suppress(BlockingIOError):
                buf += os.read(fd, 4096)
            return bool(mav.MAVLink(None).parse_buffer(buf))

        wait_until(read, IO_TIMEOUT_S, "a heartbeat on the pty")
        os.write(fd, _heartbeat().pack(mav.MAVLink(None, srcSystem=42, srcComponent=1)))
        got: list[object] = []
        wait_until(lambda: bool(got.extend(ep.receive()) or got), IO_TIMEOUT_S, "the client's heartbeat")
        assert got[0].get_srcSystem() == 42  # type: ignore[attr-defined]
    finally:
        os.close(fd)
        ep.close()


def _runner(seed: int) -> SimRunner:
    cfg = load_sim_config(None, ["autopilot.api_bind_port=0", "autopilot.gcs_enabled=false"])
    world = World("open", (0.0, 0.0, 0.0), (0.0, 0.0, -1.0), 0.0, ())
    return SimRunner(cfg, VehicleParams(), world, seed=seed, lockstep=True, enable_sensors=False)


def test_lockstep_advance_is_repeatable() -> None:
    from tests.mockpx4.helpers import command, origin_message, vision_of

    def flight(seed: int) -> np.ndarray:
        with _runner(seed) as r:
            link = 0
            r.autopilot.handle_message(link, origin_message(), 0.0)  # Hold and Takeoff need a global origin
            for k in range(700):
                r.autopilot.handle_message(link, vision_of(r.state, r.sim_time_s), r.sim_time_s)
                if k == 400:  # after EKF2's start-up ("horizontal position unstable" for ev_startup_s)
                    r.autopilot.handle_message(link, command(400, 1.0), r.sim_time_s)
                if k == 410:
                    r.autopilot.handle_message(link, command(22, *[float("nan")] * 7), r.sim_time_s)
                r.advance(r.tick_s)
            assert r.autopilot.armed
            return np.array(r.state.position_ned_m)

    a, b = flight(5), flight(5)
    np.testing.assert_array_equal(a, b)
    assert a[2] < -0.3  # it took off


def test_cli_reports_bad_config_with_the_key(capsys: pytest.CaptureFixture[str]) -> None:
    assert sim_cli.main(["--set", "autopilot.loop_rate_hz=5", "--no-sensors", "--no-log"]) == 2
    assert "autopilot.loop_rate_hz" in capsys.readouterr().err
    assert (
        sim_cli.main(
            ["--set", "autopilot.px4_params=[NOPE=1]", "--no-sensors", "--api-port", "0", "--no-gcs"]
        )
        == 2
    )
    assert "NOPE" in capsys.readouterr().err
    assert sim_cli.main(["--world", "no_such_world", "--no-sensors", "--no-log"]) == 2


def test_cli_runs_and_writes_info_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    info = tmp_path / "info.json"
    seen: dict[str, object] = {}
    original = SimRunner.write_info_file

    def spy(self: SimRunner, path: str | Path) -> None:
        original(self, path)
        seen.update(json.loads(Path(path).read_text()))

    SimRunner.write_info_file = spy  # type: ignore[method-assign]
    try:
        code = sim_cli.main(
            [
                "--duration",
                "0.2",
                "--lockstep",
                "--api-port",
                "0",
                "--gcs-port",
                "0",
                "--natnet-command-port",
                "0",
                "--natnet-data-port",
                "0",
                "--serial",
                "pty",
                "--info-file",
                str(info),
                "--log-dir",
                str(tmp_path / "log"),
            ]
        )
    finally:
        SimRunner.write_info_file = original  # type: ignore[method-assign]
    assert code == 0
    out = capsys.readouterr().out
    assert "MAVLink api: udp bind 127.0.0.1:" in out and "NatNet" in out and "arm IMUs" in out
    assert seen["pid"] == os.getpid() and set(seen["mavlink"]) == {"api", "gcs", "serial"}  # type: ignore[arg-type]
    assert seen["arm_imu_pty"] and seen["natnet"]["command_port"] > 0  # type: ignore[index]
    assert not info.exists()  # removed on exit: a stale file would point at dead ports
    assert (tmp_path / "log" / "ground_truth.csv").read_text().count("\n") > 10


def test_repository_sim_yaml_autopilot_section_is_the_defaults() -> None:
    cfg = load_sim_config(REPO_ROOT / "config" / "sim.yaml")
    assert cfg.autopilot == SimConfig().autopilot


@contextlib.contextmanager
def _app_socket_and_config(window: str) -> Iterator[tuple[socket.socket, SimConfig, World]]:
    """The app's end of the API link (a non-blocking UDP socket), a simulator config streaming to it
    with one fault window set, and an open world."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as app:
        app.bind(("127.0.0.1", 0))
        app.setblocking(False)
        cfg = load_sim_config(
            None,
            [
                "autopilot.api_bind_port=0",
                f"autopilot.api_remote_port={app.getsockname()[1]}",
                "autopilot.gcs_enabled=false",
                window,
            ],
        )
        yield app, cfg, World("open", (0.0, 0.0, 0.0), (0.0, 0.0, -1.0), 0.0, ())


def test_a_link_outage_window_cuts_every_mavlink_message_both_ways() -> None:
    """autopilot.link_outage_windows_s: nothing sent in the window, what arrives in it is dropped (not
    queued for later), and the link comes back after it."""
    with _app_socket_and_config("autopilot.link_outage_windows_s=[[1.0, 2.0]]") as (app, cfg, world):
        gcs = mav.MAVLink(None, srcSystem=255, srcComponent=190)

        def drain() -> int:
            n = 0
            with contextlib.suppress(BlockingIOError):
                while True:
                    app.recv(65536)
                    n += 1
            return n

        with SimRunner(cfg, VehicleParams(), world, lockstep=True, enable_sensors=False) as r:
            api = r.endpoints[0][1]
            assert isinstance(api, UdpEndpoint)
            r.advance(0.9)
            wait_until(lambda: drain() > 0, IO_TIMEOUT_S, "the autopilot's streams before the outage")
            r.advance(0.15)  # into the window
            drain()
            for _ in range(5):
                app.sendto(_heartbeat().pack(gcs), api.bound)
            wait_until(lambda: (r.advance(r.tick_s), r.link_dropped_rx)[1] >= 5, IO_TIMEOUT_S,
                       "the app's heartbeats read and dropped in the outage")
            r.advance(0.5)
            assert r.sim_time_s < 2.0
            assert drain() == 0, "the autopilot sent in its link outage"
            assert r.link_dropped_tx > 0
            r.advance(2.1 - r.sim_time_s)  # past the window
            wait_until(lambda: drain() > 0, IO_TIMEOUT_S, "the autopilot's streams after the outage")
            assert r.link_dropped_rx == 5


def test_a_link_outage_window_must_end_after_it_starts() -> None:
    from squeeze_onboard.errors import ConfigError

    with pytest.raises(ConfigError, match="link_outage_windows_s"):
        load_sim_config(None, ["autopilot.link_outage_windows_s=[[2.0, 1.0]]"])


def test_a_reboot_window_silences_the_autopilot_then_boots_it_afresh_with_its_saved_parameters() -> None:
    """autopilot.reboot_windows_s: silent in the window; after it a new boot (disarmed, fresh boot
    time) that kept a parameter set before the reboot (PX4 saves every change) and talks on the same link."""
    with _app_socket_and_config("autopilot.reboot_windows_s=[[1.0, 2.0]]") as (app, cfg, world):
        parser = mav.MAVLink(None)

        def received() -> list[object]:
            out: list[object] = []
            with contextlib.suppress(BlockingIOError):
                while True:
                    out += parser.parse_buffer(app.recv(65536)) or []
            return out

        with SimRunner(cfg, VehicleParams(), world, lockstep=True, enable_sensors=False) as r:
            first = r.autopilot
            first.params.set("COM_OF_LOSS_T", 3.0)
            r.advance(0.9)
            wait_until(lambda: received() != [], IO_TIMEOUT_S, "the autopilot's streams before the reboot")
            r.advance(0.2)
            received()
            r.advance(0.7)
            assert r.sim_time_s < 2.0 and r.reboots == 1
            assert received() == [], "the autopilot sent while rebooting"
            r.advance(2.3 - r.sim_time_s)
            assert r.autopilot is not first and not r.autopilot.armed
            assert r.autopilot.params.get("COM_OF_LOSS_T") == pytest.approx(3.0)
            times: list[int] = []

            def booted_again() -> bool:
                r.advance(r.tick_s)
                times.extend(m.time_boot_ms for m in received() if m.get_type() == "ATTITUDE")
                return bool(times)

            wait_until(booted_again, IO_TIMEOUT_S, "the rebooted autopilot's streams")
            assert times[0] < 1000, f"boot time {times[0]} ms: not a fresh boot"
