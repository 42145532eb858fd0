"""The NatNet server emulator against the real ``natnet`` 0.3.0 client library, and the mocap driver."""

from __future__ import annotations

import dataclasses
import itertools
import math
import socket
import struct
import threading
from collections.abc import Iterator
from contextlib import contextmanager

import numpy as np
import pytest
from natnet import NatNetClient

from squeeze_onboard.drivers.natnet_source import NatNetMocapSource
from squeeze_onboard.drivers.params import MocapParams
from squeeze_onboard.emulators.natnet_server import NatNetServer
from squeeze_onboard.emulators.params import NatNetEmulationParams
from squeeze_onboard.model.geometry import mass_properties
from squeeze_onboard.model.params import VehicleParams
from squeeze_onboard.model.rotations import quat_conjugate, quat_multiply, quat_to_rotation
from squeeze_onboard.sim.state import SimState
from squeeze_onboard.topics import MocapPose
from tests.sensors.helpers import Feeder, make_state, wait_until

pytestmark = pytest.mark.integration


def free_udp_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class Collector:
    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.poses: list[MocapPose] = []

    def __call__(self, pose: MocapPose) -> None:
        with self.lock:
            self.poses.append(pose)

    def count(self) -> int:
        with self.lock:
            return len(self.poses)

    def snapshot(self) -> list[MocapPose]:
        with self.lock:
            return list(self.poses)


@contextmanager
def streaming(emu: NatNetEmulationParams, state: SimState, mocap: MocapParams | None = None,
              vehicle: VehicleParams | None = None) -> Iterator[tuple[NatNetServer, NatNetMocapSource,
                                                                       Collector, Feeder]]:
    server = NatNetServer(emu, vehicle=vehicle)
    params = mocap or MocapParams()
    params = dataclasses.replace(params, command_port=server.command_port, data_port=server.data_port,
                                 multicast=emu.multicast, poll_interval_s=0.02)
    source = NatNetMocapSource(params)
    got = Collector()
    feeder = Feeder(server, state)
    try:
        with feeder:
            source.start(got)
            try:
                yield server, source, got, feeder
            finally:
                source.stop()
    finally:
        server.close()


def angle_between(q1: tuple[float, ...], q2: np.ndarray) -> float:
    d = quat_multiply(quat_conjugate(np.asarray(q1)), q2)
    return 2.0 * math.atan2(float(np.linalg.norm(d[1:])), abs(float(d[0])))


def test_real_client_parses_server_info_model_def_and_frames() -> None:
    server = NatNetServer(NatNetEmulationParams(command_port=0, data_port=0))
    state = make_state()
    client = NatNetClient(server_ip_address="127.0.0.1", local_ip_address="127.0.0.1",
                          command_port=server.command_port, data_port=server.data_port, use_multicast=False)
    frames: list[object] = []
    descs: list[object] = []
    client.on_data_frame_received_event.handlers.append(frames.append)
    client.on_data_description_received_event.handlers.append(descs.append)
    with Feeder(server, state):
        client.connect(timeout=5.0)
        try:
            info = client.server_info
            assert info is not None and info.application_name == "Motive"
            assert str(info.nat_net_protocol_version) == "3.1.0.0"
            client.request_modeldef()
            client.run_async()
            wait_until(lambda: len(frames) >= 5 and len(descs) >= 1, what="frames and model definitions")
        finally:
            client.shutdown()
    server.close()
    (rb_desc,) = descs[0].rigid_bodies  # type: ignore[attr-defined]
    assert (rb_desc.name, rb_desc.id_num) == ("squeeze", 1)
    assert len(rb_desc.markers) == 4
    frame = frames[-1]
    (rb,) = frame.rigid_bodies  # type: ignore[attr-defined]
    assert rb.tracking_valid is True and rb.id_num == 1
    # Y-up: Motive (x, y, z) = (north, up, east)
    np.testing.assert_allclose(rb.pos, (1.0, 0.8, -2.0), atol=0.003)
    suffix = frame.suffix  # type: ignore[attr-defined]
    assert suffix.stamp_transmit > suffix.stamp_camera_mid_exposure
    assert frame.prefix.frame_number > frames[0].prefix.frame_number  # type: ignore[attr-defined]


def test_driver_publishes_ned_poses_within_noise_and_motive_latency() -> None:
    emu = NatNetEmulationParams(command_port=0, data_port=0, position_noise_std_m=0.0005,
                                attitude_noise_std_rad=0.002, latency_s=0.004, latency_jitter_s=0.0)
    state = make_state(quat_wxyz=(math.cos(0.4), 0.1, -0.05, math.sin(0.4)))
    q_true = np.asarray(state.quat_wxyz) / np.linalg.norm(state.quat_wxyz)
    with streaming(emu, state) as (_server, source, got, _):
        wait_until(lambda: got.count() >= 30, what="30 poses")
        health = source.health()
    poses = got.snapshot()
    assert source.rigid_body_id == 1  # resolved by name from the model definitions
    assert all(p.tracking_valid and p.rigid_body_id == 1 for p in poses)
    pos = np.array([p.position_ned_m for p in poses])
    np.testing.assert_allclose(pos.mean(axis=0), state.position_ned_m, atol=5 * 0.0005)
    assert np.all(np.abs(pos - state.position_ned_m) < 6 * 0.0005)
    assert max(angle_between(p.quat_ned_frd_wxyz, q_true) for p in poses) < 6 * 0.002 * math.sqrt(3)
    assert all(p.capture_latency_s == pytest.approx(0.004, abs=1e-6) for p in poses)
    numbers = [p.frame_number for p in poses]
    assert numbers == sorted(set(numbers))
    assert health.connected and not health.stale
    assert 60.0 < health.channels_rate_hz[0] < 200.0


