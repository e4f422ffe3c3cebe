"""An in-process CAN channel for the built-in virtual wrist.

python-can's ``virtual`` interface deep-copies every frame and stamps it with the
wall clock; inside one process on a simulated clock both are pure cost (a third of
a simulated run's time went to ``deepcopy``).  :class:`LoopbackChannel` connects
ordinary :class:`can.BusABC` endpoints that hand each receiver its own copy of a
frame and keep the sender's timestamp, so runs are deterministic and cheaper.  It
is thread-safe, so the real-time virtual wrist (a thread) can use it too.  Anything
that speaks python-can can use it; ``--interface virtual`` remains available.
"""

from __future__ import annotations

import collections
import threading

import can


class LoopbackChannel:
    """A named in-process channel; every connected bus receives the others' frames."""

    def __init__(self, name: str = "loopback") -> None:
        self.name = name
        # Replaced, never mutated, so a sender can iterate it without the lock.
        self._buses: tuple[LoopbackBus, ...] = ()
        self._lock = threading.Lock()

    def connect(self, *, receive_own_messages: bool = False) -> LoopbackBus:
        """A new endpoint on this channel (close it with ``shutdown`` or ``with``)."""
        bus = LoopbackBus(self, receive_own_messages)
        with self._lock:
            self._buses = (*self._buses, bus)
        return bus

    def _detach(self, bus: LoopbackBus) -> None:
        with self._lock:
            self._buses = tuple(b for b in self._buses if b is not bus)


_new_message = can.Message.__new__


def received_copy(msg: can.Message, channel: str) -> can.Message:
    """What a receiver gets for ``msg``: a new ``can.Message`` with ``is_rx`` set, on
    ``channel``, with the sender's timestamp and no FD flags.

    Equal to ``can.Message(timestamp=..., ..., data=msg.data, is_rx=True,
    channel=channel, check=False)`` (the payload array shared, as there), filled in
    slot by slot: the constructor's keyword handling cost more than the rest of a
    frame's trip through the channel.
    """
    out = _new_message(can.Message)
    out.timestamp = msg.timestamp
    out.arbitration_id = msg.arbitration_id
    out.is_extended_id = msg.is_extended_id
    out.is_remote_frame = msg.is_remote_frame
    out.is_error_frame = msg.is_error_frame
    out.channel = channel
    out.is_fd = False
    out.is_rx = True
    out.bitrate_switch = False
    out.error_state_indicator = False
    data = msg.data
    out.data = data if isinstance(data, bytearray) else (
        bytearray() if data is None else bytearray(data))
    out.dlc = msg.dlc
    return out


class LoopbackBus(can.BusABC):
    """One endpoint of a :class:`LoopbackChannel` (make it with ``channel.connect()``)."""

    def __init__(self, channel: LoopbackChannel, receive_own_messages: bool) -> None:
        self._channel = channel
        self.receive_own_messages = receive_own_messages
        self._queue: collections.deque[can.Message] = collections.deque()
        self._ready = threading.Condition()
        self._waiters = 0  # threads blocked in recv (only they need a notify)
        self._closed = False
        self.channel_info = f"loopback {channel.name}"
        super().__init__(channel=channel.name)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Deliver a copy of ``msg`` to every other endpoint.

        Each receiver gets a frame of its own (:func:`received_copy`): python-can lets
        a sender reuse or restamp its message after ``send``, and a receiver's flags
        (``is_rx``, ``channel``) are not the sender's.
        """
        if self._closed:
            raise can.CanOperationError(f"{self.channel_info} is shut down")
        channel = self._channel
        for bus in channel._buses:
            if bus is self and not bus.receive_own_messages:
                continue
            bus._queue.append(received_copy(msg, channel.name))
            # A reader counts itself as waiting (under the condition) before it checks
            # the queue, so a reader that is not counted yet will see this frame.
            if bus._waiters:
                with bus._ready:
                    bus._ready.notify()

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """Next frame, waiting up to ``timeout`` s (``BusABC.recv`` when filters are set)."""
        if self._filters is None:
            # What BusABC.recv returns, minus its overhead: the next frame, or None
            # at once for a poll of an empty queue.
            if self._queue:
                return self._queue.popleft()
            if timeout == 0:
                return None
        return super().recv(timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if self._queue:
            return self._queue.popleft(), False
        if timeout == 0:
            return None, False
        with self._ready:
            self._waiters += 1
            try:
                self._ready.wait_for(lambda: bool(self._queue) or self._closed, timeout)
            finally:
                self._waiters -= 1
            return (self._queue.popleft() if self._queue else None), False

    def shutdown(self) -> None:
        """Leave the channel; safe to call twice."""
        if not self._closed:
            self._closed = True
            self._channel._detach(self)
            with self._ready:
                self._ready.notify_all()
        super().shutdown()
