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

The arm folds come in with each ``update`` and shape the reference at a contact with one strategy
(docs/APP.md, "The contact strategy"), four parts of one push through the opening, every length of which
comes from the vehicle (``model.entrance_geometry``) or from PX4's loops:
* **the push**: while the arms are folded the reference runs at least ``contact_speed_m_s``, with its lead
  gated at ``max_lead_m`` as on the whole leg (the lead at which PX4's position and velocity loops ask for
  about the force that holds both springs at full fold through their guards), so a touch folds the arms
  at once;
* **the release**: once a folded frame has been held ``release_hold_s`` (less than ``release_progress_m``
  gained) and then moves again, it is popping in with the push stored in PX4's loops: the reference comes
  back to ``release_lead_m`` ahead and runs at ``release_speed_m_s`` until the arms open;
* **the centring**: at an entrance, while one arm folds more than the other, the leg's line walks away
  from it (``centring_rate_m_s_rad``) and the reference stops pressing (``centring_max_lead_m``): a frame
  whose folds say it cannot go in from where it stands is moved, not pushed;
* **the exit**: when the arms open, a reference further ahead than ``exit_lead_m`` comes back to it, so the
  lead the obstacle held back does not throw the vehicle past its goal.
The yaw side of the strategy (the paper's admittance, engaged on contact and bounded) is the control
step's (runtime/control_step.py).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import numpy as np

from squeeze_onboard.errors import ConfigError
from squeeze_onboard.frames.optitrack import enu_position_to_ned
from squeeze_onboard.model import EntranceGeometry, VehicleParams, entrance_geometry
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


# The paper's set-up (section V: the admittance on for the whole flight, its yaw unbounded, the reference
# on its trapezoid through every contact), for comparison: a mission with ``setup: paper`` gets these
# wherever it does not set the key itself. In the file's units (degrees for *_deg keys).
PAPER_SETUP: Mapping[str, Any] = {
    "admittance": "always",
    "max_yaw_deviation_deg": 180.0,
    "yaw_return_rate_deg_s": 0.0,
    "contact_speed_m_s": 0.0,
    "release_hold_s": 0.0,
    "exit_lead_m": 0.0,
    "centring_rate_m_s_rad": 0.0,
}


def build_mission(data: Mapping[str, Any], path: str | Path) -> MissionSpec:
    """A mission file's parsed mapping validated into a ``MissionSpec``; errors name ``path`` and the key.
    ``setup: paper`` fills the keys the file leaves out from ``PAPER_SETUP``."""
    data = dict(data)
    if data.get("setup") == "paper":
        data = {**PAPER_SETUP, **data}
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

    def __init__(self, spec: MissionSpec, vehicle: VehicleParams | None = None) -> None:
        self.spec = spec
        self.geometry: EntranceGeometry = entrance_geometry(vehicle or VehicleParams())
        self._points = [enu_position_to_ned(np.asarray(s.to_enu_m, dtype=float)) for s in spec.segments]
        self._start = enu_position_to_ned(np.asarray(spec.start_enu_m, dtype=float))
        self._phase: Phase = "takeoff"
        self._leg = -1
        self._leg_t0 = 0.0
        self._from = self._start.copy()
        # (target, from, length, direction, direction's floats, from's floats) of the current line:
        # recomputed only when the target or the start is another array (both are replaced, never changed
        # in place)
        self._line: tuple[np.ndarray, np.ndarray, float, np.ndarray, Vec3, Vec3] | None = None
        self._heading = 0.0  # the yaw flown on this leg: its direction plus the leg's heading offset
        self._direction_rad = 0.0  # NED yaw of the leg's horizontal direction (the line's geometry)
        self._hover_until = math.inf
        self._hover_deadline = math.inf  # hover_settled waits for the goal at most this long
        self._was_folded = False  # the arms are folded, as of the latest update (the push, the exit)
        self._last_s: float | None = None  # time of the previous update (integration step)
        self._progress_m = 0.0  # reference distance along the current leg
        self._speed_m_s = 0.0  # reference speed along the current leg (the feed-forward's norm)
        self._accel_m_s2 = 0.0  # reference acceleration along the current leg (limited feed-forward)
        self.timed_out_legs: list[int] = []
        self._right: tuple[float, Vec3] | None = None  # (direction, _right_ned) of the last call
        self._obstacle_from_m: float | None = None  # vehicle progress of this obstacle's first fold
        self._open_from_m: float | None = None  # vehicle progress where the arms last opened
        self._shift_m = 0.0  # the centring's cross-track shift of the line (+: right of the heading)
        self._shift_rate_m_s = 0.0  # the centring's cross-track rate this step (fed forward)
        self._centring = False  # the centring walks the line this step (its lead cap applies)
        self._release_after_m = 0.0  # the shift fades only once the vehicle is further along than this
        self._clear_since: float | None = None  # arms open past the entrance since then
        self._release_clock = _StallClock()  # folded without progress (the release's hold)
        # the release: "held" once the folded frame stood release_hold_s, "moving" once it then moves again
        self._release_state: Literal["none", "held", "moving"] = "none"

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
        speed = self.spec.segments[self._leg].speed_m_s
        return max(speed, self.spec.contact_speed_m_s) if self._was_folded else speed

    def _max_lead(self) -> float:
        if self._centring:
            return self.spec.centring_max_lead_m
        if self._release_state == "moving":
            return self.spec.release_lead_m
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
        if math.hypot(delta[0], delta[1]) > MIN_LEG_LENGTH_M:
            self._direction_rad = math.atan2(delta[1], delta[0])
        offset = self.spec.segments[self._leg].heading_offset_rad
        self._heading = math.remainder(self._direction_rad + offset, math.tau)

    def _begin_profile(self, now_s: float) -> None:
        self._last_s = now_s
        self._progress_m = 0.0
        self._speed_m_s = 0.0
        self._accel_m_s2 = 0.0
        self._release_clock.reset()
        self._release_state = "none"
        self._obstacle_from_m = None
        self._open_from_m = None
        self._shift_m = 0.0
        self._shift_rate_m_s = 0.0
        self._centring = False
        self._release_after_m = 0.0
        self._clear_since = None

    def _track_obstacle(self, vehicle_progress_m: float, folded: bool) -> None:
        """Where the arms first folded at the current obstacle (its entrance) and last opened: a fold after
        the frame's unfolded length of open arms (geometry.clear_m) is the next obstacle's entrance; one
        sooner is still this obstacle's (its exit, or the same entrance met again after a bounce)."""
        if not folded:
            if self._open_from_m is None:
                self._open_from_m = vehicle_progress_m
            return
        opened_m = self._open_from_m
        next_obstacle = opened_m is not None and vehicle_progress_m - opened_m >= self.geometry.clear_m
        if self._obstacle_from_m is None or next_obstacle:
            self._obstacle_from_m = vehicle_progress_m
        self._open_from_m = None

    def _centre_on_folds(
        self,
        dt_s: float,
        vehicle_progress_m: float,
        cross_track_m: float,
        fold_rad: tuple[float, float] | None,
        folded: bool,
    ) -> None:
        """The fold centring: walk the leg's line sideways, away from the arm that folds more, at an
        entrance.

        Beyond w/2 - l off an opening's centre the walls push the frame further off (the near arm folds
        to its stop against its wall end, the far ring meets its corner near its rim: docs/SIMULATOR.md),
        so only the position loop can centre it, and the fold asymmetry is the one measurement of which
        way. The line moves at a rate proportional to the asymmetry beyond a dead band (an integral
        action: it stops once both arms fold alike), at most geometry.side_lead_m beside the vehicle and
        geometry.max_shift_m beside the leg, and only within geometry.depth_m of the obstacle's first fold
        (inside, the walls guide the frame). Meanwhile the reference leads by at most centring_max_lead_m:
        pressed on, the near ring's friction on its wall end would hold the frame against any sideways
        pull, and pushing a frame that cannot go in from where it stands tips it.
        """
        spec, geo = self.spec, self.geometry
        self._shift_rate_m_s = 0.0
        self._centring = False
        from_m = self._obstacle_from_m
        off = spec.centring_rate_m_s_rad <= 0.0 or dt_s <= 0.0 or self._phase != "leg"
        if off or not folded or from_m is None or fold_rad is None:
            return
        asymmetry = fold_rad[0] - fold_rad[1]  # left minus right: > 0, the vehicle is left of the opening
        excess = abs(asymmetry) - spec.centring_asymmetry_rad
        if excess <= 0.0 or vehicle_progress_m - from_m > geo.depth_m:
            return
        self._centring = True
        self._progress_m = min(self._progress_m, max(0.0, vehicle_progress_m + spec.centring_max_lead_m))
        side = 1.0 if asymmetry > 0.0 else -1.0
        walked = self._shift_m + side * spec.centring_rate_m_s_rad * excess * dt_s
        # never further beside the vehicle than the side lead (no step back if it already is)
        beside = cross_track_m + side * geo.side_lead_m
        if side > 0.0:
            walked = min(walked, max(self._shift_m, beside))
        else:
            walked = max(walked, min(self._shift_m, beside))
        shift = min(max(walked, -geo.max_shift_m), geo.max_shift_m)
        self._shift_rate_m_s = (shift - self._shift_m) / dt_s
        self._shift_m = shift
        self._release_after_m = max(self._release_after_m, vehicle_progress_m)
        self._clear_since = None

    def _release_shift(self, now_s: float, dt_s: float, vehicle_progress_m: float, folded: bool) -> None:
        """Once the vehicle is past the entrance with its arms open for contact_hold_s, the shift fades."""
        if self._shift_m == 0.0:
            return
        if folded or vehicle_progress_m <= self._release_after_m:
            self._clear_since = None
            return
        if self._clear_since is None:
            self._clear_since = now_s
        if now_s - self._clear_since >= self.spec.contact_hold_s:
            self._shift_m *= math.exp(-dt_s / self.spec.centring_release_s)

    def _watch_for_release(self, now_s: float, vehicle_progress_m: float, folded: bool) -> None:
        """The release (release_hold_s): a folded frame held that long that then moves again pops in.

        Held at an entrance, the frame is pressed on by the push's lead and by what PX4's velocity integral
        builds against the walls; freed, it leaves at 0.5 to 0.9 m/s while the reference runs on at
        contact_speed_m_s a lead ahead, and PX4 tilts the frame 20 deg or more to follow it: with the mixer
        saturated there is nothing left for yaw while the walls turn the frame, and it spins into a jam or
        over (tuning draw 20 of the wide envelope without it: held 2.8 s, popped in at 0.9 m/s, tipped
        80 deg). So the reference comes back to release_lead_m ahead and runs at release_speed_m_s until
        the arms open, and pushes again if the frame is held once more. The trigger is a distance, not a
        speed (a velocity estimate jitters across any small threshold).
        """
        spec = self.spec
        if spec.release_hold_s <= 0.0:
            return
        if not folded:
            self._release_clock.reset()
            self._release_state = "none"
            return
        stalled_s = self._release_clock.stalled_s(now_s, vehicle_progress_m, spec.release_progress_m)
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

    def _advance(self, now_s: float, length: float, vehicle_progress_m: float) -> None:
        """One step of the gated trapezoid: speed, then position by exactly speed times the step."""
        dt = 0.0 if self._last_s is None else max(0.0, now_s - self._last_s)
        self._last_s = now_s
        if dt <= 0.0:
            return
        accel = self.spec.accel_limit_m_s2
        lead = self._progress_m - vehicle_progress_m
        # Speed caps: the leg's speed; braking to stop at the end point; the lead gate. The gate lets the
        # reference run free up to LEAD_GATE_START of the limit, then
        # slows it in proportion to the room left, so the lead approaches the limit but never
        # crosses it while the vehicle moves forward. It may cut the speed faster than the acceleration
        # limit: a reference stopping in front of a vehicle that is not moving asks nothing of it.
        braking = _braking_speed(length - self._progress_m, accel, dt)
        max_lead = self._max_lead()
        if lead >= 0.0:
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
        (an arm IMU is stale): the contact state holds as it was, and neither the release nor the exit
        starts or ends anything until the folds are known again.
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
        step_s = 0.0 if self._last_s is None else max(0.0, now_s - self._last_s)
        folded = fold_rad is not None and max(fold_rad) > self.spec.contact_fold_rad
        if fold_unknown:
            folded, fold_rad = self._was_folded, None
        elif self._phase == "leg":
            self._track_obstacle(vehicle_progress, folded)
            self._watch_for_release(now_s, vehicle_progress, folded)
            if self._was_folded and not folded:
                self._reanchor_at_exit(vehicle_progress)
        self._was_folded = folded
        if not fold_unknown:
            self._centre_on_folds(step_s, vehicle_progress, cross_track, fold_rad, folded)
        self._advance(now_s, length, vehicle_progress)
        self._release_shift(now_s, step_s, vehicle_progress, folded)
        if length < MIN_LEG_LENGTH_M or self._progress_m >= length:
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
            pos, vel, acc = _floats3(target), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
        else:
            along, speed, accel = self._progress_m, self._speed_m_s, self._accel_m_s2
            pos = (start[0] + d0 * along, start[1] + d1 * along, start[2] + d2 * along)
            vel = (d0 * speed, d1 * speed, d2 * speed)
            acc = (d0 * accel, d1 * accel, d2 * accel)
        if self._shift_m != 0.0:
            # the centring's line beside the leg; its walk is the shift's derivative, fed forward like the
            # leg's own speed
            shift, rate = self._shift_m, self._shift_rate_m_s
            pos = (pos[0] + r0 * shift, pos[1] + r1 * shift, pos[2] + r2 * shift)
            vel = (vel[0] + r0 * rate, vel[1] + r1 * rate, vel[2] + r2 * rate)
        return self._reference(now_s, pos, vel, acc)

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
