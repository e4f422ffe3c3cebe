"""A CAN bus timing model on the simulated clock: bit times, arbitration, load, queueing.

python-can's ``virtual`` interface delivers every frame instantly, so an overloaded
schedule looks fine in simulation.  :class:`SimMedium` is a shared classical-CAN
medium on a :class:`~wristctl.clock.SimClock`:

* a frame occupies the bus for ``bits / bitrate`` seconds, where ``bits`` comes from
  :func:`wristctl.canbus.busload.frame_bits` (intermission included) with stuffing
  ``"worst"`` (the worst case), ``"none"``, or ``"actual"`` (the stuff bits of this
  frame's real bit stream, CRC-15 included);
* whenever the bus falls idle, every pending frame arbitrates and the one with the
  dominant identifier wins (lowest 11-bit base id; a standard frame beats an
  extended one with the same base; a data frame beats a remote frame); frames
  submitted at the same simulated instant arbitrate together;
* the frame reaches every other endpoint at the end of its transmission, stamped
  with that time;
* it counts busy time, load and the queueing delay (submission → start of
  transmission) of every frame, so overload shows up as latency, as on a real bus.

Each participant gets its own :class:`MediumBus` (a ``can.BusABC``) from
:meth:`SimMedium.connect`, so the controller and the virtual wrist both use ordinary
python-can buses.  Error frames, retransmissions and bit errors are not modelled.
"""

from __future__ import annotations

import heapq
import itertools
import math
import re
from collections import deque
from dataclasses import dataclass
from typing import Any, Literal

import can

from wristctl.canbus.busload import frame_bits
from wristctl.clock import SimClock
from wristctl.sim.loopback import received_copy

Stuffing = Literal["worst", "none", "actual"]
_STUFFING = ("worst", "none", "actual")
_CRC15_POLY = 0x4599


def _bits_of(value: int, n: int) -> list[int]:
    return [(value >> (n - 1 - i)) & 1 for i in range(n)]


def crc15(bits: list[int]) -> int:
    """CAN CRC-15 (x¹⁵+x¹⁴+x¹⁰+x⁸+x⁷+x⁴+x³+1, initial value 0) of a bit sequence."""
    crc = 0
    for b in bits:
        nxt = b ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= _CRC15_POLY
    return crc


def stuffable_bits(msg: can.Message) -> list[int]:
    """The bits of ``msg`` from SOF to the end of the CRC, before stuffing (ISO 11898-1)."""
    dlc = msg.dlc
    data = b"" if msg.is_remote_frame else bytes(msg.data)[:dlc]
    rtr = 1 if msg.is_remote_frame else 0
    if msg.is_extended_id:
        a = msg.arbitration_id
        # SOF, base id, SRR, IDE, id extension, RTR, r1, r0, DLC
        head = [0, *_bits_of(a >> 18, 11), 1, 1, *_bits_of(a & 0x3FFFF, 18), rtr, 0, 0,
                *_bits_of(dlc, 4)]
    else:
        # SOF, id, RTR, IDE, r0, DLC
        head = [0, *_bits_of(msg.arbitration_id, 11), rtr, 0, 0, *_bits_of(dlc, 4)]
    for byte in data:
        head += _bits_of(byte, 8)
    return head + _bits_of(crc15(head), 15)


def stuff_bit_count(bits: list[int]) -> int:
    """Stuff bits a transmitter inserts in ``bits`` (one after five equal bits)."""
    count, prev, run = 0, -1, 0
    for b in bits:
        if b == prev:
            run += 1
        else:
            prev, run = b, 1
        if run == 5:
            # The stuff bit is the complement and starts the next run.
            count += 1
            prev, run = 1 - b, 1
    return count


def _crc15_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 7
        for _ in range(8):
            crc = ((crc << 1) ^ _CRC15_POLY) if crc & 0x4000 else crc << 1
            crc &= 0x7FFF
        table.append(crc)
    return tuple(table)


_CRC15_TABLE = _crc15_table()
_RUNS = re.compile(r"0+|1+")


def stuff_count_of_word(value: int, n: int) -> int:
    """:func:`stuff_bit_count` of the ``n``-bit sequence ``value`` (MSB first), a run of
    equal bits at a time instead of a bit at a time."""
    prev, run, count = -1, 0, 0
    for m in _RUNS.finditer(format(value, f"0{n}b")):
        b = 1 if m.group()[0] == "1" else 0
        length = m.end() - m.start()
        start = run if b == prev else 0  # a run continues the stuff bit's value
        first = 5 - start  # bits until the first stuff bit
        if length < first:
            prev, run = b, start + length
            continue
        extra = length - first
        count += 1 + extra // 5
        rest = extra % 5
        # A stuff bit (the complement) right after the last bit starts the next run.
        prev, run = (1 - b, 1) if rest == 0 else (b, rest)
    return count


