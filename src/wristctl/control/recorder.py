"""Recording of a run: telemetry CSV, the raw CAN traffic, and ``summary.json``.

* ``telemetry.csv`` — one row per control tick, columns in :data:`TELEMETRY_COLUMNS`
  (SI units in the names; README *Recording*).  The tick copies its row into a
  preallocated ring; a writer thread formats and writes the rows, at least every
  half second, so no tick formats or touches a file.
* ``can.asc`` — every frame sent and received, in python-can's ASC format (readable
  by ``can.LogReader`` and ``can.player``), stamped with the controller's clock and
  written by the same thread.
* ``summary.json`` — written by the controller at the end.

:meth:`Recorder.close` writes what is left and closes everything and is safe to call
twice: it runs on every path out of a run, faults and Ctrl-C included.  A write that
fails (a full disk) is kept in :attr:`Recorder.error` naming the file, never raised
from the tick; the summary's ``recording`` reports it with the rows and frames lost.
"""

from __future__ import annotations

import collections
import copy
import csv
import datetime
import json
import math
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import numpy as np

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
    """

    def __init__(self, bus: can.BusABC, listener: can.Listener | None,
                 clock: Callable[[], float]) -> None:
        self._inner = bus
        self._listener = listener
        self._clock = clock
        self.channel_info = f"recording({getattr(bus, 'channel_info', '?')})"
        super().__init__(channel=None)

    def _log(self, msg: can.Message, is_rx: bool) -> None:
        if self._listener is None:
            return
        entry = copy.copy(msg)
        entry.timestamp = self._clock()
        entry.is_rx = is_rx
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


class FrameQueue(can.Listener):
    """A listener that only queues frames: the recorder's writer thread logs them.

    The tick that sends or receives a frame pays one ``deque.append``; the ASC
    formatting and the file write happen on the writer thread.  Beyond ``capacity``
    waiting frames a frame is counted in :attr:`dropped` instead of queued.
    """

    def __init__(self, capacity: int) -> None:
        self.frames: collections.deque[can.Message] = collections.deque()
        self.capacity = int(capacity)
        self.dropped = 0
        self.on_queued: Callable[[], None] | None = None

    def on_message_received(self, msg: can.Message) -> None:
        """Queue ``msg`` for the writer (or count it as dropped when the queue is full)."""
        if len(self.frames) >= self.capacity:
            self.dropped += 1
            return
        self.frames.append(msg)

    def stop(self) -> None:
        """Nothing to close: the recorder owns the file."""


class Recorder:
    """Writes a run's telemetry and CAN log into ``directory`` from a writer thread.

    The control tick only copies its row into a preallocated ring (:meth:`put`,
    :meth:`commit`) and queues its frames (:attr:`can_logger`); a writer thread
    formats and writes them, woken when ``flush_rows`` rows wait and at least every
    ``flush_interval_s``, flushing both files each time, so a killed process loses
    at most that long of recording.  A writer that falls behind never stalls the
    tick: a row or frame that finds the ring full is counted as lost
    (:meth:`report`), unless ``lossless`` (a simulated clock, where waiting costs
    no deadline), which waits for room.

    A write that fails (a full disk) stops the writer and is kept in
    :attr:`error`, naming the file; the controller polls it and stops the run.

    Parameters
    ----------
    directory : Path or None
        Output folder (created); None keeps nothing on disk but still counts rows.
    flush_rows : int
        Rows waiting that wake the writer before its interval.
    state_names : sequence of str
        Names of the integer state codes written into the ``state`` column.
    flush_interval_s : float
        The longest time between two writes [s] (wall clock).
    buffer_rows : int, optional
        Ring capacity [rows] (default 16 × ``flush_rows``); as many frames may wait.
    """

    def __init__(self, directory: Path | None, flush_rows: int,
                 state_names: tuple[str, ...], *, flush_interval_s: float = 0.5,
                 buffer_rows: int | None = None) -> None:
        if flush_rows < 1 or not flush_interval_s > 0:
            raise ValueError(f"need flush_rows >= 1 and flush_interval_s > 0, got "
                             f"{flush_rows}, {flush_interval_s}")
        cap = max(int(buffer_rows or 16 * flush_rows), flush_rows)
        self.directory = directory
        self._ring = np.full((cap, len(TELEMETRY_COLUMNS)), np.nan)
        self._spill = np.full(len(TELEMETRY_COLUMNS), np.nan)  # a row with no room
        self._cap = cap
        self._head = 0  # rows committed (the tick's count)
        self._tail = 0  # rows handed to the file (the writer's count)
        self._flushed = 0  # rows flushed to the operating system
        self._pending: np.ndarray | None = None  # the row put and not yet committed
        self._wake_at = flush_rows
        self._flush_rows = int(flush_rows)
        self._interval = float(flush_interval_s)
        self.rows_lost = 0
        self.lossless = False
        self._states = state_names
        self.error: str | None = None
        self.closed = False
        self.can_logger: FrameQueue | None = None
        self._file = None
        self._asc: RunASCWriter | None = None
        self._thread: threading.Thread | None = None
        self._wake = threading.Event()
        self._room = threading.Condition()
        self._stopping = False
        self.frames_written = 0
        if directory is not None:
            directory.mkdir(parents=True, exist_ok=True)
            self._file = (directory / "telemetry.csv").open("w", newline="", encoding="utf-8")
            self._writer = csv.writer(self._file)
            self._writer.writerow(TELEMETRY_COLUMNS)
            self._file.flush()
            self._asc = RunASCWriter(directory / "can.asc")
            self.can_logger = FrameQueue(cap * 4)
            self._thread = threading.Thread(target=self._run_writer, name="wristctl-recorder",
                                            daemon=True)
            self._thread.start()

    @property
    def rows_written(self) -> int:
        """Rows committed and handed on (written to the file, when there is one)."""
        return self._tail

    # ------------------------------------------------------------- the tick's side
    def row(self) -> np.ndarray:
        """The next row (NaN-filled); fill the columns that apply, then :meth:`commit`."""
        r = self._slot()
        r.fill(np.nan)
        return r

    def put(self, values: np.ndarray) -> np.ndarray:
        """Copy a whole row into the next slot and return it (commit it afterwards)."""
        r = self._slot()
        r[:] = values
        return r

    def _slot(self) -> np.ndarray:
        h = self._head
        if h - self._tail >= self._cap and self.lossless and self._thread is not None:
            self._wait_for_room(h)
        if h - self._tail >= self._cap:
            self._pending = self._spill
        else:
            self._pending = self._ring[h % self._cap]
        return self._pending

    def commit(self) -> None:
        """Keep the row; wakes the writer once ``flush_rows`` rows wait."""
        if self._pending is self._spill:
            self.rows_lost += 1
        else:
            self._head += 1
            if self._thread is None:
                self._tail = self._head
            elif self._head >= self._wake_at:
                self._wake_at = self._head + self._flush_rows
                self._wake.set()
        self._pending = None

    def _wait_for_room(self, h: int) -> None:
        with self._room:
            while (h - self._tail >= self._cap and self.error is None
                   and self._thread.is_alive()):
                self._wake.set()
                self._room.wait(0.1)

    # ----------------------------------------------------------- the writer's side
    def _run_writer(self) -> None:
        while True:
            self._wake.wait(self._interval)
            self._wake.clear()
            stopping = self._stopping
            self._write_pending()
            if stopping:
                return

    def _write_pending(self) -> None:
        """Write what waits, in small batches (the tick's thread gets the interpreter
        between them), then flush both files."""
        if self.error is not None:
            self._discard()
            return
        st = COLUMN["state"]
        names = self._states
        try:
            head = self._head
            while self._tail < head:
                a = self._tail
                n = min(_BATCH_LOSSLESS if self.lossless else _BATCH, head - a,
                        self._cap - a % self._cap)
                block = self._ring[a % self._cap:a % self._cap + n].tolist()
                for r in block:
                    s = r[st]
                    r[:] = ["" if v != v else repr(v) for v in r]
                    r[st] = names[int(s)]
                where = "telemetry.csv"
                self._writer.writerows(block)
                with self._room:
                    self._tail = a + n
                    self._room.notify_all()
                time.sleep(0)
            frames = self.can_logger.frames
            where = "can.asc"
            k = 0
            while frames:
                self._asc.on_message_received(frames.popleft())
                self.frames_written += 1
                k += 1
                if k % _BATCH == 0:
                    time.sleep(0)
            where = "telemetry.csv"
            self._file.flush()
            where = "can.asc"
            self._asc.file.flush()
            with self._room:
                self._flushed = head
                self._room.notify_all()
        except OSError as exc:
            self.error = f"could not write {self.directory / where}: {exc.strerror or exc}"
            self._discard()

    def _discard(self) -> None:
        """After a failed write: count what waits as lost and free the ring."""
        with self._room:
            self.rows_lost += self._head - self._tail
            self._tail = self._head
            self._room.notify_all()
        if self.can_logger is not None:
            self.can_logger.dropped += len(self.can_logger.frames)
            self.can_logger.frames.clear()

    # ------------------------------------------------------------------ the end
    def flush(self, timeout_s: float = 10.0) -> None:
        """Wait (at most ``timeout_s``) until every row committed so far is written and
        flushed to the operating system."""
        if self._thread is None or not self._thread.is_alive():
            return
        target = self._head
        with self._room:
            self._wake.set()
            self._room.wait_for(lambda: self._flushed >= target or self.error is not None,
                                timeout_s)

    def report(self) -> dict[str, Any]:
        """What was recorded and lost: the summary's ``recording``."""
        q = self.can_logger
        return {
            "directory": None if self.directory is None else str(self.directory),
            "rows_written": self._tail,
            "rows_lost": self.rows_lost,
            "frames_written": self.frames_written,
            "frames_lost": 0 if q is None else q.dropped,
            "errors": [] if self.error is None else [self.error],
        }

    def write_summary(self, summary: dict[str, Any]) -> str | None:
        """Write ``summary.json`` (strict JSON: NaN becomes null).

        Returns
        -------
        str or None
            Why the file could not be written (naming it), or None when it was.
            The caller reports it: a full disk must not lose the printed summary.
        """
        if self.directory is None:
            return None
        path = self.directory / "summary.json"
        try:
            path.write_text(json.dumps(_clean(summary), indent=2, allow_nan=False) + "\n",
                            encoding="utf-8")
        except OSError as exc:
            return f"could not write {path}: {exc.strerror or exc}"
        return None

    def close(self) -> None:
        """Write everything left, stop the writer, close the files; safe to call twice."""
        if self.closed:
            return
        self.closed = True
        if self._thread is not None:
            self._stopping = True
            self._wake.set()
            self._thread.join()
        for f, name in ((self._file, "telemetry.csv"), (self._asc, "can.asc")):
            if f is None:
                continue
            try:
                f.close() if name == "telemetry.csv" else f.stop()
            except OSError as exc:
                if self.error is None:
                    self.error = (f"could not write {self.directory / name}: "
                                  f"{exc.strerror or exc}")


_BATCH = 16
"""Rows (or frames) the writer formats between two yields of the interpreter: a
real-time tick that wakes while the writer holds the interpreter waits at most this
long (~0.1 ms), not Python's 5 ms switch interval."""
_BATCH_LOSSLESS = 1024
"""The same on a simulated clock, where no tick has a deadline but the writer must
keep pace with a loop that never sleeps."""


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
