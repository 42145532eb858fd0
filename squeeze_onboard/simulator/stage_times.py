"""Where a squeeze-sim tick's time goes: ``squeeze-sim --stage-times`` (tools/bench_lockstep.py --stages).

``instrument(runner)`` wraps the bound methods one tick calls on the runner's own objects (the MAVLink
endpoints' receive and send, the mock autopilot's handle_message, step and drain, the physics, the
NatNet and arm-IMU emulators, the ground-truth recorder, the lockstep clock's exchange) with a wall-clock
timer; ``StageTimes.report`` gives the mean per tick of each. Nothing is wrapped unless asked: a run
without the option runs the same code as before. The wrappers add about a microsecond per call, so the
sum is a little above a tick's time without them. A rebooted autopilot (autopilot.reboot_windows_s) is a
new object, no longer timed.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from squeeze_onboard.simulator.runner import SimRunner


class StageTimes:
    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}

    def wrap(self, owner: object, method: str, stage: str) -> None:
        inner: Callable[..., Any] = getattr(owner, method)
        seconds = self.seconds
        seconds.setdefault(stage, 0.0)
        clock = time.perf_counter

        def timed(*args: Any, **kwargs: Any) -> Any:
            t0 = clock()
            try:
                return inner(*args, **kwargs)
            finally:
                seconds[stage] += clock() - t0

        setattr(owner, method, timed)

    def report(self, ticks: int) -> str:
        """One line: each stage's mean per tick [us], in the order of a tick."""
        n = max(1, ticks)
        return ", ".join(f"{stage} {1e6 * s / n:.0f}" for stage, s in self.seconds.items()) + " (us per tick)"


def instrument(runner: SimRunner) -> StageTimes:
    times = StageTimes()
    times.wrap(runner, "tick", "tick")
    for _, ep in runner.endpoints:
        times.wrap(ep, "receive", "mavlink receive")
    ap = runner.autopilot
    times.wrap(ap, "handle_message", "autopilot handle_message")
    times.wrap(ap, "step", "autopilot step")
    times.wrap(runner.sim, "step", "physics")
    if runner.natnet is not None:
        times.wrap(runner.natnet, "poll", "natnet poll")
        times.wrap(runner.natnet, "tick", "natnet tick")
    if runner.arm_imu is not None:
        times.wrap(runner.arm_imu, "tick", "arm-imu tick")
    if runner.recorder is not None:
        times.wrap(runner.recorder, "record", "ground truth")
    times.wrap(ap, "drain", "autopilot drain")
    for _, ep in runner.endpoints:
        times.wrap(ep, "send", "mavlink send")
    if runner.clock is not None:
        times.wrap(runner.clock, "exchange", "lockstep exchange")
    return times