def test_garbage_datagrams_to_the_client_are_survived() -> None:
    emu = NatNetEmulationParams(command_port=0, data_port=0)
    with streaming(emu, make_state()) as (server, source, got, _):
        wait_until(lambda: got.count() >= 5 and bool(server.clients), what="first poses")
        (client_addr,) = server.clients
        rng = np.random.default_rng(11)
        garbage = [
            b"",
            b"\x07",
            struct.pack("<HH", 7, 4) + b"\x01\x00\x00\x00",  # a frame cut after its number
            struct.pack("<HH", 5, 100) + rng.bytes(100),  # a model definition of noise
            struct.pack("<HH", 7, 400) + rng.bytes(400),
            rng.bytes(1000),
        ]
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            for _ in range(5):
                for g in garbage:
                    s.sendto(g, client_addr)
        wait_until(lambda: source.health().counter("parse_errors") >= 5, what="garbage counted")
        before = got.count()
        wait_until(lambda: got.count() >= before + 20, what="poses after garbage")
        assert source.health().connected


def test_untracked_frames_outages_and_stale_detection() -> None:
    emu = NatNetEmulationParams(command_port=0, data_port=0, untracked_windows_s=((0.0, 0.3),),
                                dropout_probability=0.1)
    with streaming(emu, make_state()) as (server, source, got, feeder):
        wait_until(lambda: any(p.tracking_valid for p in got.snapshot()), what="tracking after occlusion")
        poses = got.snapshot()
        invalid = [p for p in poses if not p.tracking_valid]
        assert invalid, "the occlusion window at the start must produce untracked frames"
        assert all(math.isnan(p.position_ned_m[0]) and math.isnan(p.quat_ned_frd_wxyz[0]) for p in invalid)
        wait_until(lambda: server.counters.frames_dropped_random > 3, what="dropouts")
        numbers = [p.frame_number for p in got.snapshot()]
        assert any(b - a > 1 for a, b in itertools.pairwise(numbers))  # gaps show drops
        assert not source.health().stale
        feeder.pause()  # Motive stops streaming
        wait_until(lambda: source.health().stale, what="stale stream")
        wait_until(lambda: source.health().counter("stale_events") == 1, what="one stale event")


def loopback_multicast_works(group: str, port: int) -> bool:
    """Whether this kernel delivers multicast on 127.0.0.1 (the test skips, rather than fails, if not)."""
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx, \
                socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            rx.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            rx.bind((group, port))
            rx.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP,
                          socket.inet_aton(group) + socket.inet_aton("127.0.0.1"))
            rx.settimeout(1.0)
            tx.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_IF, socket.inet_aton("127.0.0.1"))
            tx.sendto(b"probe", (group, port))
            return rx.recv(16) == b"probe"
    except OSError:
        return False


def test_multicast_on_loopback() -> None:
    port = free_udp_port()
    emu = NatNetEmulationParams(command_port=0, data_port=port, multicast=True)
    if not loopback_multicast_works(emu.multicast_address, port):
        pytest.skip("this kernel does not deliver multicast on loopback")
    with streaming(emu, make_state()) as (server, _source, got, _):
        wait_until(lambda: got.count() >= 10, what="multicast poses")
        assert server.counters.datagrams_sent >= 10
        assert server.clients  # NAT_CONNECT was answered even in multicast


def test_rigid_body_by_id_and_foreign_bodies_ignored() -> None:
    emu = NatNetEmulationParams(command_port=0, data_port=0, rigid_body_id=7, rigid_body_name="other")
    with streaming(emu, make_state(), MocapParams(rigid_body_name="", rigid_body_id=7)) as (_s, src, got, _):
        wait_until(lambda: got.count() >= 5, what="poses of body 7")
        assert all(p.rigid_body_id == 7 for p in got.snapshot())
    with streaming(emu, make_state(), MocapParams(rigid_body_name="", rigid_body_id=3)) as (_s, src, got, _):
        wait_until(lambda: src.health().counter("body_missing") >= 5, what="frames without body 3")
        assert got.count() == 0


