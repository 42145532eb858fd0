"""Missions from YAML: take-off, straight legs in the paper's ENU arena coordinates, hover, land.

``MissionReference`` turns a ``MissionSpec`` into the position/velocity/heading reference of each control
step (time passed in, no clock). A leg moves the reference from its start to its end point at the leg's
speed, with the heading of the flight (NED yaw of the horizontal direction; flying north is yaw 0), and
ends when the reference has arrived and the vehicle is within ``goal_tolerance_m``, or on timeout.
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
        delta = self._points[self._leg] - self._from
        if math.hypot(delta[0], delta[1]) > MIN_LEG_LENGTH_M:
            self._heading = math.atan2(delta[1], delta[0])

    def update(self, now_s: float, position_ned_m: np.ndarray) -> Reference:
        """The reference at ``now_s``; advances legs when the vehicle arrives (``position_ned_m``, NED)."""
        if self._phase in ("hover", "done"):
            if self._phase == "hover" and now_s >= self._hover_until:
                self._phase = "done"
            return self._hold(now_s)
        target = self._target()
        delta = target - self._from
        length = float(np.linalg.norm(delta))
        speed = self._speed()
        travelled = speed * (now_s - self._leg_t0)
        if length < MIN_LEG_LENGTH_M or travelled >= length:
            ref_pos, ref_vel = target, np.zeros(3)
            close = float(np.linalg.norm(np.asarray(position_ned_m) - target)) <= self.spec.goal_tolerance_m
            timeout = now_s - self._leg_t0 > length / speed + self.spec.leg_timeout_margin_s
            if close or timeout:
                if timeout and not close:
                    self.timed_out_legs.append(self._leg)
                self._from = target.copy()
                self._next_leg(now_s)
                if self._phase == "hover":
                    return self._hold(now_s)
                return self.update(now_s, position_ned_m)
        else:
            direction = delta / length
            ref_pos = self._from + direction * travelled
            ref_vel = direction * speed
        return self._reference(now_s, ref_pos, ref_vel)

    def _hold(self, now_s: float) -> Reference:
        return self._reference(now_s, self._target(), np.zeros(3))

    def _reference(self, now_s: float, pos: np.ndarray, vel: np.ndarray) -> Reference:
        leg_adm = self._leg >= 0 and self._phase == "leg" and self.spec.segments[self._leg].admittance
        return Reference(
            now_s,
            (float(pos[0]), float(pos[1]), float(pos[2])),
            (float(vel[0]), float(vel[1]), float(vel[2])),
            self._heading,
            self._phase,
            self._leg if self._phase != "takeoff" else -1,
            leg_adm,
        )
