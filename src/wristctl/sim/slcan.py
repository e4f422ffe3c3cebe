"""A CAN–USB adapter speaking the LAWICEL / slcan serial protocol, emulated.

CANable, USBtin, CANUSB and similar converters show up as a serial port; the host
writes ASCII commands ended by ``\\r`` and the adapter answers ``\\r`` (done), a
reply line, or BELL (``\\a``, error).  :class:`SlcanAdapter` is that adapter as a
pure state machine (bytes and frames in, bytes and frames out, no I/O, the time
passed in); :class:`SlcanPtyBus` puts it behind a pseudo-terminal and is the
``can.BusABC`` the virtual drives sit on, so that python-can's own ``slcan``
interface (pyserial) on the terminal's slave is the controller side, unchanged.

Commands answered (``docs/sim.md`` has the table)::

    Sn      bit rate, n = 0..8 (10k, 20k, 50k, 100k, 125k, 250k, 500k, 800k, 1M)
            while the channel is closed
    O / L   open the channel (L: listen only: no frame and no ACK is sent)
    C       close the channel (also when already closed: hosts send it first)
    V / v   hardware and firmware version ``Vhhff`` / ``vhhff``
    N       serial number ``Nxxxx``
    F       status flags ``Fxx`` while open (read clears them): bit 0 receive FIFO
            full, 1 transmit FIFO full, 3 data overrun, 5 error passive, 7 bus error
    Z0/Z1   timestamps off / on (4 hex digits, ms modulo 60 000) while closed
    tiiildd… / Tiiiiiiiildd…   standard / extended data frame  → ``z\\r`` / ``Z\\r``
    riiil / Riiiiiiiil         standard / extended remote frame → ``z\\r`` / ``Z\\r``

Anything else, a malformed frame, a command in the wrong channel state, or a frame
that does not fit the transmit buffer is answered BELL and counted: the adapter
never drops a host frame silently.  The wire is the emulator's own bit rate: when the
host opened the channel at another rate no frame is acknowledged or received, as on
a real bus: host frames stay in the transmit buffer (which then fills and is
refused with BELL), and the bus-error and error-passive flags are set.  The buffer
drains at the wire's bit rate (:func:`~wristctl.canbus.busload.frame_bits`, worst
case stuffing).  Frames from the wire that the host does not read in time are lost
with the data-overrun flag set, as an adapter's receive FIFO does.
"""

from __future__ import annotations

import contextlib
import enum
import errno
import os
import select
import threading
import time
import tty
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field

import can

from wristctl.canbus.busload import frame_bits
from wristctl.canbus.slcan_lines import BELL, CR, format_frame, parse_frame

BITRATES: dict[str, int] = {
    "S0": 10_000, "S1": 20_000, "S2": 50_000, "S3": 100_000, "S4": 125_000,
    "S5": 250_000, "S6": 500_000, "S7": 800_000, "S8": 1_000_000,
}
"""LAWICEL bit-rate commands and their rates [bit/s]."""

TIMESTAMP_MODULO_MS = 60_000


class StatusFlag(enum.IntFlag):
    """The bits of the ``F`` reply (LAWICEL CAN232)."""

    RX_FIFO_FULL = 0x01
    TX_FIFO_FULL = 0x02
    ERROR_WARNING = 0x04
    DATA_OVERRUN = 0x08
    ERROR_PASSIVE = 0x20
    ARBITRATION_LOST = 0x40
    BUS_ERROR = 0x80


class ChannelState(enum.Enum):
    CLOSED = "closed"
    OPEN = "open"
    LISTEN_ONLY = "listen-only"


@dataclass
class AdapterCounters:
    """What the adapter did (for the sim's summary line)."""

    commands: int = 0
    errors: int = 0  #: commands answered BELL
    tx_frames: int = 0  #: host frames accepted into the transmit buffer
    tx_refused_full: int = 0  #: host frames refused because the buffer was full
    rx_frames: int = 0  #: wire frames passed to the host
    rx_overrun: int = 0  #: wire frames lost because the host did not read
    last_error: str = ""


