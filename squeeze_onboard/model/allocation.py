"""Control allocation: the solver half of STYLE 6 (the model half is ``geometry.allocation_matrix``).

Given the CAM of eq. (cam) (rows f, tau1, tau2, tau3; columns motors 1..4) and a wrench request, return
motor thrusts f_1..f_4 [N] that stay inside the motor limits. Priorities when the request is infeasible:

1. the limits: every thrust ends in [min_n, max_n], always (a final clip backs up the algebra);
2. roll/pitch torque (tau1, tau2), kept exactly when possible, else scaled down along its own direction;
3. total thrust f, kept exactly unless roll/pitch needs it moved (then it moves as little as possible);
4. yaw torque tau3, scaled down first.

Thrust yields to roll/pitch because a quadrotor that keeps its attitude can recover lost height, while
one that keeps its thrust but not its attitude cannot (PX4's multirotor mixer makes the same choice).

The algebra works on the columns of a generalised inverse G of the CAM, u = f g0 + tau1 g1 + tau2 g2 +
tau3 g3: each priority level is a one- or two-parameter family u(s) whose feasible set per motor is an
interval, so the best scale is found in closed form (no iterations, no LP solver).

Near-singular CAM (paper section III-C: arms 2, 3 and 4 at one location) uses the Moore-Penrose
pseudo-inverse with small singular values truncated instead of the inverse: the commanded wrench is met in
the least-squares sense, the lost direction is dropped, and the result is finite. Singularity is judged
by |det(CAM)| / prod(row norms) (1 for orthogonal rows, 0 for singular), independent of units.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import numpy as np
from numpy.typing import NDArray

from squeeze_onboard.model.params import VehicleParams

FloatArray = NDArray[np.float64]

# |det| / prod(row norms) below which the CAM counts as singular. The unfolded SQUEEZE scores about 1 and
# the folded stops 0.80; 1e-4 means a solve would amplify rounding by ~1e4, i.e. lose four digits.
SINGULAR_RATIO_MIN = 1e-4
# Relative singular-value cut-off of the fallback pseudo-inverse (numpy's rcond): drops the lost direction.
PINV_RCOND = 1e-3
# Coefficients smaller than this (N per unit of scale) do not constrain a scale factor: avoids 0/0.
_TINY = 1e-12
# Rounding slack on the limits [N]: a request exactly on a limit must not fall off it through round-off.
_SLACK_N = 1e-9


@dataclass(frozen=True, slots=True)
class MotorLimits:
    """Per-motor thrust range [N]; ``allocate`` never returns a value outside it."""

    min_n: float
    max_n: float

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_n) and math.isfinite(self.max_n)):
            raise ValueError(f"motor limits must be finite, got min_n={self.min_n!r}, max_n={self.max_n!r}")
        if not 0.0 <= self.min_n < self.max_n:
            raise ValueError(
                f"motor limits need 0 <= min_n < max_n, got min_n={self.min_n}, max_n={self.max_n}"
            )

    @classmethod
    def from_vehicle(cls, params: VehicleParams) -> MotorLimits:
        return cls(params.motor_thrust_min_n, params.motor_thrust_max_n)


@dataclass(frozen=True, slots=True)
class AllocationResult:
    """What ``allocate_detailed`` did: the thrusts plus how much of the request survived."""

    motor_thrust_n: FloatArray  # (4,) motors 1..4
    achieved_wrench: FloatArray  # (4,) CAM @ motor_thrust_n: (f [N], tau1, tau2, tau3 [N m])
    roll_pitch_scale: float  # 1 = roll/pitch torque kept, < 1 scaled down
    yaw_scale: float  # 1 = yaw torque kept
    singular: bool  # the pseudo-inverse fallback was used


def generalized_inverse(cam: FloatArray) -> tuple[FloatArray, bool]:
    """(G, singular): the inverse of the CAM, or its truncated pseudo-inverse when it is near singular."""
    rows = cam.tolist()
    scale = math.prod(math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + v[3] * v[3]) for v in rows)
    det = float(np.linalg.det(cam))
    if math.isfinite(det) and scale > 0.0 and abs(det) >= SINGULAR_RATIO_MIN * scale:
        return cast(FloatArray, np.linalg.inv(cam)), False
    return cast(FloatArray, np.linalg.pinv(cam, rcond=PINV_RCOND)), True


def _scale_interval(base: FloatArray, direction: FloatArray, lo: float, hi: float) -> tuple[float, float]:
    """[t_lo, t_hi] with lo <= base + t direction <= hi for every motor (t_lo > t_hi when empty)."""
    lo, hi = lo - _SLACK_N, hi + _SLACK_N
    t_lo, t_hi = -math.inf, math.inf
    for b, d in zip(base.tolist(), direction.tolist(), strict=True):
        if d > _TINY:
            t_lo, t_hi = max(t_lo, (lo - b) / d), min(t_hi, (hi - b) / d)
        elif d < -_TINY:
            t_lo, t_hi = max(t_lo, (hi - b) / d), min(t_hi, (lo - b) / d)
        elif not lo - _SLACK_N <= b <= hi + _SLACK_N:
            return math.inf, -math.inf
    return t_lo, t_hi


def _roll_pitch_with_thrust(
    g_thrust: FloatArray, rp: FloatArray, thrust_n: float, lo: float, hi: float
) -> tuple[float, float]:
    """Largest s in [0, 1] and then the thrust f' nearest ``thrust_n`` with f' g0 + s rp inside the limits.

    Each motor gives lo <= f' g0_i + s rp_i <= hi. Eliminating f' (Fourier-Motzkin) pairs every lower bound
    on f' with every upper bound, each pair a linear inequality in s alone.
    """
    s_max = 1.0
    lower: list[tuple[float, float]] = []  # f' >= a + b s, as (a, b)
    upper: list[tuple[float, float]] = []  # f' <= a + b s
    for g, r in zip(g_thrust.tolist(), rp.tolist(), strict=True):
        if g > _TINY:
            lower.append((lo / g, -r / g))
            upper.append((hi / g, -r / g))
        elif g < -_TINY:
            lower.append((hi / g, -r / g))
            upper.append((lo / g, -r / g))
        else:  # this motor ignores thrust: lo <= s r <= hi bounds s directly (s >= 0 assumed feasible)
            if r > _TINY:
                s_max = min(s_max, hi / r)
            elif r < -_TINY:
                s_max = min(s_max, lo / r)
    for a_lo, b_lo in lower:
        for a_hi, b_hi in upper:
            # a_lo + b_lo s <= a_hi + b_hi s  <=>  (b_lo - b_hi) s <= a_hi - a_lo
            coeff = b_lo - b_hi
            if coeff > _TINY:
                s_max = min(s_max, (a_hi - a_lo) / coeff)
    s = max(0.0, s_max)
    f_lo = max((a + b * s for a, b in lower), default=-math.inf)
    f_hi = min((a + b * s for a, b in upper), default=math.inf)
    if f_lo > f_hi:  # even thrust alone cannot be met (degenerate geometry): the final clip decides
        return s, 0.5 * (f_lo + f_hi)
    return s, min(max(thrust_n, f_lo), f_hi)


def _allocate(
    g: FloatArray, thrust: float, torque_nm: FloatArray, limits: MotorLimits
) -> tuple[FloatArray, float, float]:
    """(u, roll/pitch scale, yaw scale) for u = G w under the priorities of the module docstring."""
    tau1, tau2, tau3 = torque_nm.tolist() if isinstance(torque_nm, np.ndarray) else map(float, torque_nm)
    if not (math.isfinite(thrust) and math.isfinite(tau1) and math.isfinite(tau2) and math.isfinite(tau3)):
        raise ValueError(f"wrench must be finite, got thrust {thrust!r} N, torque {(tau1, tau2, tau3)!r} N m")
    lo, hi = limits.min_n, limits.max_n
    u = g @ np.array((thrust, tau1, tau2, tau3))
    u_list = u.tolist()
    u_min, u_max = min(u_list), max(u_list)
    if u_min >= lo and u_max <= hi:  # the common case: the exact inverse is feasible
        return u, 1.0, 1.0
    if u_min >= lo - _SLACK_N and u_max <= hi + _SLACK_N:  # on a limit up to round-off
        return np.clip(u, lo, hi), 1.0, 1.0
    g0, g1, g2, g3 = g[:, 0], g[:, 1], g[:, 2], g[:, 3]
    rp = tau1 * g1 + tau2 * g2
    yaw_dir = tau3 * g3
    u_rp = thrust * g0 + rp
    rp_scale = 1.0
    # Level 1: thrust and roll/pitch exact with as much of the yaw as fits (yaw may even be what keeps a
    # motor off its limit, so the yaw interval is searched before yaw is dropped).
    y_lo, y_hi = _scale_interval(u_rp, yaw_dir, lo, hi)
    y_lo, y_hi = max(y_lo, 0.0), min(y_hi, 1.0)
    if y_lo <= y_hi:
        yaw_scale = y_hi
    else:
        # Level 2: roll/pitch before thrust, yaw dropped to make room, then given what is left.
        rp_scale, thrust = _roll_pitch_with_thrust(g0, rp, thrust, lo, hi)
        u_rp = thrust * g0 + rp_scale * rp
        _, t_hi = _scale_interval(u_rp, yaw_dir, lo, hi)
        yaw_scale = min(1.0, max(0.0, t_hi))
    u = u_rp + yaw_scale * yaw_dir
    # Backstop for degenerate geometry (the algebra above already respects the limits when it can).
    u = np.clip(np.nan_to_num(u, nan=lo, posinf=hi, neginf=lo), lo, hi)
    return u, rp_scale, yaw_scale


def allocate_detailed(
    cam: FloatArray,
    thrust_n: float,
    torque_nm: FloatArray,
    limits: MotorLimits,
    inverse: tuple[FloatArray, bool] | None = None,
) -> AllocationResult:
    """``allocate`` with a report; ``inverse=generalized_inverse(cam)`` reuses it while the CAM holds."""
    g, singular = inverse if inverse is not None else generalized_inverse(cam)
    u, rp_scale, yaw_scale = _allocate(g, float(thrust_n), torque_nm, limits)
    return AllocationResult(
        motor_thrust_n=u,
        achieved_wrench=cam @ u,
        roll_pitch_scale=rp_scale,
        yaw_scale=yaw_scale,
        singular=singular,
    )


def allocate(cam: FloatArray, thrust_n: float, torque_nm: FloatArray, limits: MotorLimits) -> FloatArray:
    """Motor thrusts (4,) [N] for total thrust ``thrust_n`` [N] and body torque ``torque_nm`` (3,) [N m].

    Exact inverse of eq. (cam) when feasible; otherwise the priorities of the module docstring; never NaN,
    never outside ``limits``. Raises ValueError for a non-finite request (a caller bug, not a sample).
    """
    g, _ = generalized_inverse(cam)
    return _allocate(g, float(thrust_n), torque_nm, limits)[0]


def yaw_torque_range(
    cam: FloatArray, thrust_n: float, limits: MotorLimits, roll_pitch_nm: tuple[float, float] = (0.0, 0.0)
) -> tuple[float, float]:
    """(least, greatest) yaw torque tau3 [N m] the motors can give at total thrust ``thrust_n`` [N] with
    roll/pitch torque ``roll_pitch_nm`` kept exactly: the yaw authority ``allocate`` has at that request.

    Folding moves the motors of the two folding arms (2 and 4, which spin the same way) towards motor 3,
    so holding pitch loads motor 1 and unloads motor 3, and one yaw direction runs into motor 3's minimum
    thrust long before the other (``tools/yaw_authority.py`` prints the table). Raises ValueError when the
    request itself is infeasible (no yaw torque at all keeps every motor inside its limits).
    """
    g, _ = generalized_inverse(cam)
    tau1, tau2 = roll_pitch_nm
    base = g @ np.array((float(thrust_n), float(tau1), float(tau2), 0.0))
    t_lo, t_hi = _scale_interval(base, g[:, 3], limits.min_n, limits.max_n)
    if t_lo > t_hi:
        raise ValueError(
            f"thrust {thrust_n} N with roll/pitch torque {roll_pitch_nm} N m is outside the motor limits "
            f"[{limits.min_n}, {limits.max_n}] N at any yaw torque"
        )
    return t_lo, t_hi
