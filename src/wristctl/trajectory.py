"""Jerk-limited trajectories with Ruckig (community edition only).

Two modes, as Ruckig intends them:

* :func:`plan` — offline ``calculate`` for previews, dry runs and duration estimates;
  the returned :class:`PlannedMove` samples the trajectory with ``at_time``.
* :class:`OnlineTrajectory` — online ``update`` every control cycle, with
  ``pass_to_input``; a new target replans from the current state, and
  :meth:`OnlineTrajectory.brake` switches to Ruckig's velocity interface to stop
  within the limits (the controlled stop).

Every Ruckig ``Result`` is checked; an error result raises :class:`TrajectoryError`
naming the inputs, before any motion when it comes from planning.  Axes that a scene
does not move are disabled (``InputParameter.enabled``), so Ruckig does not replan
them.  Units are the caller's (joint units: rad, m; or task units).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from ruckig import (
    ControlInterface,
    InputParameter,
    OutputParameter,
    Result,
    Ruckig,
    RuckigError,
    Synchronization,
    Trajectory,
)

from wristctl.errors import WristError

FloatArray = NDArray[np.float64]

_SYNC = {
    "phase": Synchronization.Phase,
    "time": Synchronization.Time,
    "none": Synchronization.No,
}
_OK = (Result.Working, Result.Finished)


# Result codes the binding's Result enum lacks (ruckig 0.19 raises "-101 is not a valid
# Result" for them); the text is Ruckig's own description.
_UNNAMED_RESULTS = {
    -101: "ErrorTrajectoryDuration: the move would last longer than Ruckig's numerical "
          "limit (about 7.6e3 s)",
}


class TrajectoryError(WristError):
    """Ruckig rejected an input or could not compute a trajectory.

    Attributes
    ----------
    axis : int or None
        The axis that needs the longest time at its velocity limit (the one to change
        first), when the error comes from planning a move.
    """

    def __init__(self, message: str, axis: int | None = None) -> None:
        self.axis = axis
        super().__init__(message)


@dataclass(frozen=True)
class AxisLimits:
    """Kinematic limits per axis (units of the axis: rad, m, …).

    Attributes
    ----------
    max_velocity, max_acceleration, max_jerk : tuple of float
        Positive limits per axis [unit/s, unit/s², unit/s³].
    keys : tuple of str, optional
        Where each axis's limits are configured (e.g. ``"controller.yaml:
        trajectory.task.tilt"``), for messages; not part of the comparison.
    """

    max_velocity: tuple[float, ...]
    max_acceleration: tuple[float, ...]
    max_jerk: tuple[float, ...]
    keys: tuple[str, ...] | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        n = len(self.max_velocity)
        for name in ("max_velocity", "max_acceleration", "max_jerk"):
            values = getattr(self, name)
            if len(values) != n:
                raise ValueError(f"{name} has {len(values)} axes, max_velocity has {n}")
            if not all(np.isfinite(v) and v > 0 for v in values):
                raise ValueError(f"{name} must be finite and > 0 on every axis, got {values}")

    @property
    def dofs(self) -> int:
        """Number of axes."""
        return len(self.max_velocity)


def _vector(value: ArrayLike | None, n: int, name: str) -> list[float]:
    if value is None:
        return [0.0] * n
    a = np.asarray(value, dtype=float)
    if a.shape != (n,):
        raise ValueError(f"{name} must have shape ({n},), got {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    return a.tolist()


def _input(limits: AxisLimits, position: ArrayLike, velocity: ArrayLike | None,
           acceleration: ArrayLike | None, target: ArrayLike,
           target_velocity: ArrayLike | None, synchronization: str,
           enabled: Sequence[bool] | None) -> InputParameter:
    n = limits.dofs
    if synchronization not in _SYNC:
        raise ValueError(f"synchronization must be one of {sorted(_SYNC)}, got {synchronization!r}")
    inp = InputParameter(n)
    inp.current_position = _vector(position, n, "position")
    inp.current_velocity = _vector(velocity, n, "velocity")
    inp.current_acceleration = _vector(acceleration, n, "acceleration")
    inp.target_position = _vector(target, n, "target")
    inp.target_velocity = _vector(target_velocity, n, "target_velocity")
    inp.target_acceleration = [0.0] * n
    inp.max_velocity = list(limits.max_velocity)
    inp.max_acceleration = list(limits.max_acceleration)
    inp.max_jerk = list(limits.max_jerk)
    inp.synchronization = _SYNC[synchronization]
    if enabled is not None:
        if len(enabled) != n:
            raise ValueError(f"enabled must have {n} entries, got {len(enabled)}")
        inp.enabled = [bool(e) for e in enabled]
    return inp


def _call(fn: Callable[..., Result], *args: object) -> tuple[Result | int, str]:
    """Run a Ruckig call; the binding raises RuckigError on invalid input instead of
    returning an error Result, and ValueError for a code its enum lacks, so all come
    back as (result or code, text)."""
    try:
        result = fn(*args)
    except RuckigError as exc:
        return Result.ErrorInvalidInput, str(exc).strip().replace("\n", " ")
    except ValueError as exc:
        unnamed = re.fullmatch(r"(-?\d+) is not a valid Result\.?", str(exc).strip())
        if unnamed is None:
            raise
        code = int(unnamed.group(1))
        return code, _UNNAMED_RESULTS.get(code, f"Ruckig error code {code}")
    return result, result.name


def _slowest_axis(limits: AxisLimits, inp: InputParameter) -> tuple[int, float]:
    """The axis with the longest lower bound on its move time, and that bound [s]."""
    gap = np.abs(np.subtract(inp.target_position, inp.current_position))
    times = gap / np.asarray(limits.max_velocity)
    if inp.enabled is not None:
        times = np.where(np.asarray(inp.enabled, dtype=bool), times, 0.0)
    axis = int(np.argmax(times))
    return axis, float(times[axis])


@dataclass(frozen=True, eq=False)
class PlannedMove:
    """An offline Ruckig trajectory."""

    trajectory: Trajectory
    duration_s: float

    def at_time(self, t: float) -> tuple[FloatArray, FloatArray, FloatArray]:
        """Position, velocity and acceleration at time ``t`` [s] (clamped to the ends)."""
        p, v, a = self.trajectory.at_time(min(max(t, 0.0), self.duration_s))
        return np.array(p), np.array(v), np.array(a)

    def position_extrema(self) -> tuple[FloatArray, FloatArray]:
        """Smallest and largest position per axis over the whole move."""
        ext = self.trajectory.position_extrema
        return np.array([e.min for e in ext]), np.array([e.max for e in ext])


def plan(limits: AxisLimits, position: ArrayLike, target: ArrayLike, *,
         velocity: ArrayLike | None = None, acceleration: ArrayLike | None = None,
         target_velocity: ArrayLike | None = None, synchronization: str = "phase",
         enabled: Sequence[bool] | None = None) -> PlannedMove:
    """Plan a time-optimal jerk-limited move offline (Ruckig ``calculate``).

    Parameters
    ----------
    limits : AxisLimits
    position, target : array_like, shape (dofs,)
        Start and goal [axis units].
    velocity, acceleration, target_velocity : array_like, optional
        Start state and goal velocity (zero when None).
    synchronization : {"phase", "time", "none"}
        Ruckig's synchronisation: ``phase`` gives straight lines in axis space.
    enabled : sequence of bool, optional
        Axes to plan; disabled axes hold their current state.

    Raises
    ------
    TrajectoryError
        Ruckig returned an error (the message names the inputs).
    """
    inp = _input(limits, position, velocity, acceleration, target, target_velocity,
                 synchronization, enabled)
    traj = Trajectory(limits.dofs)
    result, detail = _call(Ruckig(limits.dofs).calculate, inp, traj)
    if result not in _OK:
        axis, t_min = _slowest_axis(limits, inp)
        raise TrajectoryError(
            f"Ruckig could not plan from {inp.current_position} to {inp.target_position} "
            f"within v {limits.max_velocity}, a {limits.max_acceleration}, "
            f"j {limits.max_jerk}: {detail}; axis {axis} needs at least {t_min:.3g} s "
            "at its velocity limit", axis)
    return PlannedMove(traj, float(traj.duration))


class OnlineTrajectory:
    """Ruckig ``update`` every cycle; thin state on top of the library.

    Parameters
    ----------
    limits : AxisLimits
    cycle_s : float
        Control period [s].
    position : array_like, shape (dofs,)
        Initial state (at rest).
    synchronization : {"phase", "time", "none"}
    enabled : sequence of bool, optional
        Axes that move; the others are never replanned.
    """

    def __init__(self, limits: AxisLimits, cycle_s: float, position: ArrayLike, *,
                 synchronization: str = "phase",
                 enabled: Sequence[bool] | None = None) -> None:
        if not cycle_s > 0:
            raise ValueError(f"cycle_s must be > 0 s, got {cycle_s}")
        self.limits = limits
        self.cycle_s = float(cycle_s)
        self._otg = Ruckig(limits.dofs, self.cycle_s)
        self._inp = _input(limits, position, None, None, position, None, synchronization,
                           enabled)
        self._out = OutputParameter(limits.dofs)
        self.position = np.array(self._inp.current_position)
        self.velocity = np.zeros(limits.dofs)
        self.braking = False
        self.finished = True
        # Finished with a cycle that left the state as it found it: Ruckig's next cycles
        # return that state again until the input changes (a dwell's hold), so they are
        # not asked.  Every change of the input (set_target, reset, brake) clears it.
        self._settled = False
        self.calculations = 0  # how often Ruckig actually (re)planned

    @property
    def acceleration(self) -> FloatArray:
        """The acceleration of the last cycle [axis units/s²] (zero at rest and after
        :meth:`reset`), a new array: Ruckig's state the next cycle starts from, read
        when asked (the control tick never reads it)."""
        return np.array(self._inp.current_acceleration)

    def set_target(self, target: ArrayLike, velocity: ArrayLike | None = None) -> None:
        """Move towards ``target`` (ending with ``velocity``, zero by default)."""
        n = self.limits.dofs
        self._inp.control_interface = ControlInterface.Position
        self._inp.target_position = _vector(target, n, "target")
        self._inp.target_velocity = _vector(velocity, n, "target_velocity")
        self.braking = False
        self.finished = self._settled = False

    def reset(self, position: ArrayLike, velocity: ArrayLike | None = None) -> None:
        """Continue from this state: ``position`` [axis units], ``velocity`` [units/s]
        (zero by default) and zero acceleration; the target is kept.

        Raises
        ------
        ValueError
            A vector of the wrong shape or with non-finite values.
        """
        n = self.limits.dofs
        self._inp.current_position = _vector(position, n, "position")
        self._inp.current_velocity = _vector(velocity, n, "velocity")
        self._inp.current_acceleration = [0.0] * n
        self._settled = False
        self.position[:] = self._inp.current_position
        self.velocity[:] = self._inp.current_velocity

    def brake(self) -> None:
        """Decelerate every axis to rest within the limits (velocity interface)."""
        n = self.limits.dofs
        self._inp.control_interface = ControlInterface.Velocity
        self._inp.target_velocity = [0.0] * n
        self._inp.target_acceleration = [0.0] * n
        self._inp.enabled = [True] * n
        self.braking = True
        self.finished = self._settled = False

    def step(self) -> bool:
        """Advance one cycle; returns True once the target (or rest) is reached.

        Once a finished cycle has left the state unchanged, the cycles after it are
        that state again and Ruckig is not called until the input changes.

        Raises
        ------
        TrajectoryError
            Ruckig returned an error result.
        """
        if self._settled:
            return True
        result, detail = _call(self._otg.update, self._inp, self._out)
        if result not in _OK:
            raise TrajectoryError(
                f"Ruckig update failed ({detail}) at position {self._inp.current_position}"
                f", target {self._inp.target_position}"
            )
        out = self._out
        if out.new_calculation:
            self.calculations += 1
        position, velocity = out.new_position, out.new_velocity
        self.position[:] = position
        self.velocity[:] = velocity
        self.finished = result == Result.Finished
        if self.finished:  # (before the state passes on: the cycle's start is compared)
            inp = self._inp
            self._settled = (position == inp.current_position
                             and velocity == inp.current_velocity
                             and out.new_acceleration == inp.current_acceleration)
        out.pass_to_input(self._inp)
        return self.finished
