"""Wilson intervals and the success boundary."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from squeeze_onboard.evaluation.stats import success_boundary, wilson_interval


def test_wilson_matches_the_closed_form_at_the_ends_and_the_middle() -> None:
    z2 = 1.959963984540054**2
    none = wilson_interval(0, 10)
    assert (none.low, none.rate) == (0.0, 0.0)
    assert none.high == pytest.approx(z2 / (10 + z2))
    allok = wilson_interval(200, 200)
    assert allok.high == 1.0
    assert allok.low == pytest.approx(200 / (200 + z2))  # 0.9812: 200/200 cannot prove 99 %
    half = wilson_interval(5, 10)
    assert (half.low, half.high) == pytest.approx((0.2366, 0.7634), abs=1e-4)


@given(n=st.integers(1, 500), data=st.data())
def test_wilson_contains_the_estimate_and_stays_in_unit_interval(n, data) -> None:
    k = data.draw(st.integers(0, n))
    p = wilson_interval(k, n)
    assert 0.0 <= p.low <= p.rate <= p.high <= 1.0


def test_wilson_covers_the_true_rate_about_95_percent_of_the_time() -> None:
    rng = np.random.default_rng(7)
    true_p, n, reps = 0.3, 50, 2000
    intervals = [wilson_interval(int(k), n) for k in rng.binomial(n, true_p, size=reps)]
    hits = sum(1 for w in intervals if w.low <= true_p <= w.high)
    assert 0.93 <= hits / reps <= 0.975


def test_wilson_rejects_impossible_counts() -> None:
    with pytest.raises(ValueError, match="successes <= trials"):
        wilson_interval(3, 2)
    assert math.isnan(wilson_interval(0, 0).rate)


def test_boundary_interpolates_between_the_last_good_and_first_bad_point() -> None:
    values = [0.0, 0.05, 0.10, 0.15]
    rates = [1.0, 1.0, 0.6, 0.2]
    assert success_boundary(values, rates, 0.5) == pytest.approx(0.1125)
    assert success_boundary(values, rates, 0.1) is None
    assert success_boundary(values, [0.2, 0.1, 0.0, 0.0], 0.5) == 0.0


def test_boundary_of_a_narrowing_gap_walks_downwards() -> None:
    widths = [0.28, 0.29, 0.30, 0.32]
    rates = [0.0, 0.5, 1.0, 1.0]
    assert success_boundary(widths, rates, 0.75, decreasing=True) == pytest.approx(0.295)
    assert success_boundary(widths, [1.0, float("nan"), 1.0, 1.0], 0.5, decreasing=True) is None


def test_boundary_walks_from_the_nominal_start_not_from_the_sweeps_end() -> None:
    friction = [0.0, 0.3, 0.6, 1.0, 1.5]
    rates = [0.4, 1.0, 0.8, 0.2, 0.0]  # fails at 0 too, but the nominal is 0.3
    assert success_boundary(friction, rates, 0.5) == 0.0  # from the sweep's end: at or before it
    assert success_boundary(friction, rates, 0.5, start=0.3) == pytest.approx(0.8)
    widths = [0.36, 0.32, 0.29, 0.285, 0.28]
    assert success_boundary(widths, [0.0, 1.0, 1.0, 1.0, 0.0], 0.5, decreasing=True, start=0.29) == (
        pytest.approx(0.2825)
    )
