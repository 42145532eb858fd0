"""The arm-IMU hub on a pseudo-terminal: what the onboard app's serial driver reads in simulation.

``ArmImuPty`` owns a pty pair (``os.openpty``, raw mode). The app opens ``slave_path`` (or the stable
``link_path`` symlink) with pyserial exactly as it opens the real hub's USB serial device. On every
``tick(sim_time_s, state)`` the emulator samples both arm IMUs at ``rate_hz`` from the simulator's ground
truth (``SimState.arm_gyro_rad_s``, ``arm_specific_force_m_s2``), adds turn-on bias, bias random walk,
white noise and clipping, and writes protocol frames (protocol/arm_imu.py) after ``latency_s``.

It never blocks the simulation: the master end is non-blocking and a frame that does not fit in the
pty buffer (nobody reading) is dropped whole and counted. ``unplug()`` emulates pulling the USB cable:
both ends are closed (the reader sees a hang-up: EIO / no data), the device node and the symlink
vanish; ``replug()`` creates a new pty (the path may differ) and repoints the symlink, as udev does for
/dev/serial/by-id. Outage windows are different: the line stays, the hub just goes silent.
"""

from __future__ import annotations

import contextlib
import errno
import math
import os
import tty
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType

import numpy as np

from squeeze_onboard.emulators.params import ArmImuEmulationParams, in_windows
from squeeze_onboard.protocol.arm_imu import (
    ARM_COUNT,
    STATUS_ACCEL_SATURATED,
    STATUS_GYRO_SATURATED,
    UINT32_MOD,
    encode_frame,
)
from squeeze_onboard.sim.state import SimState

_US_PER_S = 1_000_000
_PPM = 1e-6


@dataclass(slots=True)
class ArmImuPtyCounters:
    frames_written: int = 0
    frames_dropped_full: int = 0  # the pty buffer was full: nobody is reading
    frames_dropped_random: int = 0  # dropout_probability
    frames_skipped_outage: int = 0
    frames_skipped_unplugged: int = 0
    garbage_bytes_written: int = 0
    bytes_written: int = 0  # everything that went onto the line (frames, parts of frames, garbage)


def _clip3(v: tuple[float, ...], limit: float) -> tuple[float, float, float]:
    """np.clip(v, -limit, limit) of a 3-vector (NaN stays NaN), as floats."""
    x, y, z = (min(max(c, -limit), limit) for c in v)
    return x, y, z


