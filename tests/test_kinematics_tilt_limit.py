"""The limit search along a ray (``InverseKinematics.max_tilt`` on the exact inverse,
:mod:`wristctl.kinematics.tilt_limit`) against the plain bisection on the stiffness
range it replaces, on the default mechanism and on a perturbed one."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from wristctl.config.motors import load_motors_config
from wristctl.kinematics import InverseKinematics
from wristctl.kinematics.tilt_limit import bisect_tilt
from wristctl.paths import default_config_dir
from wristctl.scenes import LIMIT_SEARCH_RAD, limit_finder
from wristctl.statics import WristModel

ITERATIONS = 12
#: The search's stated resolution: one step of the bisection's grid (0.015 deg).
TOLERANCE_RAD = LIMIT_SEARCH_RAD / 2**ITERATIONS


@pytest.fixture(scope="module")
def motor_limits() -> dict[str, tuple[float, float]]:
    return {m.name: (m.position_min, m.position_max) for m in load_motors_config().motors}


@pytest.fixture(scope="module")
def models() -> dict[str, WristModel]:
    plant = default_config_dir() / "plants" / "perturbed.yaml"
    return {"default": WristModel.from_config(),
            "perturbed": WristModel.from_config(overlays=(plant,))}


def contains(ik: InverseKinematics, azimuth_rad: float, k: float) -> Callable[[float], bool]:
    """Whether the stiffness range at tilt ``s`` along the azimuth holds ``k`` [N/m]."""
    u = np.array([math.cos(azimuth_rad), math.sin(azimuth_rad)])

    def holds(s: float) -> bool:
        r = ik.stiffness_range(s * u)
        return (not r.empty) and r.contains(k, 1e-12)

    return holds


def plain_bisection(model: WristModel, limits: dict[str, tuple[float, float]],
                    azimuth_rad: float, k: float) -> float:
    """The search as it was: bisection on the stiffness range, every probe a range
    search on a new solver (written out here, independent of the module under test)."""
    holds = contains(InverseKinematics(model, motor_limits=limits, progress=False),
                     azimuth_rad, k)
    if not holds(0.0):
        return math.nan
    if holds(LIMIT_SEARCH_RAD):
        return LIMIT_SEARCH_RAD
    lo, hi = 0.0, LIMIT_SEARCH_RAD
    for _ in range(ITERATIONS):
        mid = 0.5 * (lo + hi)
        if holds(mid):
            lo = mid
        else:
            hi = mid
    return lo


# Azimuths along and between the motor axes, stiffnesses from below neutral (256 N/m)
# to where the body contact sets the limit; the cases where Newton circles a closing
# contact near the limit (45 deg at 250 N/m, 120 deg at 400 N/m) take the march
# along the screw.
CASES = [("default", 0.0, 250.0), ("default", 45.0, 250.0), ("default", 120.0, 400.0),
         ("default", 270.0, 200.0), ("perturbed", 0.0, 250.0), ("perturbed", 45.0, 250.0),
         ("perturbed", 120.0, 400.0)]


@pytest.mark.parametrize(("mechanism", "azimuth_deg", "k"), CASES)
def test_the_limit_is_the_bisection_s_within_its_resolution(
        models, motor_limits, monkeypatch, mechanism, azimuth_deg, k) -> None:
    model = models[mechanism]
    a = math.radians(azimuth_deg)
    want = plain_bisection(model, motor_limits, a, k)
    assert 0.0 < want < LIMIT_SEARCH_RAD  # a limit inside the search, not at its ends
    ranges = []
    ik = InverseKinematics(model, motor_limits=motor_limits, progress=False)
    original = ik.exact.search_range

    def counted(tilt, *args, **kw):
        ranges.append(np.asarray(tilt, dtype=float))
        return original(tilt, *args, **kw)

    monkeypatch.setattr(ik.exact, "search_range", counted)
    got = ik.max_tilt(a, k, limit_rad=LIMIT_SEARCH_RAD, iterations=ITERATIONS)
    monkeypatch.undo()
    assert abs(got - want) <= TOLERANCE_RAD
    # Reachable where it says, and not one grid step further.
    holds = contains(ik, a, k)
    assert holds(got) and not holds(got + TOLERANCE_RAD)
    # The bisection searches the range 14 times; this search at the two grid points it
    # ends between, twice that where its first prediction missed.
    assert len(ranges) <= 4


def test_a_stiffness_unreachable_at_zero_tilt_has_no_limit(models, motor_limits) -> None:
    ik = InverseKinematics(models["default"], motor_limits=motor_limits, progress=False)
    k_max = ik.stiffness_range(np.zeros(2)).k_max_N_per_m
    assert math.isnan(ik.max_tilt(0.0, 1.05 * k_max, limit_rad=LIMIT_SEARCH_RAD))


def test_a_limit_beyond_the_search_is_the_search_s_end(models, motor_limits) -> None:
    # Within 10 deg every direction reaches the neutral stiffness.
    ik = InverseKinematics(models["default"], motor_limits=motor_limits, progress=False)
    k = ik.stiffness_range(np.zeros(2)).k_min_N_per_m * 1.2
    limit = math.radians(10.0)
    assert ik.max_tilt(math.radians(30.0), k, limit_rad=limit) == limit
    assert bisect_tilt(contains(ik, math.radians(30.0), k), limit, ITERATIONS) == limit


def test_the_answer_does_not_depend_on_the_order_of_queries(models, motor_limits) -> None:
    queries = [(0.0, 250.0), (math.radians(120.0), 400.0), (math.radians(270.0), 200.0)]
    forward = limit_finder(models["default"], motor_limits)
    backward = limit_finder(models["default"], motor_limits)
    one = [forward(a, k) for a, k in queries]
    other = [backward(a, k) for a, k in reversed(queries)][::-1]
    assert one == pytest.approx(other, abs=1e-12)
    # A solver that solved elsewhere first: its warm start does not steer the search.
    ik = InverseKinematics(models["default"], motor_limits=motor_limits, progress=False)
    ik.solve(np.array([0.3, -0.2]), 300.0)
    assert ik.max_tilt(0.0, 250.0, limit_rad=LIMIT_SEARCH_RAD) == pytest.approx(
        one[0], abs=TOLERANCE_RAD)


def test_bisect_tilt_is_the_bisection() -> None:
    # On a predicate with a known edge the answer is the last grid point before it.
    edge = 0.3
    got = bisect_tilt(lambda s: s <= edge, 1.0, 10)
    assert got <= edge < got + 1.0 / 2**10
    assert math.isnan(bisect_tilt(lambda s: False, 1.0, 10))
    assert bisect_tilt(lambda s: True, 1.0, 10) == 1.0
