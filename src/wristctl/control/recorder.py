"""Recording of a run: telemetry CSV, the raw CAN traffic, and ``summary.json``.

* ``telemetry.csv`` — one row per control tick, columns in :data:`TELEMETRY_COLUMNS`
  (SI units in the names; ``wristctl schema telemetry`` prints each column's unit and
  meaning).  ``t_s`` is the controller clock [s] from the enable request, read in each
  tick right after the bus was drained: the instant of the feedback columns, and of
  the setpoint sent in the same tick.  The tick copies its row into a preallocated
  ring; a writer thread formats and writes the rows, at least every half second, so
  no tick formats or touches a file.
* ``can.asc`` — every frame sent and received, in python-can's ASC format (readable
  by ``can.LogReader`` and ``can.player``), stamped with the controller's clock and
  written by the same thread.  The bus is one channel: sent and received frames carry
  the same number, python-can's (the SocketCAN interface number plus one:
  ``can0``/``vcan0`` → 1, ``can1`` → 2; every other interface → 1; :func:`log_channel`).
* ``summary.json`` — written by the controller at the end.

:meth:`Recorder.close` writes what is left and closes everything and is safe to call
twice: it runs on every path out of a run, faults and Ctrl-C included.  A write that
fails (a full disk) is kept in :attr:`Recorder.error` naming the file, never raised
from the tick; the summary's ``recording`` reports it with the rows and frames lost.
"""

from __future__ import annotations

import collections
import contextlib
import copy
import datetime
import io
import json
import math
import os
import re
import threading
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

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

    def __init__(self, file: str | Path | TextIO,
                 started: datetime.datetime | None = None) -> None:
        super().__init__(file if hasattr(file, "write") else str(file))
        self._started = started or datetime.datetime.now()

    def log_event(self, message: str, timestamp: float | None = None) -> None:
        """Write an event; the first one opens the trigger block with the run's date."""
        if not self.header_written:
            self.started = self.last_timestamp = timestamp or 0.0
            self.file.write(f"Begin Triggerblock {self._format_header_datetime(self._started)}\n")
            self.header_written = True
            super().log_event("Start of measurement", timestamp)
        super().log_event(message, timestamp)


class _TextBuffer(io.StringIO):
    """Where the ASC writer formats: the recorder's writer takes the text out and
    writes it to the file itself, so a failed write is handled in one place."""

    def close(self) -> None:
        """Kept open: the text written by the ASC writer's ``stop`` is still taken."""

    def take(self) -> str:
        """The text written since the last call."""
        text = self.getvalue()
        self.seek(0)
        self.truncate(0)
        return text


