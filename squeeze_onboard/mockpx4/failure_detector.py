"""PX4's failure detector for multicopters (PX4: src/modules/commander/failure_detector): attitude.

Roll beyond ``FD_FAIL_R`` [deg] for ``FD_FAIL_R_TTRI`` [s] (pitch: ``FD_FAIL_P``, ``FD_FAIL_P_TTRI``)
while armed is a failure. What follows is the commander's: flight termination if the circuit breaker
``CBRK_FLIGHTTERM`` is not 121212 (its default, which disables termination), a warning otherwise.
Defaults (PX4 main): 60 deg, 0.3 s, breaker set. Pure: time is passed in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class FailureDetectorParams:
    roll_limit_rad: float
    pitch_limit_rad: float
    roll_trigger_s: float
    pitch_trigger_s: float


class FailureDetector:
    """``update`` per cycle; ``attitude_failure`` latches until disarm (``reset``)."""

    def __init__(self) -> None:
        self._roll_since_s = math.nan
        self._pitch_since_s = math.nan
        self.attitude_failure = False

    def reset(self) -> None:
        self._roll_since_s = self._pitch_since_s = math.nan
        self.attitude_failure = False

    def update(self, now_s: float, roll_rad: float, pitch_rad: float, p: FailureDetectorParams) -> bool:
        """True on the cycle the failure is first detected."""
        if self.attitude_failure:
            return False
        self._roll_since_s = _since(self._roll_since_s, abs(roll_rad) > p.roll_limit_rad > 0.0, now_s)
        self._pitch_since_s = _since(self._pitch_since_s, abs(pitch_rad) > p.pitch_limit_rad > 0.0, now_s)
        if (now_s - self._roll_since_s >= p.roll_trigger_s) or (
            now_s - self._pitch_since_s >= p.pitch_trigger_s
        ):
            self.attitude_failure = True
            return True
        return False


def _since(since_s: float, condition: bool, now_s: float) -> float:
    if not condition:
        return math.nan
    return now_s if math.isnan(since_s) else since_s
