"""Progress lines on stderr for work that takes more than a moment.

On a terminal the line is rewritten in place (carriage return) at every update.
Anywhere else — a CI log, ``2>log`` — a whole line is written at most every
``interval_s`` seconds and never a carriage return, so the log shows the work
advancing and stays readable; the last state is written when the line is closed.
Progress never goes to stdout, so ``--json`` output stays clean.

One helper for every command: :class:`ProgressLine` draws any text,
:class:`SceneProgress` is the ``progress(elapsed_s, total_s, state)`` callable that
:func:`wristctl.session.run_scene` and the calibration sweep take.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from types import TracebackType
from typing import TextIO

DEFAULT_INTERVAL_S = 5.0
"""Off a terminal: the shortest time between two progress lines [s]."""

_open_line: ProgressLine | None = None  # the terminal line a \r would overwrite, if any


class ProgressLine:
    """One progress line on a stream (stderr by default).

    Parameters
    ----------
    stream : text stream, optional
        Where to write; ``sys.stderr`` (looked up now) when None.
    interval_s : float
        Off a terminal, the shortest time between two lines [s].
    clock : callable
        Monotonic time [s] for that interval (tests pass a fake one).
    tty : bool, optional
        Whether the stream is a terminal; asked of the stream when None.
    """

    def __init__(self, stream: TextIO | None = None, *, interval_s: float = DEFAULT_INTERVAL_S,
                 clock: Callable[[], float] = time.monotonic, tty: bool | None = None) -> None:
        if not interval_s >= 0.0:
            raise ValueError(f"interval_s must be >= 0 s, got {interval_s}")
        self.stream = sys.stderr if stream is None else stream
        self.interval_s = float(interval_s)
        self._clock = clock
        self.tty = bool(self.stream.isatty()) if tty is None else tty
        self._width = 0          # length of the text on the open terminal line
        self._last_t: float | None = None
        self._pending: str | None = None  # latest text not yet written (off a terminal)

    def update(self, text: str) -> None:
        """Show ``text`` as the current state."""
        if self.tty:
            global _open_line
            if _open_line is not None and _open_line is not self:
                _open_line._end_terminal_line()  # a nested task (e.g. a table build)
            self.stream.write("\r" + text.ljust(self._width))
            self._width = len(text)
            self.stream.flush()
            _open_line = self
            return
        now = self._clock()
        if self._last_t is None or now - self._last_t >= self.interval_s:
            self._write_line(text)
            self._last_t = now
        else:
            self._pending = text

    def note(self, text: str) -> None:
        """Write ``text`` as a line of its own, now (ends an open terminal line first)."""
        self._end_terminal_line()
        self._write_line(text)

    def close(self) -> None:
        """End the line: a newline on a terminal, the last unwritten state elsewhere."""
        self._end_terminal_line()
        if self._pending is not None:
            self._write_line(self._pending)

    def __enter__(self) -> ProgressLine:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def _end_terminal_line(self) -> None:
        global _open_line
        if self.tty and self._width:
            self.stream.write("\n")
            self.stream.flush()
            self._width = 0
        if _open_line is self:
            _open_line = None

    def _write_line(self, text: str) -> None:
        if _open_line is not None:
            _open_line._end_terminal_line()  # never append to another line's text
        self.stream.write(text + "\n")
        self.stream.flush()
        self._pending = None


class SceneProgress(ProgressLine):
    """``progress(elapsed_s, total_s, state)`` of a running scene, as a progress line.

    A drop-in for the ``progress`` argument of ``run_scene`` and ``run_sweep``; call
    :meth:`close` (or use it in a ``with`` block) when the run ends.
    """

    def __call__(self, elapsed_s: float, total_s: float, state: str) -> None:
        self.update(f"  {elapsed_s:6.1f} / {total_s:6.1f} s  {state}")
