"""Identify the mechanism's parameters from dwells, with the statics in the loop.

For parameter values ``x`` the model predicts, for every dwell, the palm pose that
the measured motor positions produce (actuation map → rest lengths → equilibrium
under the recording's gravity and load).  The residual per dwell is the position
error [mm] and the orientation error (rotation vector of ``q_meas ⊗ q_model*``)
[deg], each times its weight; :func:`scipy.optimize.least_squares` minimises their
sum of squares over the free parameters, in coordinates scaled by each parameter's
typical size.  Equilibria are warm-started from the previous evaluation, so a
Jacobian column costs one warm solve per dwell.

Identifiability is decided twice:

* before the fit, geometrically: in priority order (see
  :mod:`wristctl.calibration.parameters`) a parameter whose Jacobian column lies
  within ``identifiability_threshold`` (the sine of the angle) of the span of the
  columns already accepted, or that the poses do not depend on at all, is held at its
  configured value and named together with the parameters it cannot be told apart
  from;
* after the fit, statistically: the covariance ``σ² (JᵀJ)⁻¹`` (σ² from the residual)
  gives each parameter's standard uncertainty; one known worse than
  ``max_relative_uncertainty`` of its scale is held and the fit repeated.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from wristctl.calibration.dwells import Dwells
from wristctl.calibration.parameters import Parameter, catalogue, overlay_for, select
from wristctl.config._schema import Where, merge_overlay
from wristctl.config.wrist import WristConfig, mounted, parse_wrist_config
from wristctl.errors import CalibrationDataError, CalibrationError, EquilibriumError
from wristctl.kinematics.actuation import ActuationMap
from wristctl.statics import EquilibriumResult, WristModel
from wristctl.statics.rotations import (
    quaternions_from_matrices,
    quaternions_multiply,
    rotation_vectors_from_quaternions,
)

FloatArray = NDArray[np.float64]
Progress = Callable[[str], None]

#: Finite-difference step in scaled coordinates (1e-5 of each parameter's scale).
_FD_STEP = 1e-5
#: A Jacobian column this much smaller than the largest is no dependence at all (the
#: finite-difference noise floor); a small but real effect is judged by its uncertainty.
_NO_EFFECT = 1e-7


@dataclass(frozen=True)
class FitOptions:
    """How the fit weighs and judges (``fit:`` in ``calibration.yaml``).

    Attributes
    ----------
    min_dwells : int
        Fewer dwells than this (over all recordings) is an error.
    orientation_weight_per_deg, position_weight_per_mm : float
        Residual weights: 1 deg of orientation error counts as much as
        ``position_weight / orientation_weight`` mm of position error.
    identifiability_threshold : float
        Sine of the angle below which a Jacobian column counts as lying in the span
        of the parameters accepted before it.
    max_relative_uncertainty : float
        A parameter whose standard uncertainty exceeds this times its scale is held.
    """

    min_dwells: int = 8
    orientation_weight_per_deg: float = 1.0
    position_weight_per_mm: float = 1.0
    identifiability_threshold: float = 0.01
    max_relative_uncertainty: float = 0.5


@dataclass
class ParameterEstimate:
    """One parameter's outcome (SI values; ``display`` converts for the report)."""

    name: str
    unit: str
    display: float
    nominal: float
    value: float
    std: float | None
    status: str  # "identified" or "held"
    reason: str = ""

    def to_json(self) -> dict[str, Any]:
        """SI values plus the report's unit conversion."""
        return {"name": self.name, "unit": self.unit, "display_factor": self.display,
                "nominal": self.nominal, "value": self.value, "std": self.std,
                "status": self.status, "reason": self.reason}


@dataclass
class Residuals:
    """Pose errors over all dwells: RMS and maximum, orientation [deg] and position [mm]."""

    orientation_rms_deg: float
    orientation_max_deg: float
    position_rms_mm: float
    position_max_mm: float

    @classmethod
    def of(cls, ori_deg: FloatArray, pos_mm: FloatArray) -> Residuals:
        """From per-dwell error vectors, shape (n, 3) each."""
        a = np.linalg.norm(ori_deg, axis=1)
        p = np.linalg.norm(pos_mm, axis=1)
        return cls(float(np.sqrt(np.mean(a * a))), float(a.max()),
                   float(np.sqrt(np.mean(p * p))), float(p.max()))