def _actual_stuff_bits(msg: can.Message) -> int:
    """``stuff_bit_count(stuffable_bits(msg))`` on integers: the frame's bits from SOF
    through the data as one number, CRC-15 a byte at a time from a table."""
    dlc = msg.dlc
    rtr = 1 if msg.is_remote_frame else 0
    a = msg.arbitration_id
    if msg.is_extended_id:
        # SOF, base id, SRR, IDE, id extension, RTR, r1, r0, DLC
        value = ((((a >> 18) & 0x7FF) << 2 | 0b11) << 18 | (a & 0x3FFFF)) << 7 | rtr << 6 | dlc
        n = 1 + 11 + 2 + 18 + 3 + 4
    else:
        # SOF, id, RTR, IDE, r0, DLC
        value = (a & 0x7FF) << 7 | rtr << 6 | dlc
        n = 1 + 11 + 3 + 4
    if not msg.is_remote_frame and dlc:
        data = bytes(msg.data)[:dlc]
        value = value << (8 * len(data)) | int.from_bytes(data, "big")
        n += 8 * len(data)
    # CRC: the leading bits that do not fill a byte one by one, then whole bytes.
    crc = 0
    lead = n % 8
    for i in range(lead):
        bit = (value >> (n - 1 - i)) & 1
        top = bit ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if top:
            crc ^= _CRC15_POLY
    for k in range(lead, n, 8):
        byte = (value >> (n - 8 - k)) & 0xFF
        crc = ((crc << 8) & 0x7FFF) ^ _CRC15_TABLE[((crc >> 7) ^ byte) & 0xFF]
    return stuff_count_of_word(value << 15 | crc, n + 15)


def message_bits(msg: can.Message, stuffing: Stuffing = "actual") -> int:
    """Bits ``msg`` occupies on the bus, intermission included.

    Parameters
    ----------
    msg : can.Message
        A classical CAN frame (DLC 0..8).
    stuffing : {"actual", "worst", "none"}
        Stuff bits of this frame's bit stream, the worst case, or none.
    """
    if stuffing not in _STUFFING:
        raise ValueError(f"stuffing must be one of {_STUFFING}, got {stuffing!r}")
    if msg.is_fd or not 0 <= msg.dlc <= 8:
        raise ValueError(f"the medium models classical CAN frames (DLC 0..8), got DLC {msg.dlc}")
    dlc = msg.dlc
    if stuffing != "actual":
        return frame_bits(dlc, extended=msg.is_extended_id, remote=msg.is_remote_frame,
                          stuffing=stuffing == "worst")
    base = frame_bits(dlc, extended=msg.is_extended_id, remote=msg.is_remote_frame,
                      stuffing=False)
    return base + _actual_stuff_bits(msg)


def arbitration_key(msg: can.Message) -> tuple[int, int, int, int]:
    """Sort key: the smaller key wins arbitration (dominant bits are 0)."""
    if msg.is_extended_id:
        a = msg.arbitration_id
        return (a >> 18, 1, a & 0x3FFFF, int(msg.is_remote_frame))
    return (msg.arbitration_id, 0, 0, int(msg.is_remote_frame))


@dataclass(frozen=True)
class MediumStats:
    """Traffic of a :class:`SimMedium` since its last :meth:`~SimMedium.reset_stats`.

    Attributes
    ----------
    elapsed_s : float
        Simulated time covered [s].
    frames : int
        Frames transmitted completely.
    bits : int
    busy_s : float
        Time the bus was transmitting [s].
    load : float
        ``busy_s / elapsed_s`` (0 when no time has passed).
    mean_queue_delay_s, max_queue_delay_s : float
        Submission → start of transmission [s].
    pending : int
        Frames waiting or on the wire now.
    oldest_pending_s : float
        How long the oldest waiting frame has waited so far [s] (0 when none waits):
        under overload this grows while the delays of transmitted frames cannot.
    """

    elapsed_s: float
    frames: int
    bits: int
    busy_s: float
    load: float
    mean_queue_delay_s: float
    max_queue_delay_s: float
    pending: int
    oldest_pending_s: float


