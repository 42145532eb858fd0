"""One flight scenario judged the same way on the mock and on real PX4 SITL: a vehicle flying north at
0.8 m/s loses its offboard setpoints; after COM_OF_LOSS_T PX4's failsafe lands it. Real PX4 brakes on
a jerk-limited curve, overshoots the point where Land began and comes back towards it slowly, landing
on the way; the mock must do the same (tests/px4sitl/test_failsafe_land_px4.py,
tests/mockpx4/test_braking.py).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

CRUISE_NORTH_M_S = 0.8  # the offboard velocity setpoint before the loss
CRUISE_S = 3.0  # how long it is streamed
DESCENT_STARTED_M_S = 0.1  # a downward speed above this marks the failsafe Land's start
# Real PX4 SITL (main 2b79738, 2026-12-24) at 0.86 m/s: past the descent's start by 0.33 m, stopped
# 0.7 s after it, back at up to 0.21 m/s, touched down at about 0.2 m/s, at rest 0.30 m past the start
# (another run, from higher up, came all the way back, 0.09 m behind it; in CI's clean clone, on a
# loaded machine, it touched down 1.17 s after the descent began, before it had stopped, 0.44 m past).
# The bounds are around that.
OVERSHOOT_M = (0.15, 0.6)
STOP_AFTER_S = (0.4, 1.5)  # to the first moment heading back, or the touchdown if that comes first
MAX_RETURN_SPEED_M_S = 0.5
MAX_TOUCHDOWN_SPEED_M_S = 0.4
MAX_REST_BEHIND_START_M = 0.25


@dataclass(frozen=True, slots=True)
class Sample:
    t_s: float
    north_m: float
    down_m: float
    v_north_m_s: float
    v_east_m_s: float
    v_down_m_s: float
    on_ground: bool
    crashed: bool


@dataclass(frozen=True, slots=True)
class LandingVerdict:
    overshoot_m: float  # furthest north past the descent's start
    stop_after_s: float  # from the descent's start to the first moment heading back
    return_speed_m_s: float  # the fastest southward speed before touchdown
    touchdown_speed_m_s: float
    rest_past_start_m: float
    crashed: bool

    def problems(self) -> list[str]:
        out = []
        if self.crashed:
            out.append("crashed")
        if not OVERSHOOT_M[0] <= self.overshoot_m <= OVERSHOOT_M[1]:
            out.append(f"overshoot {self.overshoot_m:.2f} m, outside {OVERSHOOT_M}")
        if not STOP_AFTER_S[0] <= self.stop_after_s <= STOP_AFTER_S[1]:
            out.append(f"stopped {self.stop_after_s:.2f} s after the descent began, outside {STOP_AFTER_S}")
        if self.return_speed_m_s > MAX_RETURN_SPEED_M_S:
            out.append(f"came back at {self.return_speed_m_s:.2f} m/s")
        if self.touchdown_speed_m_s > MAX_TOUCHDOWN_SPEED_M_S:
            out.append(f"touched down at {self.touchdown_speed_m_s:.2f} m/s horizontally")
        if self.rest_past_start_m < -MAX_REST_BEHIND_START_M:
            out.append(f"came to rest {-self.rest_past_start_m:.2f} m behind where the descent began")
        return out


def judge(samples: list[Sample], loss_t_s: float) -> LandingVerdict:
    """``samples`` of the whole flight, ``loss_t_s`` when the setpoints stopped."""
    after = [s for s in samples if s.t_s >= loss_t_s]
    start = next((s for s in after if s.v_down_m_s > DESCENT_STARTED_M_S), None)
    if start is None:
        raise AssertionError("no failsafe descent after the setpoint loss")
    landing = [s for s in after if s.t_s >= start.t_s]
    touch = next((s for s in landing if s.on_ground), None)
    if touch is None:
        raise AssertionError("never touched down")
    stop = next((s for s in landing if s.v_north_m_s <= 0.0), touch)
    airborne_back = [s for s in landing if stop.t_s <= s.t_s < touch.t_s]
    return LandingVerdict(
        overshoot_m=max(s.north_m for s in landing) - start.north_m,
        stop_after_s=stop.t_s - start.t_s,
        return_speed_m_s=max((-s.v_north_m_s for s in airborne_back), default=0.0),
        touchdown_speed_m_s=math.hypot(touch.v_north_m_s, touch.v_east_m_s),
        rest_past_start_m=after[-1].north_m - start.north_m,
        crashed=any(s.crashed for s in after),
    )
