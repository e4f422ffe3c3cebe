"""Recording of a run: telemetry CSV, the raw CAN traffic, and ``summary.json``.

* ``telemetry.csv`` — one row per control tick, columns in :data:`TELEMETRY_COLUMNS`
  (SI units in the names; ``wristctl schema telemetry`` prints each column's unit and
  meaning).  ``t_s`` is the controller clock [s] from the enable request, read in each
  tick right after the bus was drained: the instant of the feedback columns, and of
  the setpoint sent in the same tick.  Rows are buffered in a preallocated
  array and written in blocks, so a tick never allocates.
* ``can.asc`` — every frame sent and received, in python-can's ASC format (readable
  by ``can.LogReader`` and ``can.player``), stamped with the controller's clock.  The
  bus is one channel: sent and received frames carry the same number, python-can's
  (the SocketCAN interface number plus one: ``can0``/``vcan0`` → 1, ``can1`` → 2;
  every other interface → 1; :func:`log_channel`).
* ``summary.json`` — written by the controller at the end.

:meth:`Recorder.close` flushes and closes everything and is safe to call twice: it
runs on every path out of a run, faults and Ctrl-C included.
"""

from __future__ import annotations

import copy
import csv
import datetime
import json
import math
import re
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import numpy as np

from wristctl.control.timing import RowBlock

TELEMETRY_COLUMNS: tuple[str, ...] = (
    "t_s", "state", "segment", "dwell",
    "cmd_rx_deg", "cmd_ry_deg", "cmd_stiffness_N_per_m",
    "cmd_px_m", "cmd_py_m", "cmd_pz_m", "cmd_qw", "cmd_qx", "cmd_qy", "cmd_qz",
    "sp_m1_rad", "sp_m2_rad", "sp_m3_m",
    "spv_m1_rad_s", "spv_m2_rad_s", "spv_m3_m_s",
    "fb_m1_rad", "fb_m2_rad", "fb_m3_m",
    "fbv_m1_rad_s", "fbv_m2_rad_s", "fbv_m3_m_s",
    "iq_m1_A", "iq_m2_A", "iq_m3_A",
    "tension_min_N", "tension_max_N", "tendon_length_min_m",
    "pose_t_s", "palm_px_m", "palm_py_m", "palm_pz_m",
    "palm_qw", "palm_qx", "palm_qy", "palm_qz",
    "tick_compute_s",
)
COLUMN = {name: i for i, name in enumerate(TELEMETRY_COLUMNS)}
# Columns written as integers (the segment index, -1 while stopping; dwell 0/1).
INTEGER_COLUMNS: tuple[str, ...] = ("segment", "dwell")


_SOCKETCAN_NAME = re.compile(r"^v?x?can(\d+)$")


def log_channel(bus: can.BusABC) -> int:
    """The 0-based channel number a bus's frames are logged with.

    A SocketCAN name (``can1``, ``vcan0``) gives its number; every other bus (the
    in-process virtual wrist, python-can's ``virtual``, ``udp_multicast``, vendor
    interfaces) is channel 0.  python-can's ASC writer adds one, so ``can.asc`` reads
    channel 1 for ``can0`` and for every non-SocketCAN bus, 2 for ``can1``.
    """
    name = getattr(bus, "channel", None)
    if isinstance(name, str):
        m = _SOCKETCAN_NAME.match(name)
        if m is not None:
            return int(m.group(1))
    return 0


