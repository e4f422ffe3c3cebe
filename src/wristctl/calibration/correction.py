"""Fitting the residual tilt correction (:mod:`wristctl.config.tilt_correction`).

After ``calibrate fit`` the model's parameters are the best the statics family can do;
on a rig with scatter, compliance and friction outside that family the measured tilt
still differs from the model's by a smooth, repeatable, position-dependent amount.
:func:`fit_tilt_correction` fits that difference over the sweep's dwells as a
regularised polynomial in the model's tilt and, where the sweep varies it, the model's
radial stiffness; the polynomial's degrees and the ridge smoothing are chosen by
leave-one-out cross-validation over the dwells, the zero map (no correction) being one
of the candidates.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.calibration.dwells import Dwells
from wristctl.config.tilt_correction import TiltCorrection, design_matrix
from wristctl.config.wrist import WristConfig
from wristctl.errors import CalibrationError, EquilibriumError
from wristctl.kinematics.actuation import ActuationMap
from wristctl.statics import WristModel
from wristctl.statics.rotations import swing_twist

FloatArray = NDArray[np.float64]

#: Ridge smoothing candidates (times the number of dwells, on normalised inputs).
SMOOTHING: tuple[float, ...] = (0.0, 1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1)
#: Highest polynomial degree in the tilt, and in the stiffness, the search tries.
MAX_TILT_DEGREE = 5
MAX_STIFFNESS_DEGREE = 2
#: A stiffness range narrower than this fraction of its mean is a single level.
_STIFFNESS_SPREAD = 1e-3
#: A leverage this close to 1 makes the leave-one-out residual undefined.
_MAX_LEVERAGE = 1.0 - 1e-9


def polynomial_terms(degree: int, stiffness_degree: int) -> tuple[tuple[int, int, int], ...]:
    """Exponents of the tilt polynomial of total ``degree`` times the stiffness
    polynomial of ``stiffness_degree``, lowest first."""
    out = []
    for k in range(stiffness_degree + 1):
        for d in range(degree + 1):
            out.extend((d - j, j, k) for j in range(d + 1))
    return tuple(out)


@dataclass(frozen=True)
class Candidate:
    """One model of the search and its cross-validated RMS [rad] (None: undefined)."""

    degree: int
    stiffness_degree: int
    smoothing: float
    cv_rms_rad: float | None


@dataclass(frozen=True)
class CorrectionFit:
    """What :func:`fit_tilt_correction` found.

    Attributes
    ----------
    correction : TiltCorrection or None
        The best candidate; None where the zero map cross-validates best (no
        correction is written).
    residual_rms_rad : float
        RMS of the residual (the zero map's cross-validated RMS) [rad].
    candidates : list of Candidate
        Every model tried.
    """

    correction: TiltCorrection | None
    residual_rms_rad: float
    candidates: list[Candidate]
    largest_rad: float = 0.0
    """The largest correction at the dwells [rad] (0 without one)."""

    def describe(self) -> str:
        """One line for the report (deg)."""
        r = math.degrees(self.residual_rms_rad)
        c = self.correction
        if c is None:
            return (f"tilt correction: none (the zero map cross-validates best; tilt "
                    f"residual {r:.4f} deg RMS)")
        k = ("" if c.stiffness_domain_N_per_m is None
             else f" x degree {c.stiffness_degree} in stiffness")
        return (f"tilt correction: degree {c.degree} in tilt{k}, smoothing {c.smoothing:g}; "
                f"tilt residual {r:.4f} deg RMS, cross-validated with the correction "
                f"{math.degrees(c.cv_rms_rad):.4f} deg; largest correction at a dwell "
                f"{math.degrees(self.largest_rad):.4f} deg")


def fit_tilt_correction(tilt_rad: ArrayLike, stiffness_N_per_m: ArrayLike,
                        residual_rad: ArrayLike, *,
                        max_degree: int = MAX_TILT_DEGREE,
                        max_stiffness_degree: int = MAX_STIFFNESS_DEGREE,
                        smoothing: Sequence[float] = SMOOTHING) -> CorrectionFit:
    """Fit the correction to residuals at model tilts, choosing it by cross-validation.

    Every polynomial of total degree 0..``max_degree`` in the tilt times degree
    0..``max_stiffness_degree`` in the stiffness (0 only where the stiffness does not
    vary), with each ridge weight of ``smoothing`` (the constant term unpenalised), is
    scored by its leave-one-out RMS of the residual's norm; the zero map scores the
    residual's own RMS.  The lowest score wins; a tie goes to the candidate tried
    first (the zero map, then fewer terms, then more smoothing).

    Parameters
    ----------
    tilt_rad : array_like, shape (n, 2)
        The model's tilt about x and y at each dwell [rad].
    stiffness_N_per_m : array_like, shape (n,)
        The model's radial stiffness at each dwell [N/m].
    residual_rad : array_like, shape (n, 2)
        Measured minus model tilt [rad].
    max_degree, max_stiffness_degree : int
        Highest degrees tried.
    smoothing : sequence of float
        Ridge weights tried (>= 0, times ``n``).

    Returns
    -------
    CorrectionFit

    Raises
    ------
    ValueError
        Shapes that do not match, non-finite values, fewer than 2 dwells, or a
        negative degree or smoothing.
    """
    t = np.asarray(tilt_rad, dtype=float)
    k = np.asarray(stiffness_N_per_m, dtype=float)
    r = np.asarray(residual_rad, dtype=float)
    n = t.shape[0] if t.ndim == 2 else -1
    if t.shape != (n, 2) or r.shape != (n, 2) or k.shape != (n,):
        raise ValueError(f"tilt (n, 2), stiffness (n,) and residual (n, 2) expected, got "
                         f"{t.shape}, {k.shape}, {r.shape}")
    if n < 2:
        raise ValueError(f"a correction needs at least 2 dwells, got {n}")
    if not (np.isfinite(t).all() and np.isfinite(k).all() and np.isfinite(r).all()):
        raise ValueError("tilt, stiffness and residual must be finite")
    if max_degree < 0 or max_stiffness_degree < 0 or any(s < 0 for s in smoothing):
        raise ValueError(f"degrees and smoothing must be >= 0, got {max_degree}, "
                         f"{max_stiffness_degree}, {list(smoothing)}")
    zero_rms = float(np.sqrt(np.mean(np.sum(r * r, axis=1))))
    box = [(float(t[:, c].min()), float(t[:, c].max())) for c in (0, 1)]
    for c, (lo, hi) in enumerate(box):
        if not hi > lo:
            raise ValueError(f"the dwells' tilt about {'xy'[c]} does not vary "
                             f"({math.degrees(lo):.4g} deg): no domain to fit on")
    k_lo, k_hi = float(k.min()), float(k.max())
    varies = k_hi - k_lo > _STIFFNESS_SPREAD * abs(0.5 * (k_lo + k_hi))
    kdom = (k_lo, k_hi) if varies else None
    cap = float(np.max(np.linalg.norm(r, axis=1)))
    probe = TiltCorrection((), np.zeros((0, 2)), box[0], box[1], kdom, 0.0, n, zero_rms, 0.0,
                           cap)
    inputs = probe.inputs(t[:, 0], t[:, 1], k)
    candidates: list[Candidate] = []
    best: tuple[float, tuple[tuple[int, int, int], ...], float, FloatArray] | None = None
    best_score = zero_rms
    for d, s in itertools.product(range(max_degree + 1),
                                  range((max_stiffness_degree if varies else 0) + 1)):
        terms = polynomial_terms(d, s)
        e = np.array(terms, dtype=np.intp)
        X = design_matrix(inputs, e, int(e.max()))
        penalty = np.array([0.0 if sum(term) == 0 else 1.0 for term in terms])
        for lam in sorted(smoothing, reverse=True):
            A = X.T @ X + n * lam * np.diag(penalty)
            try:
                coef = np.linalg.solve(A, X.T @ r)
                lev = np.einsum("ij,ji->i", X, np.linalg.solve(A, X.T))
            except np.linalg.LinAlgError:
                candidates.append(Candidate(d, s, lam, None))
                continue
            if not np.isfinite(coef).all() or lev.max() > _MAX_LEVERAGE:
                candidates.append(Candidate(d, s, lam, None))
                continue
            loo = (r - X @ coef) / (1.0 - lev)[:, None]
            score = float(np.sqrt(np.mean(np.sum(loo * loo, axis=1))))
            candidates.append(Candidate(d, s, lam, score))
            if score < best_score:
                best_score, best = score, (score, terms, lam, coef)
    if best is None:
        return CorrectionFit(None, zero_rms, candidates)
    score, terms, lam, coef = best
    correction = TiltCorrection(terms, coef, box[0], box[1], kdom, lam, n, zero_rms, score, cap)
    largest = float(np.max(np.linalg.norm(correction.evaluate(t, k), axis=1)))
    return CorrectionFit(correction, zero_rms, candidates, largest)


def sweep_residuals(config: WristConfig, recordings: Sequence[Dwells]
                    ) -> tuple[FloatArray, FloatArray, FloatArray, int]:
    """The fitted model's tilt, stiffness and tilt residual at the dwells of the
    recordings mounted as ``config`` (its gravity, no hung load).

    A correction is a map of one mount's model error: recordings with another gravity
    or a hung load (which the fit uses to separate mass from stiffness) are left out.

    Returns
    -------
    tilt_rad : ndarray, shape (n, 2)
        The model's tilt about x and y [rad].
    stiffness_N_per_m : ndarray, shape (n,)
        The model's radial stiffness [N/m].
    residual_rad : ndarray, shape (n, 2)
        Measured minus model tilt [rad].
    left_out : int
        Dwells of recordings with another mount.

    Raises
    ------
    CalibrationError
        The model has no equilibrium at a dwell's motor positions.
    """
    model = WristModel.from_wrist_config(config)
    amap = ActuationMap.from_config(config)
    g0 = np.asarray(config.gravity_m_s2, dtype=float)
    tilts, ks, meas = [], [], []
    left_out = 0
    for rec in recordings:
        if rec.load is not None or not np.allclose(rec.gravity_m_s2, g0, rtol=0.0, atol=1e-9):
            left_out += len(rec)
            continue
        start = None
        for i, m in enumerate(rec.motors):
            try:
                eq = model.equilibrium(amap.rest_lengths_from_motors(m), start=start)
            except EquilibriumError as exc:
                raise CalibrationError(f"{rec.source}: dwell {i}: the fitted model has no "
                                       f"equilibrium at its motor positions ({exc})") from exc
            start = eq
            tilts.append(eq.palm_quaternion)
            ks.append(eq.radial_stiffness)
            meas.append(rec.quaternion_wxyz[i])
    if not tilts:
        empty = np.zeros((0, 2))
        return empty, np.zeros(0), empty, left_out
    t_model = np.array([swing_twist(q)[0] for q in tilts])
    t_meas = np.array([swing_twist(q)[0] for q in meas])
    return t_model, np.array(ks), t_meas - t_model, left_out
