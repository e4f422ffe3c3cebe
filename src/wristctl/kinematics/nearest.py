"""The nearest stored point within a radius: the lookup of every first-order cache.

The statics predictor (tendon tensions from motors) and the path inverse (motors from
the task point) both keep exact solutions at points and answer a query from the
nearest one to first order.  :class:`NearestPoints` is that lookup, written once: a
point serves a query when it lies within one radius in every coordinate (a scaled
∞-norm); the point that served the last query is tried first, on plain floats,
because motion is continuous and numpy's per-call cost exceeds the arithmetic on a
handful of values; otherwise every point is measured at once on the transposed store.
"""

from __future__ import annotations

from operator import le, sub

import numpy as np
from numpy.typing import ArrayLike, NDArray

FloatArray = NDArray[np.float64]


class NearestPoints:
    """Points in ``R^n``; which one lies within a radius of a query.

    Parameters
    ----------
    radius : array_like, shape (n,)
        Largest distance per coordinate at which a point serves a query, in the
        coordinate's unit (> 0).
    relative : array_like of bool, shape (n,), optional
        Coordinates whose radius is a fraction of the query's value there:
        ``radius[j] * |x[j]|`` (for coordinates such as a stiffness).

    Notes
    -----
    The distance of point ``p`` to query ``x`` is ``max_j |x_j - p_j| / r_j(x)``; a
    point serves when it is ≤ 1 (never for a NaN query).  Of several, the nearest.
    (The plain-float test of the last point compares ``|x_j - p_j| ≤ r_j(x)``: the
    same decision but within a rounding of the boundary.)
    """

    def __init__(self, radius: ArrayLike, relative: ArrayLike | None = None) -> None:
        r = np.asarray(radius, dtype=float)
        if r.ndim != 1 or not np.all(r > 0):
            raise ValueError(f"radius must be a vector of positive values, got {radius!r}")
        rel = np.zeros(r.shape, bool) if relative is None else np.asarray(relative, bool)
        if rel.shape != r.shape:
            raise ValueError(f"relative must have the shape of radius {r.shape}, got {rel.shape}")
        self.radius = r
        self.relative = rel
        self._radius = r.tolist()
        # With a relative coordinate, the radius of coordinate j is a_j + b_j·|x_j|:
        # (r_j, 0), or (0, r_j) where relative (adding or multiplying by zero is exact).
        self._radius_terms = ([(0.0, rj) if relj else (rj, 0.0)
                               for rj, relj in zip(self._radius, rel.tolist(), strict=True)]
                              if rel.any() else None)
        self._rows: list[FloatArray] = []
        self._floats: list[list[float]] = []
        # Columns are the points; the store doubles when full, so adding a point costs
        # a column copy, not a copy of every point (a plan's check adds hundreds).
        self._store = np.empty((r.size, 16))
        self._cols = self._store[:, :0]
        self.hint = -1
        """The point that served the last query (-1 before any)."""

    def __len__(self) -> int:
        return len(self._rows)

    def point(self, i: int) -> FloatArray:
        """Point ``i`` (a read-only view)."""
        return self._rows[i]

    def add(self, x: ArrayLike) -> int:
        """Keep ``x`` as a new point; returns its index (also the new :attr:`hint`)."""
        p = np.array(x, dtype=float)
        p.flags.writeable = False
        n = len(self._rows)
        if p.shape != (self._store.shape[0],):
            raise ValueError(f"a point must have shape {(self._store.shape[0],)}, got {p.shape}")
        if n == self._store.shape[1]:
            grown = np.empty((self._store.shape[0], 2 * n))
            grown[:, :n] = self._store
            self._store = grown
        self._store[:, n] = p
        self._cols = self._store[:, :n + 1]
        self._rows.append(p)
        self._floats.append(p.tolist())
        self.hint = n
        return self.hint

    def serves(self, i: int, x: list[float]) -> bool:
        """Does point ``i`` lie within the radius of query ``x`` (plain floats)?"""
        terms = self._radius_terms
        if terms is None:  # map in C: |x_j - p_j| <= r_j for every j (False for NaN)
            return all(map(le, map(abs, map(sub, x, self._floats[i])), self._radius))
        # Radii that scale with the query: a scalar loop costs half of building them
        # (and half of all() over a generator).
        for q, p, (a, b) in zip(x, self._floats[i], terms):  # noqa: B905, SIM110
            if not abs(q - p) <= a + b * abs(q):  # (False for NaN)
                return False
        return True

    def point_floats(self, i: int) -> list[float]:
        """Point ``i`` as plain floats (not to be changed)."""
        return self._floats[i]

    def distances(self, x: FloatArray) -> FloatArray:
        """The scaled distance of every point to ``x`` (shape ``(len(self),)``)."""
        r = np.where(self.relative, self.radius * np.abs(x), self.radius)
        return np.maximum.reduce(np.abs(self._cols - x[:, None]) / r[:, None], axis=0)

    def find(self, x: FloatArray, floats: list[float] | None = None) -> int:
        """The point that serves ``x``: the last one if it still does, else the nearest
        within the radius; -1 when none does.  A found point becomes the :attr:`hint`.
        ``floats`` is ``x.tolist()`` where the caller has it already."""
        i = self.hint
        if i >= 0 and self.serves(i, x.tolist() if floats is None else floats):
            return i
        if not self._rows:
            return -1
        d = self.distances(x)
        i = int(np.argmin(d))
        if not d[i] <= 1.0:
            return -1
        self.hint = i
        return i
