"""In-process sensor backends behind the same Protocols as the real drivers, for the app's unit tests.

Each runs a named thread that publishes at a fixed rate from a user function of the time since
start (default: hovering still, unfolded arms at rest), calling back from that thread exactly like the
real drivers. ``pause()`` / ``resume()`` stop and restart the stream (a mocap outage, an unplugged
hub) so staleness handling can be tested without sockets or ptys.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Callable
from typing import Any

from squeeze_onboard.drivers.base import (
    ChannelMonitor,
    Clock,
    ConsumedCallback,
    ImuCallback,
    PoseCallback,
    SourceHealth,
)
from squeeze_onboard.drivers.params import ArmImuParams, MocapParams
from squeeze_onboard.model.params import GRAVITY_M_S2
from squeeze_onboard.protocol.arm_imu import ARM_COUNT, UINT16_MOD
from squeeze_onboard.topics import ArmImuSample, MocapPose, Quat, Vec3

log = logging.getLogger(__name__)

PoseFunction = Callable[[float], tuple[Vec3, Quat]]  # t [s] since start -> (position_ned_m, quat wxyz)
ImuFunction = Callable[[float, int], tuple[Vec3, Vec3]]  # (t [s], arm) -> (gyro rad/s, accel m/s^2)

MOCK_HOVER_POSITION_NED_M: Vec3 = (0.0, 0.0, -0.8)  # the paper's start height (0.8 m)
_IDENTITY: Quat = (1.0, 0.0, 0.0, 0.0)
_JOIN_TIMEOUT_S = 5.0
MOCK_RIGID_BODY_ID = 1


def _hover(_t: float) -> tuple[Vec3, Quat]:
    return MOCK_HOVER_POSITION_NED_M, _IDENTITY


def _at_rest(_t: float, _arm: int) -> tuple[Vec3, Vec3]:
    return (0.0, 0.0, 0.0), (0.0, 0.0, -GRAVITY_M_S2)  # FRD accelerometer at rest reads -g on z


def _deliver(callback: Callable[[Any], None] | None, sample: object, owner: Any) -> None:
    """Call back like the real drivers do: a consumer's exception is counted and logged, not fatal."""
    if callback is None:
        return
    try:
        callback(sample)
    except Exception:
        owner.callback_errors += 1
        log.exception("mock sensor callback raised")


class _PacedThread:
    """A named thread calling ``emit(t_since_start)`` every ``period_s`` until stopped; pausable."""

    def __init__(self, name: str, period_s: float, emit: Callable[[float], None], clock: Clock) -> None:
        self._name = name
        self._period = period_s
        self._emit = emit
        self._clock = clock
        self._stop = threading.Event()
        self._running = threading.Event()
        self._running.set()
        self._thread: threading.Thread | None = None

    def start(self) -> None:
        if self._thread is not None:
            raise RuntimeError(f"{self._name} already started")
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=self._name, daemon=True)
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._running.set()
        if self._thread is not None:
            self._thread.join(_JOIN_TIMEOUT_S)
            self._thread = None

    def pause(self) -> None:
        self._running.clear()

    def resume(self) -> None:
        self._running.set()

    def _run(self) -> None:
        t0 = time.monotonic()
        next_t = t0
        while not self._stop.is_set():
            next_t += self._period
            self._stop.wait(max(0.0, next_t - time.monotonic()))
            if self._stop.is_set():
                break
            if not self._running.is_set():
                next_t = time.monotonic()
                continue
            self._emit(time.monotonic() - t0)


