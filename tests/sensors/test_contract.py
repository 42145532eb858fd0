"""One contract, every backend (STYLE 8): the real NatNet and serial drivers and their mocks behave
the same behind ``MocapSource`` / ``ArmImuSource``."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

from squeeze_onboard.drivers.arm_imu_serial import SerialArmImuSource
from squeeze_onboard.drivers.base import ArmImuSource, MocapSource
from squeeze_onboard.drivers.factory import make_arm_imu_source, make_mocap_source
from squeeze_onboard.drivers.mock_sources import MockArmImuSource, MockMocapSource
from squeeze_onboard.drivers.natnet_source import NatNetMocapSource
from squeeze_onboard.drivers.params import ArmImuParams, MocapParams
from squeeze_onboard.emulators.arm_imu_pty import ArmImuPty
from squeeze_onboard.emulators.natnet_server import NatNetServer
from squeeze_onboard.emulators.params import ArmImuEmulationParams, NatNetEmulationParams
from squeeze_onboard.topics import ArmImuSample, MocapPose
from tests.sensors.helpers import Feeder, make_state, wait_until

CLOCK_OFFSET_S = 1000.0  # the sources must stamp with the injected clock, not their own


def offset_clock() -> float:
    return time.monotonic() + CLOCK_OFFSET_S


@dataclass
class Backend:
    source: Any
    protocol: Any  # MocapSource or ArmImuSource
    message: Any
    channels: int
    silence: Callable[[], None]


@pytest.fixture(params=["natnet", "mock-mocap", "serial", "mock-imu"])
def backend(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Backend]:
    kind = request.param
    if kind == "natnet":
        server = NatNetServer(NatNetEmulationParams(command_port=0, data_port=0))
        with Feeder(server, make_state()) as feeder:
            params = MocapParams(command_port=server.command_port, poll_interval_s=0.02)
            yield Backend(NatNetMocapSource(params, clock=offset_clock), MocapSource, MocapPose, 1,
                          feeder.pause)
        server.close()
    elif kind == "mock-mocap":
        src = MockMocapSource(MocapParams(backend="mock"), clock=offset_clock)
        yield Backend(src, MocapSource, MocapPose, 1, src.pause)
    elif kind == "serial":
        pty = ArmImuPty(ArmImuEmulationParams(), link_path=tmp_path / "imu")
        with Feeder(pty, make_state()) as feeder:
            yield Backend(SerialArmImuSource(ArmImuParams(port=str(tmp_path / "imu")), clock=offset_clock),
                          ArmImuSource, ArmImuSample, 2, feeder.pause)
        pty.close()
    else:
        src_imu = MockArmImuSource(ArmImuParams(backend="mock"), clock=offset_clock)
        yield Backend(src_imu, ArmImuSource, ArmImuSample, 2, src_imu.pause)


@pytest.mark.integration
def test_source_contract(backend: Backend) -> None:
    source: Any = backend.source
    assert isinstance(source, backend.protocol)
    h0 = source.health()
    assert h0.samples_published == 0 and h0.stale
    assert all(math.isinf(a) for a in h0.channels_age_s) and len(h0.channels_age_s) == backend.channels

    got: list[Any] = []
    lock = threading.Lock()
    raised = threading.Event()

    def on_sample(msg: Any) -> None:
        with lock:
            got.append(msg)
            first = len(got) == 1
        if first:
            raised.set()
            raise RuntimeError("a consumer bug")  # must be counted, not kill the stream

    def count() -> int:
        with lock:
            return len(got)

    t_start = offset_clock()
    source.start(on_sample)
    try:
        with pytest.raises(RuntimeError):
            source.start(on_sample)  # one reader per source
        wait_until(lambda: count() >= 40, what="40 messages")
        assert raised.is_set()
        with lock:
            msgs = list(got)
        assert all(type(m) is backend.message for m in msgs)
        assert all(t_start <= m.timestamp_s <= offset_clock() for m in msgs)
        stamps = [m.timestamp_s for m in msgs]
        assert stamps == sorted(stamps)
        if backend.channels == 2:
            assert {m.arm_index for m in msgs} == {0, 1}
        h = source.health()
        assert h.connected and not h.stale
        assert h.samples_published >= len(msgs)
        assert all(r > 0 for r in h.channels_rate_hz)
        assert h.counter("callback_errors") == 1

        backend.silence()
        wait_until(lambda: source.health().stale, what="stale after the stream stops")
    finally:
        source.stop()
    n = count()
    source.stop()  # idempotent
    assert count() == n


def test_factory_picks_the_backend_from_config() -> None:
    assert isinstance(make_mocap_source(MocapParams(backend="mock")), MockMocapSource)
    assert isinstance(make_mocap_source(MocapParams()), NatNetMocapSource)
    assert isinstance(make_arm_imu_source(ArmImuParams(backend="mock")), MockArmImuSource)
    assert isinstance(make_arm_imu_source(ArmImuParams()), SerialArmImuSource)


def test_mock_sources_follow_their_functions_and_occlusion() -> None:
    mocap = MockMocapSource(MocapParams(backend="mock"))
    poses: list[MocapPose] = []
    mocap.start(poses.append)
    try:
        wait_until(lambda: len(poses) >= 3, what="mock poses")
        mocap.set_pose_function(lambda t: ((1.0, 2.0, -3.0), (1.0, 0.0, 0.0, 0.0)))
        n = len(poses)
        wait_until(lambda: len(poses) > n + 1, what="poses on the new trajectory")
        assert poses[-1].position_ned_m == pytest.approx((1.0, 2.0, -3.0), abs=2e-5)  # plus its jitter
        mocap.set_tracking(False)
        n = len(poses)
        wait_until(lambda: len(poses) > n + 1, what="untracked poses")
        assert not poses[-1].tracking_valid and math.isnan(poses[-1].position_ned_m[0])
    finally:
        mocap.stop()
    arms = MockArmImuSource(ArmImuParams(backend="mock"))
    samples: list[ArmImuSample] = []
    arms.set_sample_function(lambda t, arm: ((0.0, 0.0, float(arm)), (0.0, 0.0, -9.81)))
    arms.start(samples.append)
    try:
        wait_until(lambda: len(samples) >= 4, what="mock IMU samples")
    finally:
        arms.stop()
    assert all(s.gyro_arm_rad_s[2] == s.arm_index for s in samples)