@dataclass
class SlcanAdapter:
    """The adapter: commands from the host, frames to and from the wire.

    Parameters
    ----------
    wire_bitrate : int
        The bus's bit rate [bit/s]: one of :data:`BITRATES`.
    tx_capacity : int
        Frames the transmit buffer holds (waiting for, or on, the wire).
    version : str
        Four digits ``hhff`` answered to ``V`` and ``v``.
    serial_number : str
        Four characters answered to ``N``.
    power_on_bitrate : int
        The rate the channel opens at before any ``Sn`` [bit/s].
    """

    wire_bitrate: int = 1_000_000
    tx_capacity: int = 32
    version: str = "1013"
    serial_number: str = "WR26"
    power_on_bitrate: int = 1_000_000
    state: ChannelState = field(init=False, default=ChannelState.CLOSED)
    bitrate: int = field(init=False)
    timestamps: bool = field(init=False, default=False)
    flags: StatusFlag = field(init=False, default_factory=lambda: StatusFlag(0))
    counters: AdapterCounters = field(init=False, default_factory=AdapterCounters)
    _pending: bytearray = field(init=False, default_factory=bytearray, repr=False)
    # wire completion times [s] of the frames in the transmit buffer
    _tx_done: deque = field(init=False, default_factory=deque, repr=False)

    def __post_init__(self) -> None:
        for name in ("wire_bitrate", "power_on_bitrate"):
            if getattr(self, name) not in BITRATES.values():
                raise ValueError(f"{name} must be one of {sorted(BITRATES.values())} bit/s, "
                                 f"got {getattr(self, name)}")
        if not (len(self.version) == 4 and self.version.isdigit()):
            raise ValueError(f"version must be four digits hhff, got {self.version!r}")
        if len(self.serial_number) != 4:
            raise ValueError(f"serial_number must be four characters, got "
                             f"{self.serial_number!r}")
        if self.tx_capacity < 1:
            raise ValueError(f"tx_capacity must be >= 1 frame, got {self.tx_capacity}")
        self.bitrate = self.power_on_bitrate

    # ----------------------------------------------------------------- state
    @property
    def is_open(self) -> bool:
        return self.state is not ChannelState.CLOSED

    @property
    def on_the_wire(self) -> bool:
        """Open at the wire's bit rate: frames cross between host and bus."""
        return self.is_open and self.bitrate == self.wire_bitrate

    def tx_occupancy(self, now: float) -> int:
        """Frames in the transmit buffer at ``now`` [s]."""
        while self._tx_done and self._tx_done[0] <= now:
            self._tx_done.popleft()
        return len(self._tx_done)

    # -------------------------------------------------------------- host side
    def feed(self, data: bytes, now: float) -> tuple[bytes, list[can.Message]]:
        """Bytes written by the host at ``now`` [s].

        Returns
        -------
        replies : bytes
            What the adapter answers, in command order.
        frames : list of can.Message
            Host frames that go onto the wire (none when the bit rates differ).
        """
        self._pending += data
        replies = bytearray()
        frames: list[can.Message] = []
        while (end := self._pending.find(CR)) >= 0:
            line = bytes(self._pending[:end])
            del self._pending[:end + 1]
            if not line:
                continue  # a bare CR: hosts send a few to flush the adapter's line
            self.counters.commands += 1
            try:
                reply, frame = self._command(line.decode("ascii"), now)
            except (UnicodeDecodeError, ValueError) as exc:
                self.counters.errors += 1
                self.counters.last_error = f"{line!r}: {exc}"
                replies += BELL
                continue
            replies += reply
            if frame is not None:
                frames.append(frame)
        if len(self._pending) > 64:  # no command is this long: a stream without CR
            self.counters.errors += 1
            self.counters.last_error = f"{len(self._pending)} bytes without a CR"
            self._pending.clear()
            replies += BELL
        return bytes(replies), frames

    def _command(self, line: str, now: float) -> tuple[bytes, can.Message | None]:
        """One command; ValueError (→ BELL) naming why it is refused."""
        c = line[0]
        if c in "tTrR":
            return self._frame(line, now)
        if c == "S":
            self._closed_only(line)
            if line not in BITRATES:
                raise ValueError(f"bit rate command must be one of {list(BITRATES)}")
            self.bitrate = BITRATES[line]
            return CR, None
        if line in ("O", "L"):
            if self.is_open:
                raise ValueError("the channel is already open")
            self.state = ChannelState.OPEN if line == "O" else ChannelState.LISTEN_ONLY
            self.flags = StatusFlag(0)
            self._tx_done.clear()
            return CR, None
        if line == "C":
            self.state = ChannelState.CLOSED
            self._tx_done.clear()  # closing aborts what was waiting for the wire
            return CR, None
        if line == "V":
            return f"V{self.version}".encode() + CR, None
        if line == "v":
            return f"v{self.version}".encode() + CR, None
        if line == "N":
            return f"N{self.serial_number}".encode() + CR, None
        if line == "F":
            if not self.is_open:
                raise ValueError("F needs an open channel")
            self.tx_occupancy(now)
            flags = self.flags | self._live_flags(now)
            self.flags = StatusFlag(0)
            return f"F{int(flags):02X}".encode() + CR, None
        if line in ("Z0", "Z1"):
            self._closed_only(line)
            self.timestamps = line == "Z1"
            return CR, None
        raise ValueError("unknown command")

    def _closed_only(self, line: str) -> None:
        if self.is_open:
            raise ValueError(f"{line[:2]} needs a closed channel (send C first)")

    def _live_flags(self, now: float) -> StatusFlag:
        f = StatusFlag(0)
        if self.tx_occupancy(now) >= self.tx_capacity:
            f |= StatusFlag.TX_FIFO_FULL
        if self.is_open and not self.on_the_wire:
            f |= StatusFlag.BUS_ERROR | StatusFlag.ERROR_PASSIVE
        return f

    def _frame(self, line: str, now: float) -> tuple[bytes, can.Message | None]:
        msg = parse_frame(line)
        if self.state is not ChannelState.OPEN:
            raise ValueError(f"cannot transmit on a {self.state.value} channel")
        if self.tx_occupancy(now) >= self.tx_capacity:
            self.counters.tx_refused_full += 1
            self.flags |= StatusFlag.TX_FIFO_FULL
            raise ValueError(f"transmit buffer full ({self.tx_capacity} frames)")
        if self.on_the_wire:
            start = self._tx_done[-1] if self._tx_done else now
            bits = frame_bits(msg.dlc, extended=msg.is_extended_id,
                              remote=msg.is_remote_frame)
            self._tx_done.append(max(start, now) + bits / self.wire_bitrate)
            delivered: can.Message | None = msg
        else:
            # No node acknowledges at this rate: the frame is retransmitted for ever.
            self._tx_done.append(float("inf"))
            self.flags |= StatusFlag.BUS_ERROR | StatusFlag.ERROR_PASSIVE
            delivered = None
        self.counters.tx_frames += 1
        return (b"Z" if msg.is_extended_id else b"z") + CR, delivered

    # -------------------------------------------------------------- wire side
    def from_wire(self, msg: can.Message, now: float) -> bytes:
        """A frame on the bus at ``now`` [s]: the line the host reads (empty when the
        channel is closed or at another bit rate)."""
        if not self.is_open:
            return b""
        if not self.on_the_wire:
            self.flags |= StatusFlag.BUS_ERROR | StatusFlag.ERROR_PASSIVE
            return b""
        self.counters.rx_frames += 1
        stamp = (round(now * 1e3) % TIMESTAMP_MODULO_MS) if self.timestamps else None
        return format_frame(msg, stamp).encode("ascii") + CR

    def overrun(self) -> None:
        """The host did not take a received line: it is lost, the flags say so."""
        self.counters.rx_frames -= 1
        self.counters.rx_overrun += 1
        self.flags |= StatusFlag.DATA_OVERRUN | StatusFlag.RX_FIFO_FULL


