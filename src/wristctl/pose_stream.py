"""The palm-pose stream over the network: one UDP datagram per motion-capture sample.

``wristctl sim --pose-udp HOST:PORT`` publishes the virtual wrist's motion capture
with :class:`PoseStreamPublisher`; ``wristctl run --pose-udp HOST:PORT`` (and
``calibrate zero``) read it with :class:`UdpPoseSource`, an ordinary
:class:`~wristctl.pose.PoseSource`.  A real motion-capture system feeds the same
reader through a small adapter that sends the same datagrams.

Datagram (80 bytes, little-endian), version 2::

    offset  type      field
    0       4 bytes   magic b"WPOS"
    4       u8        version (2)
    5       u8        flags: bit 0 tracking valid (the system saw the palm); others zero
    6       2 bytes   zero
    8       u32       sequence number: +1 per sample the sender produced, valid or not
    12      4 bytes   zero
    16      float64   t: capture time [s] on CLOCK_MONOTONIC (Python's time.monotonic
                      or time.perf_counter on Linux: shared by every process of a host)
    24      float64×3 palm position px, py, pz [m], forearm frame
    48      float64×4 palm orientation qw, qx, qy, qz (unit), forearm frame

Frames and units are README *Conventions*.  A sample without the tracking-valid flag
(the body was lost) carries no pose (its values are not read) and is counted as
*invalid*, never used as a measurement.  The sequence number lets the reader count
samples *lost* (a gap never filled) and *reordered* (arrived after a later one:
dropped, UDP may reorder).  A datagram of another length, magic or version, or a
valid one with a non-finite value or a quaternion far from unit norm, is *rejected*
(the reason in ``last_rejection``).  Version 1 datagrams (72 bytes, without the
sequence number and the flag) are refused with that reason rather than read: without
the flag a lost body would pass for a pose.
A HOST that is a multicast group (224.0.0.0/4) is joined on the loopback-or-default
interface; use one only inside a private network, as for any multicast.
"""

from __future__ import annotations

import ipaddress
import math
import socket
import struct
import threading
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType
from typing import Any

from wristctl.pose import PoseSample, ReceivedPoses

MAGIC = b"WPOS"
VERSION = 2
FLAG_TRACKING_VALID = 0x01
_FORMAT = struct.Struct("<4sBB2xI4x8d")
DATAGRAM_SIZE = _FORMAT.size  # 80
_V1_SIZE = 72


@dataclass(frozen=True)
class PoseDatagram:
    """One decoded datagram.

    Attributes
    ----------
    seq : int
        Sequence number (u32).
    t : float
        Capture time [s].
    sample : PoseSample or None
        The pose; None when the tracking-valid flag is off.
    """

    seq: int
    t: float
    sample: PoseSample | None

    @property
    def valid(self) -> bool:
        return self.sample is not None


def parse_address(text: str) -> tuple[str, int]:
    """``"HOST:PORT"`` → ``(host, port)``; ValueError naming what is wrong."""
    host, sep, port_text = text.rpartition(":")
    if not sep or not host:
        raise ValueError(f"expected HOST:PORT (e.g. 127.0.0.1:5005), got {text!r}")
    try:
        port = int(port_text)
    except ValueError:
        raise ValueError(f"port must be an integer in 1..65535, got {port_text!r}") from None
    if not 1 <= port <= 65535:
        raise ValueError(f"port must be in 1..65535, got {port}")
    return host, port


def encode_pose(sample: PoseSample, seq: int) -> bytes:
    """The datagram of one tracked sample, sequence number ``seq`` (taken modulo 2³²)."""
    return _FORMAT.pack(MAGIC, VERSION, FLAG_TRACKING_VALID, seq & 0xFFFFFFFF, sample.t,
                        *sample.position_m, *sample.quaternion_wxyz)


def encode_lost(t: float, seq: int) -> bytes:
    """The datagram of a sample at capture time ``t`` [s] in which the palm was not
    tracked (no pose; the flag off)."""
    return _FORMAT.pack(MAGIC, VERSION, 0, seq & 0xFFFFFFFF, t, *([math.nan] * 7))


