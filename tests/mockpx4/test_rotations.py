"""The mock's small rotation helpers: ``cross3`` is np.cross for 3-vectors, to the bit (the mock's
flights must not change when a hot path swaps one for the other)."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from squeeze_onboard.mockpx4.rotations import cross3

finite = st.floats(min_value=-1e6, max_value=1e6, allow_nan=False, allow_infinity=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)


@settings(max_examples=300, deadline=None)
@given(vec3, vec3)
def test_cross3_is_numpy_cross_bit_for_bit(a: np.ndarray, b: np.ndarray) -> None:
    got = cross3(a, b)
    assert got.shape == (3,) and got.dtype == np.float64
    assert np.array_equal(got, np.cross(a, b))


@settings(max_examples=100, deadline=None)
@given(vec3, vec3)
def test_cross3_is_orthogonal_to_both_and_anticommutes(a: np.ndarray, b: np.ndarray) -> None:
    c = cross3(a, b)
    scale = max(1.0, float(np.linalg.norm(a) * np.linalg.norm(b)))
    assert abs(float(c @ a)) <= 1e-9 * scale * max(1.0, float(np.linalg.norm(a)))
    assert abs(float(c @ b)) <= 1e-9 * scale * max(1.0, float(np.linalg.norm(b)))
    assert np.array_equal(cross3(b, a), -c)


def test_cross3_of_the_basis() -> None:
    x, y, z = np.eye(3)
    assert np.array_equal(cross3(x, y), z)
    assert np.array_equal(cross3(y, z), x)
    assert np.array_equal(cross3(z, x), y)
