"""In-flight checks of PX4's estimate against mocap, and the mission's verdict from measured outcomes.

Real PX4 SITL moved its local z by +489 m within a second when its height reference changed, and the
app then flew its setpoints in that frame (to 75 m) and reported "done". Two checks make that
impossible to miss: ``EstimateMonitor`` compares PX4's local position (what PX4 flies the setpoints
in) with mocap (where the vehicle is) and reports a divergence that lasted
``flight_checks.estimate_divergence_s``; ``verdict`` turns the flight's record (legs that timed out,
the largest height error from the reference, the distance from the goal at the end, the landing)
into "done" only when every one of them is within its limit. ``EntranceCrossing`` measures where the
vehicle crossed an obstacle's entrance: beside it by more than half the unfolded frame's width, it went
around the opening, not through it (the simulator's ground truth calls that "went around"), and the
flight is failed, not reported done.

Pure: time is passed in.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from squeeze_onboard.runtime.params import FlightCheckParams

DONE = "done"


class EstimateMonitor:
    """PX4's estimate against mocap while flying; ``update`` returns the reason once it diverged."""

    def __init__(self, params: FlightCheckParams, flags_required: int) -> None:
        self.params = params
        self.flags_required = flags_required
        self._bad_since: float | None = None
        self.largest_error_m = 0.0

    def update(
        self,
        now_s: float,
        px4_position_ned_m: Sequence[float] | None,
        mocap_position_ned_m: Sequence[float] | None,
        estimator_flags: int | None,
    ) -> str | None:
        """None while the estimate is good or unknown (missing inputs are other failsafes' business)."""
        why = ""
        if px4_position_ned_m is not None and mocap_position_ned_m is not None:
            err = np.asarray(px4_position_ned_m, dtype=float) - np.asarray(mocap_position_ned_m, dtype=float)
            err_m = float(np.linalg.norm(err))
            self.largest_error_m = max(self.largest_error_m, err_m)
            if err_m > self.params.estimate_divergence_m:
                limit_m = self.params.estimate_divergence_m
                why = f"PX4's local position is {err_m:.2f} m from mocap (limit {limit_m:.2f} m)"
        if not why and estimator_flags is not None and self.flags_required:
            missing = self.flags_required & ~estimator_flags
            if missing:
                why = f"EKF2 lost ESTIMATOR_STATUS flags {missing} (has {estimator_flags})"
        if not why:
            self._bad_since = None
            return None
        if self._bad_since is None:
            self._bad_since = now_s
        if now_s - self._bad_since >= self.params.estimate_divergence_s:
            return f"{why} for {now_s - self._bad_since:.2f} s"
        return None


def height_error_m(down_m: float, reference_down_m: float, *, climbing: bool) -> float:
    """How far the vehicle is from its reference height [m] (NED down positions).

    During the take-off climb only the height *above* the reference counts: real PX4 spools its motors
    up and ramps its take-off (MPC_SPOOLUP_TIME, MPC_TKO_RAMP_T) whatever the offboard setpoint, so a
    vehicle still below its climbing reference is normal; one above it (a height-reference jump) is not.
    """
    below_m = down_m - reference_down_m
    return max(0.0, -below_m) if climbing else abs(below_m)


class FrozenPoseDetector:
    """A mocap pose repeated bit for bit for ``frozen_s`` or longer is frozen (pure, time passed in).

    A tracked rigid body always jitters (sub-millimetre noise on every frame); a pose that stops changing
    while its stamps stay fresh is a stream that lost the body and resends its last pose. Fed to PX4 as
    vision and to the position loop, it flies the vehicle away: it must count as mocap loss.
    """

    def __init__(self, frozen_s: float) -> None:
        self.frozen_s = frozen_s
        self._last: tuple[float, ...] | None = None
        self._same_since_s = math.inf

    def update(self, now_s: float, position: Sequence[float], quat_wxyz: Sequence[float]) -> bool:
        """True when the pose has not changed for ``frozen_s`` (never when ``frozen_s`` is 0)."""
        pose = (*position, *quat_wxyz)  # compared by value: float or numpy scalars alike
        if pose != self._last:
            self._last = pose
            self._same_since_s = now_s
            return False
        return self.frozen_s > 0.0 and now_s - self._same_since_s >= self.frozen_s

    def reset(self) -> None:
        self._last = None
        self._same_since_s = math.inf