@dataclass
class FitResult:
    """What ``calibrate fit`` found."""

    parameters: list[ParameterEstimate]
    before: Residuals
    after: Residuals
    dwells: int
    recordings: list[str]
    evaluations: int
    wall_s: float
    overlay: dict[str, Any] = field(default_factory=dict)

    @property
    def identified(self) -> list[ParameterEstimate]:
        """The parameters the data determined."""
        return [p for p in self.parameters if p.status == "identified"]

    @property
    def unidentifiable(self) -> list[ParameterEstimate]:
        """The parameters held at their configured value, with the reason."""
        return [p for p in self.parameters if p.status == "held"]

    def value(self, name: str) -> float:
        """The estimate of parameter ``name`` [SI]."""
        for p in self.parameters:
            if p.name == name:
                return p.value
        raise KeyError(f"no parameter {name!r}; have {[p.name for p in self.parameters]}")

    def to_json(self) -> dict[str, Any]:
        """JSON-ready report (SI units)."""
        return {
            "dwells": self.dwells, "recordings": self.recordings,
            "residual_before": vars(self.before), "residual_after": vars(self.after),
            "parameters": [p.to_json() for p in self.parameters],
            "evaluations": self.evaluations, "wall_s": self.wall_s,
            "overlay": self.overlay,
        }

    def table(self) -> str:
        """The report as text: residuals, then one line per parameter."""
        b, a = self.before, self.after
        lines = [
            f"{self.dwells} dwells from {len(self.recordings)} recording(s); "
            f"{self.evaluations} model evaluations in {self.wall_s:.1f} s",
            "residual          before        after",
            f"orientation rms   {b.orientation_rms_deg:9.4f} deg {a.orientation_rms_deg:9.4f} deg",
            f"orientation max   {b.orientation_max_deg:9.4f} deg {a.orientation_max_deg:9.4f} deg",
            f"position rms      {b.position_rms_mm:9.4f} mm  {a.position_rms_mm:9.4f} mm",
            f"position max      {b.position_max_mm:9.4f} mm  {a.position_max_mm:9.4f} mm",
            "",
            f"{'parameter':<20s} {'configured':>12s} {'fitted':>12s} {'± (1 σ)':>10s}  unit",
        ]
        for p in self.parameters:
            d = p.display
            if p.status == "identified":
                std = "" if p.std is None else f"{p.std * d:10.4g}"
                lines.append(f"{p.name:<20s} {p.nominal * d:12.6g} {p.value * d:12.6g} "
                             f"{std:>10s}  {p.unit}")
            else:
                lines.append(f"{p.name:<20s} {p.nominal * d:12.6g} {'held':>12s} "
                             f"{'':>10s}  {p.unit}  ({p.reason})")
        if self.unidentifiable:
            lines.append("held parameters keep their configured values; where those are "
                         "wrong, the identified ones absorb the error (a denser sweep, or "
                         "measuring them directly, helps)")
        return "\n".join(lines)


# ---------------------------------------------------------------------------- model
class _BufferStart:
    """A warm start for ``model.equilibrium`` from one row of the kernel's batch
    buffers (what the model reads of an :class:`EquilibriumResult` start)."""

    def __init__(self, kern: Any, row: FloatArray, has_hint: bool) -> None:
        from wristctl.statics.backend import KernelEvaluation, _view
        from wristctl.statics.solver import Solution

        v = kern._views
        row = np.ascontiguousarray(row)
        self.positions = _view(row, v["positions"])
        self.rotations = _view(row, v["rotations"])
        ev = KernelEvaluation(kern.geometry, 0.0, row, v, False)
        self._sol = Solution(self.positions, self.rotations, ev, 0, 0.0, 0.0,
                             _view(row, v["last_hessian"]) if has_hint else None)


def _conjugate(q: FloatArray) -> FloatArray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