@dataclass
class _Pending:
    key: tuple[int, int, int, int]
    seq: int
    sender: MediumBus
    msg: can.Message
    submitted: float
    bits: int


class SimMedium:
    """A shared classical CAN bus on a simulated clock.

    Parameters
    ----------
    clock : SimClock
        Transmissions end at scheduled events of this clock.
    bitrate : float
        Nominal bit rate [bit/s].
    stuffing : {"actual", "worst", "none"}
        How stuff bits are counted (see :func:`message_bits`).
    tx_queue_len : int
        Frames an endpoint may have pending; one more makes ``send`` raise
        :class:`can.CanOperationError` (a full transmit queue, as SocketCAN reports).
    """

    def __init__(self, clock: SimClock, bitrate: float = 1_000_000, *,
                 stuffing: Stuffing = "actual", tx_queue_len: int = 64) -> None:
        if not isinstance(clock, SimClock):
            raise ValueError("SimMedium needs a SimClock (a real bus has real timing)")
        if not (math.isfinite(bitrate) and bitrate > 0.0):
            raise ValueError(f"bitrate must be finite and > 0 bit/s, got {bitrate}")
        if stuffing not in _STUFFING:
            raise ValueError(f"stuffing must be one of {_STUFFING}, got {stuffing!r}")
        if tx_queue_len < 1:
            raise ValueError(f"tx_queue_len must be >= 1, got {tx_queue_len}")
        self.clock = clock
        self.bitrate = float(bitrate)
        self.stuffing: Stuffing = stuffing
        self.tx_queue_len = int(tx_queue_len)
        self._endpoints: list[MediumBus] = []
        self._pending: list[tuple[tuple[int, int, int, int], int, _Pending]] = []
        self._seq = itertools.count()
        self._on_wire: _Pending | None = None
        self._wire_end = 0.0
        self._arbitration_scheduled = False
        self.reset_stats()

    # ----------------------------------------------------------------- endpoints
    def connect(self, *, receive_own_messages: bool = False, **kwargs: Any) -> MediumBus:
        """A new endpoint (``can.BusABC``) on this medium."""
        bus = MediumBus(self, receive_own_messages=receive_own_messages, **kwargs)
        self._endpoints.append(bus)
        return bus

    def _disconnect(self, bus: MediumBus) -> None:
        if bus in self._endpoints:
            self._endpoints.remove(bus)

    def pending_of(self, bus: MediumBus) -> int:
        """Frames ``bus`` has waiting or on the wire."""
        n = sum(1 for *_, p in self._pending if p.sender is bus)
        return n + (1 if self._on_wire is not None and self._on_wire.sender is bus else 0)

    # ----------------------------------------------------------------- transmission
    def submit(self, sender: MediumBus, msg: can.Message) -> None:
        """Queue ``msg`` from ``sender``; it arbitrates when the bus is next idle."""
        if self.pending_of(sender) >= self.tx_queue_len:
            raise can.CanOperationError(
                f"transmit queue full ({self.tx_queue_len} frames pending)")
        bits = message_bits(msg, self.stuffing)  # rejects frames the model cannot carry, now
        p = _Pending(arbitration_key(msg), next(self._seq), sender, delivered_copy(msg),
                     self.clock.now(), bits)
        heapq.heappush(self._pending, (p.key, p.seq, p))
        if self._on_wire is None and not self._arbitration_scheduled:
            # Arbitrate at the end of this instant, so that every frame submitted at
            # the same simulated time competes.
            self._arbitration_scheduled = True
            self.clock.call_at(self.clock.now(), self._arbitrate)

    def _arbitrate(self) -> None:
        self._arbitration_scheduled = False
        if self._on_wire is not None or not self._pending:
            return
        *_, p = heapq.heappop(self._pending)
        now = self.clock.now()
        bits = p.bits
        duration = bits / self.bitrate
        delay = now - p.submitted
        self._delay_sum += delay
        self._delay_max = max(self._delay_max, delay)
        self._on_wire = p
        self._bits_total += bits
        self._busy += duration
        self._wire_end = now + duration
        self.clock.call_at(self._wire_end, self._finish)

    def _finish(self) -> None:
        p = self._on_wire
        assert p is not None
        self._on_wire = None
        now = self.clock.now()
        self._frames += 1
        for bus in tuple(self._endpoints):
            if bus is p.sender and not bus.receive_own_messages:
                continue
            out = delivered_copy(p.msg)
            out.timestamp = now
            out.is_rx = bus is not p.sender
            bus._deliver(out)
        # The clock ran its pumps before this callback: run them again at the same
        # instant so that receivers served by a pump see the frame now, then
        # arbitrate, so that answers sent at this instant compete too.
        self.clock.call_at(now, _noop)
        self._arbitration_scheduled = True
        self.clock.call_at(now, self._arbitrate)

    # ----------------------------------------------------------------- statistics
    def reset_stats(self) -> None:
        """Start counting afresh from now."""
        self._t0 = self.clock.now()
        self._frames = 0
        self._bits_total = 0
        self._busy = 0.0
        self._delay_sum = 0.0
        self._delay_max = 0.0

    def stats(self) -> MediumStats:
        """Traffic since the last reset (the transmitted part of a frame on the wire counts)."""
        now = self.clock.now()
        elapsed = now - self._t0
        started = self._frames + (1 if self._on_wire is not None else 0)
        busy = self._busy
        if self._on_wire is not None:
            busy -= max(0.0, self._wire_end - now)
        return MediumStats(
            elapsed_s=elapsed,
            frames=self._frames,
            bits=self._bits_total,
            busy_s=busy,
            load=busy / elapsed if elapsed > 0.0 else 0.0,
            mean_queue_delay_s=self._delay_sum / started if started else 0.0,
            max_queue_delay_s=self._delay_max,
            pending=len(self._pending) + (1 if self._on_wire is not None else 0),
            oldest_pending_s=max((now - p.submitted for *_, p in self._pending), default=0.0),
        )


