"""The ``tilt_correction:`` section of a calibration overlay: a residual tilt map.

``calibrate fit`` (:mod:`wristctl.calibration.correction`) fits what the fitted model
still gets wrong about the tilt, ``c(t, K) = t_measured − t_model`` [rad], as a
polynomial in the model's tilt ``t = (rx, ry)`` (the swing's rotation vector, README
*Conventions*) and its radial stiffness ``K``, each normalised from its *domain* (the
box the sweep's dwells span) to [−1, 1].  A run aims the model at ``a`` with
``a + c(a, K) = target`` (:meth:`TiltCorrection.aim`).  Outside the domain the inputs
are clamped to its boundary: the correction is held at its boundary value instead of
extrapolating a polynomial.  Format: docs/calibration.md (*The tilt correction*).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from wristctl.config._schema import Where, as_float, as_int, as_list, as_mapping, as_str
from wristctl.errors import CalibrationError

FloatArray = NDArray[np.float64]

SECTION = "tilt_correction"
"""The calibration overlay's key of the correction."""

#: Largest exponent a YAML section may give (a higher one is no smooth correction).
_MAX_EXPONENT = 8


@dataclass(frozen=True)
class TiltCorrection:
    """``c(rx, ry, K)`` [rad]: measured minus model tilt, a polynomial on a box.

    Attributes
    ----------
    terms : tuple of (int, int, int)
        Exponents of ``(u, v, w)`` per term: ``u, v`` the model tilt about x and y,
        ``w`` the stiffness, each mapped from its domain to [−1, 1].
    coefficients_rad : ndarray, shape (n_terms, 2)
        Per term, its contribution to the correction about x and about y [rad].
    tilt_x_domain_rad, tilt_y_domain_rad : (float, float)
        The box of model tilts [rad] the correction was fitted on.
    stiffness_domain_N_per_m : (float, float) or None
        The range of model stiffness [N/m]; None where the sweep had one level (no
        stiffness terms).
    smoothing : float
        The ridge weight chosen (times the number of dwells).
    dwells : int
        Dwells it was fitted to.
    residual_rms_rad : float
        RMS tilt residual over those dwells without the correction [rad].
    cv_rms_rad : float
        Its leave-one-out cross-validated RMS with the correction [rad].
    max_correction_rad : float
        Cap on the correction's size [rad] (the largest residual the dwells showed):
        inside the box but away from the dwells (a stiff level's large tilts, which
        its limits keep out of the sweep) a polynomial may swing wide, and a
        correction larger than anything measured is no correction.
    """

    terms: tuple[tuple[int, int, int], ...]
    coefficients_rad: FloatArray
    tilt_x_domain_rad: tuple[float, float]
    tilt_y_domain_rad: tuple[float, float]
    stiffness_domain_N_per_m: tuple[float, float] | None
    smoothing: float
    dwells: int
    residual_rms_rad: float
    cv_rms_rad: float
    max_correction_rad: float

    def __post_init__(self) -> None:
        e = np.array(self.terms, dtype=np.intp).reshape(-1, 3)
        object.__setattr__(self, "_exponents", e)
        object.__setattr__(self, "_top", int(e.max(initial=0)))
        # Plain-float copies for the control loop's one-point evaluations, where
        # numpy's per-call cost exceeds the arithmetic.
        object.__setattr__(self, "_rows", [
            (int(i), int(j), int(k), float(a), float(b))
            for (i, j, k), (a, b) in zip(self.terms, self.coefficients_rad.tolist(),
                                         strict=True)])
        # u = clamp(x * scale + offset): per input, from its domain.
        spans = [self.tilt_x_domain_rad, self.tilt_y_domain_rad]
        if self.stiffness_domain_N_per_m is not None:
            lo, hi = self.stiffness_domain_N_per_m
            spans.append((math.log(lo), math.log(hi)))
        object.__setattr__(self, "_affine", [(2.0 / (hi - lo), -(lo + hi) / (hi - lo))
                                             for lo, hi in spans])

    @property
    def degree(self) -> int:
        """Highest total degree in the tilt."""
        return max((i + j for i, j, _ in self.terms), default=0)

    @property
    def stiffness_degree(self) -> int:
        """Highest degree in the stiffness."""
        return max((k for *_, k in self.terms), default=0)

    def inputs(self, rx: FloatArray, ry: FloatArray, k: FloatArray) -> FloatArray:
        """(n, 3) inputs normalised to [−1, 1] over the domain, clamped to it (the
        stiffness column 0 without a stiffness domain)."""
        out = np.zeros((rx.size, 3))
        ranges = [self.tilt_x_domain_rad, self.tilt_y_domain_rad]
        values = [rx, ry]
        if self.stiffness_domain_N_per_m is not None:
            # On a log scale: the levels of a sweep are about evenly spaced there.
            lo, hi = self.stiffness_domain_N_per_m
            ranges.append((math.log(lo), math.log(hi)))
            values.append(np.log(np.maximum(k, lo)))
        for c, ((lo, hi), x) in enumerate(zip(ranges, values, strict=True)):
            out[:, c] = np.clip((2.0 * x - (lo + hi)) / (hi - lo), -1.0, 1.0)
        return out

    def evaluate(self, tilt_rad: ArrayLike, stiffness_N_per_m: ArrayLike) -> FloatArray:
        """The correction at model tilts ``(n, 2)`` [rad] and stiffnesses ``(n,)`` [N/m].

        Returns
        -------
        ndarray, shape (n, 2)
            Measured minus model tilt about x and y [rad]; outside the domain the
            value at the nearest point of its boundary; its norm at most
            ``max_correction_rad``.
        """
        t = np.asarray(tilt_rad, dtype=float).reshape(-1, 2)
        k = np.broadcast_to(np.asarray(stiffness_N_per_m, dtype=float), (t.shape[0],))
        c = design_matrix(self.inputs(t[:, 0], t[:, 1], k), self._exponents,
                          self._top) @ self.coefficients_rad
        size = np.linalg.norm(c, axis=1)
        over = size > self.max_correction_rad
        if over.any():
            c[over] *= (self.max_correction_rad / size[over])[:, None]
        return c

    def __call__(self, rx: float, ry: float, stiffness_N_per_m: float) -> FloatArray:
        """The correction at one model tilt [rad] and stiffness [N/m]: shape (2,) [rad]."""
        return np.array(self.at(rx, ry, stiffness_N_per_m))

    def at(self, rx: float, ry: float, stiffness_N_per_m: float) -> tuple[float, float]:
        """:meth:`evaluate` at one point, on plain floats (about 10 µs): (x, y) [rad]."""
        aff = self._affine
        u = min(1.0, max(-1.0, rx * aff[0][0] + aff[0][1]))
        v = min(1.0, max(-1.0, ry * aff[1][0] + aff[1][1]))
        w = 0.0
        if len(aff) == 3:
            lo = self.stiffness_domain_N_per_m[0]  # type: ignore[index]
            w = min(1.0, max(-1.0, math.log(max(stiffness_N_per_m, lo)) * aff[2][0]
                             + aff[2][1]))
        pu, pv, pw = [1.0], [1.0], [1.0]
        for _ in range(self._top):
            pu.append(pu[-1] * u)
            pv.append(pv[-1] * v)
            pw.append(pw[-1] * w)
        cx = cy = 0.0
        for i, j, k, a, b in self._rows:
            m = pu[i] * pv[j] * pw[k]
            cx += a * m
            cy += b * m
        size = math.hypot(cx, cy)
        if size > self.max_correction_rad:
            f = self.max_correction_rad / size
            cx, cy = cx * f, cy * f
        return cx, cy

    def aim(self, rx: float, ry: float, stiffness_N_per_m: float, *,
            start: tuple[float, float] | None = None, tolerance_rad: float = 1e-10,
            max_iterations: int = 50) -> FloatArray:
        """The model tilt ``a`` [rad] whose corrected tilt is the target:
        ``a + c(a, K) = (rx, ry)``.

        A fixed-point iteration ``a ← target − c(a, K)`` from ``start`` (default: the
        target); it contracts wherever the correction's slope is below 1 (a smooth
        correction of a fraction of a degree over tens of degrees has slopes of a few
        hundredths).

        Raises
        ------
        CalibrationError
            No convergence within ``max_iterations`` (the correction is not a
            contraction there: a malformed calibration).
        """
        ax, ay = (rx, ry) if start is None else start
        for _ in range(max_iterations):
            cx, cy = self.at(ax, ay, stiffness_N_per_m)
            nx, ny = rx - cx, ry - cy
            if max(abs(nx - ax), abs(ny - ay)) <= tolerance_rad:
                return np.array([nx, ny])
            ax, ay = nx, ny
        raise CalibrationError(
            f"{SECTION}: aiming at tilt ({math.degrees(rx):.4g}, {math.degrees(ry):.4g}) deg "
            f"did not converge in {max_iterations} iterations (the correction's slope "
            f"exceeds 1 there; refit it)")

    def to_yaml(self) -> dict[str, Any]:
        """The overlay's ``tilt_correction:`` section (plain YAML types, SI units)."""
        domain: dict[str, Any] = {"tilt_x_rad": list(map(float, self.tilt_x_domain_rad)),
                                  "tilt_y_rad": list(map(float, self.tilt_y_domain_rad))}
        if self.stiffness_domain_N_per_m is not None:
            domain["stiffness_N_per_m"] = list(map(float, self.stiffness_domain_N_per_m))
        return {
            "model": "polynomial",
            "domain": domain,
            "terms": [list(map(int, t)) for t in self.terms],
            "coefficients_rad": [[float(a), float(b)] for a, b in self.coefficients_rad],
            "smoothing": float(self.smoothing),
            "dwells": int(self.dwells),
            "residual_rms_rad": float(self.residual_rms_rad),
            "cv_rms_rad": float(self.cv_rms_rad),
            "max_correction_rad": float(self.max_correction_rad),
        }


