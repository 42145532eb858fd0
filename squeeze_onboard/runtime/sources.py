"""Sensor sources as the app sees them: start with a thread-side publish callback, stop.

The drivers (squeeze_onboard/drivers/) implement the ``MocapSource`` / ``ArmImuSource`` Protocols; this
module is the only place that knows how to start them and turn their samples into the app's topics,
so the app does not care whether it runs on Motive and the IMU hub or on the simulator's emulators.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol

from squeeze_onboard.topics import ArmImuSample, MocapPose

Publish = Callable[[Any], None]
Consumed = Callable[[int], None]  # what the reader consumed since its last call (lockstep counts it)


class SampleSource(Protocol):
    """Anything that calls ``publish(sample)`` from its own thread between ``start`` and ``stop``."""

    def start(self, publish: Publish, on_consumed: Consumed | None = None) -> None: ...
    def stop(self) -> None: ...


class CallbackSource:
    """A source fed by hand (tests, bench): ``push(sample)`` publishes from the caller's thread."""

    def __init__(self) -> None:
        self._publish: Publish | None = None

    def start(self, publish: Publish, on_consumed: Consumed | None = None) -> None:
        self._publish = publish

    def stop(self) -> None:
        self._publish = None

    def push(self, sample: MocapPose | ArmImuSample) -> None:
        if self._publish is not None:
            self._publish(sample)