class _Sink:
    """One output file written in whole pieces with ``os.write``.

    A write that fails (a full disk, a file-size limit) truncates the file back to
    the end of the last whole piece, so what was written stays readable, and keeps
    the error (naming the file); later writes are dropped.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self.size = 0
        self.error: str | None = None

    def write(self, text: str) -> int | None:
        """Append ``text``; returns None when all of it was written, else how many of
        its lines were kept (the file is cut after the last whole line that reached
        it) and :attr:`error` is set."""
        if self.error is not None:
            return 0
        data = text.encode("utf-8")
        view = memoryview(data)
        done = 0
        try:
            while done < len(data):
                done += os.write(self.fd, view[done:])
        except OSError as exc:
            self.error = f"could not write {self.path}: {exc.strerror or exc}"
            kept = data.rfind(b"\n", 0, done) + 1
            with contextlib.suppress(OSError):
                os.ftruncate(self.fd, self.size + kept)
            self.size += kept
            return data.count(b"\n", 0, kept)
        self.size += len(data)
        return None

    def close(self) -> None:
        """Close the file (its content is already with the operating system)."""
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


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
    no deadline), which waits for room and, at each wake-up, for the block before,
    so what is written and where a failed write stops the run do not depend on the
    threads' timing.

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
        Without a ``directory`` the ring has one row (each is counted as committed).
    """

    def __init__(self, directory: Path | None, flush_rows: int,
                 state_names: tuple[str, ...], *, flush_interval_s: float = 0.5,
                 buffer_rows: int | None = None) -> None:
        if flush_rows < 1 or not flush_interval_s > 0:
            raise ValueError(f"need flush_rows >= 1 and flush_interval_s > 0, got "
                             f"{flush_rows}, {flush_interval_s}")
        # Nothing reads a row without a file: one slot, reused, where a ring would fault
        # in (NaN-fill) megabytes before the run for nothing.
        cap = 1 if directory is None else max(int(buffer_rows or 16 * flush_rows), flush_rows)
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
        self.rows_written = 0  # rows in telemetry.csv (rows handed on, without a file)
        self.lossless = False
        self._states = state_names
        self.error: str | None = None
        self.errors: list[str] = []
        self.closed = False
        self.can_logger: FrameQueue | None = None
        self._telemetry: _Sink | None = None
        self._can: _Sink | None = None
        self._asc: RunASCWriter | None = None
        self._thread: threading.Thread | None = None
        self._wake = threading.Event()
        self._room = threading.Condition()
        self._stopping = False
        self.frames_written = 0
        if directory is not None:
            directory.mkdir(parents=True, exist_ok=True)
            self._telemetry = _Sink(directory / "telemetry.csv")
            self._can = _Sink(directory / "can.asc")
            if self._telemetry.write(",".join(TELEMETRY_COLUMNS) + _EOL) is not None:
                self._error(self._telemetry.error)
            self._asc_text = _TextBuffer()
            self._asc = RunASCWriter(self._asc_text)
            self.can_logger = FrameQueue(cap * 4)
            self._thread = threading.Thread(target=self._run_writer, name="wristctl-recorder",
                                            daemon=True)
            self._thread.start()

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
                self.rows_written = self._head
            elif self._head >= self._wake_at:
                if self.lossless:  # the block before this one is written first
                    self._wait_until_written(self._wake_at - self._flush_rows)
                self._wake_at = self._head + self._flush_rows
                self._wake.set()
        self._pending = None

    def _wait_until_written(self, rows: int) -> None:
        """Simulated clock: wait until the writer has handed on the first ``rows`` rows
        (or failed), so a failed write reaches the tick at a fixed point of the run, at
        most two blocks after it, whatever the threads' timing."""
        with self._room:
            while (self._tail < rows and self.error is None
                   and self._thread.is_alive()):
                self._wake.set()
                self._room.wait(0.1)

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
            if self._telemetry.error is not None:
                self._discard_rows()
            self._write_pending()
            if stopping:
                return

    def _write_pending(self) -> None:
        """Write what waits, in small batches (the tick's thread gets the interpreter
        between them); each batch reaches the operating system in one write."""
        st = COLUMN["state"]
        names = self._states
        head = self._head
        while self._tail < head:
            a = self._tail
            n = min(_BATCH_LOSSLESS if self.lossless else _BATCH, head - a,
                    self._cap - a % self._cap)
            lines = []
            for r in self._ring[a % self._cap:a % self._cap + n].tolist():
                state = names[int(r[st])]
                ints = [(i, r[i]) for i in _INTS if r[i] == r[i]]  # filled integer columns
                r[:] = ["" if v != v else repr(v) for v in r]
                r[st] = state
                for i, v in ints:
                    r[i] = str(int(v))
                lines.append(",".join(r))
            kept = self._telemetry.write(_EOL.join(lines) + _EOL)
            if kept is not None:
                self.rows_written += kept
                self._error(self._telemetry.error)
                with self._room:
                    self._tail = a + kept
                self._discard_rows()
                break
            self.rows_written += n
            with self._room:
                self._tail = a + n
                self._room.notify_all()
            time.sleep(0)
        frames = self.can_logger.frames
        while frames:
            k = 0
            while frames and k < _BATCH:
                self._asc.on_message_received(frames.popleft())
                k += 1
            kept = self._can.write(self._asc_text.take())
            if kept is None:
                self.frames_written += k
            else:  # one line a frame (the first piece also holds the header's lines)
                self.frames_written += min(k, kept)
                self._error(self._can.error)
                self.can_logger.dropped += k - min(k, kept) + len(frames)
                frames.clear()
            time.sleep(0)
        with self._room:
            self._flushed = head
            self._room.notify_all()

    def _error(self, error: str | None) -> None:
        if error is not None and error not in self.errors:
            self.errors.append(error)
            if self.error is None:
                self.error = error

    def _discard_rows(self) -> None:
        """After a failed telemetry write: count what waits as lost and free the ring."""
        with self._room:
            self.rows_lost += self._head - self._tail
            self._tail = self._head
            self._room.notify_all()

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
            "rows_written": self.rows_written,
            "rows_lost": self.rows_lost,
            "frames_written": self.frames_written,
            "frames_lost": 0 if q is None else q.dropped,
            "errors": list(self.errors),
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
        if self._thread is None:
            return
        self._stopping = True
        self._wake.set()
        self._thread.join()
        self._asc.stop()  # "End TriggerBlock" into its text
        if self._can.write(self._asc_text.take()) is not None:
            self._error(self._can.error)
        self._telemetry.close()
        self._can.close()


_INTS = tuple(COLUMN[c] for c in INTEGER_COLUMNS)
"""Telemetry columns written as integers (empty when never filled, as every other)."""
_EOL = "\r\n"
"""Line ending of telemetry.csv (the csv module's, as before)."""
_BATCH = 16
"""Rows (or frames) the writer formats between two yields of the interpreter: a
real-time tick that wakes while the writer holds the interpreter waits at most this
long (~0.1 ms), not Python's 5 ms switch interval."""
_BATCH_LOSSLESS = 256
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
