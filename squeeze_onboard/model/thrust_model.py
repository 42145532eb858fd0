"""Normalised thrust (PX4's 0..1 collective and per-motor outputs) <-> newtons: the app's view of PX4's
thrust chain (pure). The mock autopilot has its own (mockpx4/thrust_model.py): they share no code.

The chain, as on a PX4 multicopter:

* the allocator's per-motor output ``u`` in [0, 1] is meant to be *linear in thrust*;
* PX4 turns it into an ESC command ``s`` by inverting its motor model with ``THR_MDL_FAC`` = a:
  ``u = (1 - a) s + a s^2``, so ``s = 2u / ((1 - a) + sqrt((1 - a)^2 + 4 a u))``;
* the (simulated) motor turns ``s`` into thrust with its own curve factor c:
  ``f = f_idle + (f_max - f_idle) ((1 - c) s + c s^2)``.

When ``THR_MDL_FAC`` matches the motor (a = c, the default here) the collective normalised thrust of
SET_ATTITUDE_TARGET is linear: ``thrust_n = n f_idle + n (f_max - f_idle) u`` for n motors with no
torque demand. ``ThrustModel`` gives that mapping and its inverse for any a and c.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from squeeze_onboard.model.params import VehicleParams


def esc_from_normalized(u: float, thr_mdl_fac: float) -> float:
    """ESC command s in [0, 1] that PX4 sends for a normalised (thrust-linear) output u in [0, 1]."""
    u = min(max(u, 0.0), 1.0)
    return _solve_curve(u, thr_mdl_fac)


def _solve_curve(y: float, c: float) -> float:
    """The s in [0, 1] with (1 - c) s + c s^2 = y, cancellation-free: 2y / (b + sqrt(b^2 + 4cy))."""
    b = 1.0 - c
    return 2.0 * y / (b + math.sqrt(b * b + 4.0 * c * y)) if y > 0.0 else 0.0


def motor_curve(esc: float, curve_factor: float) -> float:
    """Fraction of the thrust range a motor gives for ESC command s in [0, 1]: (1 - c) s + c s^2."""
    s = min(max(esc, 0.0), 1.0)
    return (1.0 - curve_factor) * s + curve_factor * s * s


@dataclass(frozen=True, slots=True)
class ThrustModel:
    """Normalised thrust <-> newtons for one airframe (see the module doc for the equations)."""

    motor_count: int
    motor_thrust_idle_n: float  # thrust of an armed motor at u = 0 (props never stop)
    motor_thrust_max_n: float  # thrust of one motor at u = 1
    thr_mdl_fac: float  # PX4's THR_MDL_FAC (what the firmware assumes)
    motor_curve_factor: float  # what the motor really does

    def __post_init__(self) -> None:
        if self.motor_count < 1:
            raise ValueError(f"motor_count must be >= 1, got {self.motor_count}")
        if not 0.0 <= self.motor_thrust_idle_n < self.motor_thrust_max_n:
            raise ValueError(
                f"need 0 <= motor_thrust_idle_n ({self.motor_thrust_idle_n} N) < "
                f"motor_thrust_max_n ({self.motor_thrust_max_n} N)"
            )
        for name in ("thr_mdl_fac", "motor_curve_factor"):
            value = getattr(self, name)
            if not 0.0 <= value <= 1.0:
                raise ValueError(f"{name} must be in [0, 1], got {value}")

    @classmethod
    def from_vehicle(
        cls, vehicle: VehicleParams, thr_mdl_fac: float, motor_curve_factor: float
    ) -> ThrustModel:
        return cls(4, vehicle.motor_thrust_min_n, vehicle.motor_thrust_max_n, thr_mdl_fac, motor_curve_factor)

    @property
    def max_total_thrust_n(self) -> float:
        return self.motor_count * self.motor_thrust_max_n

    def motor_thrust_n(self, u: float) -> float:
        """Thrust [N] of one motor for its normalised output u in [0, 1]."""
        fraction = motor_curve(esc_from_normalized(u, self.thr_mdl_fac), self.motor_curve_factor)
        return self.motor_thrust_idle_n + (self.motor_thrust_max_n - self.motor_thrust_idle_n) * fraction

    def thrust_n(self, u: float) -> float:
        """Collective thrust [N] for a normalised collective thrust u in [0, 1] (all motors at u)."""
        return self.motor_count * self.motor_thrust_n(u)

    def normalized(self, thrust_n: float) -> float:
        """Inverse of ``thrust_n``: the normalised collective thrust in [0, 1] giving ``thrust_n`` [N].

        Thrusts outside what the motors can give clip to 0 or 1.
        """
        per_motor = thrust_n / self.motor_count
        span = self.motor_thrust_max_n - self.motor_thrust_idle_n
        fraction = min(max((per_motor - self.motor_thrust_idle_n) / span, 0.0), 1.0)
        esc = _solve_curve(fraction, self.motor_curve_factor)
        a = self.thr_mdl_fac
        return min(max((1.0 - a) * esc + a * esc * esc, 0.0), 1.0)
