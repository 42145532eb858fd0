"""Shared helpers of the sensor tests: a ground-truth state, condition waits, emulator feeder threads."""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from squeeze_onboard.sim.state import SimState

WAIT_TIMEOUT_S = 5.0  # generous: CI runs two cores with other test processes
FEED_PERIOD_S = 0.001  # the feeder ticks the emulator like a 1 kHz physics loop


def make_state(
    *,
    position_ned_m: tuple[float, float, float] = (1.0, -2.0, -0.8),
    quat_wxyz: tuple[float, float, float, float] = (math.cos(0.3), 0.0, 0.0, math.sin(0.3)),
    beta_rad: tuple[float, float] = (math.pi / 2, math.pi / 2),
    arm_gyro_rad_s: Any = ((0.1, -0.2, 0.3), (-0.4, 0.5, -0.6)),
    arm_specific_force_m_s2: Any = ((0.0, 0.0, -9.81), (0.5, -0.5, -9.5)),
    time_s: float = 0.0,
) -> SimState:
    def ro(a: Any) -> np.ndarray:
        arr = np.array(a, dtype=float)
        arr.setflags(write=False)
        return arr

    return SimState(
        time_s=time_s, position_ned_m=ro(position_ned_m), velocity_ned_m_s=ro((0.0, 0.0, 0.0)),
        quat_wxyz=ro(quat_wxyz), omega_frd_rad_s=ro((0.0, 0.0, 0.0)), beta_rad=ro(beta_rad),
        beta_rate_rad_s=ro((0.0, 0.0)), motor_thrust_n=ro((2.7, 2.7, 2.7, 2.7)),
        specific_force_frd_m_s2=ro((0.0, 0.0, -9.81)), arm_gyro_rad_s=ro(arm_gyro_rad_s),
        arm_specific_force_m_s2=ro(arm_specific_force_m_s2), contacts=(), on_ground=False, crashed=False,
    )


def wait_until(condition: Callable[[], bool], timeout_s: float = WAIT_TIMEOUT_S,
               what: str = "condition") -> None:
    """Poll ``condition`` until true; fail the test naming ``what`` after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout_s} s waiting for {what}")
        time.sleep(0.002)


class Feeder:
    """A thread that drives an emulator's ``tick(sim_time, state)`` (and ``poll()``) in real time."""

    def __init__(self, emulator: Any, state: SimState) -> None:
        self.emulator = emulator
        self.state = state
        self._stop = threading.Event()
        self._paused = threading.Event()
        self.lock = threading.Lock()  # held around every tick: tests unplug / inject under it
        self._thread = threading.Thread(target=self._run, name="test-feeder", daemon=True)
        self._t0 = time.monotonic()

    def __enter__(self) -> Feeder:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(WAIT_TIMEOUT_S)

    def pause(self) -> None:
        self._paused.set()

    def resume(self) -> None:
        self._paused.clear()

    def _run(self) -> None:
        while not self._stop.wait(FEED_PERIOD_S):
            with self.lock:
                poll = getattr(self.emulator, "poll", None)
                if poll is not None:
                    poll()
                if not self._paused.is_set():
                    self.emulator.tick(time.monotonic() - self._t0, self.state)
