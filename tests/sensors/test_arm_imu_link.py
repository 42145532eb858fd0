"""The arm-IMU pty emulator and the serial driver, end to end over a real pseudo-terminal."""

from __future__ import annotations

import os
import threading
from pathlib import Path

import numpy as np
import pytest
import serial

from squeeze_onboard.drivers.arm_imu_serial import SerialArmImuSource
from squeeze_onboard.drivers.params import ArmImuParams
from squeeze_onboard.emulators.arm_imu_pty import ArmImuPty
from squeeze_onboard.emulators.params import ArmImuEmulationParams
from squeeze_onboard.protocol.arm_imu import ArmImuDecoder, ArmImuFrame
from squeeze_onboard.topics import ArmImuSample
from tests.sensors.helpers import WAIT_TIMEOUT_S, Feeder, make_state, wait_until

QUIET = ArmImuEmulationParams(gyro_noise_std_rad_s=0.0, accel_noise_std_m_s2=0.0, gyro_bias_std_rad_s=0.0,
                              accel_bias_std_m_s2=0.0, gyro_bias_walk_rad_s_sqrt_s=0.0,
                              accel_bias_walk_m_s2_sqrt_s=0.0, latency_s=0.0)


def read_frames(port: str, decoder: ArmImuDecoder) -> list[ArmImuFrame]:
    fd = os.open(port, os.O_RDONLY | os.O_NONBLOCK | os.O_NOCTTY)
    out: list[ArmImuFrame] = []
    try:
        while True:
            try:
                chunk = os.read(fd, 4096)
            except BlockingIOError:
                break
            if not chunk:
                break
            out += decoder.feed(chunk)
    finally:
        os.close(fd)
    return out


def test_emulator_streams_truth_at_rate_with_board_clock() -> None:
    state = make_state()
    with ArmImuPty(QUIET) as pty:
        for k in range(1, 101):  # 0.1 s of a 1 kHz sim
            pty.tick(k * 0.001, state)
        frames = read_frames(pty.port, ArmImuDecoder())
    # samples at t = 0.005 .. 0.100 (sample k at k / 200 Hz, first due at the first tick's ceiling)
    assert len(frames) == 2 * 20
    for arm in (0, 1):
        mine = [f for f in frames if f.arm_index == arm]
        assert [f.sequence for f in mine] == list(range(20))
        np.testing.assert_allclose(mine[0].gyro_arm_rad_s, state.arm_gyro_rad_s[arm], rtol=1e-6)
        np.testing.assert_allclose(mine[0].accel_arm_m_s2, state.arm_specific_force_m_s2[arm], rtol=1e-6)
        dt_us = np.diff([f.board_time_us for f in mine])
        # 5 ms per sample on a clock running 20 ppm fast
        np.testing.assert_allclose(dt_us, 5000 * (1 + QUIET.board_clock_drift_ppm * 1e-6), atol=1.0)


def test_noise_and_bias_statistics_and_seed() -> None:
    params = ArmImuEmulationParams(gyro_bias_walk_rad_s_sqrt_s=0.0, accel_bias_walk_m_s2_sqrt_s=0.0,
                                   latency_s=0.0)
    state = make_state()

    def run() -> list[ArmImuFrame]:
        decoder = ArmImuDecoder()
        out: list[ArmImuFrame] = []
        with ArmImuPty(params) as pty:
            for k in range(1, 2001):
                pty.tick(k * 0.001, state)
                if k % 50 == 0:  # read before the pty buffer fills
                    out += read_frames(pty.port, decoder)
        return out

    a, b = run(), run()
    assert a == b  # seeded: identical streams
    gyro0 = np.array([f.gyro_arm_rad_s for f in a if f.arm_index == 0])
    assert len(gyro0) == 400
    err = gyro0 - state.arm_gyro_rad_s[0]
    # the spread is the white noise; the mean is the turn-on bias (a few sigma of its std at most)
    np.testing.assert_allclose(err.std(axis=0), params.gyro_noise_std_rad_s, rtol=0.2)
    assert np.all(np.abs(err.mean(axis=0)) < 4 * params.gyro_bias_std_rad_s)


def test_dropouts_outages_and_a_reader_that_never_reads() -> None:
    params = ArmImuEmulationParams(dropout_probability=0.2, outage_windows_s=((0.5, 1.0),))
    state = make_state()
    with ArmImuPty(params) as pty:
        for k in range(1, 5001):  # 5 s, nobody reading: must not block, must drop whole frames
            pty.tick(k * 0.001, state)
        c = pty.counters
        assert c.frames_skipped_outage == 2 * 100
        expected_drops = 0.2 * (2 * 1000 - 200)
        assert abs(c.frames_dropped_random - expected_drops) < 5 * np.sqrt(expected_drops)
        assert c.frames_dropped_full > 0  # the pty buffer filled
        frames = read_frames(pty.port, decoder := ArmImuDecoder())
        assert frames  # what fitted in the buffer is whole, decodable frames
        assert decoder.counters.crc_errors == 0


def test_unplug_removes_the_device_and_replug_repoints_the_link(tmp_path: Path) -> None:
    link = tmp_path / "arm_imu"
    with ArmImuPty(QUIET, link_path=link) as pty:
        first = pty.slave_path
        assert first is not None and os.path.realpath(link) == first
        pty.unplug()
        assert not link.exists() and pty.slave_path is None
        pty.tick(0.1, make_state())  # ticking while unplugged is harmless
        assert pty.counters.frames_skipped_unplugged > 0
        pty.replug()
        assert pty.slave_path is not None and os.path.realpath(link) == pty.slave_path
    assert not link.exists()


