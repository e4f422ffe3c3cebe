"""Identify the mechanism's parameters from dwells, with the statics in the loop.

For parameter values ``x`` the model predicts, for every dwell, the palm pose that
the measured motor positions produce (actuation map → rest lengths → equilibrium
under the recording's gravity and load).  The residual per dwell is the position
error [mm] and the orientation error (rotation vector of ``q_meas ⊗ q_model*``)
[deg], each times its weight; :func:`scipy.optimize.least_squares` minimises their
sum of squares over the free parameters, in coordinates scaled by each parameter's
typical size.  Equilibria are warm-started from the previous evaluation.  The
Jacobian costs no solve: at each dwell's equilibrium ``dx*/dp = −H⁻¹ ∂g/∂p``
(implicit function theorem; :meth:`PoseModel.jacobian`).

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

What the fitted model still gets wrong about the tilt is then fitted as a smooth
correction (:mod:`wristctl.calibration.correction`), written into the overlay's
``tilt_correction:`` section unless ``tilt_correction`` is off.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from wristctl.calibration.correction import CorrectionFit, fit_tilt_correction, sweep_residuals
from wristctl.calibration.dwells import Dwells
from wristctl.calibration.identifiability import screen, standard_uncertainties
from wristctl.calibration.parameters import Parameter, catalogue, select
from wristctl.calibration.pose_model import PoseModel
from wristctl.config.tilt_correction import SECTION
from wristctl.config.wrist import WristConfig
from wristctl.errors import CalibrationDataError, CalibrationError

if TYPE_CHECKING:
    from wristctl.calibration.settings import CalibrationSettings

FloatArray = NDArray[np.float64]
Progress = Callable[[str], None]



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
    tilt_correction : bool
        Also fit the residual tilt correction (:mod:`wristctl.calibration.correction`).
    """

    min_dwells: int = 8
    orientation_weight_per_deg: float = 1.0
    position_weight_per_mm: float = 1.0
    identifiability_threshold: float = 0.01
    max_relative_uncertainty: float = 0.5
    tilt_correction: bool = True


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
    correction: CorrectionFit | None = None
    """The residual tilt correction's fit (None: not fitted, see ``correction_note``)."""
    correction_note: str = ""
    """Why no correction was fitted, or which dwells it left out."""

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
            "overlay": self.overlay, "tilt_correction": self._correction_json(),
        }

    def _correction_json(self) -> dict[str, Any]:
        c = self.correction
        out: dict[str, Any] = {"fitted": c is not None, "note": self.correction_note}
        if c is not None:
            best = c.correction
            out.update(residual_rms_rad=c.residual_rms_rad, largest_rad=c.largest_rad,
                       section=None if best is None else best.to_yaml())
        return out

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
        if self.correction is not None:
            lines.append(self.correction.describe())
        if self.correction_note:
            lines.append(self.correction_note)
        return "\n".join(lines)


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

    before = Residuals.of(*model.errors(x0))
    say(f"before: orientation rms {before.orientation_rms_deg:.4f} deg, position rms "
        f"{before.position_rms_mm:.4f} mm over {n_dwells} dwells")
    J0 = model.jacobian(x0, range(len(params)), scale)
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
    overlay.pop(SECTION, None)  # a base calibration's correction belongs to its own fit
    correction, note = (_correction(model.config(x), recordings) if opts.tilt_correction
                        else (None, "tilt correction: off (fit.tilt_correction)"))
    if correction is not None:
        say(correction.describe())
        if correction.correction is not None:
            overlay[SECTION] = correction.correction.to_yaml()
    return FitResult(estimates, before, after, n_dwells, [r.source for r in recordings],
                     model.evaluations, time.perf_counter() - started, overlay,
                     correction, note)


def _correction(config: WristConfig, recordings: Sequence[Dwells]
                ) -> tuple[CorrectionFit | None, str]:
    """The residual tilt correction of the fitted model, and a note on what it left out
    (or why there is none)."""
    tilt, k, r, left_out = sweep_residuals(config, recordings)
    note = (f"tilt correction: {left_out} dwell(s) of recordings with another mount or a "
            "hung load left out") if left_out else ""
    if tilt.shape[0] < 2 or not (np.ptp(tilt, axis=0) > 0.0).all():
        return None, (f"tilt correction: none ({tilt.shape[0]} dwell(s) mounted as the "
                      "configuration, not spanning both tilt axes)")
    return fit_tilt_correction(tilt, k, r), note


