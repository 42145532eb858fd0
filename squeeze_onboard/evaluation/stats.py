"""Statistics for success rates: the Wilson score interval and where success drops along a sweep.

Pure functions (stdlib + numpy). The Wilson interval is used instead of the normal approximation because
the interesting rates sit near 0 and 1, where p +- z sqrt(p (1 - p) / n) collapses to a zero-width
interval at 200/200 successes; Wilson gives [0.981, 1] there, which is what a 99 % goal must be judged by.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

# z for a two-sided 95 % interval: the usual choice for reporting, and what "confidence interval" means
# in the issue unless stated otherwise.
Z_95 = 1.959963984540054


@dataclass(frozen=True, slots=True)
class Proportion:
    """k successes out of n trials, with its Wilson interval at the given z."""

    successes: int
    trials: int
    rate: float  # NaN when trials == 0
    low: float
    high: float


def wilson_interval(successes: int, trials: int, z: float = Z_95) -> Proportion:
    """Wilson score interval for a binomial proportion (E. B. Wilson, JASA 1927)."""
    if trials < 0 or successes < 0 or successes > trials:
        raise ValueError(f"wilson_interval: need 0 <= successes <= trials, got {successes}/{trials}")
    if not z > 0:
        raise ValueError(f"wilson_interval: z must be > 0, got {z}")
    if trials == 0:
        return Proportion(0, 0, math.nan, 0.0, 1.0)
    p = successes / trials
    z2 = z * z
    denom = 1.0 + z2 / trials
    centre = (p + z2 / (2 * trials)) / denom
    half = z * math.sqrt(p * (1 - p) / trials + z2 / (4 * trials * trials)) / denom
    # Clamp the rounding error at the ends: k = n must give high == 1 exactly, k = 0 low == 0.
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return Proportion(successes, trials, p, low, high)


def success_boundary(
    values: Sequence[float],
    rates: Sequence[float],
    threshold: float,
    *,
    decreasing: bool = False,
    start: float | None = None,
) -> float | None:
    """Where the success rate first falls below ``threshold`` walking ``values`` upwards (downwards if
    ``decreasing``: e.g. a gap that narrows), from ``start`` on if given (the nominal value: a sweep
    that also reaches below it, like friction from 0, is walked away from the nominal, not from its end).

    Linear interpolation between the last point at or above the threshold and the first point below it.
    None when no point is below the threshold (the sweep never reached the boundary). When the first
    point is already below it, the first value is returned: the boundary lies at or before the sweep.
    Points with NaN rates (no trials) are skipped.
    """
    if len(values) != len(rates):
        raise ValueError(f"success_boundary: {len(values)} values but {len(rates)} rates")
    pts = sorted(
        ((float(v), float(r)) for v, r in zip(values, rates, strict=True) if not math.isnan(r)),
        reverse=decreasing,
    )
    if start is not None:
        pts = [(v, r) for v, r in pts if (v <= start if decreasing else v >= start)]
    prev: tuple[float, float] | None = None
    for v, r in pts:
        if r < threshold:
            if prev is None:
                return v
            v0, r0 = prev
            if r0 == r:
                return v
            return v0 + (r0 - threshold) / (r0 - r) * (v - v0)
        prev = (v, r)
    return None
