"""Kalman filter for position and velocity from the motion capture (paper section V-A, 120 Hz).

Model per NED axis: constant velocity driven by white acceleration of spectral density q,
x = (p, v), F(dt) = [[1, dt], [0, 1]], Q(dt) = q^2 [[dt^3/3, dt^2/2], [dt^2/2, dt]], z = p + noise(r).
The three axes share the model, the noise and the measurement times, so they share one 2x2 covariance:
the filter keeps (p, v) per axis and a single 2x2 P.

Timing rules (time is each frame's ``timestamp_s``; nothing reads a clock):
* variable dt: each frame is predicted to its own time, Q scales with the actual dt;
* dropped frames: simply a longer dt; a gap longer than ``max_gap_s`` re-initialises on the new frame;
* late frames (timestamp at or before the state's time, e.g. out-of-order UDP): rejected and counted.
  A late 120 Hz frame carries nothing the newer one lacks; retrodiction is not worth its complexity.
* outliers: an innovation beyond ``gate_sigma`` (in units of its predicted std) is rejected; after
  ``max_rejections`` in a row the filter re-initialises on the mocap (the vehicle really moved, or the
  mocap re-centred) rather than coasting forever.
"""

from __future__ import annotations

import enum
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.estimation.params import MocapFilterParams

FloatArray = NDArray[np.float64]
Vec3 = tuple[float, float, float]


class FrameVerdict(enum.Enum):
    ACCEPTED = "accepted"
    INITIALIZED = "initialized"  # first frame, after a long gap, or after too many rejections
    REJECTED_LATE = "rejected_late"
    REJECTED_OUTLIER = "rejected_outlier"
    REJECTED_INVALID = "rejected_invalid"  # non-finite position


@dataclass(frozen=True, slots=True)
class PositionEstimate:
    """Position/velocity estimate of the mocap rigid body, NED."""

    timestamp_s: float
    position_ned_m: FloatArray  # (3,)
    velocity_ned_m_s: FloatArray  # (3,)
    position_std_m: float  # per axis
    velocity_std_m_s: float  # per axis