def decode_pose(data: bytes) -> PoseDatagram:
    """Parse one datagram.

    Raises
    ------
    ValueError
        Wrong length, magic or version (a version 1 datagram says so); a non-finite
        capture time; in a tracked sample, a non-finite value or a quaternion whose
        norm is more than 1e-3 from 1.
    """
    if len(data) == _V1_SIZE and data[:5] == MAGIC + b"\x01":
        raise ValueError("a version 1 pose datagram (72 bytes, no sequence number or "
                         "tracking flag): the sender must send version 2 (80 bytes; "
                         "wristctl.pose_stream)")
    if len(data) != DATAGRAM_SIZE:
        raise ValueError(f"expected a {DATAGRAM_SIZE}-byte pose datagram, got {len(data)} bytes")
    magic, version, flags, seq, t, px, py, pz, qw, qx, qy, qz = _FORMAT.unpack(data)
    if magic != MAGIC or version != VERSION:
        raise ValueError(f"expected magic {MAGIC!r} version {VERSION}, got {magic!r} "
                         f"version {version}")
    if flags & ~FLAG_TRACKING_VALID:
        raise ValueError(f"unknown flags 0x{flags:02X} (only bit 0, tracking valid, is defined)")
    if not math.isfinite(t):
        raise ValueError(f"capture time must be finite, got {t}")
    if not flags & FLAG_TRACKING_VALID:
        return PoseDatagram(seq, t, None)
    values = (t, px, py, pz, qw, qx, qy, qz)
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"pose values must be finite, got {values}")
    norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if abs(norm - 1.0) > 1e-3:
        raise ValueError(f"quaternion (qw, qx, qy, qz) must be unit, got norm {norm:.6g}")
    q = (qw / norm, qx / norm, qy / norm, qz / norm)
    if q[0] < 0.0:
        q = (-q[0], -q[1], -q[2], -q[3])
    return PoseDatagram(seq, t, PoseSample(t, (px, py, pz), q))


