"""The palm-pose stream over the network: one UDP datagram per motion-capture sample.

``wristctl sim --pose-udp HOST:PORT`` publishes the virtual wrist's motion capture
with :class:`PoseStreamPublisher`; ``wristctl run --pose-udp HOST:PORT`` (and
``calibrate zero``) read it with :class:`UdpPoseSource`, an ordinary
:class:`~wristctl.pose.PoseSource`.  A real motion-capture system feeds the same
reader through a small adapter that sends the same datagrams.

Datagram (72 bytes, little-endian)::

    offset  type      field
    0       4 bytes   magic b"WPOS"
    4       u8        version (1)
    5       3 bytes   zero
    8       float64   t: capture time [s] on CLOCK_MONOTONIC (Python's time.monotonic
                      or time.perf_counter on Linux: shared by every process of a host)
    16      float64×3 palm position px, py, pz [m], forearm frame
    40      float64×4 palm orientation qw, qx, qy, qz (unit), forearm frame

Frames and units are README *Conventions*.  A datagram of another length, magic or
version, or with a non-finite value or a quaternion far from unit norm, is counted in
:attr:`UdpPoseSource.rejected` (with the reason in ``last_rejection``) and dropped;
samples whose capture time does not increase are dropped too (UDP may reorder).
A HOST that is a multicast group (224.0.0.0/4) is joined on the loopback-or-default
interface; use one only inside a private network, as for any multicast.
"""

from __future__ import annotations

import ipaddress
import math
import socket
import struct
import threading
from collections import deque
from collections.abc import Callable
from types import TracebackType

from wristctl.pose import PoseSample

MAGIC = b"WPOS"
VERSION = 1
_FORMAT = struct.Struct("<4sB3x8d")
DATAGRAM_SIZE = _FORMAT.size  # 72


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


def encode_pose(sample: PoseSample) -> bytes:
    """The datagram of one sample."""
    return _FORMAT.pack(MAGIC, VERSION, sample.t, *sample.position_m, *sample.quaternion_wxyz)


def decode_pose(data: bytes) -> PoseSample:
    """Parse one datagram.

    Raises
    ------
    ValueError
        Wrong length, magic or version; a non-finite value; a quaternion whose norm is
        more than 1e-3 from 1.
    """
    if len(data) != DATAGRAM_SIZE:
        raise ValueError(f"expected a {DATAGRAM_SIZE}-byte pose datagram, got {len(data)} bytes")
    magic, version, t, px, py, pz, qw, qx, qy, qz = _FORMAT.unpack(data)
    if magic != MAGIC or version != VERSION:
        raise ValueError(f"expected magic {MAGIC!r} version {VERSION}, got {magic!r} "
                         f"version {version}")
    values = (t, px, py, pz, qw, qx, qy, qz)
    if not all(math.isfinite(v) for v in values):
        raise ValueError(f"pose values must be finite, got {values}")
    norm = math.sqrt(qw * qw + qx * qx + qy * qy + qz * qz)
    if abs(norm - 1.0) > 1e-3:
        raise ValueError(f"quaternion (qw, qx, qy, qz) must be unit, got norm {norm:.6g}")
    q = (qw / norm, qx / norm, qy / norm, qz / norm)
    if q[0] < 0.0:
        q = (-q[0], -q[1], -q[2], -q[3])
    return PoseSample(t, (px, py, pz), q)


def _is_multicast(host: str) -> bool:
    try:
        return ipaddress.ip_address(host).is_multicast
    except ValueError:
        return False


class PoseStreamPublisher:
    """Send pose samples as datagrams to ``(host, port)`` (unicast or a multicast group)."""

    def __init__(self, host: str, port: int) -> None:
        self.address = (host, int(port))
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        if _is_multicast(host):
            self._sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_TTL, 0)  # this host
            self._sock.setsockopt(socket.IPPROTO_IP, socket.IP_MULTICAST_LOOP, 1)
        self.sent = 0

    def publish(self, sample: PoseSample) -> None:
        """Send one sample (a refused send raises OSError: the caller decides)."""
        self._sock.sendto(encode_pose(sample), self.address)
        self.sent += 1

    def close(self) -> None:
        """Close the socket (idempotent)."""
        self._sock.close()

    def __enter__(self) -> PoseStreamPublisher:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class UdpPoseSource:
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
    received, rejected : int
        Datagrams accepted / dropped; ``last_rejection`` says why the last was dropped.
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
        self._samples: deque[PoseSample] = deque(maxlen=maxlen)
        self._lock = threading.Lock()
        self._clock_now = clock_now or time.perf_counter
        self.received = 0
        self.rejected = 0
        self.last_rejection = ""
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
                    sample = decode_pose(data)
                except ValueError as exc:
                    self.rejected += 1
                    self.last_rejection = str(exc)
                    continue
                with self._lock:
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

    def latest(self, t: float | None = None) -> PoseSample | None:
        """The newest sample captured at or before ``t`` (now when None)."""
        horizon = self._clock_now() if t is None else float(t)
        with self._lock:
            for s in reversed(self._samples):
                if s.t <= horizon:
                    return s
        return None

    def samples(self, since: float, until: float | None = None) -> list[PoseSample]:
        """Samples captured in ``(since, until]`` that have arrived."""
        horizon = self._clock_now() if until is None else float(until)
        with self._lock:
            return [s for s in self._samples if since < s.t <= horizon]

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
