"""The constraints every inverse-kinematics result must satisfy.

* **remaining tendon length**: every active tendon's length (node to node, at the
  equilibrium) ≥ ``limits.min_remaining_tendon_length_m`` (3 mm, paper §5.2), so the
  palm never touches the forearm;
* **minimum tension** / **maximum tension**: every tendon tension within
  ``[limits.tension_min_N, limits.tension_max_N]`` (no slack while driven);
* **stability**: the equilibrium is a strict minimum of the energy;
* **body contact**: no contact between palm, carpal and forearm carries load (every
  contact gap ≥ 0), when the configuration has body shapes (``contact``): a contact is
  the mechanical limit of the tilt, the paper's "collision" (§3.1, §4.2);
* **motor range**: each joint-side motor coordinate inside its limits (rad, rad, m),
  when limits are given (:func:`motor_limits_from_motors_config`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from enum import Enum
from functools import cached_property
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wristctl.config.wrist import WristConfig
from wristctl.statics.model import EquilibriumResult

FloatArray = NDArray[np.float64]


class Constraint(str, Enum):
    """The constraints by name, as :class:`~wristctl.errors.UnreachableTarget` and the
    binding-constraint reports spell them (a ``str``: compares equal to its text)."""

    REMAINING_LENGTH = "remaining tendon length"
    TENSION_MIN = "minimum tendon tension"
    TENSION_MAX = "maximum tendon tension"
    STABILITY = "stability"
    CONTACT = "body contact"
    MOTOR_RANGE = "motor range"
    """Spelled with the motor's name: :func:`motor_range`."""
    TILT = "tilt"
    """The tilt is outside the workspace (no column of the table, or no feasible state)."""
    NO_EQUILIBRIUM = "no equilibrium at this tilt"
    """No screw position has a statics solution at the tilt."""
    TWIST = "twist"
    """A quaternion target twists about z (:class:`~wristctl.kinematics.targets.TwistError`)."""

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)


REMAINING_LENGTH = Constraint.REMAINING_LENGTH
TENSION_MIN = Constraint.TENSION_MIN
TENSION_MAX = Constraint.TENSION_MAX
STABILITY = Constraint.STABILITY
CONTACT = Constraint.CONTACT
MOTOR_RANGE = Constraint.MOTOR_RANGE

ConstraintName = Constraint | str
"""A :class:`Constraint`, or one motor's range as :func:`motor_range` spells it."""


def motor_range(motor: str) -> str:
    """The motor-range constraint of one motor, e.g. ``"motor range M3"``."""
    return f"{Constraint.MOTOR_RANGE} {motor}"

# Scales that make the margins comparable (one "unit" of margin each).
_LENGTH_SCALE_M = 1e-3
_TENSION_SCALE_N = 1.0


@dataclass(frozen=True)
class Limits:
    """Limits checked on every inverse result.

    Attributes
    ----------
    min_remaining_tendon_length_m : float
    tension_min_N, tension_max_N : float
    motor_names : tuple of str
        In :attr:`ActuationMap.motor_names` order.
    motor_lower, motor_upper : ndarray, shape (n_motors,)
        Joint units (rad, rad, m); ``−inf`` / ``+inf`` where unlimited.
    """

    min_remaining_tendon_length_m: float
    tension_min_N: float
    tension_max_N: float
    motor_names: tuple[str, ...]
    motor_lower: FloatArray
    motor_upper: FloatArray

    @classmethod
    def from_config(
        cls,
        config: WristConfig,
        motor_names: Sequence[str],
        motor_limits: Mapping[str, tuple[float, float]] | None = None,
    ) -> Limits:
        """Tendon limits from ``config.limits``; motor limits [rad, rad, m] by name.

        Raises
        ------
        ValueError
            A motor name that is not in ``motor_names``, or a range with lower > upper
            or NaN bounds.
        """
        names = tuple(motor_names)
        lo = np.full(len(names), -np.inf)
        hi = np.full(len(names), np.inf)
        for name, bounds in (motor_limits or {}).items():
            if name not in names:
                raise ValueError(f"motor_limits names {name!r}; the motors are {list(names)}")
            a, b = (float(x) for x in bounds)
            if math.isnan(a) or math.isnan(b) or a > b:
                raise ValueError(f"motor_limits[{name!r}] must be (lower, upper), got {bounds}")
            i = names.index(name)
            lo[i], hi[i] = a, b
        lim = config.limits
        return cls(lim.min_remaining_tendon_length_m, lim.tension_min_N, lim.tension_max_N,
                   names, lo, hi)

    @cached_property
    def has_motor_limits(self) -> bool:
        """True when any motor coordinate is bounded."""
        return bool(np.any(np.isfinite(self.motor_lower) | np.isfinite(self.motor_upper)))

    def to_json(self) -> dict[str, Any]:
        """Limits as a JSON-able document (SI units; ``null`` for no bound)."""
        def bound(x: float) -> float | None:
            return float(x) if math.isfinite(x) else None
        return {
            "min_remaining_tendon_length_m": self.min_remaining_tendon_length_m,
            "tension_min_N": self.tension_min_N,
            "tension_max_N": self.tension_max_N,
            "motors": {n: [bound(a), bound(b)] for n, a, b in
                       zip(self.motor_names, self.motor_lower, self.motor_upper, strict=True)},
        }