class MediumBus(can.BusABC):
    """One participant on a :class:`SimMedium` (use :meth:`SimMedium.connect`).

    ``send`` queues the frame for arbitration and returns at once (as a controller's
    transmit queue does).  ``recv(timeout=0)`` returns a delivered frame or None;
    with a timeout > 0 it *advances the simulated clock* in steps of ``wait_step_s``
    until a frame arrives or the timeout has passed in simulated time, so a client
    written with blocking reads works unchanged.  Never wait with a timeout from a
    clock pump (the SimClock refuses).
    """

    def __init__(self, medium: SimMedium, *, receive_own_messages: bool = False,
                 wait_step_s: float = 100e-6, **kwargs: Any) -> None:
        if not wait_step_s > 0.0:
            raise ValueError(f"wait_step_s must be > 0 s, got {wait_step_s}")
        self.medium = medium
        self.receive_own_messages = receive_own_messages
        self.wait_step_s = float(wait_step_s)
        self._rx: deque[can.Message] = deque()
        self.channel_info = f"wristctl SimMedium {medium.bitrate:g} bit/s"
        super().__init__(channel="sim-medium", **kwargs)

    def _deliver(self, msg: can.Message) -> None:
        self._rx.append(msg)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Queue ``msg`` for transmission; ``can.CanOperationError`` if the queue is full."""
        if self._is_shutdown:
            raise can.CanOperationError("the bus is shut down")
        self.medium.submit(self, msg)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """Next delivered frame passing the filters, waiting up to ``timeout`` *simulated* s.

        ``BusABC.recv`` measures its timeout in wall time, which would let a wait on
        a simulated clock run for the timeout in wall seconds; this one counts
        simulated time.
        """
        if self._is_shutdown:
            raise can.CanOperationError("the bus is shut down")
        clock = self.medium.clock
        deadline = math.inf if timeout is None else clock.now() + max(0.0, timeout)
        while True:
            while self._rx:
                msg = self._rx.popleft()
                if self._matches_filters(msg):
                    return msg
            if clock.now() >= deadline:
                return None
            clock.sleep_until(min(deadline, clock.now() + self.wait_step_s))

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        # Only reached through BusABC helpers; recv() above is the real entry point.
        return (self._rx.popleft(), False) if self._rx else (None, False)

    def shutdown(self) -> None:
        """Leave the medium; safe to call twice."""
        self.medium._disconnect(self)
        super().shutdown()


def delivered_copy(msg: can.Message) -> can.Message:
    """What the medium delivers for ``msg``: :func:`~wristctl.sim.loopback.received_copy`
    on the sender's channel, with its own payload (the frame waits in the queue while
    the sender may reuse its buffer)."""
    out = received_copy(msg, msg.channel)
    out.data = bytearray(msg.data)
    return out


def _noop() -> None:
    return None
