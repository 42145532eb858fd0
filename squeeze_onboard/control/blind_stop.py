"""A stop without position: what the app flies when the mocap pose it was sending turns out to have been
wrong (frozen, or still with noise on it) for the time it took to find out.

For that time the autopilot fused the wrong pose, so its own position and velocity are wrong too (a
pose that stands still while the frame flies on at 0.8 m/s leaves PX4 believing it is at rest: its
Land then holds that belief and the frame touches down at speed). Neither estimate can stop the
vehicle; its attitude can. The autopilot's attitude comes from its gyros and accelerometers, not from
vision, and a multicopter holding its height accelerates horizontally by g tan(tilt) along its tilt:

    a_ne = -g * d_ne / d_d,     d = the body's down axis in NED (R e3)

The autopilot's accelerometer says better still, walls and drag included: a_ne = (R f)_ne for the
specific force f it measures (HIGHRES_IMU), used wherever it is there, the tilt where it is not. So the
horizontal velocity is carried on from the last pose that was still good, through every acceleration
the autopilot reported since, and braked to zero with a tilt against it (a = -k v, the tilt at most
``tilt_max_rad``), holding the height with the thrust (and, given a vertical speed, damping it). Once
stopped it holds level until ``hold_until_s`` (the runtime waits there for PX4 to stop trusting its
horizontal position, so that its landing is a level descent, not a hold of the wrong point).

Pure: numpy only, time passed in.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.model import GRAVITY_M_S2
from squeeze_onboard.model.rotations import quat_to_rotation, rotation_to_quat

FloatArray = NDArray[np.float64]
MIN_BODY_DOWN_Z = 0.5  # an attitude tilted past 60 deg says nothing about level flight: not integrated


@dataclass(frozen=True, slots=True)
class BlindStopParams:
    tilt_max_rad: float  # the brake's tilt limit
    velocity_gain_1_s: float  # brake: a = -k v
    vertical_gain_1_s: float  # thrust change per m/s of vertical speed, in g
    stopped_m_s: float  # below this dead-reckoned speed the brake has ended
    brake_max_s: float  # the brake ends after this whatever the estimate says


@dataclass(frozen=True, slots=True)
class BlindCommand:
    quat_ned_frd_wxyz: tuple[float, float, float, float]
    specific_thrust_m_s2: float  # thrust / mass along the body's up axis
    braking: bool  # False once stopped (or out of time): level


def _body_down(quat_wxyz: Sequence[float]) -> FloatArray:
    return quat_to_rotation(np.asarray(quat_wxyz, dtype=float))[:, 2]


def measured_acceleration_ne(accel_frd_m_s2: Sequence[float], quat_wxyz: Sequence[float]) -> FloatArray:
    """The horizontal acceleration [m/s^2] from an accelerometer's specific force (FRD) at an attitude."""
    R = quat_to_rotation(np.asarray(quat_wxyz, dtype=float))
    return (R @ np.asarray(accel_frd_m_s2, dtype=float))[0:2]


def tilt_acceleration_ne(quat_wxyz: Sequence[float]) -> FloatArray:
    """The horizontal acceleration [m/s^2] of a frame holding its height at this attitude."""
    d = _body_down(quat_wxyz)
    if d[2] < MIN_BODY_DOWN_Z:
        return np.zeros(2)
    return -GRAVITY_M_S2 * d[0:2] / d[2]