@dataclass(frozen=True)
class Margins:
    """Signed distances to each limit at one state (≥ 0 inside).

    Attributes
    ----------
    remaining_length_m : float
        ``min(tendon lengths) − limit`` [m].
    tension_min_N : float
        ``min(tensions) − T_min`` [N].
    tension_max_N : float
        ``T_max − max(tensions)`` [N].
    stable : bool
    motor : ndarray, shape (n_motors,)
        Distance to the nearer motor bound [rad or m] (``inf`` when unlimited).
    contact_gap_m : float
        Smallest body-contact gap [m] (negative: a contact carries load; ``inf``
        without body shapes).
    """

    remaining_length_m: float
    tension_min_N: float
    tension_max_N: float
    stable: bool
    motor: FloatArray
    contact_gap_m: float = math.inf

    def scaled_min(self, motor_scale: FloatArray) -> float:
        """The smallest margin in units of 1 mm, 1 N and ``motor_scale`` (negative outside).

        Unstable states score −1.
        """
        g = min(self.remaining_length_m / _LENGTH_SCALE_M,
                min(self.contact_gap_m / _LENGTH_SCALE_M, 1e9),
                self.tension_min_N / _TENSION_SCALE_N,
                self.tension_max_N / _TENSION_SCALE_N)
        # Plain floats: the table build scores every state it solves.
        for m, s in zip(self.motor.tolist(), motor_scale.tolist(), strict=True):
            g = min(g, m / s)
        return min(g, -1.0) if not self.stable else g


def motor_margins(limits: Limits, motors: FloatArray) -> FloatArray:
    """Distance of each motor coordinate to its nearer bound (negative outside)."""
    return np.minimum(motors - limits.motor_lower, limits.motor_upper - motors)


def margins(eq: EquilibriumResult, motors: FloatArray, limits: Limits) -> Margins:
    """The :class:`Margins` of an equilibrium reached at ``motors``."""
    T = eq.tendon_tensions.tolist()  # plain floats: a handful of values
    gaps = eq.contact_gaps.tolist()
    return Margins(
        remaining_length_m=min(eq.tendon_lengths.tolist()) - limits.min_remaining_tendon_length_m,
        tension_min_N=min(T) - limits.tension_min_N,
        tension_max_N=limits.tension_max_N - max(T),
        stable=eq.stable,
        motor=motor_margins(limits, np.asarray(motors, dtype=float)),
        contact_gap_m=min(gaps) if gaps else math.inf,
    )


def motor_limits_from_motors_config(motors_config: Any) -> dict[str, tuple[float, float]]:
    """Joint-unit motor ranges ``{name: (lower, upper)}`` from a ``MotorsConfig``.

    Parameters
    ----------
    motors_config : wristctl.config.motors.MotorsConfig
        Validated ``motors.yaml`` (rad at the capstans, m of nut travel).
    """
    return {m.name: (float(m.position_min), float(m.position_max)) for m in motors_config.motors}


def load_motor_limits(path: str | Path | None = None) -> dict[str, tuple[float, float]]:
    """Motor ranges in joint units from ``motors.yaml`` (the built-in one when None).

    Raises
    ------
    ConfigError
        The file is invalid (the message names the file and the key).
    """
    from wristctl.config.motors import load_motors_config

    return motor_limits_from_motors_config(load_motors_config(path))
