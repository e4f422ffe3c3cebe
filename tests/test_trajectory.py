"""Ruckig wrapper: limits hold, targets are reached, idle axes stay idle, brakes stop."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from wristctl.trajectory import AxisLimits, OnlineTrajectory, TrajectoryError, plan

LIMITS = AxisLimits((2.0, 2.0, 0.004), (10.0, 10.0, 0.02), (100.0, 100.0, 0.2))


@settings(max_examples=30, deadline=None, derandomize=True)
@given(start=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-0.005, 0.01)),
       goal=st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-0.005, 0.01)))
def test_offline_plan_respects_every_limit_and_ends_at_the_goal(start, goal) -> None:
    move = plan(LIMITS, start, goal)
    ts = np.linspace(0.0, move.duration_s, 400)
    p = np.array([move.at_time(t)[0] for t in ts])
    v = np.array([move.at_time(t)[1] for t in ts])
    a = np.array([move.at_time(t)[2] for t in ts])
    assert np.all(np.abs(v) <= np.array(LIMITS.max_velocity) * (1 + 1e-9) + 1e-12)
    assert np.all(np.abs(a) <= np.array(LIMITS.max_acceleration) * (1 + 1e-9) + 1e-12)
    assert np.allclose(p[-1], goal, atol=1e-9)
    assert np.allclose(p[0], start, atol=1e-12)


def test_online_update_reaches_the_target_and_counts_calculations() -> None:
    traj = OnlineTrajectory(LIMITS, 0.002, [0.0, 0.0, 0.0])
    traj.set_target([0.5, -0.3, 0.002])
    steps = 0
    while not traj.step():
        steps += 1
        assert steps < 5000
    assert np.allclose(traj.position, [0.5, -0.3, 0.002], atol=1e-12)
    assert np.allclose(traj.velocity, 0.0, atol=1e-12)
    assert traj.calculations == 1  # planned once, then only sampled
    duration = plan(LIMITS, [0, 0, 0], [0.5, -0.3, 0.002]).duration_s
    assert steps * 0.002 == pytest.approx(duration, abs=0.004)


def test_disabled_axes_never_move() -> None:
    traj = OnlineTrajectory(LIMITS, 0.002, [0.1, 0.2, 0.003], enabled=[False, False, True])
    traj.set_target([0.9, -0.9, 0.006])
    while not traj.step():
        assert traj.position[0] == 0.1 and traj.position[1] == 0.2
    assert traj.position[2] == pytest.approx(0.006)


def test_brake_stops_within_the_limits() -> None:
    traj = OnlineTrajectory(LIMITS, 0.001, [0.0, 0.0, 0.0])
    traj.set_target([1.0, 1.0, 0.01])
    for _ in range(300):
        traj.step()
    assert np.all(np.abs(traj.velocity[:2]) > 0.2)  # moving fast when the brake comes
    traj.brake()
    prev_v = traj.velocity.copy()
    n = 0
    while not traj.step():
        dv = np.abs(traj.velocity - prev_v) / 0.001
        assert np.all(dv <= np.array(LIMITS.max_acceleration) * 1.001 + 1e-9)
        prev_v = traj.velocity.copy()
        n += 1
        assert n < 2000
    assert np.allclose(traj.velocity, 0.0, atol=1e-9)


def test_bad_inputs_are_errors_before_motion() -> None:
    with pytest.raises(ValueError, match="finite"):
        plan(LIMITS, [0, 0, 0], [np.nan, 0, 0])
    with pytest.raises(ValueError, match="shape"):
        plan(LIMITS, [0, 0], [0, 0, 0])
    with pytest.raises(ValueError, match="synchronization"):
        plan(LIMITS, [0, 0, 0], [1, 0, 0], synchronization="sometimes")
    with pytest.raises(ValueError, match="> 0"):
        AxisLimits((1.0,), (0.0,), (1.0,))
    with pytest.raises(TrajectoryError, match="Ruckig could not plan"):
        plan(LIMITS, [0, 0, 0], [1, 0, 0], target_velocity=[5.0, 0, 0])  # above max_velocity


def test_reset_continues_from_a_moving_state() -> None:
    # From rest at 0.1 rad moving at +1 rad/s, braking ends past the start and at rest.
    traj = OnlineTrajectory(LIMITS, 0.002, [0.0, 0.0, 0.0])
    traj.reset([0.1, 0.0, 0.0], [1.0, 0.0, 0.0])
    np.testing.assert_array_equal(traj.velocity, [1.0, 0.0, 0.0])
    traj.brake()
    for _ in range(2000):
        if traj.step():
            break
    assert traj.finished and traj.position[0] > 0.1
    np.testing.assert_allclose(traj.velocity, 0.0, atol=1e-12)
    with pytest.raises(ValueError, match="velocity must be finite"):
        traj.reset([0.0, 0.0, 0.0], [np.nan, 0.0, 0.0])


def test_a_hold_at_the_target_asks_ruckig_no_more_and_the_next_move_plans(monkeypatch) -> None:
    """Once a cycle at the target leaves the state unchanged, the hold's cycles keep it
    without calling Ruckig; a new target plans from it as from that state at rest."""
    import wristctl.trajectory as trajectory

    calls = []

    class CountingRuckig(trajectory.Ruckig):
        def update(self, inp, out):
            calls.append(1)
            return super().update(inp, out)

    monkeypatch.setattr(trajectory, "Ruckig", CountingRuckig)
    traj = OnlineTrajectory(LIMITS, 0.002, [0.0, 0.0, 0.0])
    traj.set_target([0.3, -0.2, 0.001])
    while not traj.step():
        pass
    held = traj.position.copy()
    for _ in range(3):
        assert traj.step()
    before = len(calls)
    for _ in range(500):
        assert traj.step()
        assert traj.position.tolist() == held.tolist()
        assert np.all(np.abs(traj.velocity) < 1e-12)
    assert len(calls) == before  # the hold's cycles were not asked
    # The next move starts from the hold, as a planner set there at rest does.
    goal = [-0.1, 0.25, -0.0005]
    traj.set_target(goal)
    fresh = OnlineTrajectory(LIMITS, 0.002, held)
    fresh.set_target(goal)
    for _ in range(400):
        done, fresh_done = traj.step(), fresh.step()
        assert done == fresh_done
        assert np.allclose(traj.position, fresh.position, rtol=0.0, atol=1e-12)
    assert len(calls) > before + 400 - 1
    # reset and brake start asking again.
    traj.reset(held)
    n = len(calls)
    traj.step()
    assert len(calls) == n + 1
