"""Missions from YAML: take-off, straight legs in the paper's ENU arena coordinates, hover, land.

``MissionReference`` turns a ``MissionSpec`` into the position/velocity/heading reference of each control
step (time passed in, no clock). A leg (the take-off climb is one too) moves the reference from its start
to its end point along a trapezoidal speed profile: it speeds up and slows down at ``accel_limit_m_s2``,
cruises at the leg's speed, and stops exactly at the end point. Progress is gated on the tracking error:
the reference never runs more than ``max_lead_m`` ahead of the vehicle along the leg (it slows down, at
the same acceleration limit, as the lead grows), so a vehicle held back by contacts in a passage does not
leave a long position error behind it that turns into an overshoot after the exit. The velocity sent as
feed-forward is the derivative of the reference position (each step moves the position by exactly the
reported velocity times the step), so the position loop never sees the two disagree. The heading is that
of the flight (NED yaw of the horizontal direction; flying north is yaw 0). A leg ends when the reference
has arrived and the vehicle is within ``goal_tolerance_m``, or on timeout.

The arm folds come in with each ``update`` and shape the reference at contacts (docs/APP.md): the
contact push (``contact_speed_m_s``, ``contact_max_lead_m``) presses a folded entry on at once and at a
bounded lead; the fold centring (``centring_rate_m_s_rad``) walks the leg's line sideways, away from the
arm that folds more, at an entrance met off-centre; with ``retry_stall_s`` > 0 a wedge (arms folded that
long without progress along the leg) makes the reference back off, wait and try again faster, beside
the arm that folded more; with ``entrance_bracket_m`` > 0 every retry instead flies the middle of where
the touches so far put the opening's centre (the entrance search); with ``release_hold_s`` > 0 a folded
frame held that long that then moves again (it pops in) is followed at ``release_lead_m`` and
``release_speed_m_s`` instead of the push's lead and speed (the release brake).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np

from squeeze_onboard.errors import ConfigError
from squeeze_onboard.frames.optitrack import enu_position_to_ned
from squeeze_onboard.runtime.params import MissionParams, MissionSpec
from squeeze_onboard.settings.loader import build_dataclass, load_yaml_mapping

Vec3 = tuple[float, float, float]

MISSION_SCHEMA_VERSION = 1
MIN_LEG_LENGTH_M = 1e-6  # a leg shorter than this keeps the previous heading

# The lead gate opens fully while the reference leads by less than this fraction of max_lead_m: a vehicle
# tracking with the usual lag (a few cm at cruise, ~0.2 m while speeding up) is never held back by it.
LEAD_GATE_START = 0.5
ARRIVED_M = 1e-9  # the braking profile approaches the end point geometrically: snap the last nanometre

Phase = Literal["takeoff", "leg", "hover", "done"]
RetryCause = Literal["wedge", "hook"]


class Retry(NamedTuple):
    """One retry of an entrance: on which leg, when, the line's cross-track shift and why."""

    leg: int
    time_s: float
    shift_m: float  # + is to the right of the leg's heading
    cause: RetryCause  # wedged (folded without progress) or hook (stood beside the line at an entrance: a
    # wall end caught in the frame)


def load_mission(params: MissionParams, base_dir: Path) -> MissionSpec:
    """The mission ``params`` point to: the file (relative to ``base_dir``) or the inline one."""
    if params.file:
        path = Path(params.file)
        if not path.is_absolute():
            path = base_dir / path
        return load_mission_file(path)
    if params.inline is None:
        raise ConfigError("mission: set either file or inline")
    return params.inline


def load_mission_file(path: str | Path) -> MissionSpec:
    return build_mission(load_yaml_mapping(path), path)


def build_mission(data: Mapping[str, Any], path: str | Path) -> MissionSpec:
    """A mission file's parsed mapping validated into a ``MissionSpec``; errors name ``path`` and the key."""
    data = dict(data)
    version = data.pop("schema_version", None)
    if version != MISSION_SCHEMA_VERSION:
        raise ConfigError(f"{path}: schema_version must be {MISSION_SCHEMA_VERSION}, got {version!r}")
    spec = build_dataclass(MissionSpec, data, f"{Path(path).name}")
    if not spec.segments:
        raise ConfigError(f"{path}: segments: at least one leg is needed")
    return spec


def _braking_speed(distance_m: float, accel_m_s2: float, dt_s: float, final_m_s: float = 0.0) -> float:
    """The largest speed for this step after which the vehicle can still slow to ``final_m_s`` within
    ``distance_m`` (0: stop there).

    Solves v^2 = v_f^2 + 2 a (d - v dt) (braking from the end of this step), the discrete-time form of
    v = sqrt(v_f^2 + 2 a d) that keeps the step-to-step deceleration within ``accel_m_s2``.
    """
    if distance_m <= 0.0:
        return final_m_s
    a_dt = accel_m_s2 * dt_s
    return -a_dt + math.sqrt(a_dt * a_dt + final_m_s * final_m_s + 2.0 * accel_m_s2 * distance_m)


