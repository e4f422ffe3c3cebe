"""The recorder: every row and frame through close, and a failed write stops a
simulated run at a fixed row."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import can
import numpy as np
import pytest

from wristctl.control.recorder import COLUMN, TELEMETRY_COLUMNS, Recorder, RecordingBus


def test_recorder_keeps_every_row_and_frame_through_close(tmp_path) -> None:
    rec = Recorder(tmp_path, flush_rows=7, state_names=("IDLE", "RUNNING"))
    with can.Bus(interface="virtual", channel="rec-test", receive_own_messages=False) as a, \
            can.Bus(interface="virtual", channel="rec-test") as b:
        t = [0.0]
        bus = RecordingBus(a, rec.can_logger, clock=lambda: t[0])
        for i in range(23):
            t[0] = i * 0.01
            row = rec.row()
            row[COLUMN["t_s"]] = t[0]
            row[COLUMN["state"]] = i % 2
            rec.commit()
            bus.send(can.Message(arbitration_id=0x20 + i % 3, data=[i], is_extended_id=False))
            b.send(can.Message(arbitration_id=0x29, data=[i, 1], is_extended_id=False))
            assert bus.recv(timeout=0.5) is not None
        bus.shutdown()
    rec.write_summary({"ticks": 23, "nan": float("nan")})
    rec.close()
    rec.close()  # idempotent
    with (tmp_path / "telemetry.csv").open() as f:
        rows = list(csv.reader(f))
    assert tuple(rows[0]) == TELEMETRY_COLUMNS
    assert len(rows) == 24 and rows[2][1] == "RUNNING"
    frames = list(can.LogReader(str(tmp_path / "can.asc")))
    assert len(frames) == 46
    assert sum(1 for m in frames if m.is_rx) == 23
    assert json.loads((tmp_path / "summary.json").read_text()) == {"ticks": 23, "nan": None}


def test_a_simulated_run_sees_a_failed_write_at_a_fixed_row(tmp_path, monkeypatch) -> None:
    """With a simulated clock the tick waits, at each wake-up, for the block before: a
    full disk under the first block stops the run by row 2 x flush_rows, however late
    the writer thread runs (it is held here until the tick waits for it)."""
    import errno
    import os
    import threading

    real_write = os.write
    tick_waits = threading.Event()
    header = []

    def write(fd: int, data) -> int:
        if not os.readlink(f"/proc/self/fd/{fd}").endswith("telemetry.csv"):
            return real_write(fd, data)
        if header:  # the header went through; the first block does not
            assert tick_waits.wait(10.0)  # the writer is late: the tick is already waiting
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        header.append(fd)
        return real_write(fd, data)

    if not Path("/proc/self/fd").is_dir():
        pytest.skip("needs /proc to tell the files apart")
    monkeypatch.setattr(os, "write", write)
    rec = Recorder(tmp_path, flush_rows=8, state_names=("IDLE",))
    rec.lossless = True
    real_wait = rec._room.wait

    def waiting(timeout: float) -> bool:
        tick_waits.set()
        return real_wait(timeout)

    monkeypatch.setattr(rec._room, "wait", waiting)
    seen_at = None
    for i in range(64):
        rec.put(np.zeros(len(TELEMETRY_COLUMNS)))
        rec.commit()
        if rec.error is not None:
            seen_at = i + 1
            break
    rec.close()
    assert seen_at == 16 and "telemetry.csv" in rec.error
    assert rec.report()["rows_written"] == 0


def test_without_a_directory_every_row_is_counted_and_none_lost() -> None:
    # No file: one reused slot; rows beyond any ring's capacity are still counted.
    rec = Recorder(None, flush_rows=4, state_names=("IDLE",), buffer_rows=8)
    values = np.full(len(TELEMETRY_COLUMNS), 1.0)
    for i in range(25):
        if i % 2:
            row = rec.row()
            assert np.isnan(row).all()  # a fresh row whatever the last one held
            row[COLUMN["t_s"]] = i
        else:
            assert (rec.put(values) == values).all()
        rec.commit()
    rec.close()
    report = rec.report()
    assert report["rows_written"] == 25 and report["rows_lost"] == 0
    assert report["directory"] is None and rec.can_logger is None
