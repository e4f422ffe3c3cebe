"""The ``linear`` inverse: the quaternion-joint closed form, fitted to the model.

The joint behaves as a quaternion joint (paper §4.2): the capstans map
almost linearly to the quaternion's vector part, ``θ1 = c1·Qx`` and ``θ2 = c2·Qy``,
and the screw sets the stiffness.  Here ``log K`` is fitted as a cubic in the screw
travel plus a term in the tilt, ``log K = p(d3) + b·(Qx² + Qy²)``, and inverted by a
scalar Newton iteration.  For stiffness levels the reachable ``log K`` range is fitted
as quadratics in ``Qx² + Qy²``.  All coefficients come from least squares on a small
seeded sample of forward solves; the benchmark reports the honest error.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.kinematics.exact import ExactSolver, NoSolution
from wristctl.kinematics.targets import StiffnessTarget
from wristctl.statics.rotations import quaternion_from_tilt

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class LinearFit:
    """Coefficients of the closed form.

    Attributes
    ----------
    capstan_gain_rad : ndarray, shape (2,)
        ``c1, c2``: capstan angle per unit quaternion component [rad].
    log_k_poly : ndarray, shape (4,)
        ``p(d3)`` coefficients, highest power first (d3 in m).
    log_k_tilt : float
        ``b`` (per unit ``Qx² + Qy²``).
    log_k_min_poly, log_k_max_poly : ndarray, shape (3,)
        Reachable ``log K`` bounds as quadratics in ``s = Qx² + Qy²``.
    samples : int
        Forward solves used by the fit.
    """

    capstan_gain_rad: FloatArray
    log_k_poly: FloatArray
    log_k_tilt: float
    log_k_min_poly: FloatArray
    log_k_max_poly: FloatArray
    samples: int


def fit_linear(solver: ExactSolver, *, samples: int = 120, max_tilt_rad: float = 0.6,
               seed: int = 20260101) -> LinearFit:
    """Fit :class:`LinearFit` from forward solves of ``solver``'s model.

    Parameters
    ----------
    samples : int
        Random motor states (seeded) inside the zero-tilt feasible screw range.
    max_tilt_rad : float
        Capstan angles are drawn so that tilts stay below about this [rad].
    """
    rng = np.random.default_rng(seed)
    zero = solver.stiffness_range(np.zeros(2))
    if zero.empty:
        raise NoSolution("no feasible state at zero tilt; nothing to fit")
    neutral = solver.neutral
    gain = float(np.linalg.norm(neutral.tilt_jacobian(solver.actuation)[:, :2], 2))
    th_max = max_tilt_rad / gain
    q, th, d3, lk = [], [], [], []
    for _ in range(samples):
        m = np.array([rng.uniform(-th_max, th_max), rng.uniform(-th_max, th_max),
                      rng.uniform(zero.d3_min_m, zero.d3_max_m)])
        try:
            st = solver.reach(m, neutral)
        except NoSolution:
            continue
        if solver.score(st) < 0.0:
            continue
        quat = quaternion_from_tilt(*st.tilt)
        q.append(quat[1:3])
        th.append(st.motors[:2])
        d3.append(st.motors[2])
        lk.append(st.log_k)
    Q, TH, D, LK = np.array(q), np.array(th), np.array(d3), np.array(lk)
    gains = np.array([TH[:, i] @ Q[:, i] / (Q[:, i] @ Q[:, i]) for i in range(2)])
    s = (Q**2).sum(axis=1)
    X = np.column_stack([D**3, D**2, D, np.ones_like(D), s])
    coef, *_ = np.linalg.lstsq(X, LK, rcond=None)
    # reachable range versus tilt: a few exact ranges along x and the diagonal
    ss, lo, hi = [], [], []
    for mag in np.linspace(0.0, max_tilt_rad, 5):
        for ang in (0.0, math.pi / 4):
            t = mag * np.array([math.cos(ang), math.sin(ang)])
            r = solver.stiffness_range(t)
            if r.empty:
                continue
            qv = quaternion_from_tilt(*t)[1:3]
            ss.append(float(qv @ qv))
            lo.append(math.log(r.k_min_N_per_m))
            hi.append(math.log(r.k_max_N_per_m))
    deg = min(2, max(len(ss) - 1, 0))
    return LinearFit(gains, coef[:4], float(coef[4]),
                     np.polyfit(ss, lo, deg), np.polyfit(ss, hi, deg), len(LK))


class LinearMethod:
    """Closed-form inverse from a :class:`LinearFit` (no statics at query time)."""

    def __init__(self, fit: LinearFit, d3_bounds: tuple[float, float]) -> None:
        self.fit = fit
        self._p = fit.log_k_poly
        self._dp = np.polyder(fit.log_k_poly)
        self._d3_lo, self._d3_hi = d3_bounds

    def stiffness_range(self, tilt: ArrayLike) -> tuple[float, float]:
        """Fitted reachable radial stiffness ``(K_min, K_max)`` [N/m] at ``tilt``."""
        t = np.asarray(tilt, dtype=float)
        qv = quaternion_from_tilt(float(t[0]), float(t[1]))[1:3]
        s = float(qv @ qv)
        return (math.exp(float(np.polyval(self.fit.log_k_min_poly, s))),
                math.exp(float(np.polyval(self.fit.log_k_max_poly, s))))

    def motors(self, tilt: ArrayLike, stiffness: StiffnessTarget) -> tuple[FloatArray, float]:
        """Motor positions ``(θ1, θ2, d3)`` and the target stiffness [N/m]."""
        t = np.asarray(tilt, dtype=float)
        qv = quaternion_from_tilt(float(t[0]), float(t[1]))[1:3]
        s = float(qv @ qv)
        if stiffness.radial_N_per_m is not None:
            k = stiffness.radial_N_per_m
        else:
            k = stiffness.resolve(*self.stiffness_range(t))
        goal = math.log(k) - self.fit.log_k_tilt * s
        # p is increasing on the fitted range (the zero-tilt feasible screw travel,
        # which contains the neutral d3 = 0): Newton from neutral, clamped.  The
        # middle of the search window is no start: the window can reach far below the
        # fitted data (a soft mechanism stays stable at long rest lengths), where the
        # cubic turns over.
        d = min(max(0.0, self._d3_lo), self._d3_hi)
        for _ in range(30):
            f = float(np.polyval(self._p, d)) - goal
            df = float(np.polyval(self._dp, d))
            if df <= 0.0:
                break
            step = f / df
            d = min(max(d - step, 2 * self._d3_lo), self._d3_hi)
            if abs(step) < 1e-12:
                break
        g = self.fit.capstan_gain_rad
        return np.array([g[0] * qv[0], g[1] * qv[1], d]), k
