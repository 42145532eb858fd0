"""Where threads meet asyncio: latest-value topics and the one hand-over from blocking readers.

Blocking I/O (serial reads, the NatNet client, the MAVLink socket) runs in named threads. A thread never
touches application state: it calls ``ThreadBridge.post(fn, *args)``, which queues ``fn`` on the event
loop. Everything else (topics, control step, encoders) runs on the loop thread, so it needs no locks.

How a hand-over reaches the loop is the pacer's business (runtime/lockstep.py): at once in flight and
wall-clock simulation (``WallClockPacer``), or held until the simulator's tick in lockstep
(``LockstepGate``). Readers also say how much they consumed (``consumed``), which only lockstep counts.
"""

from __future__ import annotations

import asyncio
import logging
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Generic, TypeVar

from squeeze_onboard.runtime.lockstep import Channel, Pacer, WallClockPacer

T = TypeVar("T")

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class Stamped(Generic[T]):
    """A topic's value with its receive time [s, monotonic] and publish count."""

    timestamp_s: float
    value: T
    sequence: int


class Topic(Generic[T]):
    """A latest-value topic (like a uORB topic): readers see the newest message and its age.

    Loop-thread only. Subscribers (``on_publish``) run synchronously in ``publish``: the mocap topic
    uses this to trigger the control step without a queue between them.
    """

    def __init__(self, name: str) -> None:
        self.name = name
        self._count = 0  # publishes so far; the newest value and its time below once it is > 0
        self._value: T | None = None
        self._timestamp_s = 0.0
        # ``latest``, built when first asked for after a publish: most publishes (the arm IMUs' samples
        # and angles at 2 x 200 Hz) are read through ``fresh`` or their subscribers, or not at all
        self._latest: Stamped[T] | None = None
        self._subscribers: list[Callable[[T], None]] = []

    def publish(self, value: T, timestamp_s: float) -> None:
        self._count += 1
        self._value = value
        self._timestamp_s = timestamp_s
        self._latest = None
        for callback in self._subscribers:
            callback(value)

    def on_publish(self, callback: Callable[[T], None]) -> None:
        self._subscribers.append(callback)

    @property
    def latest(self) -> Stamped[T] | None:
        latest = self._latest
        if latest is None and self._count:
            latest = self._latest = Stamped(self._timestamp_s, self._value, self._count)  # type: ignore[arg-type]
        return latest

    @property
    def count(self) -> int:
        return self._count

    def age_s(self, now_s: float) -> float:
        """Age of the newest value [s]; +inf if nothing was published."""
        return float("inf") if not self._count else now_s - self._timestamp_s

    def fresh(self, now_s: float, max_age_s: float) -> T | None:
        """The newest value if it is at most ``max_age_s`` old, else None."""
        if not self._count or now_s - self._timestamp_s > max_age_s:
            return None
        return self._value


class ThreadBridge:
    """The single hand-over point from worker threads to the event loop."""

    def __init__(self, loop: asyncio.AbstractEventLoop, pacer: Pacer | None = None) -> None:
        self._loop = loop
        self.pacer: Pacer = pacer if pacer is not None else WallClockPacer(loop)

    def post(self, fn: Callable[..., Any], *args: Any, channel: Channel = Channel.OTHER) -> None:
        """Run ``fn(*args)`` on the loop thread soon. Safe from any thread; dropped once the loop closed."""
        self.pacer.post(channel, fn, args)

    def consumed(self, channel: Channel, amount: int) -> None:
        """A reader thread has read ``amount`` (datagrams; bytes on a serial line) and posted what it held."""
        self.pacer.consumed(channel, amount)

    def publisher(
        self, topic: Topic[Any], stamp: Callable[[Any], float], channel: Channel = Channel.OTHER
    ) -> Callable[[Any], None]:
        """A thread-side callable that publishes a message on ``topic`` with its ``stamp(msg)`` time."""

        def publish(msg: Any) -> None:
            self.post(topic.publish, msg, stamp(msg), channel=channel)

        return publish


class ReaderThread(threading.Thread):
    """A named daemon thread running ``body(stop_event)`` until the event is set; errors are logged."""

    def __init__(self, name: str, body: Callable[[threading.Event], None]) -> None:
        super().__init__(name=name, daemon=True)
        self._body = body
        self.stop_event = threading.Event()

    def run(self) -> None:
        try:
            self._body(self.stop_event)
        except Exception:
            log.exception("thread %s died", self.name)

    def stop(self, timeout_s: float) -> None:
        self.stop_event.set()
        if self.is_alive() and threading.current_thread() is not self:
            self.join(timeout_s)
