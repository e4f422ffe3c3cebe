"""What the control tick follows: one small object per stretch of a run.

The controller (:mod:`wristctl.control.controller`) runs a scene as a sequence of
these segments, one after the other, and every one has the same tick interface:

* :meth:`TickSegment.start` once, before its first tick, with the tick count and the
  state it begins from (the last commanded setpoint and its velocity);
* :meth:`TickSegment.step` once per control cycle ``k`` — also for the cycles a stall
  skipped, whose setpoints are never sent — which leaves the cycle's setpoint in
  :attr:`~TickSegment.position` and :attr:`~TickSegment.velocity` (in the segment's
  space: task when :attr:`~TickSegment.task`, else joint motor coordinates) and returns
  True once the segment is done.  A done segment stays done.

The segments, in the order a run meets them:

=============  ===========================================================================
``Approach``   Ruckig in motor space on a planner of its own: a task scene's way from where
               the drives are to its start, and a cone's way into and out of its pattern.
``Move``       a planned move: the scene's own planner (task or motor space) to a waypoint.
``Dwell``      the scene's planner held at the waypoint for ``dwell_s``.
``Cone``       the analytic conical pattern (:func:`~wristctl.control.plan.cone_reference`).
``Stop``       the controlled stop: Ruckig's velocity interface brakes to rest within the
               stop limits, then the drives hold for ``hold_s``.
=============  ===========================================================================

A waypoint that only stiffens is a ``Move`` like any other: the stiffness is the third
axis of a task scene, the screw the third of a motor scene (the ``stiffen`` scene).
Each object is made once per segment; a step allocates no more than its planner does.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator, Sequence

import numpy as np
from numpy.typing import NDArray

from wristctl.control.plan import Segment, cone_reference
from wristctl.control.settings import ControllerSettings
from wristctl.scenes import ConePattern
from wristctl.trajectory import AxisLimits, OnlineTrajectory

FloatArray = NDArray[np.float64]


class TickSegment:
    """The tick interface every segment shares (see the module's docstring).

    Attributes
    ----------
    index : int
        The plan segment it belongs to (the telemetry's ``segment`` column; -1 for
        the stop).
    task : bool
        Its setpoint is a task-space point (rx, ry [rad], k [N/m]) that inverse
        kinematics maps to the motors; else it is in joint motor coordinates.
    dwell : bool
        The telemetry's ``dwell`` column; a tracking error measured in it counts as
        the dwell's.
    settle : bool
        The setpoint stands still as it begins (between plan segments, and as a dwell
        begins): the loop collects young garbage then.
    position, velocity : ndarray, shape (3,)
        The setpoint of the last step and its velocity [segment units, per s].
    """

    index: int
    task: bool = False
    dwell: bool = False
    settle: bool = False
    position: FloatArray
    velocity: FloatArray

    def start(self, k: int, position: FloatArray, velocity: FloatArray) -> None:
        """Begin at tick ``k`` from the commanded ``position`` [joint units] and its
        ``velocity`` [joint units/s]."""

    def step(self, k: int) -> bool:
        """Advance to tick ``k``; True once done."""
        raise NotImplementedError

    def coast(self, k: int, n: int) -> int:
        """Step through the ``n`` cycles from tick ``k`` on that a stall skipped (they
        are never commanded; an end among them is seen on the next step); returns the
        tick count after them."""
        for _ in range(n):
            self.step(k)
            k += 1
        return k


class Approach(TickSegment):
    """Ruckig in motor space to ``target`` (arriving with ``target_velocity``), on a
    planner of its own, synchronised in time.

    Parameters
    ----------
    index : int
    limits : AxisLimits
        The motor limits.
    dt : float
        Control period [s].
    target : ndarray, shape (3,)
        Joint motor coordinates [rad, rad, m].
    target_velocity : ndarray, shape (3,), optional
        Zero by default [joint units/s].
    origin : tuple of two ndarray, optional
        Position and velocity to start from; by default the planner starts at rest at
        the commanded setpoint.
    """

    def __init__(self, index: int, limits: AxisLimits, dt: float, target: FloatArray,
                 target_velocity: FloatArray | None = None, *,
                 origin: tuple[FloatArray, FloatArray] | None = None) -> None:
        self.index = index
        self.limits, self.dt = limits, dt
        self.target, self.target_velocity = target, target_velocity
        self.origin = origin

    def start(self, k: int, position: FloatArray, velocity: FloatArray) -> None:
        """Plan from the origin (or at rest from ``position``) to the target."""
        p0 = position if self.origin is None else self.origin[0]
        self.planner = OnlineTrajectory(self.limits, self.dt, p0, synchronization="time")
        if self.origin is not None:
            self.planner.reset(*self.origin)  # continue with the origin's velocity
        self.planner.set_target(self.target, self.target_velocity)
        self.position, self.velocity = self.planner.position, self.planner.velocity

    def step(self, k: int) -> bool:
        """One Ruckig cycle; True once at the target."""
        return self.planner.step()


class Move(TickSegment):
    """A planned move: the scene's planner, continued from where the last segment left
    it, to the waypoint ``target`` (in the scene's space)."""

    def __init__(self, index: int, planner: OnlineTrajectory, target: FloatArray,
                 task: bool) -> None:
        self.index, self.planner, self.target, self.task = index, planner, target, task
        self.position, self.velocity = planner.position, planner.velocity

    def start(self, k: int, position: FloatArray, velocity: FloatArray) -> None:
        """Give the planner its new target (it keeps its state)."""
        self.planner.set_target(self.target)

    def step(self, k: int) -> bool:
        """One Ruckig cycle; True once at the waypoint."""
        return self.planner.step()


class Dwell(TickSegment):
    """The scene's planner held at its target for ``ticks`` cycles.

    The planner is stepped every cycle all the same: at its target Ruckig returns
    Finished without replanning, and its state stays the one the next move starts from.
    """

    dwell = settle = True

    def __init__(self, index: int, planner: OnlineTrajectory, ticks: int, task: bool) -> None:
        self.index, self.planner, self.ticks, self.task = index, planner, ticks, task
        self.position, self.velocity = planner.position, planner.velocity
        self.end = 0

    def start(self, k: int, position: FloatArray, velocity: FloatArray) -> None:
        """The dwell ends ``ticks`` cycles after tick ``k``."""
        self.end = k + self.ticks

    def step(self, k: int) -> bool:
        """Hold; True from the dwell's last tick on."""
        self.planner.step()
        return k >= self.end


class Cone(TickSegment):
    """The conical pattern streamed from its analytic reference, ``pattern.cycles``
    periods long at ``rate_hz`` [Hz], starting at the tick before its first step."""

    def __init__(self, index: int, pattern: ConePattern, capstan_radius_m: float,
                 rate_hz: float) -> None:
        self.index, self.pattern, self.radius = index, pattern, capstan_radius_m
        self.dt = 1.0 / rate_hz
        self.ticks = round(pattern.cycles * pattern.period_s * rate_hz)
        self.position, self.velocity = np.zeros(3), np.zeros(3)
        self.k0 = 0

    def start(self, k: int, position: FloatArray, velocity: FloatArray) -> None:
        """The pattern's time 0 is tick ``k``."""
        self.k0 = k

    def step(self, k: int) -> bool:
        """The reference at tick ``k``; True from the pattern's last tick on."""
        p, v = cone_reference(self.pattern, self.radius, (k - self.k0) * self.dt)
        self.position[:] = p
        self.velocity[:] = v
        return k - self.k0 >= self.ticks

    def end_state(self) -> tuple[FloatArray, FloatArray]:
        """Position [joint units] and velocity [joint units/s] at the pattern's end."""
        return cone_reference(self.pattern, self.radius, self.ticks * self.dt)


def cone_segments(index: int, pattern: ConePattern, target: FloatArray, limits: AxisLimits,
                  capstan_radius_m: float, rate_hz: float) -> tuple[TickSegment, ...]:
    """A cone segment as the tick follows it: Ruckig from the setpoint to the pattern's
    start (position and velocity), the pattern, Ruckig from the pattern's end state to
    ``target`` [joint units]; ``limits`` are the motor limits, ``rate_hz`` the loop's.

    The way out starts from the pattern's end state, not from the last setpoint: after a
    stall across the pattern's end the two differ.
    """
    cone = Cone(index, pattern, capstan_radius_m, rate_hz)
    dt = cone.dt
    p0, v0 = cone_reference(pattern, capstan_radius_m, 0.0)
    return (Approach(index, limits, dt, p0, v0), cone,
            Approach(index, limits, dt, target, origin=cone.end_state()))


def plan_segments(plan: Sequence[Segment], planner: OnlineTrajectory, task: bool,
                  approach_from: FloatArray | None,
                  to_motors: Callable[[FloatArray], FloatArray], motor_limits: AxisLimits,
                  capstan_radius_m: float, rate_hz: float) -> Iterator[TickSegment]:
    """The plan as the tick follows it, one segment at a time.

    Parameters
    ----------
    plan : sequence of Segment
        From :func:`wristctl.control.plan.build_segments`.
    planner : OnlineTrajectory
        The scene's planner, at the scene's start; every move and dwell continues it.
    task : bool
        A task scene.
    approach_from : ndarray, shape (3,), optional
        A task scene's setpoint as the run begins [joint units]: with calibrated zero
        offsets the task start (neutral) is not at motor coordinate 0, where the drives
        power up, so an ``Approach`` moves there in motor space first (none when it is
        there within 1e-9) rather than step the setpoint on the first task tick.
    to_motors : callable
        Scene-space point → joint motor coordinates.
    motor_limits : AxisLimits
    capstan_radius_m : float
        The cone's amplitude is a length at the capstans [m].
    rate_hz : float
        The loop's rate [Hz].
    """
    dt = 1.0 / rate_hz
    if approach_from is not None:
        target = to_motors(planner.position)
        if np.max(np.abs(target - approach_from)) > 1e-9:
            yield Approach(0, motor_limits, dt, target)
    for index, seg in enumerate(plan):
        if seg.kind == "move":
            first: TickSegment = Move(index, planner, seg.target, task)
            rest: tuple[TickSegment, ...] = (
                Dwell(index, planner, round(seg.dwell_s * rate_hz), task),)
        else:
            assert seg.pattern is not None
            first, *more = cone_segments(index, seg.pattern, seg.target, motor_limits,
                                         capstan_radius_m, rate_hz)
            rest = tuple(more)
        first.settle = index > 0  # between segments: the drives hold their setpoint
        yield first
        yield from rest


class Stop(TickSegment):
    """The controlled stop: brake every axis to rest with Ruckig's velocity interface
    within ``limits`` (the motor velocity limit, the stop acceleration and jerk), then
    hold for ``hold_ticks`` cycles.

    Parameters
    ----------
    limits : AxisLimits
    dt : float
        Control period [s].
    hold_ticks : int
        Cycles at rest before :meth:`step` reports done.
    dwell : bool
        The telemetry's ``dwell`` flag through the stop: the one of the segment the stop
        interrupted (False after a complete scene).
    """

    index = -1

    def __init__(self, limits: AxisLimits, dt: float, hold_ticks: int, dwell: bool) -> None:
        self.limits, self.dt, self.hold_ticks, self.dwell = limits, dt, hold_ticks, dwell
        self.rest_k: int | None = None  # the tick the brake reached rest

    @classmethod
    def of(cls, settings: ControllerSettings, rate_hz: float, dwell: bool) -> Stop:
        """The stop of a loop at ``rate_hz`` [Hz]: the motor velocity limit, the stop
        acceleration and jerk, ``hold_s``."""
        m, s = settings.motor_limits, settings.stop_limits
        return cls(AxisLimits(m.max_velocity, s.max_acceleration, s.max_jerk), 1.0 / rate_hz,
                   round(settings.hold_s * rate_hz), dwell)

    def start(self, k: int, position: FloatArray, velocity: FloatArray) -> None:
        """Brake from the commanded state, its velocity clipped to the velocity limit."""
        vmax = np.array(self.limits.max_velocity)
        self.brake = OnlineTrajectory(self.limits, self.dt, position)
        self.brake.reset(position, np.clip(velocity, -vmax, vmax))
        self.brake.brake()
        self.position, self.velocity = self.brake.position, self.brake.velocity

    @property
    def resting(self) -> bool:
        """The brake has reached rest (the hold runs)."""
        return self.rest_k is not None

    def step(self, k: int) -> bool:
        """One braking cycle; True once the hold is over."""
        if self.brake.step() and self.rest_k is None:
            self.rest_k = k
        return self.rest_k is not None and k - self.rest_k >= self.hold_ticks