class PoseModel:
    """Predicted dwell poses as a function of the parameter values.

    Each dwell's equilibrium starts from its solution of the previous evaluation
    (warm), and on the compiled statics kernel all dwells of a recording are solved in
    one kernel call (:meth:`~wristctl.statics.backend.KernelSolver.solve_many`);
    :meth:`_predict_dwells` is the same prediction one ``model.equilibrium`` per dwell
    (the numpy path; ``tests/test_kernel.py`` holds the two to 1e-12).

    Parameters
    ----------
    base : WristConfig
        The configuration the parameters modify.
    parameters : sequence of Parameter
        The parameters ``x`` holds, in order.
    recordings : sequence of Dwells
    options : FitOptions
    """

    def __init__(self, base: WristConfig, parameters: Sequence[Parameter],
                 recordings: Sequence[Dwells], options: FitOptions) -> None:
        self.base = base
        self.parameters = list(parameters)
        self.recordings = list(recordings)
        self.options = options
        self.evaluations = 0
        self._warm: list[list[EquilibriumResult | None]] = [[None] * len(r)
                                                            for r in self.recordings]
        # Per recording, the kernel's result buffers of the previous evaluation and
        # whether each holds a Hessian hint (the next batch's starts).
        self._batch: list[tuple[FloatArray, NDArray[np.bool_]] | None] = [
            None] * len(self.recordings)
        self.measured_position = np.concatenate([r.position_m for r in self.recordings])
        self.measured_quaternion = np.concatenate([r.quaternion_wxyz
                                                   for r in self.recordings])

    def config(self, values: FloatArray) -> WristConfig:
        """The configuration with the parameters set to ``values`` [SI]."""
        overlay = overlay_for(self.parameters, values)
        data = merge_overlay(self.base.raw, overlay, Where("calibration parameters"))
        return parse_wrist_config(data, Where(f"{self.base.source} + fitted parameters"))

    def predict(self, values: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Palm positions [m], shape (n, 3), and quaternions, shape (n, 4), per dwell."""
        self.evaluations += 1
        config = self.config(values)
        amap = ActuationMap.from_config(config)
        positions, quats = [], []
        models: dict[Any, WristModel] = {}
        for k, rec in enumerate(self.recordings):
            model = models.get(rec.load)
            if model is None:
                model = models[rec.load] = WristModel(
                    mounted(config, load=rec.load, label="recording load"))
            if model._kernel is None:
                pos, quat = self._predict_dwells(k, rec, model, amap, values)
            else:
                pos, quat = self._predict_batch(k, rec, model, amap, values)
            positions.append(pos)
            quats.append(quat)
        return np.concatenate(positions), np.concatenate(quats)

    def _solve_one(self, model: WristModel, rest: FloatArray, rec: Dwells, i: int,
                   m: FloatArray, values: FloatArray, start: Any) -> EquilibriumResult:
        try:
            return model.equilibrium(rest, rec.gravity_m_s2, start=start)
        except (EquilibriumError, ValueError) as exc:
            raise CalibrationError(
                f"the statics has no equilibrium for dwell {i} of {rec.source} "
                f"(motors {np.round(m, 6).tolist()}) with parameters "
                f"{self.describe(values)}: {exc}"
            ) from exc

    def _predict_dwells(self, k: int, rec: Dwells, model: WristModel, amap: ActuationMap,
                        values: FloatArray) -> tuple[FloatArray, FloatArray]:
        """One recording's palm poses, one warm-started ``model.equilibrium`` a dwell."""
        positions, quats = [], []
        for i, m in enumerate(rec.motors):
            rest = amap.rest_lengths_from_motors(m)
            eq = self._solve_one(model, rest, rec, i, m, values, self._warm[k][i])
            self._warm[k][i] = eq
            positions.append(eq.palm_position)
            quats.append(eq.palm_quaternion)
        return np.array(positions).reshape(-1, 3), np.array(quats).reshape(-1, 4)

    def _predict_batch(self, k: int, rec: Dwells, model: WristModel, amap: ActuationMap,
                       values: FloatArray) -> tuple[FloatArray, FloatArray]:
        """One recording's palm poses, all dwells in one compiled call."""
        kern = model._kernel
        assert kern is not None
        geom = model.geometry
        motors = np.asarray(rec.motors, dtype=float).reshape(-1, amap.n_motors)
        n = motors.shape[0]
        if np.isfinite(motors).all():
            tendon_rest = amap.neutral + motors @ amap.matrix.T  # all dwells at once
        else:  # the per-dwell call says which dwell is not finite
            tendon_rest = np.array([amap.rest_lengths_from_motors(m) for m in motors])
        rest = np.repeat(geom.rest_length[None, :], n, axis=0)
        rest[:, geom.tendons] = tendon_rest
        g = np.array(rec.gravity_m_s2, dtype=float).reshape(3)
        warm = self._batch[k]
        if warm is None or warm[0].shape[0] != n:
            starts = np.repeat(model._assembly_start[None, :], n, axis=0)
            hint = np.zeros(n, dtype=np.bool_)
            cold = True
        else:
            starts, hint = warm
            cold = False
        status, _, has_hint, bufs = kern.solve_many(
            rest, g, starts, hint, model.options, escape_saddles=cold)
        bad = np.flatnonzero((status != 0) | (tendon_rest < 0.0).any(axis=1))
        for i in bad.tolist():
            # The per-dwell path's exact semantics (continuation, messages) for the
            # few that fail here.
            start = None if cold else _BufferStart(kern, starts[i], bool(hint[i]))
            eq = self._solve_one(model, tendon_rest[i], rec, i, motors[i], values, start)
            row, h = kern.start_of(eq._sol)
            bufs[i] = 0.0
            bufs[i, :row.shape[0]] = row[:bufs.shape[1]]
            has_hint[i] = h
        self._batch[k] = (bufs, has_hint)
        p = geom.palm
        pos = kern.view(bufs, "positions")[:, p]
        quat = quaternions_from_matrices(kern.view(bufs, "rotations")[:, p])
        return pos, quat

    def errors(self, values: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Per-dwell (orientation error [deg], position error [mm]), each (n, 3)."""
        pos, quat = self.predict(values)
        dq = quaternions_multiply(self.measured_quaternion, _conjugate(quat))
        angle_deg = np.degrees(rotation_vectors_from_quaternions(dq))
        return angle_deg, (self.measured_position - pos) * 1e3

    def residual(self, values: FloatArray) -> FloatArray:
        """The weighted residual vector, shape (6 n,)."""
        ori, pos = self.errors(values)
        o = self.options
        return np.concatenate([(ori * o.orientation_weight_per_deg).ravel(),
                               (pos * o.position_weight_per_mm).ravel()])

    def describe(self, values: FloatArray) -> str:
        """``name = value unit`` for every parameter (display units)."""
        return ", ".join(f"{p.name} = {v * p.display:.6g} {p.unit}".rstrip()
                         for p, v in zip(self.parameters, values, strict=True))


# ------------------------------------------------------------------- identifiability
def jacobian(fun: Callable[[FloatArray], FloatArray], z: FloatArray,
             r0: FloatArray | None = None, upper: FloatArray | None = None,
             step: float = _FD_STEP) -> FloatArray:
    """Forward-difference Jacobian of ``fun`` at ``z`` (scaled coordinates).

    The step is absolute in scaled coordinates: a step relative to ``z`` (scipy's)
    vanishes for parameters at zero (the zero offsets) and drowns their columns in the
    solver's 1e-9 noise.  ``r0`` is ``fun(z)`` when already known; a coordinate that
    would step past ``upper`` steps backwards.
    """
    r0 = fun(z) if r0 is None else r0
    cols = []
    for j in range(len(z)):
        e = np.zeros_like(z)
        e[j] = -step if upper is not None and z[j] + step > upper[j] else step
        cols.append((fun(z + e) - r0) / e[j])
    return np.column_stack(cols)


def screen(J: FloatArray, names: Sequence[str], threshold: float
           ) -> tuple[list[int], dict[int, str]]:
    """Greedy identifiability in priority order.

    Parameters
    ----------
    J : ndarray, shape (m, n)
        Jacobian in scaled coordinates, columns in priority order.
    names : sequence of str
        The columns' parameter names.
    threshold : float
        Sine of the angle between a column and the span of the accepted ones below
        which it is rejected.

    Returns
    -------
    accepted : list of int
        Column indices kept free.
    rejected : dict of int to str
        Held columns and why.
    """
    norms = np.linalg.norm(J, axis=0)
    top = float(norms.max()) if norms.size else 0.0
    accepted: list[int] = []
    rejected: dict[int, str] = {}
    basis = np.zeros((J.shape[0], 0))
    for j in range(J.shape[1]):
        c = J[:, j]
        if top == 0.0 or norms[j] <= _NO_EFFECT * top:
            rejected[j] = "the recorded poses do not depend on it"
            continue
        u = c / norms[j]
        rest = u - basis @ (basis.T @ u)
        sine = float(np.linalg.norm(rest))
        if sine < threshold:
            coef, *_ = np.linalg.lstsq(J[:, accepted], c, rcond=None)
            weights = np.abs(coef) * norms[accepted]
            order = np.argsort(weights)[::-1]
            partners = [names[accepted[i]] for i in order[:3]
                        if weights[i] > 0.1 * weights[order[0]]]
            rejected[j] = ("its effect on the poses is a combination of "
                           f"{', '.join(partners) or 'the parameters fitted before it'}")
            continue
        accepted.append(j)
        basis = np.column_stack([basis, rest / sine])
    return accepted, rejected


# ------------------------------------------------------------------------------ fit
def fit(
    recordings: Sequence[Dwells],
    base: WristConfig,
    *,
    options: FitOptions | None = None,
    names: Sequence[str] | None = None,
    node_offsets: bool = False,
    progress: Progress | None = None,
    base_overlay: dict[str, Any] | None = None,
) -> FitResult:
    """Identify the parameters that explain the recorded dwells.

    Parameters
    ----------
    recordings : sequence of Dwells
        From :func:`wristctl.calibration.dwells.extract_dwells`.
    base : WristConfig
        The configuration to start from (``wrist.yaml`` plus any calibration given).
    options : FitOptions, optional
    names : sequence of str, optional
        Fit only these parameters (default: every parameter of the catalogue).
    node_offsets : bool
        Also fit the palm tendon nodes' x–y offsets.
    progress : callable, optional
        ``progress(text)`` as the fit advances.
    base_overlay : dict, optional
        The calibration overlay ``base`` was built with; the result's overlay
        contains it, updated by the fit, so that one file holds the calibration.

    Returns
    -------
    FitResult

    Raises
    ------
    CalibrationError
        Too few dwells, or no equilibrium for the data.
    """
    opts = options or FitOptions()
    say = progress or (lambda _text: None)
    started = time.perf_counter()
    n_dwells = sum(len(r) for r in recordings)
    if n_dwells < opts.min_dwells:
        raise CalibrationDataError(
            f"{n_dwells} dwell(s) in {[r.source for r in recordings]}; the fit needs at "
            f"least {opts.min_dwells} (record more with `wristctl calibrate sweep`)"
        )
    params = select(catalogue(base, node_offsets=node_offsets), names)
    x0 = np.array([p.nominal for p in params])
    scale = np.array([p.scale for p in params])
    model = PoseModel(base, params, recordings, opts)

    def x_of(z: FloatArray, free: list[int]) -> FloatArray:
        x = x0.copy()
        x[free] += z * scale[free]
        return x

    before = Residuals.of(*model.errors(x0))
    say(f"before: orientation rms {before.orientation_rms_deg:.4f} deg, position rms "
        f"{before.position_rms_mm:.4f} mm over {n_dwells} dwells")
    all_idx = list(range(len(params)))
    J0 = jacobian(lambda z: model.residual(x_of(z, all_idx)), np.zeros(len(params)))
    free, rejected = screen(J0, [p.name for p in params], opts.identifiability_threshold)
    for j, why in rejected.items():
        say(f"{params[j].name}: not identifiable from these data ({why}); held")
    x = x0.copy()
    std = np.full(len(params), np.nan)
    while True:
        x, std_free = _solve(model, x, scale, free, params, say)
        std[:] = np.nan
        std[free] = std_free
        relative = np.nan_to_num(std / scale, nan=np.inf)
        poor = [j for j in free if relative[j] > opts.max_relative_uncertainty]
        if not poor:
            break
        worst = max(poor, key=lambda j: relative[j])
        rejected[worst] = (f"uncertainty ±{std[worst] * params[worst].display:.3g} "
                           f"{params[worst].unit} exceeds "
                           f"{opts.max_relative_uncertainty:g} × its scale")
        say(f"{params[worst].name}: {rejected[worst]}; held, refitting")
        free = [j for j in free if j != worst]
        x[worst] = x0[worst]  # the others restart from where they were
    after = Residuals.of(*model.errors(x))
    estimates = []
    for j, p in enumerate(params):
        if j in free:
            estimates.append(ParameterEstimate(p.name, p.unit, p.display, p.nominal,
                                               float(x[j]), float(std[j]), "identified"))
        else:
            estimates.append(ParameterEstimate(p.name, p.unit, p.display, p.nominal,
                                               p.nominal, None, "held", rejected[j]))
    overlay = copy.deepcopy(base_overlay) if base_overlay else {}
    for j in free:
        params[j].write(overlay, float(x[j]))
    return FitResult(estimates, before, after, n_dwells, [r.source for r in recordings],
                     model.evaluations, time.perf_counter() - started, overlay)


def _solve(model: PoseModel, start: FloatArray, scale: FloatArray, free: list[int],
           params: list[Parameter], say: Progress) -> tuple[FloatArray, FloatArray]:
    """Least squares over the free parameters from ``start``; (x, their standard uncertainty)."""
    from scipy.optimize import least_squares  # heavy import, only when fitting

    lo = np.array([(params[j].lower - start[j]) / scale[j] for j in free])
    hi = np.array([(params[j].upper - start[j]) / scale[j] for j in free])
    z0 = np.clip(np.zeros(len(free)), lo, hi)
    best = [math.inf]

    def fun(z: FloatArray) -> FloatArray:
        x = start.copy()
        x[free] += z * scale[free]
        r = model.residual(x)
        cost = 0.5 * float(r @ r)
        if cost < 0.999 * best[0]:
            best[0] = cost
            say(f"evaluation {model.evaluations}: cost {cost:.6g}")
        return r

    last: dict[str, FloatArray] = {}

    def fun_cached(z: FloatArray) -> FloatArray:
        last["z"], last["r"] = z.copy(), fun(z)
        return last["r"]

    def jac(z: FloatArray) -> FloatArray:
        known = "z" in last and np.array_equal(last["z"], z)
        return jacobian(fun, z, last["r"] if known else None, hi)

    if not free:
        return start.copy(), np.zeros(0)
    res = least_squares(fun_cached, z0, jac=jac, bounds=(lo, hi), method="trf",
                        x_scale=1.0, xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=100)
    say(f"least squares: {res.nfev} evaluations, {res.njev} Jacobians, status {res.status}: "
        f"{res.message}")
    x = start.copy()
    x[free] += res.x * scale[free]
    m, n = res.fun.size, len(free)
    dof = max(m - n, 1)
    sigma2 = 2.0 * res.cost / dof
    std = _uncertainty(np.asarray(res.jac), sigma2) * scale[free]
    at_bound = [params[j].name for j, a in zip(free, res.active_mask, strict=True) if a != 0]
    if at_bound:
        say(f"at a bound: {at_bound}")
    return x, std


def _uncertainty(J: FloatArray, sigma2: float) -> FloatArray:
    """Standard uncertainties ``sqrt(diag(σ² (JᵀJ)⁻¹))`` in J's coordinates.

    Through the SVD and without truncation: a direction the data barely constrain
    gives the parameters taking part in it a correspondingly huge uncertainty (a
    pseudo-inverse would report them as exactly known).
    """
    _, s, Vt = np.linalg.svd(J, full_matrices=False)
    s = np.maximum(s, 1e-150)  # 1/s² stays finite, so σ² = 0 gives 0, not NaN
    return np.sqrt((Vt.T ** 2) @ (1.0 / s ** 2) * sigma2)
