"""Yaw admittance of paper section IV-B, eq. (admittance): M psi_d'' + D psi_d' + K psi_d = psi.

Discretisation: exact zero-order hold. The state x = (psi_d, psi_d') obeys x' = A x + b psi with
A = [[0, 1], [-K/M, -D/M]], b = (0, 1/M); holding psi over a step of dt gives
x+ = Phi x + Gamma psi with Phi = exp(A dt) and Gamma = A^-1 (Phi - I) b. Phi comes from the closed form of a
2x2 matrix exponential (Cayley-Hamilton), cached per dt, so the update is exact for every dt: the response
at the sample instants equals the continuous one and the filter is stable for any step (|eig(Phi)| < 1).

Input scaling: the paper's equation settles at psi_d = psi / K. We drive it with K psi (unity DC gain), the
same equation for the paper's K = 1 and the only choice that makes the set-point independent of how many
turns the unwrapped yaw has made.

Wrap-around: the measured yaw is unwrapped continuously (each new sample is taken as the previous one plus
the wrapped difference), the filter runs on the unwrapped angle, and the output is wrapped to [-pi, pi).
Both are re-based by whole turns when they drift past +-pi, so the numbers stay small forever.
"""

from __future__ import annotations

import math

from squeeze_onboard.model.rotations import wrap_pi

# Below this |q^2 dt^2| the cosh/sinh closed form loses digits to cancellation; its Taylor series is exact
# to double precision there (the next term is ~(q dt)^6 / 5040).
_SERIES_THRESHOLD = 1e-4
_TWO_PI = 2.0 * math.pi


def _expm_2x2(a11: float, a12: float, a21: float, a22: float, t: float) -> tuple[float, float, float, float]:
    """exp(A t) for a real 2x2 A, row-major, via exp(At) = e^(s t) [C I + S (A - s I)]."""
    s = 0.5 * (a11 + a22)
    q2 = s * s - (a11 * a22 - a12 * a21)  # squared half-difference of the eigenvalues
    x = q2 * t * t
    if abs(x) < _SERIES_THRESHOLD:
        c = 1.0 + x / 2.0 + x * x / 24.0
        sn = t * (1.0 + x / 6.0 + x * x / 120.0)
    elif q2 > 0.0:
        q = math.sqrt(q2)
        c, sn = math.cosh(q * t), math.sinh(q * t) / q
    else:
        w = math.sqrt(-q2)
        c, sn = math.cos(w * t), math.sin(w * t) / w
    e = math.exp(s * t)
    return (e * (c + sn * (a11 - s)), e * sn * a12, e * sn * a21, e * (c + sn * (a22 - s)))


class YawAdmittance:
    """Desired-yaw generator of eq. (admittance). Call ``reset`` when engaging, then ``update`` every step."""

    __slots__ = ("_cache", "_d", "_k", "_m", "_psi_d", "_psi_d_rate", "_psi_in")

    def __init__(self, m: float, d: float, k: float) -> None:
        self._m = self._d = self._k = 0.0
        self._cache: dict[float, tuple[float, float, float, float, float, float]] = {}
        self.set_gains(m, d, k)
        self._psi_in = 0.0  # unwrapped measured yaw [rad]
        self._psi_d = 0.0  # unwrapped desired yaw [rad], within a turn of _psi_in
        self._psi_d_rate = 0.0  # [rad/s]

    @property
    def gains(self) -> tuple[float, float, float]:
        """(M [s^2], D [s], K [1])."""
        return self._m, self._d, self._k

    @property
    def psi_d_rad(self) -> float:
        """The current desired yaw, wrapped to [-pi, pi)."""
        return wrap_pi(self._psi_d)

    @property
    def psi_d_rate_rad_s(self) -> float:
        return self._psi_d_rate

    def set_gains(self, m: float, d: float, k: float) -> None:
        """Replace M, D, K (live reload): validated first; the state is kept, so psi_d does not jump."""
        for name, value in (("m", m), ("d", d), ("k", k)):
            if not math.isfinite(value):
                raise ValueError(f"admittance gain {name} must be finite, got {value!r}")
        if m <= 0.0 or k <= 0.0 or d < 0.0:
            raise ValueError(f"admittance gains need M > 0, D >= 0, K > 0; got M={m}, D={d}, K={k}")
        self._m, self._d, self._k = float(m), float(d), float(k)
        self._cache.clear()

    def reset(self, psi_rad: float) -> None:
        """Bumpless engage: psi_d = psi with zero rate."""
        if not math.isfinite(psi_rad):
            raise ValueError(f"yaw must be finite, got {psi_rad!r}")
        self._psi_in = wrap_pi(psi_rad)
        self._psi_d = self._psi_in
        self._psi_d_rate = 0.0

    def update(self, psi_rad: float, dt_s: float) -> float:
        """Advance ``dt_s`` with the measured yaw ``psi_rad`` held over the step; return psi_d [rad], wrapped.

        ``dt_s == 0`` returns the current set-point unchanged; a negative or non-finite ``dt_s`` or yaw is a
        ValueError (the state is left untouched).
        """
        if not math.isfinite(psi_rad):
            raise ValueError(f"yaw must be finite, got {psi_rad!r}")
        if not (math.isfinite(dt_s) and dt_s >= 0.0):
            raise ValueError(f"dt_s must be finite and >= 0, got {dt_s!r}")
        self._psi_in += wrap_pi(psi_rad - self._psi_in)
        if dt_s == 0.0:
            return self.psi_d_rad
        p11, p12, p21, p22, g1, g2 = self._discrete(dt_s)
        u = self._k * self._psi_in
        x1, x2 = self._psi_d, self._psi_d_rate
        self._psi_d = p11 * x1 + p12 * x2 + g1 * u
        self._psi_d_rate = p21 * x1 + p22 * x2 + g2 * u
        if abs(self._psi_in) > math.pi:  # re-base both by whole turns (the dynamics are shift-invariant)
            turns = _TWO_PI * round(self._psi_in / _TWO_PI)
            self._psi_in -= turns
            self._psi_d -= turns
        return self.psi_d_rad

    def _discrete(self, dt_s: float) -> tuple[float, float, float, float, float, float]:
        cached = self._cache.get(dt_s)
        if cached is not None:
            return cached
        m, d, k = self._m, self._d, self._k
        a21, a22 = -k / m, -d / m
        p11, p12, p21, p22 = _expm_2x2(0.0, 1.0, a21, a22, dt_s)
        # Gamma = A^-1 (Phi - I) b with b = (0, 1/M); A^-1 = [[a22, -1], [-a21, 0]] / det, det = k/m > 0.
        det = -a21
        v1, v2 = p12 / m, (p22 - 1.0) / m  # (Phi - I) b
        g1 = (a22 * v1 - v2) / det
        g2 = (-a21 * v1) / det
        entry = (p11, p12, p21, p22, g1, g2)
        if len(self._cache) > 64:  # a jittery dt would grow the cache without bound
            self._cache.clear()
        self._cache[dt_s] = entry
        return entry