def parse_tilt_correction(data: Any, where: Where) -> TiltCorrection:
    """Validate a ``tilt_correction:`` section (see :meth:`TiltCorrection.to_yaml`).

    Raises
    ------
    ConfigError
        Naming the key: a missing or unknown key, a domain whose bounds are not
        increasing, exponents that are not small non-negative integers or repeat, a
        stiffness exponent without a stiffness domain, coefficients that do not give
        two numbers per term.
    """
    top = as_mapping(data, where, required=("model", "domain", "terms", "coefficients_rad",
                                            "smoothing", "dwells", "residual_rms_rad",
                                            "cv_rms_rad", "max_correction_rad"))
    as_str(top["model"], where.key("model"), choices=("polynomial",))
    dw = where.key("domain")
    dom = as_mapping(top["domain"], dw, required=("tilt_x_rad", "tilt_y_rad"),
                     optional=("stiffness_N_per_m",))

    def interval(key: str) -> tuple[float, float]:
        w = dw.key(key)
        items = as_list(dom[key], w)
        if len(items) != 2:
            raise w.error(f"expected [low, high], got {len(items)} number(s)")
        lo, hi = (as_float(v, w.key(i)) for i, v in enumerate(items))
        if not lo < hi:
            raise w.error(f"low must be below high, got [{lo}, {hi}]")
        return lo, hi

    tx, ty = interval("tilt_x_rad"), interval("tilt_y_rad")
    for key, (lo, hi) in (("tilt_x_rad", tx), ("tilt_y_rad", ty)):
        if lo < -math.pi or hi > math.pi:
            raise dw.key(key).error(f"tilts lie in [-pi, pi] rad, got [{lo}, {hi}]")
    tk = interval("stiffness_N_per_m") if "stiffness_N_per_m" in dom else None
    if tk is not None and tk[0] <= 0.0:
        raise dw.key("stiffness_N_per_m").error(f"stiffness must be > 0, got {tk[0]}")
    tw = where.key("terms")
    terms: list[tuple[int, int, int]] = []
    for i, t in enumerate(as_list(top["terms"], tw, min_items=1)):
        w = tw.key(i)
        items = as_list(t, w)
        if len(items) != 3:
            raise w.error(f"expected 3 exponents [tilt x, tilt y, stiffness], got {len(items)}")
        e = tuple(as_int(v, w.key(j), low=0, high=_MAX_EXPONENT) for j, v in enumerate(items))
        if e[2] and tk is None:
            raise w.error("a stiffness exponent needs domain.stiffness_N_per_m")
        if e in terms:
            raise w.error(f"term {list(e)} repeats term {terms.index(e)}")  # type: ignore[arg-type]
        terms.append(e)  # type: ignore[arg-type]
    cw = where.key("coefficients_rad")
    rows = as_list(top["coefficients_rad"], cw)
    if len(rows) != len(terms):
        raise cw.error(f"expected one [x, y] pair per term ({len(terms)}), got {len(rows)}")
    coef = np.empty((len(rows), 2))
    for i, row in enumerate(rows):
        w = cw.key(i)
        items = as_list(row, w)
        if len(items) != 2:
            raise w.error(f"expected [x, y] in rad, got {len(items)} number(s)")
        coef[i] = [as_float(v, w.key(j), low=-math.pi, high=math.pi)
                   for j, v in enumerate(items)]
    return TiltCorrection(
        tuple(terms), coef, tx, ty, tk,
        smoothing=as_float(top["smoothing"], where.key("smoothing"), nonnegative=True),
        dwells=as_int(top["dwells"], where.key("dwells"), low=1),
        residual_rms_rad=as_float(top["residual_rms_rad"], where.key("residual_rms_rad"),
                                  nonnegative=True),
        cv_rms_rad=as_float(top["cv_rms_rad"], where.key("cv_rms_rad"), nonnegative=True),
        max_correction_rad=as_float(top["max_correction_rad"], where.key("max_correction_rad"),
                                    nonnegative=True, high=0.1))


