"""The sensor backends' interfaces: ``MocapSource`` and ``ArmImuSource``, and their health report.

Every backend (real: NatNet, serial; simulated: drivers/mock_sources.py) reads in a named thread it
owns and hands each sample to the callback given to ``start``, *from that thread*: the asyncio app
bridges with ``loop.call_soon_threadsafe``. ``stop`` sets the shutdown event, joins the thread and
guarantees no callback runs afterwards. ``health(now_s)`` may be called from any thread.
"""

from __future__ import annotations

import math
import threading
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from squeeze_onboard.topics import ArmImuSample, MocapPose

Clock = Callable[[], float]
PoseCallback = Callable[[MocapPose], None]
ImuCallback = Callable[[ArmImuSample], None]
# what a reader consumed since its last call (datagrams; bytes on a serial line): lockstep counts it
ConsumedCallback = Callable[[int], None]


@dataclass(frozen=True, slots=True)
class SourceHealth:
    """A snapshot of a source's liveness. Channels: mocap (rigid body,); arm IMU (arm 0, arm 1)."""

    timestamp_s: float  # the clock time the snapshot was taken
    connected: bool  # the transport is up (socket connected to a server / serial port open)
    channels_age_s: tuple[float, ...]  # since the last sample; inf before the first
    channels_rate_hz: tuple[float, ...]  # over the last rate window; nan with fewer than 2 samples
    channels_stale: tuple[bool, ...]  # age above the stale timeout
    rate_ok: bool  # every channel's rate within the expected range (false while it is unknown)
    samples_published: int
    counters: tuple[tuple[str, int], ...]  # backend-specific error and event counts, (name, count)

    @property
    def stale(self) -> bool:
        return any(self.channels_stale)

    def counter(self, name: str) -> int:
        """One named counter (0 if this backend does not count it)."""
        return dict(self.counters).get(name, 0)


@runtime_checkable
class MocapSource(Protocol):
    """Motion capture: publishes ``MocapPose`` (NED/FRD, already converted) per frame."""

    def start(self, on_pose: PoseCallback, on_consumed: ConsumedCallback | None = None) -> None: ...

    def stop(self) -> None: ...

    def health(self, now_s: float | None = None) -> SourceHealth: ...


@runtime_checkable
class ArmImuSource(Protocol):
    """The two arm IMUs: publishes ``ArmImuSample`` per decoded frame, either arm."""

    def start(self, on_sample: ImuCallback, on_consumed: ConsumedCallback | None = None) -> None: ...

    def stop(self) -> None: ...

    def health(self, now_s: float | None = None) -> SourceHealth: ...


class ChannelMonitor:
    """Thread-safe per-channel receive times: age, rate over a window, staleness (shared by backends)."""

    def __init__(self, channels: int, *, stale_timeout_s: float, rate_window_s: float,
                 rate_min_hz: float, rate_max_hz: float) -> None:
        self._lock = threading.Lock()
        self._times: list[deque[float]] = [deque() for _ in range(channels)]
        self._stale_timeout_s = stale_timeout_s
        self._window_s = rate_window_s
        self._rate_min = rate_min_hz
        self._rate_max = rate_max_hz
        self.samples = 0

    def record(self, channel: int, t_s: float) -> None:
        with self._lock:
            times = self._times[channel]
            times.append(t_s)
            while times and t_s - times[0] > self._window_s:
                times.popleft()
            self.samples += 1

    def reset(self) -> None:
        with self._lock:
            for times in self._times:
                times.clear()

    def age(self, channel: int, now_s: float) -> float:
        """Seconds since ``channel``'s last sample (inf before the first): ``snapshot``'s age alone,
        without its rate over the window (a pass over every time in it: a reader checking staleness
        after each datagram needs only this)."""
        with self._lock:
            times = self._times[channel]
            return now_s - times[-1] if times else math.inf

    def snapshot(self, now_s: float) -> tuple[tuple[float, ...], tuple[float, ...], tuple[bool, ...],
                                              bool, int]:
        """(ages, rates, stale flags, rate_ok, samples) at ``now_s``."""
        with self._lock:
            ages: list[float] = []
            rates: list[float] = []
            for times in self._times:
                ages.append(now_s - times[-1] if times else math.inf)
                recent = [t for t in times if now_s - t <= self._window_s]
                if len(recent) >= 2 and recent[-1] > recent[0]:
                    rates.append((len(recent) - 1) / (recent[-1] - recent[0]))
                else:
                    rates.append(math.nan)
            samples = self.samples
        stale = tuple(age > self._stale_timeout_s for age in ages)
        rate_ok = all(self._rate_min <= r <= self._rate_max for r in rates)  # nan compares false
        return tuple(ages), tuple(rates), stale, rate_ok, samples
