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
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from squeeze_onboard.errors import ConfigError
from squeeze_onboard.frames.optitrack import enu_position_to_ned
from squeeze_onboard.runtime.params import MissionParams, MissionSpec
from squeeze_onboard.settings.loader import build_dataclass, load_yaml_mapping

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
    data = load_yaml_mapping(path)
    version = data.pop("schema_version", None)
    if version != MISSION_SCHEMA_VERSION:
        raise ConfigError(f"{path}: schema_version must be {MISSION_SCHEMA_VERSION}, got {version!r}")
    spec = build_dataclass(MissionSpec, data, f"{Path(path).name}")
    if not spec.segments:
        raise ConfigError(f"{path}: segments: at least one leg is needed")
    return spec


def _braking_speed(distance_m: float, accel_m_s2: float, dt_s: float) -> float:
    """The largest speed for this step after which the vehicle can still stop within ``distance_m``.

    Solves v^2 = 2 a (d - v dt) (braking from the end of this step), the discrete-time form of
    v = sqrt(2 a d) that keeps the step-to-step deceleration within ``accel_m_s2``.
    """
    if distance_m <= 0.0:
        return 0.0
    a_dt = accel_m_s2 * dt_s
    return -a_dt + math.sqrt(a_dt * a_dt + 2.0 * accel_m_s2 * distance_m)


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
        self._phase: Phase = "takeoff"
        self._leg = -1
        self._leg_t0 = 0.0
        self._from = self._start.copy()
        self._heading = 0.0
        self._hover_until = math.inf
        self._last_s: float | None = None  # time of the previous update (integration step)
        self._progress_m = 0.0  # reference distance along the current leg
        self._speed_m_s = 0.0  # reference speed along the current leg (the feed-forward's norm)
        self._accel_m_s2 = 0.0  # reference acceleration along the current leg (limited feed-forward)
        self.timed_out_legs: list[int] = []

    @property
    def phase(self) -> Phase:
        return self._phase

    @property
    def goal_ned_m(self) -> np.ndarray:
        return self._points[-1]

    def start(self, now_s: float, position_ned_m: np.ndarray, yaw_rad: float) -> None:
        """Begin the take-off from where the vehicle is (its heading kept for the climb)."""
        self._from = np.asarray(position_ned_m, dtype=float).copy()
        self._heading = yaw_rad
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
        return self.spec.takeoff_speed_m_s if self._leg < 0 else self.spec.segments[self._leg].speed_m_s

    def _next_leg(self, now_s: float) -> None:
        self._leg += 1
        if self._leg >= len(self._points):
            self._phase = "hover"
            self._leg = len(self._points) - 1
            self._hover_until = now_s + self.spec.hover_s
            return
        self._phase = "leg"
        self._leg_t0 = now_s
        self._begin_profile(now_s)
        delta = self._points[self._leg] - self._from
        if math.hypot(delta[0], delta[1]) > MIN_LEG_LENGTH_M:
            self._heading = math.atan2(delta[1], delta[0])

    def _begin_profile(self, now_s: float) -> None:
        self._last_s = now_s
        self._progress_m = 0.0
        self._speed_m_s = 0.0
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
        # reference run free up to LEAD_GATE_START of the limit, then slows it in proportion to the room
        # left, so the lead approaches the limit but never crosses it while the vehicle moves forward. It
        # may cut the speed faster than the acceleration limit: a reference stopping in front of a vehicle
        # that is not moving asks nothing of it.
        stop_at_end = _braking_speed(length - self._progress_m, accel, dt)
        max_lead = self.spec.max_lead_m
        if lead >= 0.0:
            gate = (max_lead - lead) / ((1.0 - LEAD_GATE_START) * max_lead)
        else:
            # The vehicle ran ahead of its plan (the surge after an obstacle lets go of it): the plan
            # waits, so the position loop brakes the surge instead of the goal doing it.
            overrun = self.spec.max_overrun_m
            gate = (overrun + lead) / ((1.0 - LEAD_GATE_START) * overrun)
        leg_speed = self._speed()
        speed = min(self._speed_m_s + accel * dt, leg_speed, stop_at_end, leg_speed * max(0.0, gate))
        # Within one step the gate must not carry the reference past the limit (coarse steps, fast legs).
        speed = min(speed, max(0.0, max_lead - lead) / dt)
        new_progress = self._progress_m + speed * dt
        if new_progress >= length - ARRIVED_M:
            new_progress = length
        new_speed = (new_progress - self._progress_m) / dt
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

    def update(self, now_s: float, position_ned_m: np.ndarray) -> Reference:
        """The reference at ``now_s``; advances legs when the vehicle arrives (``position_ned_m``, NED)."""
        if self._phase in ("hover", "done"):
            if self._phase == "hover" and now_s >= self._hover_until:
                self._phase = "done"
            return self._hold(now_s)
        target = self._target()
        delta = target - self._from
        length = float(np.linalg.norm(delta))
        position = np.asarray(position_ned_m, dtype=float)
        direction = delta / length if length >= MIN_LEG_LENGTH_M else np.zeros(3)
        self._advance(now_s, length, float(direction @ (position - self._from)))
        if length < MIN_LEG_LENGTH_M or self._progress_m >= length:
            ref_pos, ref_vel, ref_acc = target, np.zeros(3), np.zeros(3)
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
            ref_pos = self._from + direction * self._progress_m
            ref_vel = direction * self._speed_m_s
            ref_acc = direction * self._accel_m_s2
        return self._reference(now_s, ref_pos, ref_vel, ref_acc)

    def _hold(self, now_s: float) -> Reference:
        return self._reference(now_s, self._target(), np.zeros(3))

    def _reference(
        self, now_s: float, pos: np.ndarray, vel: np.ndarray, acc: np.ndarray | None = None
    ) -> Reference:
        leg_adm = self._leg >= 0 and self._phase == "leg" and self.spec.segments[self._leg].admittance
        return Reference(
            now_s,
            (float(pos[0]), float(pos[1]), float(pos[2])),
            (float(vel[0]), float(vel[1]), float(vel[2])),
            self._heading,
            self._phase,
            self._leg if self._phase != "takeoff" else -1,
            leg_adm,
            (0.0, 0.0, 0.0) if acc is None else (float(acc[0]), float(acc[1]), float(acc[2])),
        )