class PoseJumpDetector:
    """A mocap position farther from the last accepted one than the vehicle can move is a jump (a
    re-labelled marker set, a bumped camera): pure, time passed in.

    Within ``dt`` of the last accepted frame the vehicle moves at most ``|v| dt + 0.5 max_accel dt**2``
    (``v`` the velocity between the last two accepted frames; its thrust, gravity, a wall strike's
    velocity change), plus ``gate_m`` for noise and stamp jitter. Bounding the distance, not the miss
    from a predicted point, keeps a noisy two-frame velocity from raising false jumps. A jumped frame
    is not accepted, so a lasting offset keeps being a jump; the caller latches the first one (the pose
    is not trusted again this flight).
    """

    def __init__(self, gate_m: float, max_accel_m_s2: float) -> None:
        self.gate_m = gate_m
        self.max_accel_m_s2 = max_accel_m_s2
        self._last: tuple[float, tuple[float, float, float]] | None = None
        self._velocity = (0.0, 0.0, 0.0)
        self.jump_m = 0.0  # the last jump's distance from the prediction [m]

    def update(self, now_s: float, position: Sequence[float]) -> bool:
        """True when ``position`` [m] jumped (never when ``gate_m`` is 0)."""
        pos = (float(position[0]), float(position[1]), float(position[2]))
        if self._last is None or self.gate_m <= 0.0:
            self._last = (now_s, pos)
            return False
        t0, p0 = self._last
        dt = now_s - t0
        if not dt > 0.0:
            return False
        moved = math.dist(pos, p0)
        speed = math.hypot(*self._velocity)
        if moved > self.gate_m + speed * dt + 0.5 * self.max_accel_m_s2 * dt * dt:
            self.jump_m = moved
            return True
        self._velocity = tuple((p - q) / dt for p, q in zip(pos, p0, strict=True))  # type: ignore[assignment]
        self._last = (now_s, pos)
        return False

    def reset(self) -> None:
        self._last = None
        self._velocity = (0.0, 0.0, 0.0)


def _body_down(quat_wxyz: Sequence[float]) -> tuple[float, float, float]:
    """Body z (down) in NED of a unit (w, x, y, z) body FRD -> NED quaternion: R[:, 2]."""
    w, x, y, z = quat_wxyz
    return (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))


def _angle(a: Sequence[float], b: Sequence[float]) -> float:
    """Angle [rad] between two unit vectors."""
    cos = a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    return math.acos(max(-1.0, min(1.0, cos)))


class _Window:
    """Timestamped body-down vectors of the last ``keep_s``, and the one sample before them."""

    def __init__(self, keep_s: float) -> None:
        self.keep_s = keep_s
        self.times: deque[float] = deque()
        self.downs: deque[tuple[float, float, float]] = deque()

    def add(self, t_s: float, down: tuple[float, float, float]) -> None:
        if self.times and t_s <= self.times[-1]:
            return  # the same (or an older) sample again
        self.times.append(t_s)
        self.downs.append(down)
        while len(self.times) >= 2 and self.times[1] <= t_s - self.keep_s:
            self.times.popleft()
            self.downs.popleft()

    def _latest(self, t_s: float) -> int:
        """The index of the latest sample at or before ``t_s`` (-1 if there is none)."""
        return bisect.bisect_right(self.times, t_s) - 1

    def at(self, t_s: float) -> tuple[float, float, float] | None:
        """The latest sample at or before ``t_s`` (None if there is none)."""
        k = self._latest(t_s)
        return self.downs[k] if k >= 0 else None

    def time_at(self, t_s: float) -> float | None:
        """The time of the latest sample at or before ``t_s`` (None if there is none)."""
        k = self._latest(t_s)
        return self.times[k] if k >= 0 else None

    def turn_rad(self, start_s: float, end_s: float) -> float | None:
        """How far body down turned between the samples at ``start_s`` and ``end_s`` (None: no sample)."""
        a, b = self.at(start_s), self.at(end_s)
        return None if a is None or b is None else _angle(a, b)

    def clear(self) -> None:
        self.times.clear()
        self.downs.clear()


