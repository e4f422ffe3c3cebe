"""The tick's timing rows: a preallocated block hands out NaN-filled rows, passes the
committed ones on when full or drained, and is NaN-filled again for reuse."""

from __future__ import annotations

import math

import numpy as np
import pytest

from wristctl.control.timing import RowBlock, TickTimes


def test_rows_are_handed_on_as_filled_and_come_back_nan_filled() -> None:
    seen: list[list[list[float]]] = []
    block = RowBlock(3, 2, lambda rows: seen.append(rows.tolist()))
    for k in range(7):  # two full blocks and one row
        r = block.row()
        assert np.isnan(r).all(), f"row {k} handed out with {r.tolist()}"
        r[k % 2] = float(k)
        block.commit()
    assert len(seen) == 2
    nan = math.nan
    assert np.array_equal(seen[0], [[0.0, nan], [nan, 1.0], [2.0, nan]], equal_nan=True)
    assert np.array_equal(seen[1], [[nan, 3.0], [4.0, nan], [nan, 5.0]], equal_nan=True)
    assert block.drain() == 1
    assert np.array_equal(seen[2], [[6.0, nan]], equal_nan=True)
    assert block.drain() == 0 and len(seen) == 3
    assert np.isnan(block.row()).all()


def test_a_failing_sink_still_leaves_the_block_nan_filled() -> None:
    def sink(rows: np.ndarray) -> None:
        raise OSError("disk full")

    block = RowBlock(2, 1, sink)
    block.row()[0] = 1.0
    block.commit()
    with pytest.raises(OSError, match="disk full"):
        block.drain()
    assert np.isnan(block.row()).all()


def test_tick_times_summarise_only_the_columns_written() -> None:
    times = TickTimes(("a", "b"), block=4)
    for k in range(10):
        r = times.row()
        r[0] = 1e-3 * (k + 1)
        times.commit()
    a = times.summary("a")
    assert a is not None and a["max"] == pytest.approx(1e-2)
    assert a["mean"] == pytest.approx(5.5e-3)
    assert times.summary("b") is None
