"""The host side of an slcan (LAWICEL) CAN–USB adapter: python-can's ``slcan`` bus,
with what a controller needs from it.

python-can's :class:`can.interfaces.slcan.slcanBus` opens the port, sets the bit rate,
opens and closes the channel and transmits; :class:`SlcanHostBus` wraps it, unchanged,
and receives itself, for three measured problems of python-can's receive:

* it reads the port one byte per pyserial call: 134–142 µs of CPU per received frame,
  which at 1 kHz with three drives is most of the cycle.  :class:`SlcanHostBus`
  reads every byte waiting in one call and splits the lines with the project's slcan
  codec (:mod:`wristctl.canbus.slcan_lines`, the one the emulated adapter speaks);
* ``recv(timeout=0)`` returns ``None`` for every reply line (the ``\r``, ``z\r``
  or ``Z\r`` an adapter answers to each transmitted frame), so a caller that drains
  "until None" stopped at the first reply with frames still waiting behind it; here
  None means nothing is left;
* its read of an empty port blocks for the port's own timeout (1 ms) even under
  ``timeout=0``; here the wait is a ``select`` on the port.

It also counts what python-can throws away: BELL (the adapter refused a command, e.g.
its transmit buffer is full) in :attr:`SlcanHostBus.refused`, and lines that are
neither a frame nor a reply in :attr:`SlcanHostBus.malformed`.

And its errors name the adapter: a port that fails (the adapter unplugged, its
terminal closed) raises :class:`AdapterError` ("slcan adapter PATH: ...") with the
serial error, where python-can says only "Could not read from serial device"; it is
a ``can.CanOperationError`` for python-can's callers and a
:class:`~wristctl.errors.CommunicationError` for wristctl's (the controller then
records a communication fault and stops what it can reach).
After such a failure :meth:`~SlcanHostBus.shutdown` closes the port without the
``C`` command it can no longer send.  :func:`wristctl.cli.bus_options.open_bus` wraps
every ``--interface slcan`` bus.
"""

from __future__ import annotations

import select
import time
from typing import Any

import can

from wristctl.canbus.slcan_lines import parse_frame
from wristctl.errors import CommunicationError


class AdapterError(can.CanOperationError, CommunicationError):
    """The adapter's serial port failed (unplugged, powered off, its terminal closed)."""


MIN_WRITE_TIMEOUT_S = 0.05
"""Shortest bound on one serial write [s] (see :meth:`SlcanHostBus.send`)."""


class SlcanHostBus(can.BusABC):
    """python-can's slcan bus, drained completely and with errors naming the adapter.

    Parameters
    ----------
    inner : can.BusABC
        An open ``can.Bus(interface="slcan", ...)``; shut down with this bus.
    channel : str
        The serial port (for the messages).
    """

    def __init__(self, inner: can.BusABC, channel: str, **kwargs: Any) -> None:
        self._inner = inner
        self.lost: BaseException | None = None
        self._pending = bytearray()  # bytes read, not yet a whole line
        self.refused = 0  #: BELL lines: the adapter refused a command
        self.malformed = 0  #: lines neither a frame nor a reply
        self.channel_info = f"slcan adapter {channel}"
        super().__init__(channel=channel, **kwargs)

    def _failed(self, exc: BaseException, doing: str) -> AdapterError:
        cause = exc.__cause__  # python-can raises its errors from the serial one
        why = f"{exc} ({type(cause).__name__}: {cause})" if cause is not None else str(exc)
        self.lost = exc
        return AdapterError(
            f"{self.channel_info}: {doing} failed: {why}; is the adapter plugged in and "
            "powered?")

    def _port(self) -> Any:
        return self._inner.serialPortOrig  # python-can's slcanBus: the pyserial port

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        deadline = None if timeout is None else time.monotonic() + timeout
        port = self._port()
        try:
            while True:
                msg = self._next_frame()
                if msg is not None:
                    return msg, False
                waiting = port.in_waiting
                if waiting:
                    self._pending += port.read(waiting)  # one call for every byte waiting
                    continue
                remaining = None if deadline is None else deadline - time.monotonic()
                if remaining is not None and remaining <= 0.0:
                    return None, False
                ready, _, _ = select.select([port.fileno()], [], [], remaining)
                if not ready:
                    return None, False
        except (can.CanError, OSError, ValueError) as exc:  # ValueError: a closed port
            raise self._failed(exc, "receive") from exc

    def _next_frame(self) -> can.Message | None:
        """The first frame among the whole lines read; replies are skipped, BELL and
        malformed lines counted.  None when no whole frame line is left."""
        pending = self._pending
        while pending:
            cr, bell = pending.find(b"\r"), pending.find(b"\a")
            end = cr if bell < 0 or 0 <= cr < bell else bell
            if end < 0:
                return None  # the rest of a line is still on its way
            line = bytes(pending[:end])
            del pending[:end + 1]
            if end == bell:
                self.refused += 1
                continue
            if line[:1] not in (b"t", b"T", b"r", b"R"):
                if line not in (b"", b"z", b"Z"):  # done, frame queued
                    self.malformed += 1
                continue
            try:
                msg = parse_frame(line.decode("ascii"), timestamp=None)
            except (ValueError, UnicodeDecodeError):
                self.malformed += 1
                continue
            msg.timestamp = time.time()  # as python-can stamps a received slcan frame
            return msg
        return None

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Transmit through the adapter (errors name it).

        The serial write is bounded by at least :data:`MIN_WRITE_TIMEOUT_S`: pyserial
        raises "Write timeout" whenever the write call as a whole took longer than
        its timeout, even after every byte was written (it reads the clock after the
        write), so the driver's 1 ms bound turned any 1 ms preemption into a failed,
        then re-sent (duplicated) frame.  A write into the port's buffer that really
        waits that long means the adapter has stopped reading: an error all the same.
        """
        if timeout is not None:
            timeout = max(timeout, MIN_WRITE_TIMEOUT_S)
        try:
            self._inner.send(msg, timeout=timeout)
        except (can.CanError, OSError) as exc:
            raise self._failed(exc, "send") from exc

    def shutdown(self) -> None:
        """Close the channel and the port; after a failure, only the port."""
        if self._is_shutdown:
            return
        super().shutdown()
        if self.lost is None:
            # python-can writes the close command with the last send's bound
            self._port().write_timeout = MIN_WRITE_TIMEOUT_S
            self._inner.shutdown()
            return
        # The port is gone (already reported): the close command cannot be sent.
        can.BusABC.shutdown(self._inner)  # the base class's part: no serial I/O
        self._port().close()