def design_matrix(inputs: FloatArray, exponents: NDArray[np.intp], top: int) -> FloatArray:
    """(n, n_terms) monomials of normalised inputs ``(n, 3)`` for exponent rows
    ``(n_terms, 3)``, ``top`` the largest exponent."""
    powers = inputs[:, :, None] ** np.arange(top + 1)  # (n, 3, top + 1)
    return (powers[:, 0, exponents[:, 0]] * powers[:, 1, exponents[:, 1]]
            * powers[:, 2, exponents[:, 2]])


def aimed(to_motors: Callable[[FloatArray], FloatArray],
          correction: TiltCorrection | None) -> Callable[[FloatArray], FloatArray]:
    """A task → motor map that aims the model so that the rig lands on the target.

    Parameters
    ----------
    to_motors : callable
        ``(rx [rad], ry [rad], K [N/m]) → motors`` of the model.
    correction : TiltCorrection or None
        The calibration's correction; None returns ``to_motors`` itself.

    Returns
    -------
    callable
        ``x ↦ to_motors((a_x, a_y, K))`` with ``a`` from :meth:`TiltCorrection.aim`,
        started from the previous call's correction (the loop's setpoints move little
        between ticks: one or two iterations).
    """
    if correction is None:
        return to_motors

    last: list[tuple[float, float]] = []  # the last correction: the next aim's start

    def corrected(x: FloatArray) -> FloatArray:
        rx, ry, k = (float(v) for v in x)
        start = (rx - last[0][0], ry - last[0][1]) if last else None
        a = correction.aim(rx, ry, k, start=start)
        last[:] = [(rx - float(a[0]), ry - float(a[1]))]
        return to_motors(np.array([a[0], a[1], k]))

    return corrected