class AdapterUnplugged(can.CanOperationError):
    """The emulated adapter's terminal was closed (unplugged)."""


class SlcanPtyBus(can.BusABC):
    """The wire side of an emulated slcan adapter behind a pseudo-terminal.

    Opens a pseudo-terminal (raw mode) and makes ``link`` a symbolic link to its
    slave, the serial port the host opens (``--interface slcan --channel LINK``).
    Frames the host transmits come out of :meth:`recv`; frames sent here go to the
    host, as frames on the bus reach the adapter.  One thread should call
    :meth:`recv` and :meth:`send` (the virtual wrist's).

    Parameters
    ----------
    link : str
        Path of the symbolic link to create (refused if something exists there).
    adapter : SlcanAdapter
    clock_now : callable
        Seconds, for the wire timing and the timestamps (``time.monotonic``).
    """

    def __init__(self, link: str, adapter: SlcanAdapter,
                 clock_now: Callable[[], float] = time.monotonic, **kwargs: object) -> None:
        self.adapter = adapter
        self.link = str(link)
        self._now = clock_now
        self._master, self._slave = os.openpty()
        try:
            tty.setraw(self._slave)
            os.set_blocking(self._master, False)
            if os.path.islink(self.link) and not os.path.exists(self.link):
                os.unlink(self.link)  # left by an emulator that was killed
            os.symlink(os.ttyname(self._slave), self.link)
        except OSError:
            os.close(self._master)
            os.close(self._slave)
            raise
        self._frames: deque[can.Message] = deque()
        self._lock = threading.Lock()
        self._unplug = threading.Event()  # asked for by unplug()
        self._unplugged = threading.Event()  # done, in the serving thread
        self.channel_info = f"slcan adapter emulated on {self.link}"
        super().__init__(channel=self.link, **kwargs)

    def _write(self, data: bytes, *, frame: bool) -> None:
        if not data:
            return
        try:
            n = os.write(self._master, data)
        except BlockingIOError:
            n = 0
        except OSError as exc:
            if exc.errno == errno.EIO:  # no host has the port open
                n = 0
            else:
                raise can.CanOperationError(f"{self.channel_info}: {exc}") from exc
        if n < len(data):
            if frame:
                self.adapter.overrun()
            elif n:
                raise can.CanOperationError(f"{self.channel_info}: reply cut short")

    def _check_plugged(self) -> None:
        """In the serving thread: carry out an unplug request, then refuse."""
        if self._unplug.is_set():
            if not self._unplugged.is_set():
                self._close()
                self._unplugged.set()
            raise AdapterUnplugged(f"{self.channel_info} is unplugged")

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        self._check_plugged()
        if not self._frames:
            ready, _, _ = select.select([self._master], [], [], timeout)
            if ready:
                try:
                    data = os.read(self._master, 4096)
                except BlockingIOError:
                    data = b""
                except OSError as exc:
                    if exc.errno != errno.EIO:  # EIO: the host closed the port
                        raise can.CanOperationError(f"{self.channel_info}: {exc}") from exc
                    data = b""
                if data:
                    with self._lock:
                        replies, frames = self.adapter.feed(data, self._now())
                        self._write(replies, frame=False)
                    self._frames.extend(frames)
        if self._frames:
            msg = self._frames.popleft()
            msg.timestamp = self._now()
            return msg, False
        return None, False

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """A frame on the bus: passed to the host if its channel is open at this rate."""
        self._check_plugged()
        with self._lock:
            self._write(self.adapter.from_wire(msg, self._now()), frame=True)

    def unplug(self, timeout_s: float = 5.0) -> None:
        """Close the terminal as a pulled USB cable does: the host's port fails.

        The thread serving the bus closes it at its next :meth:`recv` or :meth:`send`
        (never under a ``select`` of another thread); this waits for that, bounded.

        Raises
        ------
        TimeoutError
            Nothing called recv or send within ``timeout_s``.
        """
        self._unplug.set()
        if not self._unplugged.wait(timeout_s):
            raise TimeoutError(f"{self.channel_info}: not unplugged within {timeout_s:g} s "
                               "(is a thread serving the bus?)")

    def _close(self) -> None:
        for fd in (self._master, self._slave):
            with contextlib.suppress(OSError):  # already closed by unplug()
                os.close(fd)
        with contextlib.suppress(FileNotFoundError):
            if os.path.islink(self.link):
                os.unlink(self.link)

    def shutdown(self) -> None:
        """Close the terminal and remove the link (idempotent)."""
        if not self._is_shutdown:
            self._close()
        super().shutdown()