class MotionHistory:
    """The last ``span_s`` of good poses (position, velocity) and of the autopilot's attitudes, to start
    a stop from the moment the pose went wrong rather than from when that was noticed."""

    def __init__(self, span_s: float) -> None:
        self.span_s = span_s
        # t, position NED, velocity NE: kept as floats (every frame adds one; only a blind stop reads them)
        self._poses: deque[tuple[float, tuple[float, float, float], tuple[float, float]]] = deque()
        self._attitude: deque[tuple[float, tuple[float, float, float, float]]] = deque()
        self._accel: deque[tuple[float, FloatArray]] = deque()  # t, measured horizontal acceleration

    def add_pose(
        self, t_s: float, position_ned_m: Sequence[float], velocity_ned_m_s: Sequence[float]
    ) -> None:
        p, v = position_ned_m, velocity_ned_m_s
        self._poses.append((t_s, (float(p[0]), float(p[1]), float(p[2])), (float(v[0]), float(v[1]))))
        while self._poses and self._poses[0][0] < t_s - self.span_s:
            self._poses.popleft()

    def add_attitude(self, t_s: float, quat_wxyz: Sequence[float]) -> None:
        if self._attitude and t_s <= self._attitude[-1][0]:
            return  # a repeated sample
        q = (float(quat_wxyz[0]), float(quat_wxyz[1]), float(quat_wxyz[2]), float(quat_wxyz[3]))
        self._attitude.append((t_s, q))
        while self._attitude and self._attitude[0][0] < t_s - self.span_s:
            self._attitude.popleft()

    def add_imu(self, t_s: float, accel_frd_m_s2: Sequence[float], quat_wxyz: Sequence[float]) -> None:
        if self._accel and t_s <= self._accel[-1][0]:
            return  # a repeated sample
        self._accel.append((t_s, measured_acceleration_ne(accel_frd_m_s2, quat_wxyz)))
        while self._accel and self._accel[0][0] < t_s - self.span_s:
            self._accel.popleft()

    def still_since(self, radius_m: float) -> float | None:
        """When the positions stopped leaving a ball of ``radius_m`` about the latest one: where a frozen
        pose began (or, for a frame that hovered before, somewhere in the hover, which is as good)."""
        if not self._poses:
            return None
        latest = np.array(self._poses[-1][1])
        since = self._poses[-1][0]
        for t, p, _v in reversed(self._poses):
            if float(np.linalg.norm(np.array(p) - latest)) > radius_m:
                break
            since = t
        return since

    def velocity_before(self, from_s: float) -> FloatArray | None:
        """The velocity of the last pose before ``from_s`` (None: no pose that old)."""
        before = [v for t, _p, v in self._poses if t < from_s]
        return np.array(before[-1]) if before else None

    def carried(self, velocity_ne_m_s: FloatArray, from_s: float, now_s: float) -> FloatArray:
        """``velocity_ne_m_s`` at ``from_s`` carried to ``now_s`` through the accelerations in between:
        the measured ones if the accelerometer reported over the span, else the attitudes' tilt."""
        measured = [(t, a) for t, a in self._accel if from_s <= t <= now_s]
        if len(measured) >= 2:
            samples = measured
        else:
            samples = [(t, tilt_acceleration_ne(q)) for t, q in self._attitude if from_s <= t <= now_s]
        v = np.asarray(velocity_ne_m_s, dtype=float).copy()
        for i, (t0, a0) in enumerate(samples):
            t1 = samples[i + 1][0] if i + 1 < len(samples) else now_s
            v += a0 * (t1 - t0)
        return v


class BlindStop:
    """Brake the dead-reckoned velocity to zero, then hold level (see the module doc)."""

    def __init__(
        self, params: BlindStopParams, velocity_ne_m_s: FloatArray, t_s: float, yaw_rad: float
    ) -> None:
        self.params = params
        self.velocity_ne_m_s = np.asarray(velocity_ne_m_s, dtype=float).copy()
        self.started_s = t_s
        self.yaw_rad = yaw_rad
        self._last_s = t_s
        self.stopped_s: float | None = None

    def propagate(self, t_s: float, acceleration_ne_m_s2: FloatArray) -> None:
        """Carry the velocity to ``t_s`` with the latest horizontal acceleration (measured or tilt)."""
        dt = t_s - self._last_s
        if dt > 0.0:
            self.velocity_ne_m_s += acceleration_ne_m_s2 * dt
            self._last_s = t_s

    def command(self, t_s: float, vertical_speed_ned_m_s: float | None) -> BlindCommand:
        p = self.params
        speed = math.hypot(float(self.velocity_ne_m_s[0]), float(self.velocity_ne_m_s[1]))
        if self.stopped_s is None and (speed < p.stopped_m_s or t_s - self.started_s >= p.brake_max_s):
            self.stopped_s = t_s
        braking = self.stopped_s is None
        a = -p.velocity_gain_1_s * self.velocity_ne_m_s if braking else np.zeros(2)
        a_max = GRAVITY_M_S2 * math.tan(p.tilt_max_rad)
        norm = math.hypot(float(a[0]), float(a[1]))
        if norm > a_max:
            a *= a_max / norm
        up = GRAVITY_M_S2
        if vertical_speed_ned_m_s is not None and math.isfinite(vertical_speed_ned_m_s):
            up += p.vertical_gain_1_s * vertical_speed_ned_m_s  # sinking (NED +): more thrust
        force = np.array([a[0], a[1], -up])  # specific force wanted, NED
        b3 = -force / float(np.linalg.norm(force))  # body down
        b1_heading = np.array([math.cos(self.yaw_rad), math.sin(self.yaw_rad), 0.0])
        b2 = np.cross(b3, b1_heading)
        b2 /= float(np.linalg.norm(b2))
        b1 = np.cross(b2, b3)
        q = rotation_to_quat(np.column_stack([b1, b2, b3]))
        thrust = float(np.linalg.norm(force))
        return BlindCommand((float(q[0]), float(q[1]), float(q[2]), float(q[3])), thrust, braking)
