"""Constant-memory timing statistics for the control loop.

An hour at 1 kHz is 3.6 million ticks: keeping every duration would grow memory by
hundreds of megabytes.  :class:`DurationHistogram` bins durations on a log scale
(bins 1 % wide), so percentiles are exact to 1 % and memory is fixed; the maximum
is exact.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np


class DurationHistogram:
    """Log-binned histogram of durations [s] from ``low`` to ``high``.

    Parameters
    ----------
    low, high : float
        Range [s]; values outside land in the first / last bin (the maximum stays
        exact).
    ratio : float
        Width of a bin as a ratio of its edges (1.01: percentiles to 1 %).
    """

    def __init__(self, low: float = 1e-7, high: float = 10.0, ratio: float = 1.01) -> None:
        if not (0 < low < high and ratio > 1):
            raise ValueError(f"need 0 < low < high and ratio > 1, got {low}, {high}, {ratio}")
        self._log_low = math.log(low)
        self._scale = 1.0 / math.log(ratio)
        self._ratio = ratio
        self._low = low
        n = math.ceil((math.log(high) - self._log_low) * self._scale) + 1
        self._counts = np.zeros(n, dtype=np.int64)
        self.count = 0
        self.max = 0.0
        self.total = 0.0

    def add(self, x: float) -> None:
        """Count one duration [s] (negative values count as zero)."""
        if x > self.max:
            self.max = x
        self.total += x
        self.count += 1
        if x <= self._low:
            self._counts[0] += 1
            return
        i = int((math.log(x) - self._log_low) * self._scale)
        self._counts[min(i, len(self._counts) - 1)] += 1

    def add_many(self, values: np.ndarray) -> None:
        """Count many durations at once (vectorised)."""
        v = np.asarray(values, dtype=float)
        if v.size == 0:
            return
        self.max = max(self.max, float(v.max()))
        self.total += float(v.sum())
        self.count += v.size
        idx = np.zeros(v.size, dtype=np.int64)
        pos = v > self._low
        idx[pos] = ((np.log(v[pos]) - self._log_low) * self._scale).astype(np.int64)
        np.minimum(idx, len(self._counts) - 1, out=idx)
        self._counts += np.bincount(idx, minlength=len(self._counts))

    def percentile(self, p: float) -> float:
        """Duration [s] below which ``p`` % of the counted values lie (bin centre)."""
        if self.count == 0:
            return math.nan
        rank = p / 100.0 * self.count
        i = int(np.searchsorted(np.cumsum(self._counts), max(rank, 1), side="left"))
        if i == 0:
            return min(self._low, self.max)  # at or below the first edge (e.g. zero)
        centre = self._low * self._ratio ** (i + 0.5)
        return min(centre, self.max)

    def summary(self) -> dict[str, float]:
        """``{p50, p99, max, mean}`` [s]."""
        return {"p50": self.percentile(50), "p99": self.percentile(99), "max": self.max,
                "mean": self.total / self.count if self.count else math.nan}


class RowBlock:
    """Rows of floats in a preallocated block, handed on when the block is full.

    The control tick fills one row in place (no allocation) and commits it; a full
    block goes to ``sink`` in one call (to a CSV writer, to histograms) and is reused.

    Parameters
    ----------
    rows, columns : int
        Block shape.
    sink : callable
        Receives the filled rows (a view, valid during the call).
    """

    def __init__(self, rows: int, columns: int, sink: Callable[[np.ndarray], None]) -> None:
        self._rows = np.full((rows, columns), np.nan)
        # One view per row, made once: a row's index and NaN fill cost more than the
        # tick's stores into it; the block is NaN-filled again in one step once drained.
        self._views = list(self._rows)
        self._n = 0
        self._sink = sink

    def row(self) -> np.ndarray:
        """The next row (NaN-filled); fill the columns that apply, then :meth:`commit`.
        Until it is committed the same row is handed out again, as it was filled."""
        return self._views[self._n]

    def put(self, values: np.ndarray) -> np.ndarray:
        """Copy a whole row into the next slot and return it (commit it afterwards)."""
        r = self._rows[self._n]
        r[:] = values
        return r

    def commit(self) -> None:
        """Keep the row; hands the block on when it is full."""
        self._n += 1
        if self._n == len(self._rows):
            self.drain()

    def drain(self) -> int:
        """Hand on the rows written so far, then NaN-fill them for reuse; returns how
        many."""
        n, self._n = self._n, 0
        if n:
            done = self._rows[:n]
            try:
                self._sink(done)
            finally:
                done.fill(np.nan)
        return n


class TickTimes:
    """Per-tick durations written into a preallocated block, folded into histograms.

    Writing a row costs a few array stores; every ``block`` ticks the block is
    binned in one vectorised step, so memory stays constant however long the run.

    Parameters
    ----------
    names : tuple of str
        One column per quantity (e.g. compute, lateness and the tick's stages).
    block : int
        Rows kept before folding.
    """

    def __init__(self, names: tuple[str, ...], block: int = 8192) -> None:
        self.names = names
        self.histograms = {n: DurationHistogram() for n in names}
        self._block = RowBlock(block, len(names), self._fold)
        self.row = self._block.row
        self.commit = self._block.commit

    def _fold(self, rows: np.ndarray) -> None:
        for j, name in enumerate(self.names):
            col = rows[:, j]
            self.histograms[name].add_many(col[~np.isnan(col)])

    def summary(self, name: str) -> dict[str, float] | None:
        """Percentiles of one column (None when it was never written)."""
        self._block.drain()
        h = self.histograms[name]
        return h.summary() if h.count else None
