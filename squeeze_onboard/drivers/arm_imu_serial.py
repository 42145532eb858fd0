"""The arm-IMU hub over a serial line: pyserial, the protocol decoder, reconnect after unplug.

``SerialArmImuSource`` runs one named thread: open the port (retrying with exponential backoff while
it does not exist), read what arrives, feed ``protocol.arm_imu.ArmImuDecoder``, publish each valid
frame as ``topics.ArmImuSample`` through the callback. A vanished port (USB unplugged, the
simulator's pty closed: ``SerialException`` or ``OSError``) closes it and goes back to reopening the
same path, so a /dev/serial/by-id link or the simulator's symlink brings it back. Garbage on the line
costs only the frames it hits (the decoder resyncs and counts). Frames flagged STATUS_SENSOR_FAULT
are dropped and counted: their values are not measurements.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
from typing import Any

import serial

from squeeze_onboard.drivers.base import ChannelMonitor, Clock, ConsumedCallback, ImuCallback, SourceHealth
from squeeze_onboard.drivers.params import ArmImuParams
from squeeze_onboard.protocol.arm_imu import (
    ARM_COUNT,
    STATUS_ACCEL_SATURATED,
    STATUS_GYRO_SATURATED,
    STATUS_HUB_OVERRUN,
    STATUS_SENSOR_FAULT,
    UINT16_MOD,
    UINT32_MOD,
    ArmImuDecoder,
    ArmImuFrame,
    WrapUnwrapper,
)
from squeeze_onboard.topics import ArmImuSample

log = logging.getLogger(__name__)

_US_PER_S = 1e6
_READ_CHUNK_MAX = 4096  # bytes per read call: one pty buffer
_JOIN_TIMEOUT_S = 5.0


class SerialArmImuSource:
    """``ArmImuSource`` over pyserial (see module doc)."""

    def __init__(self, params: ArmImuParams, *, clock: Clock = time.monotonic,
                 serial_factory: Any = None) -> None:
        self._p = params
        self._clock = clock
        self._serial_factory = serial_factory or serial.Serial
        self._decoder = ArmImuDecoder()
        self._monitor = ChannelMonitor(
            ARM_COUNT,
            stale_timeout_s=params.stale_timeout_s,
            rate_window_s=params.rate_window_s,
            rate_min_hz=params.expected_rate_hz * (1.0 - params.rate_tolerance),
            rate_max_hz=params.expected_rate_hz * (1.0 + params.rate_tolerance),
        )
        self._time_unwrap = [WrapUnwrapper(UINT32_MOD) for _ in range(ARM_COUNT)]
        self._last_seq: list[int | None] = [None] * ARM_COUNT
        self._lock = threading.Lock()
        self._counts: dict[str, int] = dict.fromkeys(
            ("opens", "open_failures", "disconnects", "bytes_read", "sequence_gaps", "sensor_faults",
             "saturated", "hub_overruns", "callback_errors"), 0)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._serial: Any = None
        self._connected = False
        self._on_sample: ImuCallback | None = None
        self._on_consumed: ConsumedCallback | None = None

    # -- lifecycle --------------------------------------------------------------------------------
    def start(self, on_sample: ImuCallback, on_consumed: ConsumedCallback | None = None) -> None:
        """Publish samples through ``on_sample``; ``on_consumed(n)`` after each read of n bytes."""
        if self._thread is not None:
            raise RuntimeError("SerialArmImuSource already started")
        self._on_sample = on_sample
        self._on_consumed = on_consumed
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="arm-imu-serial", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        ser = self._serial
        if ser is not None:
            with contextlib.suppress(AttributeError, OSError, serial.SerialException):
                ser.cancel_read()  # wakes a blocking read at once (posix pyserial)
        if self._thread is not None:
            self._thread.join(_JOIN_TIMEOUT_S)
            if self._thread.is_alive():
                log.error("arm-imu-serial thread did not stop within %.1f s", _JOIN_TIMEOUT_S)
            self._thread = None
        self._on_sample = None

    def _count(self, name: str, n: int = 1) -> None:
        with self._lock:
            self._counts[name] += n

    def health(self, now_s: float | None = None) -> SourceHealth:
        now = self._clock() if now_s is None else now_s
        ages, rates, stale, rate_ok, samples = self._monitor.snapshot(now)
        c = self._decoder.counters
        with self._lock:
            counts = dict(self._counts)
        counts.update(frames_ok=c.frames_ok, crc_errors=c.crc_errors, resyncs=c.resyncs,
                      bytes_discarded=c.bytes_discarded, length_errors=c.length_errors,
                      unknown_version=c.unknown_version, field_errors=c.field_errors)
        return SourceHealth(
            timestamp_s=now, connected=self._connected, channels_age_s=ages, channels_rate_hz=rates,
            channels_stale=stale, rate_ok=rate_ok, samples_published=samples,
            counters=tuple(sorted(counts.items())),
        )

    # -- the reader thread ------------------------------------------------------------------------
    def _run(self) -> None:
        backoff = self._p.reconnect_backoff_initial_s
        while not self._stop.is_set():
            try:
                ser = self._serial_factory(self._p.port, self._p.baud, timeout=self._p.read_timeout_s)
            except (serial.SerialException, OSError, ValueError) as exc:
                self._count("open_failures")
                log.debug("arm IMU port %s not available (%s); retry in %.2f s", self._p.port, exc, backoff)
                self._stop.wait(backoff)
                backoff = min(2.0 * backoff, self._p.reconnect_backoff_max_s)
                continue
            backoff = self._p.reconnect_backoff_initial_s
            self._serial = ser
            self._connected = True
            self._count("opens")
            log.info("arm IMU hub open on %s at %d baud", self._p.port, self._p.baud)
            try:
                # frames buffered before we opened are old: the board timestamps would say so, but
                # the receive timestamps would lie
                ser.reset_input_buffer()
                self._read_loop(ser)
            except (serial.SerialException, OSError) as exc:
                if not self._stop.is_set():
                    self._count("disconnects")
                    log.warning("arm IMU port %s lost (%s); reconnecting", self._p.port, exc)
            finally:
                self._connected = False
                self._serial = None
                with contextlib.suppress(serial.SerialException, OSError):
                    ser.close()
                self._decoder.reset()
                for unwrap in self._time_unwrap:
                    unwrap.reset()
                self._last_seq = [None] * ARM_COUNT

    def _read_loop(self, ser: Any) -> None:
        while not self._stop.is_set():
            waiting = ser.in_waiting
            data = ser.read(min(max(waiting, 1), _READ_CHUNK_MAX))
            if not data:
                continue
            now = self._clock()
            self._count("bytes_read", len(data))
            for frame in self._decoder.feed(data):
                self._publish(frame, now)
            if self._on_consumed is not None:
                self._on_consumed(len(data))

    def _publish(self, frame: ArmImuFrame, now_s: float) -> None:
        arm = frame.arm_index
        last = self._last_seq[arm]
        if last is not None:
            gap = (frame.sequence - last - 1) % UINT16_MOD
            if gap:
                self._count("sequence_gaps", gap)
        self._last_seq[arm] = frame.sequence
        if frame.status & STATUS_HUB_OVERRUN:
            self._count("hub_overruns")
        if frame.status & STATUS_SENSOR_FAULT:
            self._count("sensor_faults")
            return
        if frame.status & (STATUS_GYRO_SATURATED | STATUS_ACCEL_SATURATED):
            self._count("saturated")
        sample = ArmImuSample(
            timestamp_s=now_s,
            arm_index=arm,
            sequence=frame.sequence,
            sensor_time_s=self._time_unwrap[arm].update(frame.board_time_us) / _US_PER_S,
            gyro_arm_rad_s=frame.gyro_arm_rad_s,
            accel_arm_m_s2=frame.accel_arm_m_s2,
        )
        self._monitor.record(arm, now_s)
        callback = self._on_sample
        if callback is None:
            return
        try:
            callback(sample)
        except Exception:  # a consumer bug must not kill the reader
            self._count("callback_errors")
            log.exception("arm IMU sample callback raised")