def _solve(model: PoseModel, start: FloatArray, scale: FloatArray, free: list[int],
           params: list[Parameter], say: Progress) -> tuple[FloatArray, FloatArray]:
    """Least squares over the free parameters from ``start``; (x, their standard uncertainty)."""
    from scipy.optimize import least_squares  # heavy import, only when fitting

    lo = np.array([(params[j].lower - start[j]) / scale[j] for j in free])
    hi = np.array([(params[j].upper - start[j]) / scale[j] for j in free])
    z0 = np.clip(np.zeros(len(free)), lo, hi)
    best = [math.inf]
    size = [0]
    infeasible = [0]

    def fun(z: FloatArray) -> FloatArray:
        x = start.copy()
        x[free] += z * scale[free]
        try:
            r = model.residual(x)
        except CalibrationError as exc:
            if not size[0]:
                raise  # the start itself has no equilibrium: nothing to fit from
            # A trial point without an equilibrium for some dwell: a non-finite
            # residual is a rejected step to TRF, which shrinks its trust region.
            infeasible[0] += 1
            say(f"evaluation {model.evaluations}: a trial point without an equilibrium, "
                f"rejected ({str(exc)[:60]}…)")
            return np.full(size[0], np.nan)
        size[0] = r.size
        cost = 0.5 * float(r @ r)
        if cost < 0.999 * best[0]:
            best[0] = cost
            say(f"evaluation {model.evaluations}: cost {cost:.6g}")
        return r

    upper = np.array([p.upper for p in params])

    def jac(z: FloatArray) -> FloatArray:
        x = start.copy()
        x[free] += z * scale[free]  # as fun: the last evaluation's values, bit for bit
        return model.jacobian(x, free, scale, upper)

    if not free:
        return start.copy(), np.zeros(0)
    res = least_squares(fun, z0, jac=jac, bounds=(lo, hi), method="trf",
                        x_scale=1.0, xtol=1e-10, ftol=1e-10, gtol=1e-10, max_nfev=100)
    say(f"least squares: {res.nfev} evaluations ({infeasible[0]} without an equilibrium, "
        f"rejected), {res.njev} Jacobians, status {res.status}: {res.message}")
    x = start.copy()
    x[free] += res.x * scale[free]
    m, n = res.fun.size, len(free)
    dof = max(m - n, 1)
    sigma2 = 2.0 * res.cost / dof
    std = standard_uncertainties(np.asarray(res.jac), sigma2) * scale[free]
    at_bound = [params[j].name for j, a in zip(free, res.active_mask, strict=True) if a != 0]
    if at_bound:
        say(f"at a bound: {at_bound}")
    return x, std


def fit_recordings(
    recordings: Sequence[str | Path],
    *,
    mocap: Sequence[str | Path] = (),
    calibration: Sequence[str | Path] = (),
    settings: CalibrationSettings | None = None,
    names: Sequence[str] | None = None,
    node_offsets: bool = False,
    progress: Progress | None = None,
) -> FitResult:
    """The whole fit of ``calibrate fit``: dwells from recordings, then :func:`fit`.

    Parameters
    ----------
    recordings : sequence of path
        Folders written by ``wristctl calibrate sweep`` (or ``run --record``).
    mocap : sequence of path, optional
        One motion-capture CSV per recording (the pose from it instead of the
        telemetry's); empty: the telemetry's pose.
    calibration : sequence of path, optional
        Overlays the fit starts from; the result's overlay contains them, updated.
    settings : CalibrationSettings, optional
        Dwell extraction and fit options (default: the built-in ``calibration.yaml``).
    names : sequence of str, optional
        Fit only these parameters (default: every parameter of the catalogue).
    node_offsets : bool
        Also fit the palm tendon nodes' x–y offsets.
    progress : callable, optional
        ``progress(text)`` as the fit advances.

    Raises
    ------
    ValueError
        ``mocap`` does not give one file per recording, or ``names`` names a
        parameter the catalogue does not have (:func:`fit`).
    CalibrationDataError
        A recording or motion-capture file that cannot be used (named).
    """
    from wristctl.calibration.dwells import extract_dwells, load_mocap
    from wristctl.calibration.overlay import read_overlays
    from wristctl.calibration.settings import load_calibration_settings
    from wristctl.config.wrist import load_wrist_config
    from wristctl.kinematics.actuation import ActuationMap

    if mocap and len(mocap) != len(recordings):
        raise ValueError(f"give one motion-capture file per recording: {len(recordings)} "
                         f"recording(s), {len(mocap)} file(s)")
    s = settings or load_calibration_settings()
    base = load_wrist_config(None, tuple(str(c) for c in calibration))
    amap = ActuationMap.from_config(base)
    dwells = [extract_dwells(r, amap.motor_names, amap.motor_kinds, base.gravity_m_s2,
                             mocap=load_mocap(mocap[i]) if mocap else None,
                             settle_fraction=s.sweep.settle_fraction,
                             min_pose_samples=s.min_pose_samples_per_dwell,
                             max_clock_mismatch_s=s.max_clock_mismatch_s)
              for i, r in enumerate(recordings)]
    return fit(dwells, base, options=s.fit, names=names, node_offsets=node_offsets,
               progress=progress, base_overlay=read_overlays([str(c) for c in calibration]))