class RecordingBus(can.BusABC):
    """A pass-through bus that logs every frame sent and received.

    Parameters
    ----------
    bus : can.BusABC
        The real (or virtual) bus; not closed by this wrapper.
    listener : can.Listener or None
        Receives a copy of each frame (e.g. a ``can.Logger``).
    clock : callable
        Time stamp source [s] for the log.
    channel : int
        The one channel number every logged frame carries (:func:`log_channel`).
    """

    def __init__(self, bus: can.BusABC, listener: can.Listener | None,
                 clock: Callable[[], float], channel: int = 0) -> None:
        self._inner = bus
        self._listener = listener
        self._clock = clock
        self._channel = int(channel)
        self.channel_info = f"recording({getattr(bus, 'channel_info', '?')})"
        super().__init__(channel=None)

    def _log(self, msg: can.Message, is_rx: bool) -> None:
        if self._listener is None:
            return
        entry = copy.copy(msg)
        entry.timestamp = self._clock()
        entry.is_rx = is_rx
        entry.channel = self._channel
        self._listener.on_message_received(entry)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send through the wrapped bus, then log the frame as transmitted."""
        self._inner.send(msg, timeout)
        self._log(msg, is_rx=False)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        msg = self._inner.recv(timeout)
        if msg is not None:
            self._log(msg, is_rx=True)
        return msg, False

    def shutdown(self) -> None:
        """Detach; the wrapped bus stays open (its owner closes it)."""
        super().shutdown()


class RunASCWriter(can.ASCWriter):
    """python-can's ASC writer, with the trigger block dated when the run started.

    The frames are stamped with the controller's clock (simulated time from 0, or a
    monotonic clock with no calendar origin), which python-can would turn into a
    1970 date in the ``Begin Triggerblock`` line; the relative times are unchanged.
    """

    def __init__(self, path: str | Path, started: datetime.datetime | None = None) -> None:
        super().__init__(str(path))
        self._started = started or datetime.datetime.now()

    def log_event(self, message: str, timestamp: float | None = None) -> None:
        """Write an event; the first one opens the trigger block with the run's date."""
        if not self.header_written:
            self.started = self.last_timestamp = timestamp or 0.0
            self.file.write(f"Begin Triggerblock {self._format_header_datetime(self._started)}\n")
            self.header_written = True
            super().log_event("Start of measurement", timestamp)
        super().log_event(message, timestamp)


class Recorder:
    """Writes a run's telemetry and CAN log into ``directory``.

    Parameters
    ----------
    directory : Path or None
        Output folder (created); None keeps nothing on disk but still counts rows.
    flush_rows : int
        Rows buffered between writes.
    state_names : sequence of str
        Names of the integer state codes written into the ``state`` column.
    """

    def __init__(self, directory: Path | None, flush_rows: int,
                 state_names: tuple[str, ...]) -> None:
        self.directory = directory
        self._block = RowBlock(flush_rows, len(TELEMETRY_COLUMNS), self._write)
        self.row = self._block.row
        self.put = self._block.put
        self.commit = self._block.commit
        self.rows_written = 0
        self._states = state_names
        self._file = None
        self._writer = None
        self.can_logger: can.Listener | None = None
        self.closed = False
        if directory is not None:
            directory.mkdir(parents=True, exist_ok=True)
            self._file = (directory / "telemetry.csv").open("w", newline="", encoding="utf-8")
            self._writer = csv.writer(self._file)
            self._writer.writerow(TELEMETRY_COLUMNS)
            self.can_logger = RunASCWriter(directory / "can.asc")

    def _write(self, rows: np.ndarray) -> None:
        if self._writer is not None:
            st = COLUMN["state"]
            ints = [COLUMN[c] for c in INTEGER_COLUMNS]
            for r in rows:
                values = [_fmt(v) for v in r]
                values[st] = self._states[int(r[st])]
                for i in ints:
                    if not math.isnan(r[i]):
                        values[i] = str(int(r[i]))
                self._writer.writerow(values)
            self._file.flush()
        self.rows_written += len(rows)

    def flush(self) -> None:
        """Write buffered rows (``row()``/``commit()``) and flush the files."""
        self._block.drain()
        if self.can_logger is not None and hasattr(self.can_logger, "file"):
            f = self.can_logger.file
            if f is not None and not f.closed:
                f.flush()

    def write_summary(self, summary: dict[str, Any]) -> None:
        """Write ``summary.json`` (strict JSON: NaN becomes null)."""
        if self.directory is not None:
            (self.directory / "summary.json").write_text(
                json.dumps(_clean(summary), indent=2, allow_nan=False) + "\n", encoding="utf-8")

    def close(self) -> None:
        """Flush and close the telemetry and the CAN log; safe to call twice."""
        if self.closed:
            return
        self.flush()
        if self._file is not None:
            self._file.close()
        if self.can_logger is not None:
            self.can_logger.stop()
        self.closed = True


def _fmt(v: float) -> str:
    return "" if math.isnan(v) else repr(float(v))


def _clean(obj: Any) -> Any:
    if isinstance(obj, float):
        return None if not math.isfinite(obj) else obj
    if isinstance(obj, dict):
        return {k: _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.generic):
        return _clean(obj.item())
    return obj