class StillPoseDetector:
    """A mocap attitude that does not turn while the autopilot's IMU says the frame did: frozen, jitter or
    not (pure, time passed in).

    A solver that holds a lost body's last pose may add its noise to it, so no two frames repeat and
    ``FrozenPoseDetector`` never fires. The autopilot's attitude is an independent measurement of the
    same rotation: PX4's roll and pitch come from its gyros and accelerometers, not from vision (EKF2
    fuses vision position, velocity and yaw), so body down (the tilt; yaw left out) is compared. Over the
    ``window_s`` that ends at the autopilot's latest sample its body down turned ``turn``, the mocap's
    over the same span less than ``max_ratio`` of that, with ``turn`` at least ``min_turn_rad``: the pose
    is still and the frame is not. Held for ``hold_s`` it is frozen: a live pose off by the two streams'
    latency difference disagrees for less than that. A frame that turns less than ``min_turn_rad`` in a
    window (a steady hover) says nothing either way: a frozen pose of a still frame is found once the
    frame moves (any horizontal drift starts with a tilt). Both turns are taken between the autopilot's
    samples at the window's ends; a span longer than two windows (a gap in its stream: the link was
    lost and came back) says nothing. ``window_s`` 0: off.
    """

    def __init__(self, window_s: float, min_turn_rad: float, max_ratio: float, hold_s: float) -> None:
        self.window_s = window_s
        self.min_turn_rad = min_turn_rad
        self.max_ratio = max_ratio
        self.hold_s = hold_s
        # the autopilot's window ends up to a telemetry period before the latest mocap frame: keep more
        self._mocap = _Window(2.0 * window_s)
        self._autopilot = _Window(window_s)
        self._still_since_s = math.inf
        self.turns_rad: tuple[float, float] | None = None  # (mocap, autopilot) at the last frame

    def update_autopilot(self, t_s: float, quat_wxyz: Sequence[float]) -> None:
        """The autopilot's attitude (ATTITUDE_QUATERNION) as received at ``t_s``; repeats are ignored."""
        self._autopilot.add(t_s, _body_down(quat_wxyz))

    def update(self, now_s: float, quat_wxyz: Sequence[float]) -> bool:
        """A mocap frame's attitude; True while the pose is still and the frame turns (for ``hold_s``)."""
        self._mocap.add(now_s, _body_down(quat_wxyz))
        times = self._autopilot.times
        # Both turns over the autopilot's own samples' span: across a gap in its stream (a link outage)
        # its sample at the window's start is older than the window; beyond two windows (the mocap's
        # memory) that span says nothing.
        end_s = times[-1] if times else math.nan
        start_s = self._autopilot.time_at(end_s - self.window_s) if times else None
        if (
            self.window_s <= 0.0
            or start_s is None
            or end_s - times[0] < self.window_s
            or end_s - start_s > 2.0 * self.window_s
        ):
            self._still_since_s = math.inf
            self.turns_rad = None
            return False
        px4_turn = self._autopilot.turn_rad(start_s, end_s)
        mocap_turn = self._mocap.turn_rad(start_s, end_s)
        self.turns_rad = None if px4_turn is None or mocap_turn is None else (mocap_turn, px4_turn)
        still = (
            self.turns_rad is not None
            and px4_turn is not None
            and mocap_turn is not None
            and px4_turn >= self.min_turn_rad
            and mocap_turn < self.max_ratio * px4_turn
        )
        if not still:
            self._still_since_s = math.inf
            return False
        self._still_since_s = min(self._still_since_s, now_s)
        return now_s - self._still_since_s >= self.hold_s

    def reset(self) -> None:
        self._mocap.clear()
        self._autopilot.clear()
        self._still_since_s = math.inf


class EstimateWatch:
    """PX4's position estimate against the mocap (pure, time passed in): True when a vision reset is due.

    PX4's EKF2 fuses vision only within its innovation gate; pushed beyond it (an IMU that saw a hard
    touchdown or a wall strike as motion, on real PX4) it rejects every vision sample and dead-reckons
    away, and its controllers fly that estimate: on real PX4 SITL a landing that touched down hard
    climbed 2 m and crashed while the estimate sank below the floor. A change of ODOMETRY's
    ``reset_counter`` makes EKF2 set its position to the vision's (ev_pos_control / ev_height_control).
    Farther than ``gate_m`` for ``hold_s``: a reset is due, then none for another ``hold_s``.
    """

    def __init__(self, gate_m: float, hold_s: float) -> None:
        self.gate_m = gate_m
        self.hold_s = hold_s
        self._beyond_since_s = math.inf
        self.error_m = 0.0  # the last distance seen [m]

    def update(self, now_s: float, estimate_ned_m: Sequence[float], mocap_ned_m: Sequence[float]) -> bool:
        """True when the estimate has been beyond the gate for ``hold_s`` (never when ``gate_m`` is 0)."""
        self.error_m = math.dist(estimate_ned_m, mocap_ned_m)
        if self.gate_m <= 0.0 or not self.error_m > self.gate_m:
            self._beyond_since_s = math.inf
            return False
        self._beyond_since_s = min(self._beyond_since_s, now_s)
        if now_s - self._beyond_since_s < self.hold_s:
            return False
        self._beyond_since_s = now_s  # the next reset only after another hold
        return True


