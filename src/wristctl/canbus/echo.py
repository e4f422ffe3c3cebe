"""Keep a host's own frames out of what it receives, on a medium that echoes them.

python-can's ``udp_multicast`` interface delivers every frame to every member of the
multicast group, the sender included (IP multicast loops back by default, and the
interface does not implement ``receive_own_messages=False``).  To the driver and the
CAN log those echoes would look like frames received from the bus: another host
commanding the drives.  :class:`EchoFilterBus` tags every frame it sends with a
channel name unique to it (the interface carries ``channel`` inside the datagram)
and drops, and counts, the received frames that carry the tag.  A SocketCAN bus does
not echo (its ``receive_own_messages`` defaults to False); :func:`without_self_echo`
wraps only the buses that do.
"""

from __future__ import annotations

import copy
import time
import uuid

import can

__all__ = ["EchoFilterBus", "echoes_own_frames", "without_self_echo"]


def echoes_own_frames(bus: can.BusABC) -> bool:
    """True for an interface that delivers a sender's frames back to it
    (python-can's ``udp_multicast``)."""
    try:
        from can.interfaces.udp_multicast import UdpMulticastBus
    except ImportError:  # an install without the interface cannot have opened one
        return False
    return isinstance(bus, UdpMulticastBus)


class EchoFilterBus(can.BusABC):
    """A pass-through bus that drops the echoes of the frames sent through it.

    Parameters
    ----------
    bus : can.BusABC
        The echoing bus; not closed by this wrapper.

    Attributes
    ----------
    echoes : int
        Own frames received back and dropped.
    tag : str
        The channel name this wrapper's frames carry.
    """

    def __init__(self, bus: can.BusABC) -> None:
        self._inner = bus
        self.tag = f"wristctl-{uuid.uuid4().hex}"
        self.echoes = 0
        self.channel_info = f"echo-filtered({getattr(bus, 'channel_info', '?')})"
        super().__init__(channel=None)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send a copy of ``msg`` tagged with :attr:`tag` (``msg`` is not changed)."""
        out = copy.copy(msg)
        out.channel = self.tag
        self._inner.send(out, timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        deadline = None if timeout is None else time.monotonic() + timeout
        wait = timeout
        while True:
            msg = self._inner.recv(wait)
            if msg is None or msg.channel != self.tag:
                return msg, False
            self.echoes += 1
            if deadline is not None:
                wait = max(0.0, deadline - time.monotonic())

    def shutdown(self) -> None:
        """Detach; the wrapped bus stays open (its owner closes it)."""
        super().shutdown()


def without_self_echo(bus: can.BusABC) -> can.BusABC:
    """``bus`` wrapped in an :class:`EchoFilterBus` if it echoes its own frames,
    otherwise ``bus`` itself."""
    return EchoFilterBus(bus) if echoes_own_frames(bus) else bus
