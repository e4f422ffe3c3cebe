"""The tick segments (wristctl.control.segments): what each does per step, and the plan
as the tick follows it."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wristctl.control.plan import Segment, cone_reference
from wristctl.control.segments import (
    Approach,
    Cone,
    Dwell,
    Move,
    Stop,
    plan_segments,
)
from wristctl.scenes import ConePattern
from wristctl.trajectory import AxisLimits, OnlineTrajectory

LIMITS = AxisLimits((1.0, 1.0, 0.01), (10.0, 10.0, 0.1), (100.0, 100.0, 1.0))
RATE = 100.0
DT = 1.0 / RATE
PATTERN = ConePattern(amplitude_m=0.002, period_s=2.0, cycles=2.0, m3_m=0.001)
RADIUS = 0.01


def _run(segment, k0: int = 0, limit: int = 10_000) -> int:
    """Step ``segment`` from tick ``k0`` until done; the ticks it took."""
    segment.start(k0, np.zeros(3), np.zeros(3))
    for n in range(1, limit):
        if segment.step(k0 + n):
            return n
    raise AssertionError(f"not done after {limit} ticks")


def test_a_move_ends_at_its_target_and_a_dwell_holds_it_for_its_ticks() -> None:
    planner = OnlineTrajectory(LIMITS, DT, np.zeros(3))
    target = np.array([0.1, -0.05, 0.002])
    move = Move(1, planner, target, task=False)
    _run(move)
    np.testing.assert_allclose(move.position, target, atol=1e-9)
    dwell = Dwell(1, planner, ticks=7, task=False)
    assert dwell.dwell and dwell.settle
    assert _run(dwell, k0=40) == 7
    np.testing.assert_allclose(dwell.position, target, atol=1e-9)
    assert dwell.step(48)  # a done segment stays done


def test_an_approach_starts_at_rest_at_the_setpoint_or_from_its_origin() -> None:
    target = np.array([0.2, 0.0, 0.0])
    a = Approach(0, LIMITS, DT, target)
    a.start(0, np.array([0.1, 0.0, 0.0]), np.array([5.0, 0.0, 0.0]))
    a.step(1)
    # From rest at 0.1: one jerk-limited cycle moves it by at most jerk·dt³/6.
    assert abs(a.position[0] - 0.1) <= 100.0 * DT ** 3 / 6 * (1 + 1e-6)
    b = Approach(0, LIMITS, DT, target, origin=(np.array([0.1, 0.0, 0.0]),
                                                 np.array([0.5, 0.0, 0.0])))
    b.start(0, np.zeros(3), np.zeros(3))
    b.step(1)
    assert b.position[0] == pytest.approx(0.1 + 0.5 * DT, abs=10.0 * DT ** 2)


def test_the_cone_follows_its_reference_and_ends_after_its_cycles() -> None:
    cone = Cone(0, PATTERN, RADIUS, RATE)
    cone.start(10, np.zeros(3), np.zeros(3))
    cone.step(13)
    p, v = cone_reference(PATTERN, RADIUS, 3 * DT)
    np.testing.assert_allclose(cone.position, p, rtol=1e-12)
    np.testing.assert_allclose(cone.velocity, v, rtol=1e-12)
    ticks = round(PATTERN.cycles * PATTERN.period_s * RATE)
    assert not cone.step(10 + ticks - 1)
    assert cone.step(10 + ticks)
    end_p, _ = cone.end_state()
    assert end_p[0] == pytest.approx(PATTERN.amplitude_m / RADIUS, rel=1e-9)  # two cycles


def test_coasting_steps_through_the_skipped_cycles() -> None:
    dwell = Dwell(0, OnlineTrajectory(LIMITS, DT, np.zeros(3)), ticks=5, task=False)
    dwell.start(0, np.zeros(3), np.zeros(3))
    assert dwell.coast(1, 4) == 5
    assert dwell.step(5)


def test_the_stop_brakes_to_rest_then_holds() -> None:
    stop = Stop(LIMITS, DT, hold_ticks=3, dwell=True)
    assert stop.index == -1 and stop.dwell
    stop.start(0, np.array([0.0, 0.0, 0.0]), np.array([0.5, -0.5, 0.0]))
    k = 0
    while not stop.resting:
        k += 1
        assert not stop.step(k)
    rest = stop.position.copy()
    np.testing.assert_allclose(stop.velocity, 0.0, atol=1e-9)
    assert rest[0] > 0.0 > rest[1]  # it moved on while braking
    assert not stop.step(k + 1) and not stop.step(k + 2)
    assert stop.step(k + 3)
    np.testing.assert_allclose(stop.position, rest, atol=1e-12)


def test_the_stop_clips_the_velocity_it_starts_with_to_the_limit() -> None:
    stop = Stop(LIMITS, DT, hold_ticks=0, dwell=False)
    stop.start(0, np.zeros(3), np.array([50.0, 0.0, 0.0]))
    assert stop.velocity[0] == pytest.approx(1.0)


def test_the_plan_of_a_task_scene_approaches_then_moves_and_dwells() -> None:
    planner = OnlineTrajectory(LIMITS, DT, np.zeros(3))
    plan = [Segment("move", np.array([0.1, 0.0, 0.0]), 0.5),
            Segment("move", np.array([0.0, 0.1, 0.0]), 0.0)]
    got = list(plan_segments(plan, planner, True, np.array([0.3, 0.0, 0.0]),
                             lambda x: x + 0.01, LIMITS, RADIUS, RATE))
    assert [type(s).__name__ for s in got] == ["Approach", "Move", "Dwell", "Move", "Dwell"]
    assert [s.index for s in got] == [0, 0, 0, 1, 1]
    assert [s.task for s in got] == [False, True, True, True, True]
    assert [s.settle for s in got] == [False, False, True, True, True]
    assert got[2].ticks == 50
    # At the start already: no approach.
    again = list(plan_segments(plan, planner, True, np.full(3, 0.01), lambda x: x + 0.01,
                               LIMITS, RADIUS, RATE))
    assert type(again[0]).__name__ == "Move"


def test_the_plan_of_a_cone_goes_in_follows_the_pattern_and_comes_out() -> None:
    planner = OnlineTrajectory(LIMITS, DT, np.zeros(3))
    target = np.array([0.0, 0.0, PATTERN.m3_m])
    got = list(plan_segments([Segment("cone", target, 0.0, PATTERN)], planner, False, None,
                             lambda x: x, LIMITS, RADIUS, RATE))
    assert [type(s).__name__ for s in got] == ["Approach", "Cone", "Approach"]
    entry, cone, leave = got
    _run(entry)
    p0, v0 = cone_reference(PATTERN, RADIUS, 0.0)
    np.testing.assert_allclose(entry.position, p0, atol=1e-9)
    np.testing.assert_allclose(entry.velocity, v0, atol=1e-9)
    leave.start(0, np.zeros(3), np.zeros(3))  # from the pattern's end state, not from here
    p1, v1 = cone.end_state()
    assert leave.position[0] == pytest.approx(p1[0], abs=1e-12)
    assert leave.velocity[1] == pytest.approx(v1[1], abs=1e-12)
    _run(leave)
    np.testing.assert_allclose(leave.position, target, atol=1e-9)
    assert math.isfinite(float(leave.position.sum()))