class MockMocapSource:
    """``MocapSource`` publishing ``pose_fn(t)`` at ``params.mock_rate_hz``."""

    def __init__(self, params: MocapParams | None = None, *, pose_fn: PoseFunction | None = None,
                 clock: Clock = time.monotonic) -> None:
        self._p = params or MocapParams()
        self._pose_fn = pose_fn or _hover
        self._clock = clock
        self._monitor = ChannelMonitor(
            1, stale_timeout_s=self._p.stale_timeout_s, rate_window_s=self._p.rate_window_s,
            rate_min_hz=self._p.expected_rate_min_hz, rate_max_hz=self._p.expected_rate_max_hz)
        self._frame = 0
        self.callback_errors = 0
        self._tracking = True
        self._on_pose: PoseCallback | None = None
        self._thread = _PacedThread("mock-mocap", 1.0 / self._p.mock_rate_hz, self._emit, clock)

    def start(self, on_pose: PoseCallback, on_consumed: ConsumedCallback | None = None) -> None:
        """``on_consumed`` is unused: this in-process source has nothing a simulator counts."""
        self._on_pose = on_pose
        self._thread.start()

    def stop(self) -> None:
        self._thread.stop()
        self._on_pose = None

    def pause(self) -> None:
        self._thread.pause()

    def resume(self) -> None:
        self._thread.resume()

    def set_pose_function(self, pose_fn: PoseFunction) -> None:
        """Replace the trajectory mid-run (e.g. a pose with NaN in it, a jump)."""
        self._pose_fn = pose_fn

    def set_tracking(self, valid: bool) -> None:
        """Emulate occlusion: frames keep coming with ``tracking_valid`` false and NaN pose."""
        self._tracking = valid

    def _emit(self, t_s: float) -> None:
        self._frame += 1
        if self._tracking:
            position, quat = self._pose_fn(t_s)
            jitter = self._p.mock_jitter_m * ((self._frame % 3) - 1)  # -1, 0, +1: never twice the same
            position = (position[0] + jitter, position[1], position[2])
        else:
            nan = float("nan")
            position, quat = (nan, nan, nan), (nan, nan, nan, nan)
        now = self._clock()
        pose = MocapPose(timestamp_s=now, frame_number=self._frame, capture_latency_s=0.0,
                         position_ned_m=position, quat_ned_frd_wxyz=quat, tracking_valid=self._tracking,
                         rigid_body_id=MOCK_RIGID_BODY_ID)
        self._monitor.record(0, now)
        _deliver(self._on_pose, pose, self)

    def health(self, now_s: float | None = None) -> SourceHealth:
        now = self._clock() if now_s is None else now_s
        ages, rates, stale, rate_ok, samples = self._monitor.snapshot(now)
        return SourceHealth(timestamp_s=now, connected=True, channels_age_s=ages, channels_rate_hz=rates,
                            channels_stale=stale, rate_ok=rate_ok, samples_published=samples,
                            counters=(("frames_received", self._frame),
                                      ("callback_errors", self.callback_errors)))


class MockArmImuSource:
    """``ArmImuSource`` publishing ``sample_fn(t, arm)`` for both arms at ``params.expected_rate_hz``."""

    def __init__(self, params: ArmImuParams | None = None, *, sample_fn: ImuFunction | None = None,
                 clock: Clock = time.monotonic) -> None:
        self._p = params or ArmImuParams()
        self._sample_fn = sample_fn or _at_rest
        self._clock = clock
        tol = self._p.rate_tolerance
        self._monitor = ChannelMonitor(
            ARM_COUNT, stale_timeout_s=self._p.stale_timeout_s, rate_window_s=self._p.rate_window_s,
            rate_min_hz=self._p.expected_rate_hz * (1 - tol),
            rate_max_hz=self._p.expected_rate_hz * (1 + tol))
        self._sequence = 0
        self.callback_errors = 0
        self._on_sample: ImuCallback | None = None
        self._thread = _PacedThread("mock-arm-imu", 1.0 / self._p.expected_rate_hz, self._emit, clock)

    def start(self, on_sample: ImuCallback, on_consumed: ConsumedCallback | None = None) -> None:
        """``on_consumed`` is unused: this in-process source has nothing a simulator counts."""
        self._on_sample = on_sample
        self._thread.start()

    def stop(self) -> None:
        self._thread.stop()
        self._on_sample = None

    def pause(self) -> None:
        self._thread.pause()

    def resume(self) -> None:
        self._thread.resume()

    def set_sample_function(self, sample_fn: ImuFunction) -> None:
        """Replace the signal mid-run (e.g. an arm folding)."""
        self._sample_fn = sample_fn

    def _emit(self, t_s: float) -> None:
        seq = self._sequence
        self._sequence = (seq + 1) % UINT16_MOD
        for arm in range(ARM_COUNT):
            gyro, accel = self._sample_fn(t_s, arm)
            now = self._clock()
            sample = ArmImuSample(timestamp_s=now, arm_index=arm, sequence=seq, sensor_time_s=t_s,
                                  gyro_arm_rad_s=gyro, accel_arm_m_s2=accel)
            self._monitor.record(arm, now)
            _deliver(self._on_sample, sample, self)

    def health(self, now_s: float | None = None) -> SourceHealth:
        now = self._clock() if now_s is None else now_s
        ages, rates, stale, rate_ok, samples = self._monitor.snapshot(now)
        return SourceHealth(timestamp_s=now, connected=True, channels_age_s=ages, channels_rate_hz=rates,
                            channels_stale=stale, rate_ok=rate_ok, samples_published=samples,
                            counters=(("frames_ok", samples), ("callback_errors", self.callback_errors)))
