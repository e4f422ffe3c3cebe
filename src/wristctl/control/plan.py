"""From a scene to segments the loop executes, and the offline check of a whole plan.

A plan is a list of :class:`Segment`: point-to-point moves (Ruckig, online in the
loop) followed by dwells, or the analytic conical pattern.  :func:`check_plan` plans
every move offline (Ruckig ``calculate``), samples it, maps task-space samples to
motors, and checks every limit before any motion: motor ranges, tendon tensions
and remaining tendon length (statics), finite values.  The same samples prime the
statics predictor, so the loop itself rarely solves.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.config.wrist import WristConfig
from wristctl.control.predictor import StaticsPredictor
from wristctl.errors import ConfigError, UnreachableTarget
from wristctl.kinematics.constraints import Constraint
from wristctl.scenes import ConePattern, Scene, SceneKey, scene_key
from wristctl.trajectory import AxisLimits, PlannedMove, TrajectoryError, plan

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Segment:
    """One step of a plan.

    Attributes
    ----------
    kind : {"move", "cone"}
    target : ndarray, shape (3,)
        Move goal in the scene's space (task: rx, ry [rad], k [N/m]; motor: θ1, θ2
        [rad], d3 [m]).  For a cone, its centre (0, 0, d3).
    dwell_s : float
        Hold at the goal after a move [s].
    pattern : ConePattern or None
    origin : tuple of SceneKey, optional
        Per axis, the scene key that sets the target (for error messages).
    """

    kind: str
    target: FloatArray
    dwell_s: float
    pattern: ConePattern | None = None
    origin: tuple[SceneKey, ...] | None = None


def cone_reference(pattern: ConePattern, capstan_radius_m: float,
                   t: float) -> tuple[FloatArray, FloatArray]:
    """Motor position and velocity of the conical motion at time ``t`` into it.

    ``θ1 = (A/r) cos(ω t)``, ``θ2 = −(A/r) sin(ω t)``, ``d3`` constant (paper eq. 9
    through the capstans; README Conventions), ω = 2π / period.
    """
    a = pattern.amplitude_m / capstan_radius_m
    w = 2.0 * math.pi / pattern.period_s
    c, s = math.cos(w * t), math.sin(w * t)
    return (np.array([a * c, -a * s, pattern.m3_m]),
            np.array([-a * w * s, -a * w * c, 0.0]))


def build_segments(scene: Scene) -> list[Segment]:
    """The scene as segments (waypoints in order, or the cone)."""
    def origin(i: int) -> tuple[SceneKey, ...]:
        return tuple(scene_key(scene, i, axis) for axis in range(3))

    if scene.pattern is not None:
        return [Segment("cone", np.array([0.0, 0.0, scene.pattern.m3_m]), 0.0, scene.pattern,
                        origin(0))]
    if scene.space == "task":
        return [Segment("move", np.array([*w.tilt_rad, w.stiffness_N_per_m]), w.dwell_s,
                        origin=origin(i)) for i, w in enumerate(scene.waypoints)]
    return [Segment("move", np.array(w.motors, dtype=float), w.dwell_s, origin=origin(i))
            for i, w in enumerate(scene.waypoints)]


def plan_move(seg: Segment, limits: AxisLimits, position: ArrayLike,
              **kwargs: Any) -> PlannedMove:
    """:func:`~wristctl.trajectory.plan` to a segment's target; a move Ruckig cannot plan
    is a :class:`ConfigError` naming the scene key to change.

    Raises
    ------
    ConfigError
        Ruckig cannot plan the move to a target the scene wrote (exit status 2).
    TrajectoryError
        Ruckig cannot plan a move the segment does not locate in a scene.
    """
    try:
        return plan(limits, position, seg.target, **kwargs)
    except TrajectoryError as exc:
        if seg.origin is None or exc.axis is None:
            raise
        where = seg.origin[exc.axis]
        settings = ("controller.yaml (trajectory)" if limits.keys is None
                    else f"{limits.keys[exc.axis]} (ranges: docs/configuration.md)")
        raise ConfigError(
            where.source, where.key,
            f"{where.value} cannot be reached by a planned move ({exc}); allowed: a value "
            f"closer to the previous waypoint, or higher limits in {settings}") from exc


def check_waypoints(scene: Scene, motor_ranges: FloatArray, capstan_radius_m: float,
                    solve: Callable[[FloatArray, float], object] | None = None) -> None:
    """Check every waypoint's own target before any path is planned through it.

    A task waypoint is solved with ``solve(tilt_rad, stiffness_N_per_m)`` (the exact
    inverse kinematics); a motor waypoint, or the cone's amplitude and screw travel,
    is checked against the motor ranges.

    Raises
    ------
    UnreachableTarget
        Naming the waypoint (index, key and the value the scene wrote), the constraint
        and, for motor ranges, the allowed range.
    ValueError
        A task scene without ``solve``.
    """
    names = ("M1", "M2", "M3")
    if scene.space == "task":
        if solve is None:
            raise ValueError("a task scene's waypoints need solve (the inverse kinematics)")
        for i, w in enumerate(scene.waypoints):
            try:
                solve(np.asarray(w.tilt_rad), w.stiffness_N_per_m)
            except UnreachableTarget as exc:
                written = ", ".join(f"{k.key} = {k.value}" for k in
                                    (scene_key(scene, i, 0), scene_key(scene, i, 2)))
                detail = str(exc).removeprefix(f"unreachable target ({exc.constraint}): ")
                raise UnreachableTarget(
                    exc.constraint, f"{scene.source}: waypoint {i} ({written}): {detail}",
                    exc.nearest) from exc
        return
    if scene.pattern is not None:
        a = scene.pattern.amplitude_m / capstan_radius_m
        targets = [(0, np.array([s * a, s * a, scene.pattern.m3_m])) for s in (1.0, -1.0)]
    else:
        targets = [(i, np.asarray(w.motors)) for i, w in enumerate(scene.waypoints)]
    for i, m in targets:
        for j, name in enumerate(names):
            lo, hi = motor_ranges[j]
            if not lo <= m[j] <= hi:
                unit, k = ("mm", 1e3) if j == 2 else ("deg", 180.0 / math.pi)
                key = scene_key(scene, i, j)
                raise UnreachableTarget(
                    f"motor range {name}",
                    f"{key} needs {name} = {m[j] * k:.6g} {unit}; allowed "
                    f"[{lo * k:.6g}, {hi * k:.6g}] {unit} (motors.yaml)",
                    nearest=float(np.clip(m[j], lo, hi)))


@dataclass(frozen=True)
class PlanCheck:
    """What the offline check found."""

    duration_s: float
    samples: int
    min_tension_N: float
    max_tension_N: float
    min_tendon_length_m: float
    motor_min: FloatArray
    motor_max: FloatArray


@dataclass(frozen=True)
class SafetyLimits:
    """The mechanism's limits the plan check and the controller enforce, together.

    Attributes
    ----------
    tension_min_N, tension_max_N : float
        Every tendon's tension stays in ``[tension_min_N, tension_max_N]`` [N].
    min_length_m : float
        Smallest remaining tendon length [m].
    capstan_radius_m : float
        Capstan radius [m] (the cone pattern's amplitude → capstan angle).
    """

    tension_min_N: float
    tension_max_N: float
    min_length_m: float
    capstan_radius_m: float

    @classmethod
    def from_config(cls, config: WristConfig) -> SafetyLimits:
        """From ``config.limits`` and ``config.transmission`` (``wrist.yaml``)."""
        lim = config.limits
        return cls(lim.tension_min_N, lim.tension_max_N, lim.min_remaining_tendon_length_m,
                   config.transmission.capstan_radius_m)

    @property
    def tension_window(self) -> tuple[float, float]:
        """``(tension_min_N, tension_max_N)`` [N]."""
        return self.tension_min_N, self.tension_max_N


def check_plan(
    segments: list[Segment],
    scene: Scene,
    start: FloatArray,
    limits: AxisLimits,
    motor_limits: AxisLimits,
    synchronization: str,
    to_motors: Callable[[FloatArray], FloatArray],
    predictor: StaticsPredictor,
    motor_ranges: FloatArray,
    safety: SafetyLimits,
    sample_dt: float = 0.01,
) -> PlanCheck:
    """Plan every segment offline and check every limit along it.

    Parameters
    ----------
    segments : list of Segment
    scene : Scene
    start : ndarray, shape (3,)
        Start state in the scene's space (at rest).
    limits : AxisLimits
        Ruckig limits in the scene's space.
    motor_limits : AxisLimits
        Motor-space limits (the cone's approach and exit moves).
    synchronization : str
    to_motors : callable
        Scene-space point → motor coordinates (identity in motor space, IK in task
        space).
    predictor : StaticsPredictor
        Primed along the way.
    motor_ranges : ndarray, shape (3, 2)
        Allowed joint range per motor.
    safety : SafetyLimits
        Tension window, remaining length, capstan radius.
    sample_dt : float
        Sampling step along each move [s].

    Raises
    ------
    UnreachableTarget
        Naming the constraint, where in the plan, and the value.
    TrajectoryError
        Ruckig cannot plan a move.
    """
    capstan_radius_m = safety.capstan_radius_m
    min_length_m = safety.min_length_m
    samples: list[FloatArray] = []
    times: list[float] = []
    t0 = 0.0
    here = np.asarray(start, dtype=float)
    mask = list(scene.moving_mask) if scene.space == "motor" else None
    for seg in segments:
        if seg.kind == "move":
            move = plan_move(seg, limits, here, synchronization=synchronization, enabled=mask)
            for t in np.arange(0.0, move.duration_s + sample_dt, sample_dt):
                samples.append(to_motors(move.at_time(t)[0]))
                times.append(t0 + t)
            t0 += move.duration_s + seg.dwell_s
            here = seg.target
        else:
            pat = seg.pattern
            assert pat is not None
            here_m = to_motors(here)
            p0, v0 = cone_reference(pat, capstan_radius_m, 0.0)
            approach = plan(motor_limits, here_m, p0, target_velocity=v0,
                            synchronization="time")
            for t in np.arange(0.0, approach.duration_s, sample_dt):
                samples.append(approach.at_time(t)[0])
                times.append(t0 + t)
            t0 += approach.duration_s
            run = pat.cycles * pat.period_s
            for t in np.arange(0.0, run, sample_dt):
                samples.append(cone_reference(pat, capstan_radius_m, t)[0])
                times.append(t0 + t)
            t0 += run
            p1, v1 = cone_reference(pat, capstan_radius_m, run)
            leave = plan(motor_limits, p1, seg.target, velocity=v1, synchronization="time")
            for t in np.arange(0.0, leave.duration_s + sample_dt, sample_dt):
                samples.append(leave.at_time(t)[0])
                times.append(t0 + t)
            t0 += leave.duration_s
            here = seg.target if scene.space == "motor" else here
    motors = np.array(samples)
    if not np.all(np.isfinite(motors)):
        raise UnreachableTarget("finite values", "the plan produced non-finite motor positions")
    names = ("M1", "M2", "M3")
    for j, name in enumerate(names):
        lo, hi = motor_ranges[j]
        bad = np.flatnonzero((motors[:, j] < lo) | (motors[:, j] > hi))
        if bad.size:
            i = int(bad[0])
            raise UnreachableTarget(
                f"motor range {name}",
                f"at t = {times[i]:.2f} s the plan needs {name} = {motors[i, j]:.6g} (allowed "
                f"[{lo:.6g}, {hi:.6g}] joint units)",
                nearest=float(np.clip(motors[i, j], lo, hi)),
            )
    t_lo, t_hi = safety.tension_window
    tmin, tmax, lmin = math.inf, -math.inf, math.inf
    for i, m in enumerate(motors):
        T, L = predictor.predict(m)
        tmin, tmax, lmin = min(tmin, T.min()), max(tmax, T.max()), min(lmin, L.min())
        if T.min() < t_lo or T.max() > t_hi:
            raise UnreachableTarget(
                "tendon tension",
                f"at t = {times[i]:.2f} s the statics predicts tendon tensions "
                f"{np.round(T, 3).tolist()} N outside [{t_lo}, {t_hi}] N",
                nearest=float(np.clip(T, t_lo, t_hi).min()),
            )
        if L.min() < min_length_m:
            raise UnreachableTarget(
                Constraint.REMAINING_LENGTH,
                f"at t = {times[i]:.2f} s a tendon would be {L.min() * 1e3:.3f} mm long "
                f"(at least {min_length_m * 1e3:.3f} mm must remain)",
                nearest=min_length_m,
            )
    return PlanCheck(t0, len(samples), float(tmin), float(tmax), float(lmin),
                     motors.min(axis=0), motors.max(axis=0))