class _StallClock:
    """How long the vehicle has gained no more than a tolerance along the leg (a watcher's stall mark)."""

    __slots__ = ("_mark",)

    def __init__(self) -> None:
        self._mark: tuple[float, float] | None = None  # (time, vehicle progress) of the last gain

    def reset(self) -> None:
        self._mark = None

    def stalled_s(self, now_s: float, progress_m: float, tolerance_m: float) -> float | None:
        """Seconds since the last gain of more than ``tolerance_m``; None when this step starts the
        count (the first step watched, or the vehicle got further)."""
        mark = self._mark
        if mark is None or progress_m > mark[1] + tolerance_m:
            self._mark = (now_s, progress_m)
            return None
        return now_s - mark[0]


def _within(value: float, limit: float) -> float:
    """``value`` clamped to [-limit, limit] (a line's shift beside the leg)."""
    return min(max(value, -limit), limit)


@dataclass(frozen=True, slots=True)
class Reference:
    """The mission's reference for one control step (NED)."""

    timestamp_s: float
    position_ned_m: tuple[float, float, float]
    velocity_ned_m_s: tuple[float, float, float]
    heading_rad: float
    phase: Phase
    leg_index: int  # -1 during take-off
    leg_admittance: bool
    # The profile's acceleration (within +-accel_limit_m_s2; a lead-gate stop is not fed forward).
    acceleration_ned_m_s2: tuple[float, float, float] = (0.0, 0.0, 0.0)