def _is_multicast(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_multicast
    except ValueError:
        return False


class PoseStreamPublisher:
    """Send pose samples as datagrams to ``(host, port)`` (unicast or a multicast group),
    numbered 0, 1, 2 … in the order given."""

    def __init__(self, host: str, port: int) -> None:
        self.address = (host, int(port))
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if _is_multicast(host):
            self._sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)  # this host
            self._sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        self.sent = 0

    def publish(self, sample: PoseSample) -> None:
        """Send one tracked sample (a refused send raises OSError: the caller decides)."""
        self._sock.sendto(encode_pose(sample, self.sent), self.address)
        self.sent += 1

    def publish_lost(self, t: float) -> None:
        """Send a sample at capture time ``t`` [s] in which the palm was not tracked."""
        self._sock.sendto(encode_lost(t, self.sent), self.address)
        self.sent += 1

    def close(self) -> None:
        """Close the socket (idempotent)."""
        self._sock.close()

    def __enter__(self) -> PoseStreamPublisher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class UdpPoseSource(ReceivedPoses):
    """A :class:`~wristctl.pose.PoseSource` fed by pose datagrams on a UDP port.

    A daemon thread receives with a bounded timeout (``poll_s``) and keeps the newest
    ``maxlen`` samples; :meth:`close` (or leaving the ``with`` block) stops and joins it.
    A sample is *available* when it has arrived; ``latest(t)`` and ``samples(since, t)``
    answer from the samples that had arrived when they are called, limited to capture
    times ≤ ``t``.

    Parameters
    ----------
    host, port : str, int
        Address to listen on: ``127.0.0.1`` (or ``0.0.0.0``), or a multicast group to
        join.
    maxlen : int
        Samples kept.
    poll_s : float
        Longest wait in ``recv`` before the thread checks for :meth:`close` [s].
    clock_now : callable, optional
        Time for ``latest()`` / ``samples()`` without an explicit ``t`` (CLOCK_MONOTONIC
        by default: the datagram's time base).

    Attributes
    ----------
    received : int
        Tracked samples accepted (the only ones ``latest``/``samples`` return).
    invalid, lost, reordered, rejected : int
        Samples flagged not tracked; sequence numbers never received; samples that
        arrived after a later one (dropped); datagrams that are not valid pose
        datagrams (``last_rejection`` says why the last was dropped).
    """

    def __init__(self, host: str, port: int, *, maxlen: int = 10_000, poll_s: float = 0.1,
                 clock_now: Callable[[], float] | None = None) -> None:
        import time

        self.address = (host, int(port))
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        if _is_multicast(host):
            self._sock.bind(("", int(port)))
            req = struct.pack("4s4s", socket.inet_aton(host), socket.inet_aton("0.0.0.0"))
            self._sock.setsockopt(socket.IPPROTO_IP, socket.IP_ADD_MEMBERSHIP, req)
        else:
            self._sock.bind(self.address)
        self._sock.settimeout(poll_s)
        super().__init__(maxlen, clock_now or time.perf_counter)
        self.received = 0
        self.invalid = 0
        self.lost = 0
        self.reordered = 0
        self.rejected = 0
        self.last_rejection = ""
        self._next_seq: int | None = None  # the sequence number expected next
        self._missing: set[int] = set()  # gaps that may still be filled late
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="UdpPoseSource", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                try:
                    data = self._sock.recv(DATAGRAM_SIZE + 1)
                except TimeoutError:
                    continue
                try:
                    datagram = decode_pose(data)
                except ValueError as exc:
                    self.rejected += 1
                    self.last_rejection = str(exc)
                    continue
                with self._lock:
                    if not self._in_sequence(datagram.seq):
                        continue
                    sample = datagram.sample
                    if sample is None:
                        self.invalid += 1
                        continue
                    if self._samples and sample.t <= self._samples[-1].t:
                        self.rejected += 1
                        self.last_rejection = (f"capture time {sample.t} does not increase "
                                               f"(last {self._samples[-1].t})")
                        continue
                    self._samples.append(sample)
                    self.received += 1
        except OSError as exc:  # the socket closed under us, or the network failed
            if not self._stop.is_set():
                self.error = exc

    _MAX_GAP = 1 << 16  # a bigger jump is a restarted sender, not lost samples

    def _in_sequence(self, seq: int) -> bool:
        """Count ``seq`` against the ones seen; False for a late (reordered) one."""
        if self._next_seq is None or not 0 <= seq - self._next_seq < self._MAX_GAP:
            if self._next_seq is not None and seq in self._missing:
                self._missing.discard(seq)
                self.lost -= 1  # not lost after all: late
                self.reordered += 1
                return False
            if self._next_seq is not None and self._next_seq - self._MAX_GAP < seq:
                self.reordered += 1  # a duplicate or a late one counted lost already
                return False
            self._missing.clear()  # the first datagram, or a restarted sender
            self._next_seq = seq + 1
            return True
        gap = seq - self._next_seq
        if gap:
            self.lost += gap
            self._missing.update(range(self._next_seq, seq))
            if len(self._missing) > self._MAX_GAP:
                self._missing = set(sorted(self._missing)[-self._MAX_GAP:])
        self._next_seq = seq + 1
        return True

    def stats(self) -> dict[str, Any]:
        """The counts, for a run's summary (``pose_stream``)."""
        return {"received": self.received, "invalid": self.invalid, "lost": self.lost,
                "reordered": self.reordered, "rejected": self.rejected,
                "last_rejection": self.last_rejection or None}

    def close(self) -> None:
        """Stop the receiving thread and close the socket (idempotent).

        Raises
        ------
        OSError
            What stopped the receiving thread, if the network failed.
        """
        if not self._stop.is_set():
            self._stop.set()
            self._thread.join(timeout=5.0)
            self._sock.close()
        if self.error is not None:
            err, self.error = self.error, None
            raise err

    def __enter__(self) -> UdpPoseSource:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()
