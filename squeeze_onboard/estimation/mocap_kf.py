"""Kalman filter for position and velocity from the motion capture (paper section V-A, 120 Hz).

Model per NED axis: constant velocity driven by white acceleration of spectral density q,
x = (p, v), F(dt) = [[1, dt], [0, 1]], Q(dt) = q^2 [[dt^3/3, dt^2/2], [dt^2/2, dt]], z = p + noise(r).
The three axes share the model, the noise and the measurement times, so they share one 2x2 covariance:
the filter keeps x as a (2, 3) array and a single P.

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
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.estimation.params import MocapFilterParams

FloatArray = NDArray[np.float64]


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
    """See the module docstring. ``update`` per frame, ``predict(now_s)`` to read the state at any time."""

    def __init__(self, params: MocapFilterParams) -> None:
        self._p = params
        self._x = np.zeros((2, 3))
        self._P = np.eye(2)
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

    def update(self, timestamp_s: float, position_ned_m: FloatArray) -> FrameVerdict:
        """Fuse one mocap position [m, NED] taken at ``timestamp_s``; returns what happened to it."""
        z = np.asarray(position_ned_m, dtype=float)
        verdict = self._update(float(timestamp_s), z)
        self.counts[verdict] += 1
        return verdict

    def _update(self, t: float, z: FloatArray) -> FrameVerdict:
        if z.shape != (3,) or not math.isfinite(t):
            return FrameVerdict.REJECTED_INVALID
        z0, z1, z2 = z.tolist()
        if not (math.isfinite(z0) and math.isfinite(z1) and math.isfinite(z2)):
            return FrameVerdict.REJECTED_INVALID
        p = self._p
        if self._t is None or t - self._t > p.max_gap_s:
            self._initialize(t, z)
            return FrameVerdict.INITIALIZED
        dt = t - self._t
        if dt <= 0.0:
            return FrameVerdict.REJECTED_LATE
        x, P = self._predicted(dt)
        r2 = p.position_noise_m**2
        s = P[0, 0] + r2
        innov = z - x[0]
        if float(innov @ innov) > p.gate_sigma**2 * s:
            self._rejections += 1
            if self._rejections >= p.max_rejections:
                self._initialize(t, z)
                return FrameVerdict.INITIALIZED
            return FrameVerdict.REJECTED_OUTLIER
        self._rejections = 0
        k = P[:, 0] / s  # (2,) gain, the same for every axis
        self._x = x + np.outer(k, innov)
        # Joseph form keeps P symmetric positive definite whatever the rounding. I - K H with H = [1, 0],
        # written out (the same numbers as np.eye(2) - np.outer(k, [1, 0]), without the two temporaries).
        k0, k1 = k.tolist()
        ikh = np.array([[1.0 - k0, 0.0 - k0 * 0.0], [0.0 - k1, 1.0 - k1 * 0.0]])
        self._P = ikh @ P @ ikh.T + r2 * np.outer(k, k)
        self._t = t
        return FrameVerdict.ACCEPTED

    def predict(self, now_s: float) -> PositionEstimate:
        """The estimate extrapolated to ``now_s`` (state unchanged); at the state's own time if older."""
        if self._t is None:
            raise RuntimeError("MocapKalmanFilter has no estimate before its first frame")
        dt = max(0.0, float(now_s) - self._t)
        x, P = self._predicted(dt)
        return PositionEstimate(self._t + dt, x[0].copy(), x[1].copy(),
                                math.sqrt(P[0, 0]), math.sqrt(P[1, 1]))

    def velocity_at(self, now_s: float) -> FloatArray:
        """The velocity of ``predict(now_s)`` [m/s, NED], without extrapolating the covariance."""
        if self._t is None:
            raise RuntimeError("MocapKalmanFilter has no estimate before its first frame")
        dt = max(0.0, float(now_s) - self._t)
        F = np.array([[1.0, dt], [0.0, 1.0]])
        return (F @ self._x)[1]

    def _predicted(self, dt: float) -> tuple[FloatArray, FloatArray]:
        F = np.array([[1.0, dt], [0.0, 1.0]])
        q2 = self._p.accel_noise_m_s2**2
        Q = q2 * np.array([[dt**3 / 3.0, dt**2 / 2.0], [dt**2 / 2.0, dt]])
        return F @ self._x, F @ self._P @ F.T + Q

    def _initialize(self, t: float, z: FloatArray) -> None:
        self._x = np.vstack((z, np.zeros(3)))
        self._P = np.diag([self._p.position_noise_m**2, self._p.initial_velocity_std_m_s**2])
        self._t = t
        self._rejections = 0
