"""The nearest-point lookup shared by the statics predictor and the path inverse."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wristctl.kinematics.nearest import NearestPoints


def _brute_force(points: np.ndarray, x: np.ndarray, radius: np.ndarray,
                 relative: np.ndarray) -> np.ndarray:
    """The scaled ∞-norm distance of each point, one point at a time."""
    r = np.where(relative, radius * np.abs(x), radius)
    return np.array([max(abs(x[j] - p[j]) / r[j] for j in range(len(x))) for p in points])


@settings(max_examples=200, deadline=None)
@given(st.integers(1, 40), st.integers(0, 2**32 - 1), st.booleans())
def test_find_is_the_nearest_point_within_the_radius(n, seed, relative_last) -> None:
    rng = np.random.default_rng(seed)
    radius = np.array([0.02, 0.02, 0.05])
    relative = np.array([False, False, relative_last])
    pts = np.column_stack([rng.normal(scale=0.05, size=(n, 2)), rng.uniform(200, 400, n)])
    pts = np.vstack([pts, pts[: n // 3]])  # duplicated points make ties
    lookup = NearestPoints(radius, relative)
    for p in pts:
        lookup.add(p)
    for _ in range(10):
        x = np.array([*rng.normal(scale=0.05, size=2), rng.uniform(200, 400)])
        want = _brute_force(pts, x, radius, relative)
        np.testing.assert_allclose(lookup.distances(x), want, rtol=1e-15)
        hint = lookup.hint
        got = lookup.find(x)
        if hint >= 0 and want[hint] <= 1.0 - 1e-12:
            assert got == hint  # the last point is kept while it serves (motion is continuous)
        elif want.min() > 1.0 + 1e-12:
            assert got == -1 and lookup.hint == hint
        elif got >= 0 and got != hint:
            assert want[got] == pytest.approx(want.min(), rel=1e-12)  # else the nearest


@settings(max_examples=300, deadline=None)
@given(st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3),
       st.lists(st.floats(-1.0, 1.0), min_size=3, max_size=3), st.booleans())
def test_the_plain_float_test_agrees_with_the_array_distance(p, x, relative_last) -> None:
    lookup = NearestPoints([0.3, 0.5, 0.2], relative=[False, False, relative_last])
    lookup.add(p)
    d = lookup.distances(np.array(x))[0]
    if abs(d - 1.0) > 1e-12:  # away from the boundary, where rounding may differ
        assert lookup.serves(0, x) == (d <= 1.0)


def test_a_relative_radius_scales_with_the_query_and_nan_is_never_served() -> None:
    lookup = NearestPoints([1.0, 0.05], relative=[False, True])
    lookup.add([0.0, 100.0])
    assert lookup.find(np.array([0.5, 104.9])) == 0  # 5 % of 104.9 is 5.2
    assert lookup.find(np.array([0.5, 94.0])) == -1  # 5 % of 94 is 4.7 < 6
    assert lookup.find(np.array([np.nan, 100.0])) == -1
    assert lookup.find(np.array([0.0, 100.0])) == 0


def test_a_stored_point_cannot_be_changed_through_its_view() -> None:
    lookup = NearestPoints([1.0])
    x = np.array([2.0])
    lookup.add(x)
    x[0] = 5.0  # the caller's array is copied
    assert lookup.point(0).tolist() == [2.0]
    with pytest.raises(ValueError, match="read-only"):
        lookup.point(0)[0] = 3.0


def test_radius_must_be_positive_and_relative_of_its_shape() -> None:
    with pytest.raises(ValueError, match="positive"):
        NearestPoints([1.0, 0.0])
    with pytest.raises(ValueError, match="shape"):
        NearestPoints([1.0, 1.0], relative=[True])