class ArmImuPty:
    """Two arm IMUs behind one hub, streaming on a pty (see module doc)."""

    def __init__(self, params: ArmImuEmulationParams, *, link_path: str | Path | None = None) -> None:
        self._p = params
        chosen = link_path if link_path is not None else (params.link_path or None)
        self._link_path = Path(chosen) if chosen else None
        self._rng = np.random.default_rng(params.seed)
        self._gyro_bias = self._rng.normal(0.0, params.gyro_bias_std_rad_s, (ARM_COUNT, 3))
        self._accel_bias = self._rng.normal(0.0, params.accel_bias_std_m_s2, (ARM_COUNT, 3))
        self._sequence = [0] * ARM_COUNT
        self._garbage_rng = np.random.default_rng(params.seed + 1)  # its own: the noise draws stay the same
        self._last_reading: tuple[np.ndarray, np.ndarray] | None = None  # for stuck_windows_s
        self._next_sample: int | None = None  # index k of the next sample, at t = k / rate_hz
        self._queue: deque[tuple[float, bytes]] = deque()  # (release sim time, frame)
        self._pending = b""  # the unwritten tail of a partially written frame
        self._master_fd: int | None = None
        self._slave_fd: int | None = None
        self._slave_path: str | None = None
        self.counters = ArmImuPtyCounters()
        self._open()

    # -- device lifecycle -------------------------------------------------------------------------
    def _open(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._master_fd, self._slave_fd = master, slave
        self._slave_path = os.ttyname(slave)
        self._pending = b""
        if self._link_path is not None:
            tmp = self._link_path.with_name(self._link_path.name + ".tmp")
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
            tmp.symlink_to(self._slave_path)
            tmp.replace(self._link_path)  # atomic: a reader never sees a missing link during replug

    def _close_fds(self) -> None:
        for fd in (self._master_fd, self._slave_fd):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._master_fd = self._slave_fd = None
        self._slave_path = None
        self._pending = b""

    @property
    def plugged(self) -> bool:
        return self._master_fd is not None

    @property
    def slave_path(self) -> str | None:
        """The pty device the app opens (None while unplugged)."""
        return self._slave_path

    @property
    def link_path(self) -> Path | None:
        return self._link_path

    @property
    def port(self) -> str:
        """What to put in the app's ``arm_imu.port``: the symlink if there is one, else the pty path."""
        if self._link_path is not None:
            return str(self._link_path)
        if self._slave_path is None:
            raise RuntimeError("the emulated hub is unplugged: it has no device path")
        return self._slave_path

    def unplug(self) -> None:
        """Pull the cable: close both ends and remove the symlink; frames are skipped until replug()."""
        self._close_fds()
        self._queue.clear()
        if self._link_path is not None:
            with contextlib.suppress(FileNotFoundError):
                self._link_path.unlink()

    def replug(self) -> None:
        """Plug back in: a new pty (path may differ), the symlink points at it."""
        if self.plugged:
            return
        self._open()

    def close(self) -> None:
        self.unplug()

    def __enter__(self) -> ArmImuPty:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    # -- streaming --------------------------------------------------------------------------------
    def board_time_us(self, sim_time_s: float) -> int:
        """The hub's wrapping microsecond clock at a sim time (offset + crystal drift)."""
        t = self._p.board_clock_offset_s + sim_time_s * (1.0 + self._p.board_clock_drift_ppm * _PPM)
        return round(t * _US_PER_S) % UINT32_MOD

    def tick(self, sim_time_s: float, state: SimState) -> int:
        """Sample every IMU sample time up to ``sim_time_s`` from ``state``; write released frames.

        Returns the number of frames written to the line in this call. Several samples due in one
        tick (a sim stepping slower than ``rate_hz``) all read this ``state``.
        """
        p = self._p
        if self._next_sample is None:
            self._next_sample = math.ceil(sim_time_s * p.rate_hz - 1e-9)
        dt_s = 1.0 / p.rate_hz
        while self._next_sample / p.rate_hz <= sim_time_s + 1e-12:
            t_k = self._next_sample / p.rate_hz
            self._next_sample += 1
            self._sample(t_k, dt_s, state)
        return self._flush(sim_time_s)

    def _sample(self, t_k: float, dt_s: float, state: SimState) -> None:
        p = self._p
        walk = math.sqrt(dt_s)
        self._gyro_bias += self._rng.normal(0.0, p.gyro_bias_walk_rad_s_sqrt_s * walk, (ARM_COUNT, 3))
        self._accel_bias += self._rng.normal(0.0, p.accel_bias_walk_m_s2_sqrt_s * walk, (ARM_COUNT, 3))
        gyro = (np.asarray(state.arm_gyro_rad_s, dtype=float) + self._gyro_bias
                + self._rng.normal(0.0, p.gyro_noise_std_rad_s, (ARM_COUNT, 3)))
        accel = (np.asarray(state.arm_specific_force_m_s2, dtype=float) + self._accel_bias
                 + self._rng.normal(0.0, p.accel_noise_std_m_s2, (ARM_COUNT, 3)))
        if in_windows(t_k, p.stuck_windows_s) and self._last_reading is not None:
            gyro, accel = self._last_reading  # the registers stop updating; frames keep coming
        else:
            self._last_reading = (gyro, accel)
        garbage = in_windows(t_k, p.garbage_windows_s)
        board_us = self.board_time_us(t_k)
        silent = in_windows(t_k, p.outage_windows_s)
        for arm in range(ARM_COUNT):
            seq = self._sequence[arm]
            self._sequence[arm] = (seq + 1) & 0xFFFF  # the hub counts every sample, sent or not
            drop = self._rng.random() < p.dropout_probability  # drawn always: same faults per seed
            if not self.plugged:
                self.counters.frames_skipped_unplugged += 1
                continue
            if silent:
                self.counters.frames_skipped_outage += 1
                continue
            if drop:
                self.counters.frames_dropped_random += 1
                continue
            status = 0
            # plain floats: numpy's any/abs/clip on three numbers cost more than the rest of the frame
            g = tuple(gyro[arm].tolist())
            a = tuple(accel[arm].tolist())
            if any(abs(x) > p.gyro_range_rad_s for x in g):
                status |= STATUS_GYRO_SATURATED
                g = _clip3(g, p.gyro_range_rad_s)
            if any(abs(x) > p.accel_range_m_s2 for x in a):
                status |= STATUS_ACCEL_SATURATED
                a = _clip3(a, p.accel_range_m_s2)
            frame = encode_frame(arm_index=arm, sequence=seq, board_time_us=board_us,
                                 gyro_arm_rad_s=g, accel_arm_m_s2=a, status=status)
            if garbage:  # as many bytes as the frame, none of them the hub's
                frame = self._garbage_rng.integers(0, 256, len(frame), dtype=np.uint8).tobytes()
                self.counters.garbage_bytes_written += len(frame)
            self._queue.append((t_k + p.latency_s, frame))

    def _flush(self, sim_time_s: float) -> int:
        written = 0
        if self._pending and not self._write_pending():
            # the line is still blocked: frames due now would only pile up; drop them whole
            while self._queue and self._queue[0][0] <= sim_time_s:
                self._queue.popleft()
                self.counters.frames_dropped_full += 1
            return 0
        due: list[bytes] = []
        while self._queue and self._queue[0][0] <= sim_time_s:
            due.append(self._queue.popleft()[1])
        if not due:
            return 0
        # One write for all the frames due (a system call, and a wake-up of the reader, per tick rather
        # than per frame, as a USB serial adapter hands over what it buffered). What the line took is
        # what frame-by-frame writes would have put on it: whole frames, then at most one frame in part
        # (its tail pending), and the frames after it dropped whole.
        n = self._write(due[0] if len(due) == 1 else b"".join(due))
        start = 0
        for frame in due:
            end = start + len(frame)
            if end <= n:
                written += 1
            elif start < n:
                self._pending = frame[n - start :]
                written += 1
            else:
                self.counters.frames_dropped_full += 1
            start = end
        self.counters.frames_written += written
        return written

    def _write_pending(self) -> bool:
        n = self._write(self._pending)
        self._pending = self._pending[n:]
        return not self._pending

    def _write(self, data: bytes) -> int:
        if self._master_fd is None:
            return 0
        try:
            n = os.write(self._master_fd, data)
        except BlockingIOError:
            return 0
        except OSError as exc:
            if exc.errno in (errno.EIO, errno.EAGAIN):
                return 0
            raise
        self.counters.bytes_written += n
        return n

    def inject(self, data: bytes) -> int:
        """Write raw bytes (line noise, a truncated frame) onto the line; returns bytes written."""
        if self._pending and not self._write_pending():
            return 0
        n = self._write(data)
        self.counters.garbage_bytes_written += n
        return n
