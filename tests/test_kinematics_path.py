"""The path inverse: first order near the exact solutions it holds, and its disk cache."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wristctl.kinematics import InverseKinematics
from wristctl.kinematics.path import PathInverse
from wristctl.statics import WristModel


@pytest.fixture(scope="module")
def model() -> WristModel:
    return WristModel.from_config()


@pytest.fixture(scope="module")
def ik(model) -> InverseKinematics:
    return InverseKinematics(model, progress=False)


def _path(model: WristModel, n: int = 4, tilt_deg: float = 12.0) -> np.ndarray:
    """``n`` task points along a tilt ramp about x at the neutral stiffness."""
    k = model.neutral.radial_stiffness
    return np.array([[math.radians(tilt_deg) * i / (n - 1), 0.0, k] for i in range(n)])


def test_an_answer_near_a_held_point_is_the_exact_inverse_to_second_order(model, ik) -> None:
    """Answered from one held point, the first-order motors' error against the exact
    inverse is second order in the distance: halving the distance quarters it."""
    k = model.neutral.radial_stiffness
    held = np.array([math.radians(6.0), math.radians(-3.0), k])
    path = PathInverse(ik, tilt_radius_rad=0.2)
    path.add(held)
    u = np.array([0.6, 0.8, 0.0])
    errors = []
    for d in (0.08, 0.04):
        x = held + d * u
        first_order = path.motors(x)
        assert path.points == 1  # answered from the held point
        exact = ik.solve(x[:2], k, method="exact").motors
        errors.append(float(np.max(np.abs(first_order - exact))))
    assert errors[1] > 0.0
    assert 3.0 < errors[0] / errors[1] < 6.0, errors  # 4 for a pure second order


def test_a_primed_path_is_read_back_from_disk_with_the_same_answers(model, ik, tmp_path) -> None:
    """The second priming of the same path solves nothing and answers every query as
    the first did; other samples or another mechanism solve again; an unreadable
    entry is solved again and replaced; a path already holding points solves."""
    samples = _path(model)
    first = PathInverse(ik)
    assert first.prime(samples, cache_dir=tmp_path) is False
    solved = first.solves
    assert solved == first.points > 1
    (entry,) = tmp_path.glob("path-*.json")

    again = PathInverse(ik)
    assert again.prime(samples, cache_dir=tmp_path) is True
    assert again.solves == 0 and again.points == first.points
    rng = np.random.default_rng(7)
    for x in samples + rng.normal(0.0, [0.004, 0.004, 1.0], size=samples.shape):
        np.testing.assert_allclose(again.motors(x), first.motors(x), rtol=0.0, atol=1e-12)

    noisy = samples * (1.0 + 1e-15)  # another CPU's last bits: the same key
    assert PathInverse(ik).prime(noisy, cache_dir=tmp_path) is True
    other = PathInverse(ik)
    assert other.prime(_path(model, tilt_deg=10.0), cache_dir=tmp_path) is False
    assert other.solves > 0

    overlay = tmp_path / "stiffer.yaml"
    overlay.write_text("elements: [{name: q5, stiffness_N_per_m: 880.0}]\n")
    stiffer = InverseKinematics(WristModel.from_config(overlays=(overlay,)), progress=False)
    samples_stiffer = samples.copy()
    samples_stiffer[:, 2] = stiffer.model.neutral.radial_stiffness
    assert PathInverse(stiffer).prime(samples_stiffer, cache_dir=tmp_path) is False

    entry.write_text('{"key": "x", "value": {"points": [[1, 2]]}}')
    broken = PathInverse(ik)
    assert broken.prime(samples, cache_dir=tmp_path) is False and broken.solves == solved
    assert PathInverse(ik).prime(samples, cache_dir=tmp_path) is True  # replaced

    holding = PathInverse(ik)
    holding.add(samples[0])
    assert holding.prime(samples, cache_dir=tmp_path) is False  # its points depend on its own


def test_samples_of_the_wrong_shape_are_refused(ik) -> None:
    with pytest.raises(ValueError, match=r"shape \(n, 3\)"):
        PathInverse(ik).prime(np.zeros((4, 2)))
    with pytest.raises(ValueError, match=r"shape \(3,\)"):
        PathInverse(ik).motors(np.zeros(2))


def test_a_repeated_question_gets_a_copy_and_a_new_point_is_used(model, ik) -> None:
    """Asked the same point twice, the path inverse answers equal, separate arrays; a
    point added in between serves the question as it does in a path holding it alone."""
    k = model.neutral.radial_stiffness
    x = np.array([math.radians(4.0), 0.0, k])
    path = PathInverse(ik)
    first = path.motors(x)
    second = path.motors(x)
    assert second.tolist() == first.tolist() and second is not first
    second[0] += 1.0  # the caller's array: the next answer is not changed by it
    assert path.motors(x).tolist() == first.tolist()
    near = x + np.array([0.01, 0.0, 0.0])  # within the 0.02 rad radius of x
    path.add(near)
    alone = PathInverse(ik)
    alone.add(near)
    # The two exact solutions at `near` started from different states: they agree to
    # the solver's convergence, far inside the first-order error that tells the
    # answer from `near` apart from the one from `x`.
    answer = path.motors(x)
    assert np.max(np.abs(answer - alone.motors(x))) < 1e-9
    assert np.max(np.abs(answer - first)) > 1e-7
