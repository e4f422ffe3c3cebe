"""The actuation map: motor positions ↔ tendon rest lengths (pure, linear).

Joint-side motor coordinates (README *Conventions*): a capstan angle θ [rad] for each
capstan motor (M1, M2), then a nut travel d [m] for each screw motor (M3).  With the
capstan radius r and the pulley ratio p from ``transmission`` in ``wrist.yaml``::

    L0[shortened] = L0n − r·θ,   L0[lengthened] = L0n + r·θ     (per capstan)
    L0[t]        −= p·d            for every tendon the screw carries

and, with the per-motor ``corrections`` (gain ``g`` and zero offset ``o``, measured by
``wristctl calibrate``), ``L0 = L0n + A·diag(g)·(m − o)``: still affine, stored as
``L0 = neutral + matrix·m``.  Conversion to motor turns
(gear ratio, screw lead, sign, zero offset) belongs to the drive layer
(``motors.yaml``).
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.config.wrist import WristConfig

FloatArray = NDArray[np.float64]


class MotorKind(str, Enum):
    """What a motor drives (a ``str``: compares equal to its text)."""

    CAPSTAN = "capstan"
    """A capstan: the coordinate is its angle [rad]."""
    SCREW = "screw"
    """A lead screw: the coordinate is the nut travel [m]."""

    def __str__(self) -> str:
        return self.value

    def __format__(self, spec: str) -> str:
        return format(self.value, spec)


@dataclass(frozen=True, eq=False)
class ActuationMap:
    """``L0 = neutral + matrix @ motors`` for one mechanism.

    Attributes
    ----------
    motor_names : tuple of str
        Capstan motors in configuration order, then screw motors (``M1, M2, M3``).
    motor_kinds : tuple of MotorKind
        :attr:`MotorKind.CAPSTAN` (coordinate in rad) or :attr:`MotorKind.SCREW`
        (coordinate in m).
    tendon_names : tuple of str
        Tendons in configuration order (``q1..q4``).
    neutral : ndarray, shape (n_tendons,)
        Rest lengths at zero motor coordinates [m].
    matrix : ndarray, shape (n_tendons, n_motors)
        ∂L0/∂m: [m/rad] for capstans, [m/m] for screws.
    zero : ndarray, shape (n_motors,)
        The motor coordinates at which the tendons have their configured rest lengths
        (the calibrated zero offsets; zeros when uncalibrated) [rad, rad, m].
    """

    motor_names: tuple[str, ...]
    motor_kinds: tuple[MotorKind, ...]
    tendon_names: tuple[str, ...]
    neutral: FloatArray
    matrix: FloatArray
    zero: FloatArray

    @classmethod
    def from_config(cls, config: WristConfig) -> ActuationMap:
        """Build the map from the configuration's ``transmission`` section."""
        tr = config.transmission
        tendons = tuple(e.name for e in config.tendons)
        row = {name: i for i, name in enumerate(tendons)}
        names = (*tr.capstans, *tr.screw)
        kinds = (MotorKind.CAPSTAN,) * len(tr.capstans) + (MotorKind.SCREW,) * len(tr.screw)
        A = np.zeros((len(tendons), len(names)))
        for j, (shortened, lengthened) in enumerate(tr.capstans.values()):
            A[row[shortened], j] -= tr.capstan_radius_m
            A[row[lengthened], j] += tr.capstan_radius_m
        for j, carried in enumerate(tr.screw.values(), start=len(tr.capstans)):
            for t in carried:
                A[row[t], j] -= tr.pulley_ratio
        gains = np.array([tr.gains[m] for m in names])
        offsets = np.array([tr.zero_offsets[m] for m in names])
        matrix = A * gains
        neutral = np.array([e.rest_length_m for e in config.tendons]) - matrix @ offsets
        return cls(names, kinds, tendons, neutral, matrix, offsets)

    @property
    def n_motors(self) -> int:
        """Number of motors."""
        return len(self.motor_names)

    def rest_lengths_from_motors(self, motors: ArrayLike) -> FloatArray:
        """Tendon rest lengths [m] for joint-side motor coordinates.

        Parameters
        ----------
        motors : array_like, shape (n_motors,)
            ``(θ1 [rad], θ2 [rad], d3 [m])`` for the default mechanism.
        """
        m = np.asarray(motors, dtype=float)
        if m.shape != (self.n_motors,):
            raise ValueError(
                f"motor coordinates must have shape ({self.n_motors},) for "
                f"{self.motor_names}, got {m.shape}"
            )
        if not np.all(np.isfinite(m)):
            raise ValueError(f"motor coordinates must be finite, got {m.tolist()}")
        return self.neutral + self.matrix @ m

    def motors_from_rest_lengths(self, rest_lengths: ArrayLike) -> tuple[FloatArray, float]:
        """Least-squares motor coordinates for tendon rest lengths.

        Three motors span a 3-dimensional subspace of the four rest lengths, so an
        arbitrary set of rest lengths is reproduced only up to a residual.

        Parameters
        ----------
        rest_lengths : array_like, shape (n_tendons,)  [m]

        Returns
        -------
        motors : ndarray, shape (n_motors,)
            Joint-side coordinates [rad, rad, m].
        residual_m : float
            Largest rest-length difference the motors cannot produce [m]; 0 for rest
            lengths from :meth:`rest_lengths_from_motors`.
        """
        u = np.asarray(rest_lengths, dtype=float)
        if u.shape != self.neutral.shape:
            raise ValueError(
                f"rest lengths must have shape {self.neutral.shape} for "
                f"{self.tendon_names}, got {u.shape}"
            )
        if not np.all(np.isfinite(u)):
            raise ValueError(f"rest lengths must be finite, got {u.tolist()}")
        m, *_ = np.linalg.lstsq(self.matrix, u - self.neutral, rcond=None)
        residual = float(np.max(np.abs(self.neutral + self.matrix @ m - u)))
        return m, residual
