"""The simulated mechanism: joint motor coordinates → rest lengths → equilibrium.

:class:`WristPlant` holds the "true" wrist (its own :class:`~wristctl.statics.WristModel`,
which a ``--plant`` overlay may make differ from the controller's model).  It
re-solves the equilibrium, warm-started from the previous one, only when a tendon
rest length has moved more than ``threshold_m`` since the last solve, or when asked
to (a motion-capture sample is due), and counts its solves.

Load on the motors (README *Conventions* for the signs): by virtual work the effort
motor ``j`` must supply to hold the tendons is ``e_j = −Σ_t T_t · ∂L0_t/∂m_j``, which
for a capstan is ``r·(T_shortened − T_lengthened)`` [N·m at the capstan] and for the
screw ``pulley_ratio · Σ T_carried`` [N on the nut].
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.kinematics.actuation import ActuationMap
from wristctl.statics import EquilibriumResult, WristModel

FloatArray = NDArray[np.float64]


class WristPlant:
    """The wrist the virtual drives move.

    Parameters
    ----------
    model : WristModel
        The true mechanism.
    threshold_m : float
        Re-solve when any rest length moved more than this [m] since the last solve.
    forced_threshold_m : float
        With ``force`` (a pose sample is due), re-solve when a rest length moved more
        than this [m]; below it the change is numerical creep of a settled servo.
    min_interval_s : float
        Without ``force``, solve at most once per this interval [s] (needs ``t``).
    gravity : array_like, shape (3,), optional
        [m/s²], world frame; the model's default when None.

    Attributes
    ----------
    solves : int
        Equilibria computed so far (the neutral one at construction included).
    result : EquilibriumResult
        The latest equilibrium.
    """

    def __init__(self, model: WristModel, threshold_m: float = 1e-6,
                 gravity: ArrayLike | None = None, forced_threshold_m: float = 1e-9,
                 min_interval_s: float = 0.0) -> None:
        if not threshold_m >= 0.0:
            raise ValueError(f"threshold_m must be >= 0 m, got {threshold_m}")
        if not 0.0 <= forced_threshold_m <= threshold_m:
            raise ValueError(f"forced_threshold_m must be in [0, threshold_m], got "
                             f"{forced_threshold_m}")
        if not min_interval_s >= 0.0:
            raise ValueError(f"min_interval_s must be >= 0 s, got {min_interval_s}")
        self.forced_threshold_m = float(forced_threshold_m)
        self.min_interval_s = float(min_interval_s)
        self._last_solve_t = -np.inf
        self.model = model
        self.actuation = ActuationMap.from_config(model.config)
        self.threshold_m = float(threshold_m)
        self.gravity = None if gravity is None else np.asarray(gravity, dtype=float)
        self.solves = 0
        self._rest = self.actuation.neutral.copy()
        self._rest_list: list[float] = self._rest.tolist()  # (compared at every update)
        self.joint = np.zeros(self.actuation.n_motors)
        self.result: EquilibriumResult = self._solve(self._rest, None)

    @classmethod
    def from_config(cls, path: str | Path | None = None, overlays: tuple[str | Path, ...] = (),
                    threshold_m: float = 1e-6, forced_threshold_m: float = 1e-9) -> WristPlant:
        """Build from ``wrist.yaml`` (built-in when None) plus overlays (``--plant``)."""
        return cls(WristModel.from_config(path, overlays), threshold_m,
                   forced_threshold_m=forced_threshold_m)

    @property
    def motor_names(self) -> tuple[str, ...]:
        """Motor names in the order of :attr:`joint` (``M1, M2, M3``)."""
        return self.actuation.motor_names

    def _solve(self, rest: FloatArray, start: EquilibriumResult | None) -> EquilibriumResult:
        result = self.model.equilibrium(rest, gravity=self.gravity, start=start)
        self.solves += 1
        return result

    def update(self, joint: ArrayLike, *, force: bool = False, t: float | None = None) -> bool:
        """Move the motors to ``joint`` and re-solve if needed.

        Parameters
        ----------
        joint : array_like, shape (n_motors,)
            Joint-side coordinates ``(θ1 [rad], θ2 [rad], d3 [m])``.
        force : bool
            A pose sample is due: solve above ``forced_threshold_m``, whatever the
            interval since the last solve.
        t : float, optional
            Current time [s], for ``min_interval_s``; None ignores the interval.

        Returns
        -------
        bool
            True if the equilibrium was re-solved.

        Raises
        ------
        ValueError
            Rest lengths that are not positive.
        EquilibriumError
            The solver did not converge.
        """
        self.joint = np.asarray(joint, dtype=float).copy()
        if not force and t is not None and t - self._last_solve_t < self.min_interval_s:
            return False  # checked first: it costs nothing, the rest lengths do
        amap = self.actuation
        if self.joint.shape == (amap.n_motors,) and all(map(math.isfinite, self.joint.tolist())):
            # = amap.rest_lengths_from_motors(self.joint) for joints it accepts, without
            # its numpy checks (a numpy reduction costs more than the product)
            rest = amap.neutral + amap.matrix @ self.joint
        else:
            rest = amap.rest_lengths_from_motors(self.joint)  # raises its ValueError
        # = float(np.max(np.abs(rest - self._rest))) on four floats (rest is finite)
        moved = 0.0
        for a, b in zip(rest.tolist(), self._rest_list, strict=True):
            d = abs(a - b)
            if d > moved:
                moved = d
        if moved <= (self.forced_threshold_m if force else self.threshold_m) or moved == 0.0:
            return False
        self.result = self._solve(rest, self.result)
        self._rest = rest
        self._rest_list = rest.tolist()
        if t is not None:
            self._last_solve_t = t
        return True

    @property
    def rest_lengths(self) -> FloatArray:
        """Rest lengths [m] of the latest solve (q1..q4), as the drives set them."""
        return self._rest.copy()

    @property
    def paid_out_rest_lengths(self) -> FloatArray:
        """Rest lengths [m] of q1..q4 after the drives paid out: a tendon held at its
        tension cap (``max_tension_N``) is longer than :attr:`rest_lengths` by what its
        drive let go (:attr:`~wristctl.statics.model.EquilibriumResult.paid_out_rest_lengths`);
        equal to :attr:`rest_lengths` without caps."""
        return self.result.paid_out_rest_lengths

    @property
    def palm_position(self) -> FloatArray:
        """Palm frame origin [m], world frame."""
        return self.result.palm_position

    @property
    def palm_quaternion(self) -> FloatArray:
        """Palm orientation, unit ``(w, x, y, z)``, ``w ≥ 0``."""
        return self.result.palm_quaternion

    @property
    def tendon_tensions(self) -> FloatArray:
        """Tensions of q1..q4 [N]."""
        return self.result.tendon_tensions

    def joint_efforts(self) -> FloatArray:
        """Effort each motor supplies to hold the tendons, in motor order.

        Returns
        -------
        ndarray, shape (n_motors,)
            [N·m at the capstan] for capstans, [N on the nut] for the screw.
        """
        return -(self.actuation.matrix.T @ self.tendon_tensions)