class MissionReference:
    """Reference generator for one mission, started at the vehicle's position on the ground."""

    def __init__(self, spec: MissionSpec) -> None:
        self.spec = spec
        self._points = [enu_position_to_ned(np.asarray(s.to_enu_m, dtype=float)) for s in spec.segments]
        self._start = enu_position_to_ned(np.asarray(spec.start_enu_m, dtype=float))
        self._entries = [
            None if s.entry_enu_m is None else enu_position_to_ned(np.asarray(s.entry_enu_m, dtype=float))
            for s in spec.segments
        ]
        self._entry_m: float | None = None  # the current leg's entrance, distance along it (entry speed)
        self._phase: Phase = "takeoff"
        self._leg = -1
        self._leg_t0 = 0.0
        self._from = self._start.copy()
        # (target, from, length, direction) of the line flown: recomputed only when the target or the
        # start is another array (both are replaced, never changed in place)
        # (target, from, length, direction, direction's floats, from's floats) of the current line
        self._line: tuple[np.ndarray, np.ndarray, float, np.ndarray, Vec3, Vec3] | None = None
        self._right: tuple[float, Vec3] | None = None  # (direction, _right_ned) of the last call
        self._heading = 0.0  # the yaw flown on this leg: its direction plus the leg's heading offset
        self._direction_rad = 0.0  # NED yaw of the leg's horizontal direction (the line's geometry)
        self._hover_until = math.inf
        self._hover_deadline = math.inf  # hover_settled waits for the goal at most this long
        self._was_folded = False  # the arms are folded, as of the latest update (contact push, exit)
        self._last_s: float | None = None  # time of the previous update (integration step)
        self._progress_m = 0.0  # reference distance along the current leg
        self._speed_m_s = 0.0  # reference speed along the current leg (the feed-forward's norm)
        self._accel_m_s2 = 0.0  # reference acceleration along the current leg (limited feed-forward)
        self.timed_out_legs: list[int] = []
        # Retry of a wedged entry (spec.retry_*): "back" moves the reference back, "hold" waits there.
        self._retry_state: Literal["none", "back", "hold"] = "none"
        self._retry_to_m = 0.0
        self._retry_hold_until = 0.0
        self._retries = 0  # on the current leg
        self._speed_floor_m_s = 0.0  # after a retry the leg is flown at least at spec.retry_speed_m_s
        self._stall_clock = _StallClock()  # folded without progress (the wedge)
        self._stall_asymmetry: list[float] = []  # left minus right fold over the current stall window
        self._episode_start_m: float | None = None  # progress where the current contact began
        self._clear_from_s: float | None = None  # arms open since (within the current contact rule)
        self._shift_m = 0.0  # cross-track shift of the leg after retries (+: to the right of the heading)
        self._release_after_m = 0.0  # the shift fades only once the vehicle is further along than this
        self._shift_rate_m_s = 0.0  # the centring's cross-track rate this step (fed forward)
        self._centring = False  # the centring walks the line this step (its lead cap applies)
        self._clear_since: float | None = None  # arms unfolded past the wedge since then
        self._obstacle_from_m: float | None = None  # vehicle progress of this obstacle's first fold
        self._hook_clock = _StallClock()  # standing beside the line at an entrance
        self._open_from_m: float | None = None  # vehicle progress where the arms last opened
        self._bracket: tuple[float, float] | None = None  # entrance_bracket_m: where the centre can be
        self._release_clock = _StallClock()  # folded without progress (the release brake's hold)
        # release_hold_s: "held" once the folded frame stood that long, "moving" once it then moves again
        self._release_state: Literal["none", "held", "moving"] = "none"
        self.retries: list[Retry] = []
        # The first contact rule that fired again with max_retries used up on its leg (the vehicle pushes
        # on; the app's abort criterion "retries exhausted", abort.on_retries_exhausted, gives up).
        self.retries_exhausted: Retry | None = None

    @property
    def phase(self) -> Phase:
        return self._phase

    @property
    def goal_ned_m(self) -> np.ndarray:
        return self._points[-1]

    @property
    def leg_line_ned_m(self) -> tuple[np.ndarray, np.ndarray]:
        """(start, end) of the leg flown now, NED (the take-off's climb before the first leg)."""
        return self._from.copy(), self._target().copy()

    def start(self, now_s: float, position_ned_m: np.ndarray, yaw_rad: float) -> None:
        """Begin the take-off from where the vehicle is (its heading kept for the climb)."""
        self._from = np.asarray(position_ned_m, dtype=float).copy()
        self._heading = yaw_rad
        self._direction_rad = yaw_rad
        self._leg_t0 = now_s
        self._phase = "takeoff"
        self._leg = -1
        self._begin_profile(now_s)

    def begin_legs(self, now_s: float, position_ned_m: np.ndarray) -> None:
        """Skip the take-off ramp (the autopilot took off on its own): fly the legs from here."""
        self._from = np.asarray(position_ned_m, dtype=float).copy()
        self._next_leg(now_s)

    def _target(self) -> np.ndarray:
        return self._start if self._leg < 0 else self._points[self._leg]

    def _speed(self) -> float:
        if self._leg < 0:
            return self.spec.takeoff_speed_m_s
        if self._release_state == "moving":
            return self.spec.release_speed_m_s
        floor = self._speed_floor_m_s
        if self._was_folded:
            floor = max(floor, self.spec.contact_speed_m_s)
        speed = self.spec.segments[self._leg].speed_m_s
        entry = self._entry_m
        if entry is not None and abs(self._progress_m - entry) <= self.spec.entry_window_m:
            speed = self.spec.entry_speed_m_s
        return max(speed, floor)

    def _max_lead(self) -> float:
        if self._centring:
            return self.spec.centring_max_lead_m
        if self._release_state == "moving":
            return self.spec.release_lead_m
        if self._was_folded and self._leg >= 0 and self.spec.contact_max_lead_m > 0.0:
            return self.spec.contact_max_lead_m
        return self.spec.max_lead_m

    def _right_ned(self) -> Vec3:
        """Unit vector to the right of the leg's line (horizontal, NED)."""
        right = self._right
        if right is None or right[0] != self._direction_rad:
            right = self._right = (
                self._direction_rad,
                (-math.sin(self._direction_rad), math.cos(self._direction_rad), 0.0),
            )
        return right[1]

    def _line_geometry(self, target: np.ndarray) -> tuple[float, Vec3, Vec3]:
        """(|target - from|, the unit direction or zeros below MIN_LEG_LENGTH_M, from), the vectors as
        floats: per step they enter a few products and sums, cheaper in floats than as arrays (the same
        numbers: numpy's 3-vector dot is the plain (a0 b0 + a1 b1) + a2 b2)."""
        line = self._line
        if line is None or line[0] is not target or line[1] is not self._from:
            delta = target - self._from
            length = float(np.linalg.norm(delta))
            direction = delta / length if length >= MIN_LEG_LENGTH_M else np.zeros(3)
            line = self._line = (target, self._from, length, direction, _vec3(direction), _vec3(self._from))
        return line[2], line[4], line[5]

    def _next_leg(self, now_s: float) -> None:
        self._leg += 1
        if self._leg >= len(self._points):
            self._phase = "hover"
            self._leg = len(self._points) - 1
            self._hover_until = now_s + self.spec.hover_s
            self._hover_deadline = self._hover_until + self.spec.leg_timeout_margin_s
            return
        self._phase = "leg"
        self._leg_t0 = now_s
        self._begin_profile(now_s)
        delta = self._points[self._leg] - self._from
        length = float(np.linalg.norm(delta))
        if math.hypot(delta[0], delta[1]) > MIN_LEG_LENGTH_M:
            self._direction_rad = math.atan2(delta[1], delta[0])
        offset = self.spec.segments[self._leg].heading_offset_rad
        self._heading = math.remainder(self._direction_rad + offset, math.tau)
        entry = self._entries[self._leg]
        self._entry_m = None
        if entry is not None and self.spec.entry_speed_m_s > 0.0 and length > MIN_LEG_LENGTH_M:
            self._entry_m = float((delta / length) @ (entry - self._from))

    def _begin_profile(self, now_s: float) -> None:
        self._last_s = now_s
        self._progress_m = 0.0
        self._speed_m_s = 0.0
        self._accel_m_s2 = 0.0
        self._retry_state = "none"
        self._retries = 0
        self._speed_floor_m_s = 0.0
        self._stall_clock.reset()
        self._stall_asymmetry = []
        self._shift_m = 0.0
        self._shift_rate_m_s = 0.0
        self._centring = False
        self._release_after_m = 0.0
        self._clear_since = None
        self._episode_start_m = None
        self._clear_from_s = None
        self._obstacle_from_m = None
        self._hook_clock.reset()
        self._open_from_m = None
        self._bracket = self._whole_bracket()
        self._release_clock.reset()
        self._release_state = "none"

    def _whole_bracket(self) -> tuple[float, float] | None:
        """Where the opening's centre can be before any touch: within entrance_bracket_m of the line."""
        half = self.spec.entrance_bracket_m
        return (-half, half) if half > 0.0 else None

    def _track_obstacle(self, vehicle_progress_m: float, folded: bool) -> None:
        """Where the arms first folded at the current obstacle (its entrance) and last opened.

        A fold after retry_back_off_m of open arms is the next obstacle's entrance (a retry there backs
        off clear of the last one); one sooner is still this obstacle's: its exit, or the same entrance
        met again after a bounce.
        """
        if not folded:
            if self._open_from_m is None:
                self._open_from_m = vehicle_progress_m
            return
        opened_m = self._open_from_m
        next_obstacle = opened_m is not None and vehicle_progress_m - opened_m >= self.spec.retry_back_off_m
        if next_obstacle and self._obstacle_from_m is not None:
            self._bracket = self._whole_bracket()  # the last obstacle's touches say nothing of this one
        if self._obstacle_from_m is None or next_obstacle:
            self._obstacle_from_m = vehicle_progress_m
        self._open_from_m = None

    def _narrow_bracket(
        self, vehicle_progress_m: float, cross_track_m: float, fold_rad: tuple[float, float] | None
    ) -> None:
        """Narrow the bracket on the opening's centre (cross-track, + right) by this step's touch.

        At an entrance (within retry_max_depth_m of the obstacle's first fold) the arm that folds more is
        on the side of the nearer wall end, as for the centring: left more, the vehicle is left of the
        centre, so the centre is right of it. A reading against the bracket (a bounce, a frame flown at a
        yaw angle) is dropped rather than trusted over the earlier ones.
        """
        bracket, from_m = self._bracket, self._obstacle_from_m
        if bracket is None or fold_rad is None or from_m is None:
            return
        if vehicle_progress_m - from_m > self.spec.retry_max_depth_m:
            return
        asymmetry = fold_rad[0] - fold_rad[1]
        if abs(asymmetry) <= self.spec.centring_asymmetry_rad:
            return
        low, high = bracket
        if asymmetry > 0.0:
            low = max(low, cross_track_m)
        else:
            high = min(high, cross_track_m)
        if low < high:
            self._bracket = (low, high)

    def _watch_for_hook(
        self,
        now_s: float,
        vehicle_progress_m: float,
        cross_track_m: float,
        fold_rad: tuple[float, float] | None,
    ) -> None:
        """Start a retry when the vehicle has stood beside the line at an entrance for hook_stall_s.

        Knocked aside by the springs, or met off-centre, a frame takes its wall end into the notch between
        the nose guard and a side arm and hangs there, centimetres beside the line, its arms open or
        folded: the push presses it on and the position loop pulls it sideways, and neither frees it (the
        arm would have to pass through the wall end). Backing out does. Deeper than retry_max_depth_m
        past the first fold the frame is inside the opening, where backing out would jam its folded arms;
        with an arm folded beyond hook_max_fold_rad it is pressing in, and without fresh arm angles the
        rule cannot tell: it waits.
        """
        spec = self.spec
        if spec.hook_stall_s <= 0.0 or self._leg < 0:
            return
        from_m = self._obstacle_from_m
        if from_m is None or vehicle_progress_m - from_m > spec.retry_max_depth_m:
            self._hook_clock.reset()
            return
        pressing = fold_rad is None or max(fold_rad) > spec.hook_max_fold_rad
        # ahead of the reference (a surge it waits for, the overrun gate) the vehicle is not held back
        overran = vehicle_progress_m - self._progress_m > spec.retry_progress_m
        if pressing or overran or abs(cross_track_m - self._shift_m) < spec.hook_off_line_m:
            self._hook_clock.reset()
            return
        stalled_s = self._hook_clock.stalled_s(now_s, vehicle_progress_m, spec.retry_progress_m)
        if stalled_s is not None and stalled_s >= spec.hook_stall_s and self._may_retry(now_s, "hook"):
            self._start_retry(now_s, vehicle_progress_m, "hook")

    def _watch_for_wedge(
        self,
        now_s: float,
        vehicle_progress_m: float,
        cross_track_m: float,
        fold_rad: tuple[float, float] | None,
        folded: bool,
    ) -> None:
        """Start a retry when the arms have been folded for retry_stall_s without progress along the leg.

        ``fold_rad``: (left arm, right arm) fold from the unfolded angle. The arm that folds more is on
        the side that sits deeper in its wall end, so the retry moves the leg's line towards the other.
        """
        spec = self.spec
        if spec.retry_stall_s <= 0.0 or self._leg < 0:
            return
        if not folded or fold_rad is None:
            self._stall_clock.reset()
            if self._clear_from_s is None:
                self._clear_from_s = now_s
            elif now_s - self._clear_from_s >= spec.contact_hold_s:
                self._episode_start_m = None  # the next fold is a new obstacle, or a new try
            return
        self._clear_from_s = None
        if self._episode_start_m is None:
            self._episode_start_m = vehicle_progress_m
        if vehicle_progress_m - self._episode_start_m > spec.retry_max_depth_m:
            # In the opening: the arms fold only backwards, so a frame this deep cannot back out past
            # the obstacle's entrance (its open arms would catch the far side). Push on.
            self._stall_clock.reset()
            return
        stalled_s = self._stall_clock.stalled_s(now_s, vehicle_progress_m, spec.retry_progress_m)
        if stalled_s is None:
            self._stall_asymmetry = []
            return
        self._stall_asymmetry.append(fold_rad[0] - fold_rad[1])
        if stalled_s < spec.retry_stall_s or not self._may_retry(now_s, "wedge"):
            return
        asymmetry = sum(self._stall_asymmetry) / len(self._stall_asymmetry)
        if abs(asymmetry) > spec.retry_asymmetry_rad:
            # Left arm folded more: the vehicle is left of the opening, so the next line runs right (+) of
            # where the vehicle was wedged (not of the old line: the position loop had not got it there).
            side = 1.0 if asymmetry > 0.0 else -1.0
            self._shift_m = _within(cross_track_m + side * spec.retry_shift_m, spec.retry_max_shift_m)
        self._start_retry(now_s, vehicle_progress_m, "wedge")

    def _may_retry(self, now_s: float, cause: RetryCause) -> bool:
        """Whether a contact rule that fired may start a retry; with max_retries used up on this leg the
        first such rule is recorded (``retries_exhausted``) and the vehicle pushes on."""
        if self._retries < self.spec.max_retries:
            return True
        if self.retries_exhausted is None:
            self.retries_exhausted = Retry(self._leg, now_s, self._shift_m, cause)
        return False

    def _start_retry(self, now_s: float, vehicle_progress_m: float, cause: RetryCause) -> None:
        """Back the reference off retry_back_off_m behind the vehicle, hold, then try at retry_speed_m_s;
        with entrance_bracket_m, on the line through the middle of where the opening's centre can be."""
        if self._bracket is not None:
            self._shift_m = _within(sum(self._bracket) / 2.0, self.spec.retry_max_shift_m)
        self._retries += 1
        self.retries.append(Retry(self._leg, now_s, self._shift_m, cause))
        self._retry_state = "back"
        self._retry_to_m = max(0.0, vehicle_progress_m - self.spec.retry_back_off_m)
        self._release_after_m = vehicle_progress_m + self.spec.retry_back_off_m
        self._clear_since = None
        self._stall_clock.reset()
        self._obstacle_from_m = None  # the new try's first fold marks the entrance again
        self._hook_clock.reset()
        self._open_from_m = None
        self._release_clock.reset()
        self._release_state = "none"
        self._leg_t0 = now_s  # the leg's timeout starts again with the new try

    def _watch_for_release(self, now_s: float, vehicle_progress_m: float, folded: bool) -> None:
        """The release brake (release_hold_s): a folded frame held that long that then moves again pops in.

        Held at an entrance, the frame is pressed on by the contact push's lead and by what PX4's velocity
        integral builds against the walls; freed, it leaves at 0.5 to 0.9 m/s while the reference, its lead
        shrinking, runs on at contact_speed_m_s, and PX4 tilts the frame 20 to 27 deg to follow it: with
        the mixer saturated there is nothing left for yaw while the walls turn the yawed frame straight,
        and it spins through the passage's axis into the jam or over (docs/EVALUATION.md as of 5cb5191,
        "The pop-in": its trial history, flown before the simulator's friction fix).
        So the reference comes back to release_lead_m ahead and runs at release_speed_m_s until the arms
        open, and pushes again (the contact push) if the frame is held once more. The trigger is a
        distance, not a speed: a frame creeping through rough walls gains retry_progress_m after each hold
        too, and each time the push is cut (in the calibrated passageway with contact_max_lead_m 0.4, 0/10
        through; with the lead at 1 m such a frame is not held and the brake does not act, 10/10).
        """
        spec = self.spec
        if spec.release_hold_s <= 0.0:
            return
        if not folded:
            self._release_clock.reset()
            self._release_state = "none"
            return
        stalled_s = self._release_clock.stalled_s(now_s, vehicle_progress_m, spec.retry_progress_m)
        if stalled_s is not None and stalled_s >= spec.release_hold_s:
            self._release_state = "held"
        elif stalled_s is None and self._release_state == "held":
            self._release_state = "moving"
            self._come_back_to(vehicle_progress_m, spec.release_lead_m)
            self._speed_m_s = min(self._speed_m_s, self._speed())  # the release speed, now it is moving
            self._accel_m_s2 = 0.0

    def _come_back_to(self, vehicle_progress_m: float, lead_m: float) -> bool:
        """A reference further than ``lead_m`` ahead of the vehicle comes back to that lead (True if so)."""
        if self._progress_m - vehicle_progress_m <= lead_m:
            return False
        self._progress_m = max(0.0, vehicle_progress_m + lead_m)
        return True

    def _reanchor_at_exit(self, vehicle_progress_m: float) -> None:
        """The arms just opened: the lead the obstacle held back would throw the vehicle forward (the
        position loop's push on top of the springs'), so the reference comes back to exit_lead_m ahead."""
        limit = self.spec.exit_lead_m
        if limit > 0.0 and self._come_back_to(vehicle_progress_m, limit):
            self._speed_m_s = min(self._speed_m_s, self._speed())
            self._accel_m_s2 = 0.0

    def _centre_on_folds(
        self,
        dt_s: float,
        vehicle_progress_m: float,
        cross_track_m: float,
        fold_rad: tuple[float, float] | None,
        folded: bool,
    ) -> None:
        """Walk the leg's line sideways, away from the arm that folds more, while the arms are folded.

        Beyond w/2 - l off an opening's centre the walls push the frame further off (the near arm folds
        to its stop against its wall end, the far ring meets its corner near its rim: docs/SIMULATOR.md),
        so only the position loop can centre it, and the fold asymmetry is the one measurement of which
        way. The line moves at a rate proportional to the asymmetry beyond a dead band (an integral
        action: it stops once both arms fold alike), at most centring_side_lead_m beside the vehicle and
        centring_max_shift_m beside the leg. Meanwhile the reference leads by at most
        centring_max_lead_m: pressed on at the contact push's lead, the near ring's friction on its wall
        end holds the frame against any sideways pull PX4's position loop gives.
        """
        spec = self.spec
        self._shift_rate_m_s = 0.0
        self._centring = False
        if self._retry_state != "none" or self._phase != "leg":
            return  # a retry moves the reference on its own; the take-off has no line to walk
        from_m = self._obstacle_from_m
        off = spec.centring_rate_m_s_rad <= 0.0 or dt_s <= 0.0
        if off or not folded or from_m is None or fold_rad is None:
            return
        asymmetry = fold_rad[0] - fold_rad[1]  # left minus right: > 0, the vehicle is left of the opening
        excess = abs(asymmetry) - spec.centring_asymmetry_rad
        if excess <= 0.0:
            return
        if vehicle_progress_m - from_m > spec.centring_max_depth_m:
            # In the opening: its walls guide the frame, an entrance's centring no longer applies. Counted
            # from the obstacle's first fold, not this touch's: an arm that opens for a moment in there
            # (a bounce, a fold reading at the threshold) must not start an entrance's centring inside.
            return
        self._centring = True
        self._progress_m = min(self._progress_m, max(0.0, vehicle_progress_m + spec.centring_max_lead_m))
        side = 1.0 if asymmetry > 0.0 else -1.0
        walked = self._shift_m + side * spec.centring_rate_m_s_rad * excess * dt_s
        # never further beside the vehicle than centring_side_lead_m (no step back if it already is)
        beside = cross_track_m + side * spec.centring_side_lead_m
        if side > 0.0:
            walked = min(walked, max(self._shift_m, beside))
        else:
            walked = max(walked, min(self._shift_m, beside))
        shift = _within(walked, spec.centring_max_shift_m)
        self._shift_rate_m_s = (shift - self._shift_m) / dt_s
        self._shift_m = shift
        self._release_after_m = max(self._release_after_m, vehicle_progress_m)
        self._clear_since = None

    def _release_shift(self, now_s: float, dt_s: float, vehicle_progress_m: float, folded: bool) -> None:
        """Once the vehicle is past the wedge with its arms open for contact_hold_s, the shift fades out."""
        spec = self.spec
        if self._shift_m == 0.0 or self._retry_state != "none":
            return
        past = vehicle_progress_m > self._release_after_m
        if folded or not past:
            self._clear_since = None
            return
        if self._clear_since is None:
            self._clear_since = now_s
        if now_s - self._clear_since >= spec.contact_hold_s:
            self._shift_m *= math.exp(-dt_s / spec.retry_shift_release_s)

    def _advance_retry(self, now_s: float) -> None:
        """Back the reference off along the leg (trapezoid at the retry speed), then hold it there."""
        dt = 0.0 if self._last_s is None else max(0.0, now_s - self._last_s)
        self._last_s = now_s
        spec = self.spec
        if self._retry_state == "hold":
            self._speed_m_s = self._accel_m_s2 = 0.0
            if now_s >= self._retry_hold_until:
                self._retry_state = "none"
                self._speed_floor_m_s = spec.retry_speed_m_s
            return
        if dt <= 0.0:
            return
        accel = spec.accel_limit_m_s2
        distance = self._progress_m - self._retry_to_m
        stop_there = _braking_speed(distance, accel, dt)
        back_speed = max(0.0, min(-self._speed_m_s + accel * dt, spec.retry_speed_m_s, stop_there))
        new_progress = self._progress_m - back_speed * dt
        if new_progress <= self._retry_to_m + ARRIVED_M:
            new_progress = self._retry_to_m
            self._retry_state = "hold"
            self._retry_hold_until = now_s + spec.retry_hold_s
        new_speed = (new_progress - self._progress_m) / dt  # negative: backwards along the leg
        self._accel_m_s2 = min(max((new_speed - self._speed_m_s) / dt, -accel), accel)
        self._speed_m_s = new_speed if self._retry_state == "back" else 0.0
        self._progress_m = new_progress

    def _advance(self, now_s: float, length: float, vehicle_progress_m: float) -> None:
        """One step of the gated trapezoid: speed, then position by exactly speed times the step."""
        dt = 0.0 if self._last_s is None else max(0.0, now_s - self._last_s)
        self._last_s = now_s
        if dt <= 0.0:
            return
        accel = self.spec.accel_limit_m_s2
        lead = self._progress_m - vehicle_progress_m
        # Speed caps: the leg's speed; braking to stop at the end point (and to the entry speed before an
        # entrance); the lead gate. The gate lets the reference run free up to LEAD_GATE_START of the
        # limit, then slows it in proportion to the room left, so the lead approaches the limit but never
        # crosses it while the vehicle moves forward. It may cut the speed faster than the acceleration
        # limit: a reference stopping in front of a vehicle that is not moving asks nothing of it.
        braking = _braking_speed(length - self._progress_m, accel, dt)
        entry = self._entry_m
        if entry is not None and self._progress_m < entry - self.spec.entry_window_m:
            # slow down in time to meet the entry window at the entry speed (a faster leg's)
            window_m = entry - self.spec.entry_window_m - self._progress_m
            braking = min(braking, _braking_speed(window_m, accel, dt, self.spec.entry_speed_m_s))
        max_lead = self._max_lead()
        if lead >= 0.0:
            # a limit at or behind the vehicle (the centring's may be) leaves no room to run
            gate = (max_lead - lead) / ((1.0 - LEAD_GATE_START) * max_lead) if max_lead > 0.0 else 0.0
        else:
            # The vehicle ran ahead of its plan (the surge after an obstacle lets go of it): the plan
            # waits, so the position loop brakes the surge instead of the goal doing it.
            overrun = self.spec.max_overrun_m
            gate = (overrun + lead) / ((1.0 - LEAD_GATE_START) * overrun)
        leg_speed = self._speed()
        rising = self._speed_m_s + accel * dt
        if self._was_folded and self._leg >= 0 and self._release_state != "moving":
            # at a touch the contact speed floor applies at once (a step, not fed forward as an
            # acceleration): a slow entry is pushed before the springs can throw it back (not in the
            # take-off climb, whose arms may read folded on the ground)
            rising = max(rising, self.spec.contact_speed_m_s)
        speed = min(rising, leg_speed, braking, leg_speed * max(0.0, gate))
        # Within one step the gate must not carry the reference past the limit (coarse steps, fast legs).
        speed = min(speed, max(0.0, max_lead - lead) / dt)
        new_progress = self._progress_m + speed * dt
        if self._release_state == "moving":
            # the brake's reference never falls behind the popped-in frame: at it, it asks for no pull back,
            # only for the release speed
            new_progress = max(new_progress, min(vehicle_progress_m, length))
        if new_progress >= length - ARRIVED_M:
            new_progress = length
        new_speed = (new_progress - self._progress_m) / dt
        if self._release_state == "moving":
            new_speed = min(new_speed, leg_speed)  # carried along, it still feeds the release speed forward
        # Fed forward only within the profile's limit: a gate stop faster than that is the reference
        # waiting for a vehicle that is not moving, not a manoeuvre to fly.
        self._accel_m_s2 = min(max((new_speed - self._speed_m_s) / dt, -accel), accel)
        self._speed_m_s = new_speed
        self._progress_m = new_progress

    def leg_duration_s(self, length_m: float, speed_m_s: float) -> float:
        """Time of the ungated trapezoid over ``length_m`` (a triangle if the leg is too short to cruise)."""
        accel = self.spec.accel_limit_m_s2
        ramp_m = speed_m_s * speed_m_s / accel  # speeding up plus slowing down
        if length_m < ramp_m:
            return 2.0 * math.sqrt(length_m / accel)
        return length_m / speed_m_s + speed_m_s / accel

    def update(
        self,
        now_s: float,
        position_ned_m: np.ndarray | Sequence[float],
        fold_rad: tuple[float, float] | None = None,
        *,
        fold_unknown: bool = False,
    ) -> Reference:
        """The reference at ``now_s``; advances legs when the vehicle arrives (``position_ned_m``, NED).

        ``fold_rad``: (left, right) arm fold from the unfolded angle; None: no contact. ``fold_unknown``
        (an arm IMU is stale): the contact state holds as it was, and no contact rule starts or ends
        anything (no retry, no centring walk, no re-anchoring) until the folds are known again.
        """
        if self._phase in ("hover", "done"):
            if self._phase == "hover":
                away = float(np.linalg.norm(np.asarray(position_ned_m, dtype=float) - self._target()))
                if (
                    self.spec.hover_settled
                    and away > self.spec.goal_tolerance_m
                    and now_s < self._hover_deadline
                ):
                    # Not there yet (still braking a surge): the hover time counts from when it is.
                    self._hover_until = max(self._hover_until, now_s + self.spec.hover_s)
                if now_s >= self._hover_until:
                    self._phase = "done"
            return self._hold(now_s)
        target = self._target()
        length, direction, start = self._line_geometry(target)
        d0, d1, d2 = direction
        x0, x1, x2 = _floats3(position_ned_m)
        o0, o1, o2 = x0 - start[0], x1 - start[1], x2 - start[2]
        vehicle_progress = d0 * o0 + d1 * o1 + d2 * o2
        r0, r1, r2 = self._right_ned()
        cross_track = r0 * o0 + r1 * o1 + r2 * o2
        last_s = self._last_s
        folded = fold_rad is not None and max(fold_rad) > self.spec.contact_fold_rad
        if fold_unknown:
            folded, fold_rad = self._was_folded, None
        watch = not fold_unknown  # the contact rules' watchers run only on known folds
        if self._phase == "leg" and watch:
            self._track_obstacle(vehicle_progress, folded)
            if folded and self._retry_state == "none":
                self._narrow_bracket(vehicle_progress, cross_track, fold_rad)
        watching = watch and self._retry_state == "none" and self._phase == "leg"
        if watching:
            self._watch_for_wedge(now_s, vehicle_progress, cross_track, fold_rad, folded)
        if watching and self._retry_state == "none":
            self._watch_for_hook(now_s, vehicle_progress, cross_track, fold_rad)
        if watching and self._retry_state == "none":
            self._watch_for_release(now_s, vehicle_progress, folded)
        if watching and self._retry_state == "none" and self._was_folded and not folded:
            self._reanchor_at_exit(vehicle_progress)
        self._was_folded = folded
        step_s = 0.0 if last_s is None else max(0.0, now_s - last_s)
        if watch:
            self._centre_on_folds(step_s, vehicle_progress, cross_track, fold_rad, folded)
        if self._retry_state != "none":
            self._advance_retry(now_s)
        else:
            self._advance(now_s, length, vehicle_progress)
        self._release_shift(now_s, step_s, vehicle_progress, folded)
        ref_pos: np.ndarray | Vec3
        ref_vel: np.ndarray | Vec3
        ref_acc: np.ndarray | Vec3
        if length < MIN_LEG_LENGTH_M or self._progress_m >= length:
            ref_pos, ref_vel, ref_acc = target, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
            position = np.array((x0, x1, x2))
            close = float(np.linalg.norm(position - target)) <= self.spec.goal_tolerance_m
            timeout = (
                now_s - self._leg_t0
                > self.leg_duration_s(length, self._speed()) + self.spec.leg_timeout_margin_s
            )
            if close or timeout:
                if timeout and not close:
                    self.timed_out_legs.append(self._leg)
                self._from = target.copy()
                self._next_leg(now_s)
                if self._phase == "hover":
                    return self._hold(now_s)
                return self.update(now_s, position_ned_m)
        else:
            along, speed, accel = self._progress_m, self._speed_m_s, self._accel_m_s2
            ref_pos = (start[0] + d0 * along, start[1] + d1 * along, start[2] + d2 * along)
            ref_vel = (d0 * speed, d1 * speed, d2 * speed)
            ref_acc = (d0 * accel, d1 * accel, d2 * accel)
        if self._shift_m != 0.0:
            shift, rate = self._shift_m, self._shift_rate_m_s
            p0, p1, p2 = _floats3(ref_pos)
            v0, v1, v2 = _floats3(ref_vel)
            ref_pos = (p0 + r0 * shift, p1 + r1 * shift, p2 + r2 * shift)
            # the centring's walk is the derivative of the shift: fed forward like the leg's own speed
            ref_vel = (v0 + r0 * rate, v1 + r1 * rate, v2 + r2 * rate)
        return self._reference(now_s, ref_pos, ref_vel, ref_acc)

    def _hold(self, now_s: float) -> Reference:
        return self._reference(now_s, self._target(), (0.0, 0.0, 0.0))

    def _reference(
        self,
        now_s: float,
        pos: np.ndarray | Vec3,
        vel: np.ndarray | Vec3,
        acc: np.ndarray | Vec3 | None = None,
    ) -> Reference:
        leg_adm = self._leg >= 0 and self._phase == "leg" and self.spec.segments[self._leg].admittance
        return Reference(
            now_s,
            _floats3(pos),
            _floats3(vel),
            self._heading,
            self._phase,
            self._leg if self._phase != "takeoff" else -1,
            leg_adm,
            (0.0, 0.0, 0.0) if acc is None else _floats3(acc),
        )


def _vec3(v: np.ndarray) -> Vec3:
    """A 3-vector as a tuple of Python floats (the same numbers)."""
    x, y, z = v.tolist()
    return (x, y, z)


def _floats3(v: Sequence[float] | np.ndarray) -> Vec3:
    """A 3-vector (tuple of floats as it is, array or other sequence converted) as three Python floats."""
    if type(v) is tuple:
        return v
    x, y, z = np.asarray(v, dtype=float).tolist()
    return (x, y, z)