def test_unfolded_cg_origin_follows_the_fold() -> None:
    vehicle = VehicleParams()
    beta = (0.9, math.pi / 2)
    state = make_state(beta_rad=beta)
    emu = NatNetEmulationParams(command_port=0, data_port=0, rigid_body_origin="unfolded_cg",
                                position_noise_std_m=0.0, attitude_noise_std_rad=0.0)
    with streaming(emu, state, vehicle=vehicle) as (_s, _src, got, _):
        wait_until(lambda: got.count() >= 3, what="poses")
    offset_q = (mass_properties(vehicle, math.pi / 2, math.pi / 2).cg_m
                - mass_properties(vehicle, *beta).cg_m)
    assert np.linalg.norm(offset_q) > 0.005  # the fold moves the CG by millimetres to centimetres
    expected = np.asarray(state.position_ned_m) + quat_to_rotation(np.asarray(state.quat_wxyz)) @ offset_q
    np.testing.assert_allclose(got.snapshot()[-1].position_ned_m, expected, atol=1e-5)


def test_server_counts_malformed_commands_and_answers_unknown_ones() -> None:
    server = NatNetServer(NatNetEmulationParams(command_port=0, data_port=0))
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.settimeout(5.0)
            s.bind(("127.0.0.1", 0))
            dest = ("127.0.0.1", server.command_port)
            s.sendto(b"\x00", dest)
            s.sendto(struct.pack("<HH", 0, 10) + b"x", dest)  # size field lies
            s.sendto(struct.pack("<HH", 77, 0), dest)
            wait_until(lambda: server.poll() >= 0 and server.counters.commands_received >= 3,
                       what="commands read")
            reply, _ = s.recvfrom(100)
        assert struct.unpack_from("<H", reply)[0] == 100  # NAT_UNRECOGNIZED_REQUEST
        assert server.counters.bad_commands == 2
        assert server.counters.unknown_commands == 1
        assert not server.clients
    finally:
        server.close()


def test_emulator_needs_the_vehicle_for_unfolded_cg() -> None:
    with pytest.raises(ValueError, match="vehicle"):
        NatNetServer(NatNetEmulationParams(command_port=0, data_port=0, rigid_body_origin="unfolded_cg"))


def test_a_stray_server_info_packet_makes_the_driver_reconnect() -> None:
    emu = NatNetEmulationParams(command_port=0, data_port=0)
    with streaming(emu, make_state()) as (server, source, got, _):
        wait_until(lambda: got.count() >= 5 and bool(server.clients), what="first poses")
        (client_addr,) = server.clients
        fake = b"Evil".ljust(256, b"\0") + bytes((9, 9, 0, 0)) + bytes((2, 0, 0, 0))  # claims NatNet 2.0
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.sendto(struct.pack("<HH", 1, len(fake)) + fake, client_addr)
        wait_until(lambda: source.health().counter("protocol_changes") >= 1, what="protocol change seen")
        wait_until(lambda: source.health().counter("connects") >= 2, what="reconnect")
        before = got.count()
        wait_until(lambda: got.count() >= before + 10, what="poses after reconnect")


def test_driver_reconnects_to_a_restarted_server() -> None:
    emu = NatNetEmulationParams(command_port=0, data_port=0)
    state = make_state()
    first = NatNetServer(emu)
    port = first.command_port
    params = MocapParams(command_port=port, poll_interval_s=0.02, reconnect_after_stale_s=0.3,
                         connect_timeout_s=0.5, reconnect_backoff_s=0.1)
    source = NatNetMocapSource(params)
    got = Collector()
    try:
        with Feeder(first, state):
            source.start(got)
            wait_until(lambda: got.count() >= 5, what="poses from the first server")
        first.close()  # Motive quits; its successor knows no clients
        second = NatNetServer(dataclasses.replace(emu, command_port=port))
        try:
            with Feeder(second, state):
                before = got.count()
                wait_until(lambda: got.count() >= before + 10, what="poses from the restarted server")
            h = source.health()
            assert h.counter("stale_reconnects") >= 1 and h.counter("connects") >= 2
        finally:
            second.close()
    finally:
        source.stop()


def test_a_still_window_streams_the_pose_of_its_start_with_fresh_noise_while_the_body_moves() -> None:
    """still_windows_s: a solver locked onto a ghost: no two frames alike, none follows the body."""
    emu = NatNetEmulationParams(command_port=0, data_port=0, still_windows_s=((0.0, 1.0e6),),
                                position_noise_std_m=0.0005)
    start = make_state(position_ned_m=(1.0, -2.0, -0.8))
    with streaming(emu, start) as (_server, _source, got, feeder):
        wait_until(lambda: got.count() >= 10, what="poses at the start")
        with feeder.lock:
            feeder.state = make_state(position_ned_m=(1.5, -2.0, -0.8))  # the body moves 0.5 m north
        moved = got.count()
        wait_until(lambda: got.count() >= moved + 20, what="poses after the move")
    pos = np.array([p.position_ned_m for p in got.snapshot()])
    np.testing.assert_allclose(pos, np.tile((1.0, -2.0, -0.8), (len(pos), 1)), atol=6 * 0.0005)
    assert len({tuple(p) for p in pos}) == len(pos), "a frame repeated: that is frozen_windows_s"
