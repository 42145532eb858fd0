"""Abort criteria, the crash detector and the back-out reference of a safe abort (pure: time passed in).

* ``AbortMonitor``: gives a reason to abort the mission while it flies: tilt or roll/pitch rate beyond
  its limit for ``limit_time_s``; arms folded for ``no_progress_s`` without ``no_progress_m`` along the
  leg; arms folded longer than ``max_fold_held_s`` in one contact. An unknown fold (a stale arm IMU)
  neither starts nor ends a contact.
* ``CrashDetector``: a frame tilted past ``crash_tilt`` with its CG within ``crash_height_m`` of the
  take-off height (on the ground at a tilt), or upside down anywhere, for ``crash_time_s``: the app kills
  the motors (MAV_CMD_COMPONENT_ARM_DISARM with PX4's force magic 21196).
* ``BackOut``: the reference of a safe abort: back along the leg's approach, at ``back_out_speed_m_s``
  and at most ``back_out_lead_m`` ahead of the vehicle,
  to ``clearance_m`` before where the arms first folded on this leg (or to the leg's start), hover
  ``back_out_hover_s`` there; the app then lands. A frame held where it is (an obstacle's walls hold it
  by friction) is lowered on the same leash to the floor first: PX4's Land would take it for landed in
  the air (commanded down and not moving) and disarm it.

Limits of 0 in ``AbortParams`` are derived from the vehicle (``AbortLimits.from_params``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from squeeze_onboard.model.params import VehicleParams
from squeeze_onboard.runtime.mission import Reference
from squeeze_onboard.runtime.params import AbortParams

GRAVITY_M_S2 = 9.81
MOTOR_COUNT = 4
UPSIDE_DOWN_RAD = 0.5 * math.pi  # past this tilt the thrust points at the floor: crashed wherever it is


@dataclass(frozen=True, slots=True)
class AbortLimits:
    """``AbortParams`` with every derived limit filled in."""

    max_tilt_rad: float
    max_body_rate_rad_s: float
    limit_time_s: float
    no_progress_s: float
    no_progress_m: float
    max_fold_held_s: float
    clearance_m: float
    back_out_speed_m_s: float
    back_out_hover_s: float
    back_out_lead_m: float
    back_out_held_s: float
    crash_tilt_rad: float
    crash_height_m: float
    crash_time_s: float

    @staticmethod
    def from_params(p: AbortParams, vehicle: VehicleParams) -> AbortLimits:
        weight_n = vehicle.total_mass_kg * GRAVITY_M_S2
        full_thrust_n = MOTOR_COUNT * vehicle.motor_thrust_max_n
        # Tilted by theta, full thrust holds height only while T cos(theta) >= m g.
        derived_tilt = math.acos(min(1.0, weight_n / full_thrust_n))
        tilt = p.max_tilt_rad if p.max_tilt_rad > 0.0 else derived_tilt
        return AbortLimits(
            max_tilt_rad=tilt,
            max_body_rate_rad_s=p.max_body_rate_rad_s,
            limit_time_s=p.limit_time_s,
            no_progress_s=p.no_progress_s,
            no_progress_m=p.no_progress_m,
            max_fold_held_s=p.max_fold_held_s,
            clearance_m=p.clearance_m if p.clearance_m > 0.0 else vehicle.full_width_m,
            back_out_speed_m_s=p.back_out_speed_m_s,
            back_out_hover_s=p.back_out_hover_s,
            back_out_lead_m=p.back_out_lead_m,
            back_out_held_s=p.back_out_held_s,
            crash_tilt_rad=p.crash_tilt_rad if p.crash_tilt_rad > 0.0 else tilt,
            crash_height_m=p.crash_height_m if p.crash_height_m > 0.0 else 0.5 * vehicle.full_width_m,
            crash_time_s=p.crash_time_s,
        )


def tilt_rad(quat_wxyz: tuple[float, float, float, float]) -> float:
    """Angle between body z and NED down [rad] of a unit quaternion (body FRD -> NED)."""
    _, x, y, _ = quat_wxyz
    cos_tilt = 1.0 - 2.0 * (x * x + y * y)  # R[2, 2]
    return math.acos(max(-1.0, min(1.0, cos_tilt)))


class _HeldFor:
    """How long a condition has held continuously."""

    def __init__(self) -> None:
        self._since_s: float | None = None

    def update(self, now_s: float, condition: bool) -> float:
        if not condition:
            self._since_s = None
            return 0.0
        if self._since_s is None:
            self._since_s = now_s
        return now_s - self._since_s


class AbortMonitor:
    """``update`` once per control step while the mission flies; the first reason latches."""

    def __init__(self, limits: AbortLimits) -> None:
        self.limits = limits
        self.reason: str | None = None
        self._tilt = _HeldFor()
        self._rate = _HeldFor()
        self._folded = False
        self._fold_since_s: float | None = None
        self._progress_anchor: tuple[float, float] | None = None  # (time, progress) of the last progress

    def update(
        self,
        now_s: float,
        tilt: float,
        roll_pitch_rate_rad_s: float | None,
        folded: bool | None,
        progress_m: float | None,
    ) -> str | None:
        """``folded`` None: unknown (stale arm IMU), the contact state holds; ``progress_m`` along the leg,
        None off a leg. Returns the reason once an abort criterion is met (and from then on)."""
        if self.reason is not None:
            return self.reason
        lim = self.limits
        if self._tilt.update(now_s, tilt > lim.max_tilt_rad) >= lim.limit_time_s:
            self.reason = f"tilt {math.degrees(tilt):.0f} deg beyond {math.degrees(lim.max_tilt_rad):.0f} deg"
            return self.reason
        rate = roll_pitch_rate_rad_s if roll_pitch_rate_rad_s is not None else 0.0
        if self._rate.update(now_s, rate > lim.max_body_rate_rad_s) >= lim.limit_time_s:
            self.reason = (
                f"roll/pitch rate {math.degrees(rate):.0f} deg/s beyond "
                f"{math.degrees(lim.max_body_rate_rad_s):.0f} deg/s"
            )
            return self.reason
        if folded is not None:
            if folded and not self._folded:
                self._fold_since_s = now_s
                self._progress_anchor = None
            self._folded = folded
        if not self._folded or self._fold_since_s is None:
            self._progress_anchor = None
            return None
        if now_s - self._fold_since_s > lim.max_fold_held_s:
            self.reason = f"arms folded for more than {lim.max_fold_held_s:.0f} s in one contact"
            return self.reason
        if progress_m is None:
            return None
        anchor = self._progress_anchor
        if anchor is None or progress_m - anchor[1] >= lim.no_progress_m:
            self._progress_anchor = (now_s, progress_m)
        elif now_s - anchor[0] > lim.no_progress_s:
            self.reason = (
                f"no progress through the obstacle: less than {lim.no_progress_m:.2f} m in "
                f"{lim.no_progress_s:.0f} s with the arms folded"
            )
        return self.reason


class CrashDetector:
    """True once the frame has held a crash posture for ``crash_time_s`` (latched)."""

    def __init__(self, limits: AbortLimits) -> None:
        self.limits = limits
        self.crashed = False
        self._held = _HeldFor()

    def update(self, now_s: float, tilt: float, height_over_takeoff_m: float) -> bool:
        lim = self.limits
        on_ground_tilted = tilt > lim.crash_tilt_rad and height_over_takeoff_m <= lim.crash_height_m
        posture = on_ground_tilted or tilt > UPSIDE_DOWN_RAD
        if self._held.update(now_s, posture) >= lim.crash_time_s:
            self.crashed = True
        return self.crashed


class BackOut:
    """A straight reference from where the abort began to the hover point, then a hover.

    It moves at ``back_out_speed_m_s`` but never more than ``back_out_lead_m`` ahead of the vehicle
    along the line: a frame held where it is (an arm caught on a wall end: the arms fold only one way)
    is not pulled by a reference running on ahead, which once broke it free at 1.67 m/s into the floor
    (tools/why_fail.py, tuning draw 25). Held without progress (``no_progress_m``) for ``back_out_held_s``
    it is ``held``: with the floor known (``floor_down_m``, the take-off's NED down) the reference then
    lowers it where it stands, at most ``back_out_lead_m`` below it and at ``back_out_speed_m_s`` with no
    vertical feed-forward, until it is within that leash of the floor (done: the app lands it there).

    Why not PX4's Land at once: a frame held in an opening does not move when commanded down, which is
    PX4's test of ground contact; its land detector declares it landed and PX4 disarms it in the air
    (tuning draw 134 of the wide envelope: held at 0.7 m, disarmed, dropped). On a leash PX4 is never
    asked to descend faster than the frame does, and the frame slides down the walls as its thrust is
    eased. Held also while lowered (``back_out_held_s`` without ``no_progress_m`` down), or without a
    floor, it gives up: done, ``gave_up`` set, and the app lands where the vehicle is."""

    def __init__(
        self,
        now_s: float,
        from_ned_m: np.ndarray,
        to_ned_m: np.ndarray,
        heading_rad: float,
        leg_index: int,
        limits: AbortLimits,
        floor_down_m: float | None = None,
    ) -> None:
        self._from = np.asarray(from_ned_m, dtype=float).copy()
        self.hover_point_ned_m = np.asarray(to_ned_m, dtype=float).copy()
        delta = self.hover_point_ned_m - self._from
        self._length_m = float(np.linalg.norm(delta))
        self._direction = delta / self._length_m if self._length_m > 0.0 else np.zeros(3)
        self._limits = limits
        self._heading = heading_rad
        self._leg = leg_index
        self._last_s = now_s
        self._along_m = 0.0  # the reference's progress along the line
        self._arrived_s: float | None = None if self._length_m > 0.0 else now_s
        self._best_m = 0.0  # the vehicle's best progress, and since when it has not bettered it
        self._best_since_s = now_s
        self._floor_down_m = floor_down_m
        self.held = False  # held where it is: lowered on the leash (or, without a floor, given up)
        self._down_m: float | None = None  # the lowering reference's NED down
        self._lowered = False
        self.gave_up = False

    def done(self, now_s: float) -> bool:
        if self.gave_up or self._lowered:
            return True
        return self._arrived_s is not None and now_s - self._arrived_s >= self._limits.back_out_hover_s

    def update(self, now_s: float, position_ned_m: tuple[float, float, float]) -> Reference:
        lim = self._limits
        dt = max(0.0, now_s - self._last_s)
        self._last_s = now_s
        if self.held:
            return self._lower(now_s, dt, position_ned_m)
        vehicle_m = float(self._direction @ (np.asarray(position_ned_m, dtype=float) - self._from))
        if vehicle_m > self._best_m + lim.no_progress_m:
            self._best_m, self._best_since_s = vehicle_m, now_s
        elif self._arrived_s is None and now_s - self._best_since_s >= lim.back_out_held_s:
            self.held = True
            if self._floor_down_m is None:
                self.gave_up = True
            else:
                self._down_m = position_ned_m[2]
                self._best_m, self._best_since_s = position_ned_m[2], now_s
                return self._lower(now_s, 0.0, position_ned_m)
        free_m = min(self._along_m + lim.back_out_speed_m_s * dt, self._length_m)
        self._along_m = max(self._along_m, min(free_m, vehicle_m + lim.back_out_lead_m))
        leashed = self._along_m < free_m  # held back by the vehicle: no feed-forward speed either
        moving = self._along_m < self._length_m
        if self._arrived_s is None and self._along_m >= self._length_m:
            self._arrived_s = now_s
        pos = self._from + self._direction * self._along_m
        vel = self._direction * lim.back_out_speed_m_s if moving and not leashed else np.zeros(3)
        return Reference(
            now_s,
            (float(pos[0]), float(pos[1]), float(pos[2])),
            (float(vel[0]), float(vel[1]), float(vel[2])),
            self._heading,
            "hover",
            self._leg,
            False,
        )

    def _lower(self, now_s: float, dt: float, position_ned_m: tuple[float, float, float]) -> Reference:
        """Held: the reference stays where the back-out's leash left it along the line and goes down at
        back_out_speed_m_s, never more than back_out_lead_m below the vehicle nor below the floor."""
        lim, floor, previous = self._limits, self._floor_down_m, self._down_m
        assert floor is not None and previous is not None
        vehicle_d = position_ned_m[2]
        if vehicle_d > self._best_m + lim.no_progress_m:
            self._best_m, self._best_since_s = vehicle_d, now_s
        elif not self._lowered and now_s - self._best_since_s >= lim.back_out_held_s:
            self.gave_up = True  # held on the way down too: PX4's Land where it is, the last resort
        lowered = min(previous + lim.back_out_speed_m_s * dt, vehicle_d + lim.back_out_lead_m, floor)
        self._down_m = down = max(lowered, previous)  # the leash never pulls it back up
        if vehicle_d >= floor - lim.back_out_lead_m:
            self._lowered = True  # within the leash of the floor: PX4 lands it from there
        pos = self._from + self._direction * self._along_m
        return Reference(
            now_s,
            (float(pos[0]), float(pos[1]), down),
            (0.0, 0.0, 0.0),
            self._heading,
            "hover",
            self._leg,
            False,
        )


def back_out_point(
    leg_start_ned_m: np.ndarray,
    leg_direction_ned: np.ndarray,
    first_fold_progress_m: float | None,
    vehicle_progress_m: float,
    clearance_m: float,
) -> np.ndarray:
    """The hover point of a back-out: ``clearance_m`` before the first fold along the leg (or before where
    the vehicle is, without a fold), never behind the leg's start."""
    ahead = first_fold_progress_m if first_fold_progress_m is not None else vehicle_progress_m
    along = max(0.0, min(ahead, vehicle_progress_m) - clearance_m)
    return np.asarray(leg_start_ned_m, dtype=float) + along * np.asarray(leg_direction_ned, dtype=float)