class EntranceCrossing:
    """Where the vehicle crossed a leg's entrance plane (through ``entry_ne_m``, across the leg's line).

    Horizontal NED: the leg runs from ``from_ne_m`` to ``to_ne_m``; each time the vehicle goes from before
    the entrance to past it, the crossing's distance beside the entrance point is kept; ``largest_m`` is
    the widest (0 before any crossing). An opening narrower than the unfolded frame (W_u) is crossed
    through with the frame's centre less than (W_u - W_f) / 2 beside the opening's centre; a centre more
    than W_u / 2 beside it means the frame was not in the opening at all.
    """

    def __init__(
        self, from_ne_m: Sequence[float], to_ne_m: Sequence[float], entry_ne_m: Sequence[float]
    ) -> None:
        dn, de = float(to_ne_m[0]) - float(from_ne_m[0]), float(to_ne_m[1]) - float(from_ne_m[1])
        length = math.hypot(dn, de)
        self._along = (dn / length, de / length) if length > 0.0 else (1.0, 0.0)
        self._entry = (float(entry_ne_m[0]), float(entry_ne_m[1]))
        self._last: tuple[float, float] | None = None  # (along, beside) of the last position
        self.largest_m = 0.0

    def update(self, position_ne_m: Sequence[float]) -> None:
        """A position (horizontal NED); a crossing between it and the last is placed on the plane."""
        un, ue = self._along
        rn, re = float(position_ne_m[0]) - self._entry[0], float(position_ne_m[1]) - self._entry[1]
        along, beside = rn * un + re * ue, -rn * ue + re * un
        if self._last is not None and self._last[0] < 0.0 <= along:
            a0, b0 = self._last
            beside_at_plane = b0 + (beside - b0) * (-a0) / (along - a0)
            self.largest_m = max(self.largest_m, abs(beside_at_plane))
        self._last = (along, beside)


class LandingWatch:
    """The landing as the mocap saw it, from the land command to the disarm (NED, pure).

    A landing only descends, where it began: ``climb_m`` is how far the vehicle rose above the height it
    had when the landing began, ``drift_m`` how far beside that point (horizontal) its last pose is. On
    real PX4 SITL a hard touchdown sent EKF2 off the vision; its landing climbed 1.3 m, crashed and came
    to rest 1.4 m away, and only then disarmed.
    """

    def __init__(self, start_ned_m: Sequence[float]) -> None:
        self._start = (float(start_ned_m[0]), float(start_ned_m[1]), float(start_ned_m[2]))
        self.climb_m = 0.0
        self.drift_m = 0.0

    def update(self, position_ned_m: Sequence[float]) -> None:
        n, e, d = (float(position_ned_m[0]), float(position_ned_m[1]), float(position_ned_m[2]))
        self.climb_m = max(self.climb_m, self._start[2] - d)
        self.drift_m = math.hypot(n - self._start[0], e - self._start[1])


@dataclass(frozen=True, slots=True)
class FlightRecord:
    """What a flight measured, for its verdict."""

    timed_out_legs: tuple[int, ...]
    largest_height_error_m: float  # |mocap z - reference z| over the flight
    final_goal_error_m: float  # mocap position at the end of the hover to the mission's goal (nan: unknown)
    landed_and_disarmed: bool | None  # None: the mission does not land
    widest_entrance_crossing_m: float = 0.0  # EntranceCrossing.largest_m over the legs with an entrance
    around_limit_m: float = math.inf  # beside an entrance by more than this: around it (W_u / 2)
    landing_climb_m: float = 0.0  # LandingWatch.climb_m (0: the mission does not land)
    landing_drift_m: float = 0.0  # LandingWatch.drift_m (0: the mission does not land)


def verdict(record: FlightRecord, params: FlightCheckParams, goal_tolerance_m: float) -> str:
    """ "done" if every outcome is within its limit, else "failed: " and each reason."""
    reasons = []
    if record.timed_out_legs:
        reasons.append(f"legs {list(record.timed_out_legs)} ended on timeout, not within the goal tolerance")
    if record.largest_height_error_m > params.max_height_error_m:
        reasons.append(
            f"flew {record.largest_height_error_m:.2f} m above or below its reference "
            f"(limit {params.max_height_error_m:.2f} m)"
        )
    if not math.isfinite(record.final_goal_error_m):
        reasons.append("no mocap pose at the goal to measure the final error")
    elif record.final_goal_error_m > goal_tolerance_m:
        reasons.append(
            f"ended {record.final_goal_error_m:.2f} m from the goal (tolerance {goal_tolerance_m:.2f} m)"
        )
    if record.landed_and_disarmed is False:
        reasons.append("still armed after landing")
    if record.landing_climb_m > goal_tolerance_m:
        reasons.append(
            f"the landing climbed {record.landing_climb_m:.2f} m (tolerance {goal_tolerance_m:.2f} m)"
        )
    if record.landing_drift_m > goal_tolerance_m:
        reasons.append(
            f"came to rest {record.landing_drift_m:.2f} m from where the landing began "
            f"(tolerance {goal_tolerance_m:.2f} m)"
        )
    if record.widest_entrance_crossing_m > record.around_limit_m:
        reasons.append(
            f"went around an obstacle: crossed its entrance {record.widest_entrance_crossing_m:.2f} m beside "
            f"it (more than half the unfolded frame, {record.around_limit_m:.3f} m)"
        )
    return DONE if not reasons else "failed: " + "; ".join(reasons)
