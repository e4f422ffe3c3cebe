"""Inverse kinematics: palm orientation + radial stiffness → motor positions (θ1, θ2, d3).

Three interchangeable methods behind one interface (:class:`InverseKinematics`):

``exact``
    Newton in motor space on the forward statics (:mod:`.exact`); tilt residual
    ≤ 1e-9 rad.
``table``
    The exact solution tabulated over the workspace, interpolated (:mod:`.table`);
    cached on disk per configuration.
``linear``
    The quaternion-joint closed form ``θ1 ∝ Qx, θ2 ∝ Qy`` with a fitted stiffness
    curve (:mod:`.linear`).

Every result of :meth:`InverseKinematics.solve` is checked on the forward statics at
the returned motor positions: remaining tendon length, tendon tension window,
stability and motor ranges (:mod:`.constraints`).  A violation raises
:class:`~wristctl.errors.UnreachableTarget` naming the constraint, with the nearest
reachable target in ``nearest`` (a dict: ``tilt_rad``, ``radial_stiffness_N_per_m``).

Units and conventions: README *Conventions*.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.errors import EquilibriumError, UnreachableTarget
from wristctl.kinematics.actuation import ActuationMap, MotorKind
from wristctl.kinematics.constraints import (
    Constraint,
    ConstraintName,
    Limits,
    Margins,
    margins,
    motor_range,
)
from wristctl.kinematics.exact import (
    ExactSolver,
    NoSolution,
    RangeSearch,
    State,
    StiffnessRange,
)
from wristctl.kinematics.linear import LinearMethod, fit_linear
from wristctl.kinematics.table import KinematicsTable, TableResolution
from wristctl.kinematics.targets import (
    DEFAULT_TWIST_TOLERANCE_RAD,
    OrientationTarget,
    StiffnessTarget,
    as_stiffness_target,
    orientation_from_quaternion,
    orientation_from_tilt,
)
from wristctl.kinematics.tilt_limit import bisect_tilt, largest_tilt
from wristctl.statics.model import EquilibriumResult, WristModel
from wristctl.statics.rotations import angle_between

FloatArray = NDArray[np.float64]

METHODS = ("exact", "table", "linear")
"""Names accepted by ``method=``."""

# Slack allowed when checking a result: numerical noise at a constraint boundary
# (a stiffness level of exactly 0 or 1 lands on it) is not a violation.
_TOL_LENGTH_M = 1e-9
_TOL_TENSION_N = 1e-7
_TOL_MOTOR = 1e-9


@dataclass(frozen=True)
class IKResult:
    """A checked inverse-kinematics solution (SI units, README *Conventions*).

    Attributes
    ----------
    method : str
    motor_names : tuple of str
    motors : ndarray, shape (3,)
        ``(θ1 [rad], θ2 [rad], d3 [m])`` joint side.
    rest_lengths_m, tendon_lengths_m, tensions_N : ndarray, shape (4,)
        Tendons q1..q4 at the equilibrium reached.
    quaternion : ndarray, shape (4,)
        Achieved palm orientation ``(w, x, y, z)``, ``w ≥ 0``.
    tilt_rad : ndarray, shape (2,)
        Achieved tilt ``(rx, ry)``.
    twist_rad : float
        Achieved twist about z (the mechanism's own; it has no twist freedom).
    radial_stiffness_N_per_m : float
        Achieved radial stiffness at the palm origin.
    target_quaternion : ndarray, shape (4,)
        What was asked for (after any twist projection).
    target_tilt_rad : ndarray, shape (2,)
    target_stiffness_N_per_m : float
        Requested radial stiffness (a level resolved over the reachable range).
    orientation_error_rad : float
        Angle between achieved and requested orientation (includes the twist).
    tilt_error_rad : float
        ``‖achieved tilt − target tilt‖``.
    stiffness_error : float
        ``achieved / target − 1``.
    dropped_twist_rad : float
        Twist removed by projection (0 if none).
    equilibrium : EquilibriumResult
        The forward statics at ``motors``.
    """

    method: str
    motor_names: tuple[str, ...]
    motors: FloatArray
    rest_lengths_m: FloatArray
    tendon_lengths_m: FloatArray
    tensions_N: FloatArray
    quaternion: FloatArray
    tilt_rad: FloatArray
    twist_rad: float
    radial_stiffness_N_per_m: float
    target_quaternion: FloatArray
    target_tilt_rad: FloatArray
    target_stiffness_N_per_m: float
    orientation_error_rad: float
    tilt_error_rad: float
    stiffness_error: float
    dropped_twist_rad: float
    equilibrium: EquilibriumResult = field(repr=False, compare=False)

    @property
    def orientation_error_deg(self) -> float:
        """:attr:`orientation_error_rad` in degrees."""
        return math.degrees(self.orientation_error_rad)

    @property
    def stiffness_error_pct(self) -> float:
        """:attr:`stiffness_error` in percent."""
        return 100.0 * self.stiffness_error

    def to_json(self) -> dict[str, Any]:
        """The ``wristctl ik --json`` document."""
        m = self.motors
        return {
            "method": self.method,
            "motors": {"m1_rad": float(m[0]), "m2_rad": float(m[1]), "m3_m": float(m[2])},
            "rest_lengths_m": self.rest_lengths_m.tolist(),
            "tendon_lengths_m": self.tendon_lengths_m.tolist(),
            "tensions_N": self.tensions_N.tolist(),
            "target": {
                "quaternion_wxyz": self.target_quaternion.tolist(),
                "tilt_rad": self.target_tilt_rad.tolist(),
                "radial_stiffness_N_per_m": self.target_stiffness_N_per_m,
                "dropped_twist_rad": self.dropped_twist_rad,
            },
            "achieved": {
                "quaternion_wxyz": self.quaternion.tolist(),
                "tilt_rad": self.tilt_rad.tolist(),
                "twist_rad": self.twist_rad,
                "radial_stiffness_N_per_m": self.radial_stiffness_N_per_m,
            },
            "orientation_error_deg": self.orientation_error_deg,
            "tilt_error_deg": math.degrees(self.tilt_error_rad),
            "stiffness_error_pct": self.stiffness_error_pct,
        }


class InverseKinematics:
    """Orientation + stiffness → motor positions for one wrist model.

    Parameters
    ----------
    model : WristModel
    motor_limits : mapping str -> (float, float), optional
        Joint-unit ranges ``{"M1": (lo, hi) [rad], "M2": …, "M3": (lo, hi) [m]}``;
        no motor limits when None (see
        :func:`~wristctl.kinematics.constraints.load_motor_limits` for
        ``motors.yaml``).
    gravity : array_like, shape (3,), optional
        [m/s²] world frame; the configuration's when None.
    table : KinematicsTable, optional
        A prebuilt table; otherwise loaded from (or built into) the cache on first use.
    table_resolution : TableResolution, optional
    cache_directory : str or Path, optional
        Table cache folder (``$WRISTCTL_CACHE_DIR`` or ``~/.cache/wristctl`` when None).
    table_tilt_limit_rad : float, optional
        Half-width of the table's tilt grid (found from the workspace when None).
    progress : bool
        Print table-building progress to stderr.
    twist_tolerance_rad : float
        Largest twist a quaternion target may carry without ``project_twist``.
    """

    def __init__(
        self,
        model: WristModel,
        *,
        motor_limits: Mapping[str, tuple[float, float]] | None = None,
        gravity: ArrayLike | None = None,
        table: KinematicsTable | None = None,
        table_resolution: TableResolution | None = None,
        cache_directory: str | Path | None = None,
        table_tilt_limit_rad: float | None = None,
        progress: bool = True,
        twist_tolerance_rad: float = DEFAULT_TWIST_TOLERANCE_RAD,
    ) -> None:
        self.model = model
        self.actuation = ActuationMap.from_config(model.config)
        if self.actuation.motor_kinds != (MotorKind.CAPSTAN, MotorKind.CAPSTAN, MotorKind.SCREW):
            raise ValueError(
                "the inverse kinematics expects motors (capstan, capstan, screw), got "
                f"{list(zip(self.actuation.motor_names, self.actuation.motor_kinds, strict=True))}"
            )
        self.limits = Limits.from_config(model.config, self.actuation.motor_names,
                                         motor_limits)
        self.gravity = model.default_gravity if gravity is None else np.asarray(
            gravity, dtype=float)
        self.exact = ExactSolver(model, self.actuation, self.limits, gravity=self.gravity)
        self.twist_tolerance_rad = twist_tolerance_rad
        self._table = table
        self._table_resolution = table_resolution
        self._cache_directory = cache_directory
        self._table_tilt_limit = table_tilt_limit_rad
        self._progress = progress
        self._linear: LinearMethod | None = None
        self._last_eq: EquilibriumResult | None = None

    # -- methods ------------------------------------------------------------------
    @property
    def table(self) -> KinematicsTable:
        """The :class:`KinematicsTable` (loaded or built on first use)."""
        if self._table is None:
            self._table = KinematicsTable.load_or_build(
                self.model, self.actuation, resolution=self._table_resolution,
                gravity=self.gravity, directory=self._cache_directory,
                tilt_limit_rad=self._table_tilt_limit, limits=self.limits,
                progress=self._progress,
            )
        return self._table

    @property
    def linear(self) -> LinearMethod:
        """The fitted :class:`LinearMethod` (fitted on first use, ~0.5 s)."""
        if self._linear is None:
            fit = fit_linear(self.exact)
            self._linear = LinearMethod(fit, self.exact.d3_window())
        return self._linear

    # -- targets ------------------------------------------------------------------
    def target(self, orientation: ArrayLike | OrientationTarget, *,
               project_twist: bool = False) -> OrientationTarget:
        """Parse an orientation: a quaternion ``(w, x, y, z)`` or a tilt ``(rx, ry)`` [rad].

        Raises
        ------
        ValueError
            Wrong shape; non-unit, zero or non-finite quaternion.
        TwistError
            Twist beyond tolerance without ``project_twist``.
        """
        if isinstance(orientation, OrientationTarget):
            return orientation
        a = np.asarray(orientation, dtype=float)
        if a.shape == (4,):
            return orientation_from_quaternion(
                a, twist_tolerance_rad=self.twist_tolerance_rad, project_twist=project_twist)
        if a.shape == (2,):
            return orientation_from_tilt(a)
        raise ValueError(
            "orientation must be a unit quaternion (w, x, y, z), shape (4,), or tilt "
            f"angles (rx, ry) [rad], shape (2,); got shape {a.shape}"
        )

    # -- fast path ------------------------------------------------------------------
    def motors(self, orientation: ArrayLike | OrientationTarget,
               stiffness: float | StiffnessTarget | None = None, *, level: float | None = None,
               method: str = "exact", project_twist: bool = False) -> tuple[FloatArray, float]:
        """Motor positions for a target, without the forward-statics check.

        ``exact`` checks its own equilibrium; ``table`` checks its interpolated
        margins and the motor ranges; ``linear`` checks the motor ranges only.  Use
        :meth:`solve` for a result checked on the statics.

        Returns
        -------
        motors : ndarray, shape (3,)
            ``(θ1 [rad], θ2 [rad], d3 [m])``.
        stiffness_N_per_m : float
            The requested radial stiffness (a level resolved) [N/m].
        """
        tgt = self.target(orientation, project_twist=project_twist)
        st = as_stiffness_target(stiffness, level)
        m, k, _ = self._motors(tgt, st, method)
        return m, k

    def _motors(self, tgt: OrientationTarget, st: StiffnessTarget, method: str
                ) -> tuple[FloatArray, float, State | None]:
        tilt = tgt.tilt
        if method == "exact":
            if st.radial_N_per_m is not None:
                k = st.radial_N_per_m
            else:
                rng = self.exact.stiffness_range(tilt)
                if rng.empty:
                    raise self._nearest_error(tilt, st, rng.binding_min)
                k = st.resolve(rng.k_min_N_per_m, rng.k_max_N_per_m)
            try:
                state = self.exact.solve(tilt, math.log(k))
            except NoSolution:
                raise self._nearest_error(tilt, st, None) from None
            bad = _violations(self.exact.margins(state), self.limits)
            if bad:
                raise self._nearest_error(tilt, st, bad[0])
            return state.motors.copy(), k, state
        if method == "table":
            m, k = self.table.motors(tilt, st, self.limits)
            return m, k, None
        if method == "linear":
            m, k = self.linear.motors(tilt, st)
            g = np.minimum(m - self.limits.motor_lower, self.limits.motor_upper - m)
            if np.any(g < -_TOL_MOTOR):
                raise self._nearest_error(
                    tilt, st, motor_range(self.limits.motor_names[int(np.argmin(g))]))
            return m, k, None
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")

    # -- checked solve --------------------------------------------------------------
    def solve(self, orientation: ArrayLike | OrientationTarget,
              stiffness: float | StiffnessTarget | None = None, *, level: float | None = None,
              method: str = "exact", project_twist: bool = False) -> IKResult:
        """Solve and check a target.

        Parameters
        ----------
        orientation : array_like or OrientationTarget
            Unit quaternion ``(w, x, y, z)``, shape (4,), or tilt ``(rx, ry)`` [rad],
            shape (2,).
        stiffness : float or StiffnessTarget, optional
            Radial stiffness at the palm origin [N/m].
        level : float, optional
            Instead of ``stiffness``: a level in [0, 1] over the reachable range at
            this orientation, geometric (``K_min^(1−L)·K_max^L``).
        method : {"exact", "table", "linear"}
        project_twist : bool
            Drop a quaternion's twist instead of rejecting it.

        Returns
        -------
        IKResult

        Raises
        ------
        ValueError
            Malformed orientation or stiffness; unknown method.
        TwistError
            The quaternion's twist exceeds the tolerance.
        UnreachableTarget
            A constraint is violated; ``constraint`` names it, ``nearest`` is the
            nearest reachable target.
        """
        tgt = self.target(orientation, project_twist=project_twist)
        st = as_stiffness_target(stiffness, level)
        m, k, state = self._motors(tgt, st, method)
        if state is not None:
            eq = state.eq
        else:
            try:
                eq = self.model.equilibrium(
                    self.actuation.rest_lengths_from_motors(m), gravity=self.gravity,
                    start=self._last_eq)
            except (EquilibriumError, ValueError):
                raise self._nearest_error(tgt.tilt, st, None) from None
            bad = _violations(margins(eq, m, self.limits), self.limits)
            if bad:
                raise self._nearest_error(tgt.tilt, st, bad[0])
        self._last_eq = eq
        tilt, twist = eq.palm_tilt_twist
        q = eq.palm_quaternion
        k_ach = eq.radial_stiffness
        return IKResult(
            method=method,
            motor_names=self.actuation.motor_names,
            motors=m,
            rest_lengths_m=eq.tendon_rest_lengths.copy(),
            tendon_lengths_m=eq.tendon_lengths.copy(),
            tensions_N=eq.tendon_tensions.copy(),
            quaternion=q,
            tilt_rad=np.asarray(tilt, dtype=float),
            twist_rad=float(twist),
            radial_stiffness_N_per_m=float(k_ach),
            target_quaternion=tgt.requested_quaternion,
            target_tilt_rad=tgt.tilt,
            target_stiffness_N_per_m=float(k),
            orientation_error_rad=angle_between(q, tgt.requested_quaternion),
            tilt_error_rad=float(np.linalg.norm(np.asarray(tilt) - tgt.tilt)),
            stiffness_error=float(k_ach / k - 1.0),
            dropped_twist_rad=tgt.dropped_twist_rad,
            equilibrium=eq,
        )

    # -- workspace ------------------------------------------------------------------
    def stiffness_range(self, orientation: ArrayLike | OrientationTarget, *,
                        method: str = "exact", project_twist: bool = False) -> StiffnessRange:
        """Radial stiffness reachable at an orientation with every constraint holding.

        ``method`` ``"exact"`` (default) or ``"table"``.
        """
        tilt = self.target(orientation, project_twist=project_twist).tilt
        if method == "exact":
            return self.exact.stiffness_range(tilt)
        if method == "table":
            r = self.table.stiffness_range(tilt, self.limits)
            if r is None:
                reason = self.table.last_reason
                return StiffnessRange(math.nan, math.nan, math.nan, math.nan, reason, reason)
            return StiffnessRange(r[0], r[1], math.nan, math.nan, r[2], r[3])
        raise ValueError(f"stiffness_range method must be 'exact' or 'table', got {method!r}")

    def max_tilt(self, direction_rad: float, stiffness: float | StiffnessTarget | None = None,
                 *, level: float | None = None, method: str = "exact",
                 limit_rad: float = math.radians(90.0), iterations: int = 12) -> float:
        """Largest tilt [rad] along azimuth ``direction_rad`` reachable at a stiffness.

        The tilt is ``s·(cos a, sin a)``; the largest ``s`` on the grid of a bisection
        on ``[0, limit_rad]`` (``iterations`` halvings, resolution
        ``limit_rad / 2**iterations``) where the stiffness range holds the stiffness,
        assuming the reachable tilts along a ray form an interval from zero.  Returns
        NaN when the stiffness is not reachable even at zero tilt.

        With ``method="exact"`` and a stiffness in N/m, the bisection's probes are
        answered by the margin of the exact inverse along the ray and only the two it
        ends between by the stiffness range (:mod:`.tilt_limit`): the same answer
        with two range searches instead of ``iterations + 2``.
        """
        st = as_stiffness_target(stiffness, level)
        u = np.array([math.cos(direction_rad), math.sin(direction_rad)])

        def ok(s: float) -> bool:
            r = self.stiffness_range(s * u, method=method)
            return (not r.empty) and r.contains(st.resolve(r.k_min_N_per_m, r.k_max_N_per_m),
                                                1e-12)

        if method == "exact" and st.radial_N_per_m is not None:
            k = st.radial_N_per_m
            step = limit_rad / 2.0**iterations
            last: list[tuple[float, RangeSearch]] = []

            def in_range(s: float) -> bool:
                # A probe one grid step from the last one starts its screw samples
                # from that search's (the table build's continuation, with its check
                # that both follow the same branch).
                warm = last[0][1] if last and abs(s - last[0][0]) <= 1.5 * step else None
                found = self.exact.search_range(s * u, warm=warm)
                last[:] = [(s, found)]
                return found.range.contains(k, 1e-12)

            return largest_tilt(self.exact, direction_rad, k, in_range, limit_rad,
                                iterations)
        return bisect_tilt(ok, limit_rad, iterations)

    # -- errors ---------------------------------------------------------------------
    def _nearest_error(self, tilt: FloatArray, st: StiffnessTarget,
                       constraint: ConstraintName | None) -> UnreachableTarget:
        """An :class:`UnreachableTarget` with the nearest reachable target (exact)."""
        rng = self.exact.stiffness_range(tilt)
        if not rng.empty:
            k = st.resolve(rng.k_min_N_per_m, rng.k_max_N_per_m)
            low = k < rng.k_min_N_per_m
            near_k = min(max(k, rng.k_min_N_per_m), rng.k_max_N_per_m)
            name = constraint or (rng.binding_min if low else rng.binding_max)
            return UnreachableTarget(
                name,
                f"radial stiffness {k:.6g} N/m at tilt {np.degrees(tilt).round(4).tolist()} "
                f"deg; reachable there: [{rng.k_min_N_per_m:.6g}, {rng.k_max_N_per_m:.6g}] "
                f"N/m (bounded by {rng.binding_min} / {rng.binding_max}); nearest "
                f"reachable: {near_k:.6g} N/m",
                {"tilt_rad": tilt.tolist(), "radial_stiffness_N_per_m": near_k},
            )
        zero = self.exact.stiffness_range(np.zeros(2))
        if zero.empty:
            return UnreachableTarget(constraint or zero.binding_min,
                                     "no state satisfies every constraint, even at zero tilt",
                                     None)
        k0 = st.resolve(zero.k_min_N_per_m, zero.k_max_N_per_m)
        k0 = min(max(k0, zero.k_min_N_per_m), zero.k_max_N_per_m)
        lo, hi = 0.0, 1.0
        for _ in range(14):
            s = 0.5 * (lo + hi)
            r = self.exact.stiffness_range(s * tilt)
            if not r.empty and r.contains(k0, 1e-12):
                lo = s
            else:
                hi = s
        near = lo * tilt
        return UnreachableTarget(
            constraint or rng.binding_min,
            f"tilt {np.degrees(tilt).round(4).tolist()} deg is not reachable at any "
            f"stiffness ({rng.binding_min}); nearest reachable along the same direction "
            f"at {k0:.6g} N/m: {np.degrees(near).round(4).tolist()} deg",
            {"tilt_rad": near.tolist(), "radial_stiffness_N_per_m": k0},
        )


def _violations(mg: Margins, limits: Limits) -> list[ConstraintName]:
    """Violated constraints, with the numerical slack of a boundary allowed."""
    out: list[ConstraintName] = []
    if not mg.stable:
        out.append(Constraint.STABILITY)
    if mg.contact_gap_m < -_TOL_LENGTH_M:
        out.append(Constraint.CONTACT)
    if mg.remaining_length_m < -_TOL_LENGTH_M:
        out.append(Constraint.REMAINING_LENGTH)
    if mg.tension_min_N < -_TOL_TENSION_N:
        out.append(Constraint.TENSION_MIN)
    if mg.tension_max_N < -_TOL_TENSION_N:
        out.append(Constraint.TENSION_MAX)
    out.extend(motor_range(n)
               for n, g in zip(limits.motor_names, mg.motor, strict=True) if g < -_TOL_MOTOR)
    return out
