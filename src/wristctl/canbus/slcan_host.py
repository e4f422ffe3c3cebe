"""The host side of an slcan (LAWICEL) CAN–USB adapter: python-can's ``slcan`` bus,
with two things a controller needs from it.

python-can's :class:`can.interfaces.slcan.slcanBus` returns ``None`` from
``recv(timeout=0)`` for every reply line it reads that is not a frame (the ``\\r``,
``z\\r`` or ``Z\\r`` an adapter answers to each transmitted frame), so a caller that
drains "until None" stops at the first reply with the frames behind it still
waiting: at a 200 Hz loop with three commands per cycle the feedback falls further
behind every cycle.  :class:`SlcanHostBus` keeps reading while the serial port has
bytes waiting, so ``recv(timeout=0)`` returns None only when nothing is left; and
it waits for bytes itself (``select`` on the port), because python-can's read of an
empty port blocks for the port's own timeout (1 ms) even under ``timeout=0``: a
controller polling once per cycle lost a millisecond per cycle (measured: tick
compute p50 3.9 ms at 200 Hz against 0.46 ms over udp_multicast).

And its errors name the adapter: a port that fails (the adapter unplugged, its
terminal closed) raises :class:`AdapterError` ("slcan adapter PATH: ...") with the
serial error, where python-can says only "Could not read from serial device"; it is
a ``can.CanOperationError`` for python-can's callers and a
:class:`~wristctl.errors.CommunicationError` for wristctl's (the controller then
records a communication fault and stops what it can reach).
After such a failure :meth:`~SlcanHostBus.shutdown` closes the port without the
``C`` command it can no longer send.  The wrapped bus is python-can's, unchanged;
:func:`wristctl.cli.bus_options.open_bus` wraps every ``--interface slcan`` bus.
"""

from __future__ import annotations

import select
import time
from typing import Any

import can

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
                if port.in_waiting == 0:
                    # Wait here, not in python-can: its read of an empty port blocks for
                    # the port's own timeout (1 ms) even when asked not to wait.
                    remaining = None if deadline is None else deadline - time.monotonic()
                    if remaining is not None and remaining <= 0.0:
                        return None, False
                    ready, _, _ = select.select([port.fileno()], [], [], remaining)
                    if not ready:
                        return None, False
                msg = self._inner.recv(timeout=0.0)
                if msg is not None:
                    return msg, False
                # None: a reply line (not a frame) was read, or a frame is incomplete
        except (can.CanError, OSError, ValueError) as exc:  # ValueError: a closed port
            raise self._failed(exc, "receive") from exc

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