@pytest.mark.integration
def test_serial_driver_end_to_end_with_garbage_and_replug(tmp_path: Path) -> None:
    link = tmp_path / "arm_imu"
    pty = ArmImuPty(ArmImuEmulationParams(), link_path=link)
    samples: list[ArmImuSample] = []
    lock = threading.Lock()

    def on_sample(s: ArmImuSample) -> None:
        with lock:
            samples.append(s)

    def count(arm: int | None = None) -> int:
        with lock:
            return sum(1 for s in samples if arm is None or s.arm_index == arm)

    source = SerialArmImuSource(ArmImuParams(port=str(link), reconnect_backoff_initial_s=0.01,
                                             reconnect_backoff_max_s=0.05))
    state = make_state()
    with Feeder(pty, state) as feeder:
        source.start(on_sample)
        try:
            wait_until(lambda: count(0) >= 20 and count(1) >= 20, what="samples from both arms")
            with lock:
                s0 = next(s for s in reversed(samples) if s.arm_index == 0)
            np.testing.assert_allclose(s0.gyro_arm_rad_s, state.arm_gyro_rad_s[0], atol=0.05)
            np.testing.assert_allclose(s0.accel_arm_m_s2, state.arm_specific_force_m_s2[0], atol=0.5)

            # line noise: random bytes and a torn frame in the middle of the stream
            rng = np.random.default_rng(3)
            with feeder.lock:
                pty.inject(rng.integers(0, 256, 300).astype(np.uint8).tobytes())
                pty.inject(b"\xa5\x5a\x01\x20" + bytes(10))
            before = count()
            wait_until(lambda: count() >= before + 40, what="samples after garbage")
            h = source.health()
            assert h.counter("bytes_discarded") >= 300
            assert h.counter("resyncs") >= 1
            assert h.connected and not h.stale

            # unplug: the driver sees the hang-up, retries, and resumes on the new pty
            with feeder.lock:
                pty.unplug()
            wait_until(lambda: source.health().counter("disconnects") >= 1, what="disconnect detected")
            wait_until(lambda: source.health().stale, what="stale while unplugged")
            with feeder.lock:
                pty.replug()
            before = count()
            wait_until(lambda: count() >= before + 40, what="samples after replug")
            h = source.health()
            assert h.counter("opens") >= 2 and h.connected
            seqs = [s.sequence for s in samples if s.arm_index == 1]
            assert len(seqs) > 40
            times = [s.timestamp_s for s in samples]
            assert times == sorted(times)
        finally:
            source.stop()
    pty.close()
    n = count()
    assert source.health().connected is False
    assert count() == n  # nothing after stop()


def test_driver_retries_a_missing_port_without_raising(tmp_path: Path) -> None:
    source = SerialArmImuSource(ArmImuParams(port=str(tmp_path / "nothing"), reconnect_backoff_initial_s=0.01,
                                             reconnect_backoff_max_s=0.02))
    source.start(lambda s: None)
    try:
        wait_until(lambda: source.health().counter("open_failures") >= 3, what="open retries")
        assert not source.health().connected
    finally:
        source.stop()


def test_pyserial_opens_the_pty_like_a_device() -> None:
    with ArmImuPty(QUIET) as pty:
        with serial.Serial(pty.port, 460800, timeout=WAIT_TIMEOUT_S) as ser:
            ser.reset_input_buffer()
            pty.tick(0.0, make_state())
            pty.tick(0.005, make_state())
            data = ser.read(4 * 38)
        frames = ArmImuDecoder().feed(data)
        assert [(f.arm_index, f.sequence) for f in frames] == [(0, 0), (1, 0), (0, 1), (1, 1)]


def test_a_stuck_window_repeats_the_last_reading_and_a_garbage_window_sends_no_frame() -> None:
    """sensors.arm_imu.stuck_windows_s and garbage_windows_s (the fault matrix's stuck and garbled line)."""
    import dataclasses

    moving = make_state(arm_gyro_rad_s=((1.0, 0.0, 0.0), (0.0, 1.0, 0.0)))
    still = make_state(arm_gyro_rad_s=((0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    stuck = dataclasses.replace(QUIET, rate_hz=100.0, stuck_windows_s=((0.1, 0.2),))
    with ArmImuPty(stuck) as pty:
        for k in range(1, 31):  # moving until 0.1 s, then still: the stuck window keeps the moving reading
            pty.tick(k * 0.01, moving if k <= 9 else still)
        frames = read_frames(pty.port, ArmImuDecoder())
    gyro0 = [f.gyro_arm_rad_s[0] for f in frames if f.arm_index == 0]
    assert gyro0[:19] == pytest.approx([1.0] * 19)  # 0.01 to 0.19 s: the moving reading, stuck from 0.1 s
    assert gyro0[19:] == pytest.approx([0.0] * len(gyro0[19:]))  # from 0.2 s (after the window): still
    assert len({f.sequence for f in frames if f.arm_index == 0}) == len(gyro0)  # fresh sequence numbers

    garbled = dataclasses.replace(QUIET, rate_hz=100.0, garbage_windows_s=((0.1, 0.2),))
    with ArmImuPty(garbled) as pty:
        for k in range(1, 31):
            pty.tick(k * 0.01, moving)
        decoder = ArmImuDecoder()
        frames = read_frames(pty.port, decoder)
        assert pty.counters.garbage_bytes_written > 0
    times = sorted({f.board_time_us for f in frames})
    assert len(times) == 20  # 0.01-0.09 s and 0.2-0.3 s: nothing decodable from the window's 10 samples