class MocapKalmanFilter:
    """See the module docstring. ``update`` per frame, ``predict(now_s)`` to read the state at any time.

    The state is kept in Python floats, not arrays: per axis (p, v), and the shared covariance's four
    entries. The filter runs on every mocap frame in the control loop, and these 2x2 products written
    out are a handful of float operations where numpy's matrix products, ``outer`` and temporaries cost
    tens of microseconds. The arithmetic is the matrix form's, term by term (the docstrings of
    ``_predicted_covariance`` and ``_update`` say which); tests/core/test_estimators.py checks it against
    the textbook matrix filter.
    """

    def __init__(self, params: MocapFilterParams) -> None:
        self._p = params
        self._pos = (0.0, 0.0, 0.0)  # [m] NED
        self._vel = (0.0, 0.0, 0.0)  # [m/s] NED
        self._cov = (1.0, 0.0, 0.0, 1.0)  # P row-major (p00, p01, p10, p11), shared by the three axes
        self._t: float | None = None
        self._rejections = 0
        self.counts: dict[FrameVerdict, int] = dict.fromkeys(FrameVerdict, 0)

    @property
    def initialized(self) -> bool:
        return self._t is not None

    @property
    def time_s(self) -> float | None:
        return self._t

    def reset(self) -> None:
        self._t = None
        self._rejections = 0

    def update(self, timestamp_s: float, position_ned_m: Sequence[float] | FloatArray) -> FrameVerdict:
        """Fuse one mocap position [m, NED] taken at ``timestamp_s``; returns what happened to it."""
        verdict = self._update(float(timestamp_s), position_ned_m)
        self.counts[verdict] += 1
        return verdict

    def _update(self, t: float, position: Sequence[float] | FloatArray) -> FrameVerdict:
        """x+ = x + K (z - H x), P+ = (I - K H) P (I - K H)^T + K r^2 K^T with H = [1, 0] (Joseph form: P
        stays symmetric positive definite whatever the rounding), K = P H^T / (H P H^T + r^2)."""
        if isinstance(position, tuple) and len(position) == 3:
            z0, z1, z2 = position
        else:
            z = np.asarray(position, dtype=float)
            if z.shape != (3,):
                return FrameVerdict.REJECTED_INVALID
            z0, z1, z2 = z.tolist()
        z0, z1, z2 = float(z0), float(z1), float(z2)
        if not (math.isfinite(t) and math.isfinite(z0) and math.isfinite(z1) and math.isfinite(z2)):
            return FrameVerdict.REJECTED_INVALID
        p = self._p
        if self._t is None or t - self._t > p.max_gap_s:
            self._initialize(t, (z0, z1, z2))
            return FrameVerdict.INITIALIZED
        dt = t - self._t
        if dt <= 0.0:
            return FrameVerdict.REJECTED_LATE
        (x0, x1, x2), (v0, v1, v2) = self._predicted_state(dt)
        a00, a01, a10, a11 = self._predicted_covariance(dt)
        r2 = p.position_noise_m**2
        s = a00 + r2
        i0, i1, i2 = z0 - x0, z1 - x1, z2 - x2
        if i0 * i0 + i1 * i1 + i2 * i2 > p.gate_sigma**2 * s:
            self._rejections += 1
            if self._rejections >= p.max_rejections:
                self._initialize(t, (z0, z1, z2))
                return FrameVerdict.INITIALIZED
            return FrameVerdict.REJECTED_OUTLIER
        self._rejections = 0
        k0, k1 = a00 / s, a10 / s  # the gain, the same for every axis
        self._pos = (x0 + k0 * i0, x1 + k0 * i1, x2 + k0 * i2)
        self._vel = (v0 + k1 * i0, v1 + k1 * i1, v2 + k1 * i2)
        # (I - K H) = [[1 - k0, 0], [-k1, 1]]; B = (I - K H) P, then B (I - K H)^T, then + r^2 K K^T.
        m00, m10 = 1.0 - k0, 0.0 - k1
        b00, b01 = m00 * a00, m00 * a01
        b10, b11 = m10 * a00 + a10, m10 * a01 + a11
        self._cov = (
            b00 * m00 + r2 * (k0 * k0),
            b00 * m10 + b01 + r2 * (k0 * k1),
            b10 * m00 + r2 * (k1 * k0),
            b10 * m10 + b11 + r2 * (k1 * k1),
        )
        self._t = t
        return FrameVerdict.ACCEPTED

    def predict(self, now_s: float) -> PositionEstimate:
        """The estimate extrapolated to ``now_s`` (state unchanged); at the state's own time if older."""
        if self._t is None:
            raise RuntimeError("MocapKalmanFilter has no estimate before its first frame")
        dt = max(0.0, float(now_s) - self._t)
        pos, vel = self._predicted_state(dt)
        c00, _, _, c11 = self._predicted_covariance(dt)
        return PositionEstimate(self._t + dt, np.array(pos), np.array(vel), math.sqrt(c00), math.sqrt(c11))

    def velocity_at(self, now_s: float) -> Vec3:
        """The velocity of ``predict(now_s)`` [m/s, NED]: the constant-velocity model's, the state's own."""
        if self._t is None:
            raise RuntimeError("MocapKalmanFilter has no estimate before its first frame")
        return self._vel

    def _predicted_state(self, dt: float) -> tuple[Vec3, Vec3]:
        """F x with F = [[1, dt], [0, 1]] per axis: p + dt v, v."""
        (x0, x1, x2), vel = self._pos, self._vel
        v0, v1, v2 = vel
        return (x0 + dt * v0, x1 + dt * v1, x2 + dt * v2), vel

    def _predicted_covariance(self, dt: float) -> tuple[float, float, float, float]:
        """F P F^T + Q(dt), row-major: (F P) first, then times F^T, as the matrix products group it."""
        c00, c01, c10, c11 = self._cov
        f00, f01 = c00 + dt * c10, c01 + dt * c11  # F P, first row (the second is P's)
        q2 = self._p.accel_noise_m_s2**2
        return (
            f00 + dt * f01 + q2 * (dt**3 / 3.0),
            f01 + q2 * (dt**2 / 2.0),
            c10 + dt * c11 + q2 * (dt**2 / 2.0),
            c11 + q2 * dt,
        )

    def _initialize(self, t: float, z: Vec3) -> None:
        self._pos = z
        self._vel = (0.0, 0.0, 0.0)
        self._cov = (self._p.position_noise_m**2, 0.0, 0.0, self._p.initial_velocity_std_m_s**2)
        self._t = t
        self._rejections = 0
