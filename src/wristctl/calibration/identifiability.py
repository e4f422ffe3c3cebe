"""Identifiability of calibration parameters: finite-difference Jacobians, the
geometric screen (which parameters the data can tell apart) and the standard
uncertainties of a least-squares fit."""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Finite-difference step in scaled coordinates (1e-5 of each parameter's scale).
_FD_STEP = 1e-5
#: A Jacobian column this much smaller than the largest is no dependence at all (the
#: noise floor of a finite-difference Jacobian, kept for the analytic one); a small but
#: real effect is judged by its uncertainty.
_NO_EFFECT = 1e-7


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


def standard_uncertainties(J: FloatArray, sigma2: float) -> FloatArray:
    """Standard uncertainties ``sqrt(diag(σ² (JᵀJ)⁻¹))`` in J's coordinates.

    Through the SVD and without truncation: a direction the data barely constrain
    gives the parameters taking part in it a correspondingly huge uncertainty (a
    pseudo-inverse would report them as exactly known).
    """
    _, s, Vt = np.linalg.svd(J, full_matrices=False)
    s = np.maximum(s, 1e-150)  # 1/s² stays finite, so σ² = 0 gives 0, not NaN
    return np.sqrt((Vt.T ** 2) @ (1.0 / s ** 2) * sigma2)
