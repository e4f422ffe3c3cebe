"""The control tick's plain-float paths give the values of the array paths they replace:
the predictor's check values, the quaternion rotation, the tilt quaternion and the
tracking swing (the nearest-point lookup: tests/test_kinematics_nearest.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wristctl.control.predictor import StaticsPredictor
from wristctl.kinematics import ActuationMap
from wristctl.statics import WristModel
from wristctl.statics.rotations import (
    angle_between,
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
def amap(model) -> ActuationMap:
    return ActuationMap.from_config(model.config)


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
        # Bit for bit: the same prediction, reduced on plain floats.
        assert (t_min, t_max, l_min) == (T.min(), T.max(), L.min())
        assert list(p2) == p.tolist() and list(q2) == q.tolist()


def test_the_limit_check_asks_the_palm_pose_of_its_own_prediction(predictor) -> None:
    """LimitCheck predicts the palm pose only when asked, from the prediction of its
    last check, even after the predictor has answered another query meanwhile."""
    from wristctl.control.checks import LimitCheck
    from wristctl.control.plan import SafetyLimits

    ranges = np.array([[-1.0, 1.0], [-1.0, 1.0], [-0.01, 0.01]])
    lim = LimitCheck(("M1", "M2", "M3"), ranges, predictor,
                     SafetyLimits(-1e9, 1e9, -1e9, 0.01))
    assert all(math.isnan(v) for v in (*lim.palm_pred[0], *lim.palm_pred[1]))
    m = np.array([0.2, -0.1, 0.001])
    lim.check(m.tolist(), [0.0] * 3, m)
    t_min, t_max, l_min, p, q = predictor.check_values(m)
    assert [lim.t_min, lim.t_max, lim.l_min] == pytest.approx([t_min, t_max, l_min],
                                                              rel=1e-12)
    other = predictor.check_values(np.array([-0.2, 0.1, -0.001]))  # a query in between
    assert not np.allclose(other[3], p, rtol=0.0, atol=1e-9)
    got_p, got_q = lim.palm_pred
    assert np.allclose(got_p, p, rtol=0.0, atol=1e-12)
    assert np.allclose(got_q, q, rtol=0.0, atol=1e-12)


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


def test_predictor_matches_exact_statics_within_its_radius(model, amap) -> None:
    pred = StaticsPredictor(model, amap, radius_m=3e-4)
    rng = np.random.default_rng(3)
    # Centres in the smooth part of the workspace of the default mechanism (no body
    # contact within 2 mm there: see test_kinematics' validity box); across a contact's
    # closing the statics has a kink and no second-order prediction holds.
    centres = rng.uniform([-0.5, -0.5, -0.003], [0.5, 0.5, 0.003], size=(15, 3))
    pred.prime(centres)
    for c in centres:
        m = c + rng.uniform(-1, 1, 3) * [0.02, 0.02, 1e-4]  # within 0.3 mm of rest length
        T, L = pred.predict(m)
        exact = model.equilibrium(amap.rest_lengths_from_motors(m))
        assert np.max(np.abs(T - exact.tendon_tensions)) < 2e-3  # N, second order
        # m, second order: the identified tendons (541 N/m) follow their rest lengths,
        # so 0.3 mm off the linearisation costs up to 0.16 um (120 samples); stiff tendons
        # (20 kN/m) hold 1e-7.  The remaining-length rule is 3 mm.
        assert np.max(np.abs(L - exact.tendon_lengths)) < 3e-7
        p, q = pred.palm_pose(m)
        assert np.linalg.norm(p - exact.palm_position) < 1e-6  # m, second order
        assert np.degrees(angle_between(q, exact.palm_quaternion)) < 2e-3


def test_predictor_solves_only_outside_its_radius(model, amap) -> None:
    pred = StaticsPredictor(model, amap, radius_m=3e-4)
    pred.predict([0.0, 0.0, 0.0])
    assert pred.solves == 1
    pred.predict([0.01, 0.0, 0.0])  # 0.1 mm of tendon: answered from the same point
    assert pred.solves == 1
    pred.predict([0.1, 0.0, 0.0])  # 1 mm: a new linearisation
    assert pred.solves == 2
    pred.predict([0.0, 0.0, 0.0])
    assert pred.solves == 2 and pred.points == 2


def test_a_repeated_check_is_answered_as_its_lookup_would(model, amap) -> None:
    """The same motors twice give the same answer; another lookup in between moves the
    lookup's hint, and the repeated question is then answered from where it moved."""
    radius = 3e-4
    pred = StaticsPredictor(model, amap, radius_m=radius)
    gain = float(np.max(np.abs(amap.matrix[:, 0])))  # rest length per rad of M1
    a = np.zeros(3)
    b = np.array([1.5 * radius / gain, 0.0, 0.0])  # beyond one radius of a
    q = 0.5 * (a + b)  # within one radius of both
    pred.prime(np.array([a, b]))
    assert pred.points == 2
    first = pred.check_limits(q)[:3]  # from b, the point that served last
    assert pred.check_limits(q)[:3] == first
    pred.evaluate(a)  # the hint moves to a
    again = pred.check_limits(q)[:3]
    T, L, _, _ = pred.evaluate(q)  # a lookup of q from where the hint is now
    assert again == (T.min(), T.max(), L.min())
    assert again != first  # two points' first-order answers: the test can tell them apart
