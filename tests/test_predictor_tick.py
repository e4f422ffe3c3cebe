"""The control tick's plain-float paths give the values of the array paths they replace:
the predictor's check values, the path inverse's repeated query, the tilt quaternion."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wristctl.control.predictor import StaticsPredictor
from wristctl.kinematics import ActuationMap, InverseKinematics
from wristctl.kinematics.path import PathInverse
from wristctl.statics import WristModel
from wristctl.statics.rotations import (
    quaternion_from_tilt,
    quaternion_from_tilt_floats,
    rotate_quaternion,
    rotate_quaternion_floats,
    swing_twist_floats,
)


@pytest.fixture(scope="module")
def model() -> WristModel:
    return WristModel.from_config()


@pytest.fixture(scope="module")
def predictor(model) -> StaticsPredictor:
    amap = ActuationMap.from_config(model.config)
    pred = StaticsPredictor(model, amap, radius_m=3e-4)
    rng = np.random.default_rng(5)
    pred.prime(rng.uniform([-0.3, -0.3, -0.002], [0.3, 0.3, 0.002], size=(8, 3)))
    return pred


def test_check_values_are_evaluate_reduced(predictor) -> None:
    rng = np.random.default_rng(6)
    for _ in range(200):
        m = rng.uniform([-0.3, -0.3, -0.002], [0.3, 0.3, 0.002])
        T, L, p, q = predictor.evaluate(m)
        t_min, t_max, l_min, p2, q2 = predictor.check_values(m)
        # Bit for bit: the same stacked product, reduced on plain floats.
        assert (t_min, t_max, l_min) == (T.min(), T.max(), L.min())
        assert list(p2) == p.tolist() and list(q2) == q.tolist()


def _fresh_check_values(pred: StaticsPredictor, m: np.ndarray) -> tuple:
    """check_values computed from the lookup, without the kept last answer."""
    y, q = pred._tick_values(m)
    n = pred._n
    return (min(y[:n]), max(y[:n]), min(y[n:2 * n]), tuple(y[2 * n:2 * n + 3]), q)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.integers(0, 3), st.booleans()), min_size=1, max_size=30))
def test_repeated_check_values_are_the_computed_ones(predictor, script) -> None:
    """Queries that repeat the last motors (dwells), interleaved with other lookups that
    move the hint, answer what the lookup computes (bit for bit) and leave the same
    hint."""
    rng = np.random.default_rng(len(script))
    motors = rng.uniform([-0.3, -0.3, -0.002], [0.3, 0.3, 0.002], size=(4, 3))
    for k, other in script:
        m = motors[k].copy()  # a new array with the same values, as the tick passes
        got = predictor.check_values(m)
        hint = predictor._hint
        assert got == _fresh_check_values(predictor, m) and predictor._hint == hint
        if other:
            predictor.palm_pose(motors[(k + 1) % 4])


finite = st.floats(-0.5, 0.5, allow_nan=False, allow_infinity=False)


@settings(max_examples=300, deadline=None)
@given(finite, finite, finite, st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1),
       st.floats(0.1, 1))
def test_rotate_quaternion_on_floats_is_the_array_version(x, y, z, a, b, c, w) -> None:
    n = math.sqrt(w * w + a * a + b * b + c * c)
    q = (w / n, a / n, b / n, c / n)
    want = rotate_quaternion(np.array([x, y, z]), np.array(q))
    assert list(rotate_quaternion_floats(x, y, z, q)) == np.asarray(want).tolist()


@settings(max_examples=300, deadline=None)
@given(finite, finite)
def test_tilt_quaternion_on_floats_is_the_array_version(rx, ry) -> None:
    got = quaternion_from_tilt_floats(rx, ry)
    want = quaternion_from_tilt(rx, ry).tolist()
    assert got[0] == want[0] and got[3] == want[3] == 0.0
    # The trigonometry on plain floats: the same libm values on common platforms,
    # within an ulp where numpy brings its own.
    assert got[1:3] == pytest.approx(want[1:3], rel=4e-16, abs=1e-300)


@pytest.fixture(scope="module")
def path_inverse(model) -> PathInverse:
    ik = InverseKinematics(model)
    pi = PathInverse(ik)
    k = model.neutral.radial_stiffness
    pi.prime([[0.0, 0.0, k], [0.03, 0.0, k], [0.06, 0.01, k]])
    return pi


def test_repeated_path_query_returns_the_first_answer_unshared(path_inverse) -> None:
    k = path_inverse._x[0, 2]
    x = np.array([0.031, 0.002, k])
    first = path_inverse.motors(x)
    again = path_inverse.motors(x.copy())
    assert again.tolist() == first.tolist() and again is not first
    again[:] = 0.0  # a caller's writes do not reach the cached answer
    assert path_inverse.motors(x).tolist() == first.tolist()


def test_path_query_on_floats_picks_what_the_array_distance_picks(path_inverse) -> None:
    rng = np.random.default_rng(7)
    k = path_inverse._x[0, 2]
    for _ in range(300):
        x = np.array([rng.uniform(-0.01, 0.07), rng.uniform(-0.01, 0.02),
                      k * rng.uniform(0.97, 1.03)])
        for i in range(path_inverse.points):
            assert path_inverse._within(i, x.tolist()) == bool(path_inverse._distance(i, x) <= 1.0)


def _unit(q):
    n = math.sqrt(sum(v * v for v in q))
    return tuple(v / n for v in q)


@settings(max_examples=500, deadline=None)
@given(st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1))
       .filter(lambda q: sum(v * v for v in q) > 1e-3),
       st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1))
       .filter(lambda q: sum(v * v for v in q) > 1e-3))
def test_tracking_swing_on_floats_is_the_array_version(p, q) -> None:
    from wristctl.statics.rotations import angle_between, swing_twist

    p, q = _unit(p), _unit(q)
    tilt_p, _ = swing_twist(np.array(p))
    tilt_q, twist = swing_twist(np.array(q))
    want = angle_between(quaternion_from_tilt(*tilt_p), quaternion_from_tilt(*tilt_q))
    sp, _ = swing_twist_floats(*p)
    sq, twist2 = swing_twist_floats(*q)
    got = 2.0 * math.acos(min(1.0, abs(sum(a * b for a, b in zip(sp, sq, strict=True)))))
    assert sq == pytest.approx(quaternion_from_tilt(*tilt_q).tolist(), abs=1e-12)
    assert got == pytest.approx(want, abs=1e-7)  # acos near 1 amplifies rounding
    assert twist2 == pytest.approx(twist, abs=1e-12) or abs(abs(twist2) - math.pi) < 1e-9


@settings(max_examples=300, deadline=None)
@given(st.integers(1, 60), st.integers(0, 2**32 - 1), st.floats(1e-6, 1e-2))
def test_transposed_searches_are_the_row_searches(n, seed, scale) -> None:
    """The nearest-point searches on the transposed stores give the row-wise
    reductions' distances bit for bit (so the same nearest point, ties included)."""
    rng = np.random.default_rng(seed)
    # Predictor: ∞-norm over four tendons; duplicated rows make ties.
    U = np.round(rng.normal(scale=scale, size=(n, 4)), 5)
    U = np.vstack([U, U[: n // 3]])
    u = np.round(rng.normal(scale=scale, size=4), 5)
    want = np.max(np.abs(U - u), axis=1)
    got = np.maximum.reduce(np.abs(np.ascontiguousarray(U.T) - u[:, None]), axis=0)
    assert got.tolist() == want.tolist() and int(np.argmin(got)) == int(np.argmin(want))
    # Path inverse: its _distance against _distances on the same store.
    pi = PathInverse.__new__(PathInverse)
    pi.tilt_radius_rad, pi.stiffness_radius = 0.02, 0.05
    X = np.column_stack([rng.normal(scale=0.1, size=(n, 2)), rng.uniform(50, 500, n)])
    pi._x, pi._xcols = X, np.ascontiguousarray(X.T)
    x = np.array([*rng.normal(scale=0.1, size=2), rng.uniform(50, 500)])
    assert pi._distances(x).tolist() == pi._distance(slice(None), x).tolist()


def test_check_values_tell_a_signed_zero_from_zero(predictor) -> None:
    """The kept answer is keyed by the motors' bytes: -0.0 is a new query."""
    for a, b in (([0.0, 0.0, 0.0], [-0.0, 0.0, 0.0]), ([0.1, -0.0, 0.0], [0.1, 0.0, -0.0])):
        predictor.check_values(np.array(a))
        m = np.array(b)
        assert predictor._check_key != m.tobytes()
        assert predictor.check_values(m) == _fresh_check_values(predictor, m)
        assert predictor._check_key == m.tobytes()
