"""Classical CAN bit counts and bus load (pure functions).

A classical (CAN 2.0) data frame with an 11-bit identifier has these fields:
SOF 1, identifier 11, RTR 1, IDE 1, r0 1, DLC 4, data 8·n, CRC 15, CRC delimiter 1,
ACK slot 1, ACK delimiter 1, EOF 7, and the intermission (IFS) 3 bits that must
pass before the next frame: ``47 + 8·n`` bits.  The extended (29-bit) format adds
SRR 1, IDE stays, identifier extension 18, r1 1: ``67 + 8·n``.

Bit stuffing inserts a complementary bit after five equal bits, from SOF to the end
of the CRC sequence (``34 + 8·n`` bits standard, ``54 + 8·n`` extended).  Because a
stuff bit itself starts the next run, the worst case is one stuff bit per four
bits after the first: ``⌊(L − 1) / 4⌋`` for ``L`` stuffable bits (Tindell, Burns
& Wellings; Davis et al. 2007, "Controller Area Network (CAN) schedulability
analysis: refuted, revisited and revised", eq. 2).  A standard frame with 8 bytes is
therefore 111 bits unstuffed and 135 bits at worst (``docs/canbus.md``, *Bus load*).

A remote (RTR) frame carries no data field whatever its DLC.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

_FIXED_BITS = {False: 47, True: 67}  # all fields but data, IFS included
_STUFFABLE_FIXED = {False: 34, True: 54}  # SOF .. end of CRC, without data


@dataclass(frozen=True)
class FrameSpec:
    """The shape of one classical CAN frame on the wire.

    Attributes
    ----------
    dlc : int
        Data length code, 0..8.
    extended : bool
        29-bit identifier.
    remote : bool
        RTR frame (no data field on the wire).
    """

    dlc: int = 8
    extended: bool = False
    remote: bool = False

    def __post_init__(self) -> None:
        if isinstance(self.dlc, bool) or not isinstance(self.dlc, int) or not 0 <= self.dlc <= 8:
            raise ValueError(f"dlc must be an int in [0, 8] (classical CAN), got {self.dlc!r}")


def frame_bits(
    dlc: int | FrameSpec = 8,
    *,
    extended: bool = False,
    remote: bool = False,
    stuffing: bool = True,
) -> int:
    """Bits one classical CAN frame occupies on the bus, intermission included.

    Parameters
    ----------
    dlc : int or FrameSpec
        Data length code 0..8, or a :class:`FrameSpec` (then the keywords are ignored).
    extended : bool
        29-bit identifier.
    remote : bool
        Remote (RTR) frame: no data bits.
    stuffing : bool
        If True, add the worst-case number of stuff bits.

    Returns
    -------
    int
        47 + 8·n (+ ⌊(34 + 8·n − 1)/4⌋ stuffed) for a standard frame with n data bytes.
    """
    spec = dlc if isinstance(dlc, FrameSpec) else FrameSpec(dlc, extended, remote)
    n = 0 if spec.remote else spec.dlc
    bits = _FIXED_BITS[spec.extended] + 8 * n
    if stuffing:
        bits += (_STUFFABLE_FIXED[spec.extended] + 8 * n - 1) // 4
    return bits


FrameLike = int | FrameSpec


def _bits_per_cycle(frames: Iterable[FrameLike], stuffing: bool) -> int:
    return sum(frame_bits(f, stuffing=stuffing) for f in frames)


def _check_bitrate(bitrate: float) -> float:
    b = float(bitrate)
    if not (math.isfinite(b) and b > 0.0):
        raise ValueError(f"bitrate must be finite and > 0 bit/s, got {bitrate!r}")
    return b


def _background_bits_per_s(background: Iterable[tuple[float, FrameLike]], stuffing: bool) -> float:
    total = 0.0
    for rate, frame in background:
        r = float(rate)
        if not (math.isfinite(r) and r >= 0.0):
            raise ValueError(f"background frame rates must be finite and >= 0 Hz, got {rate!r}")
        total += r * frame_bits(frame, stuffing=stuffing)
    return total


def bus_load(
    rate_hz: float,
    frames: Sequence[FrameLike],
    bitrate: float,
    *,
    background: Iterable[tuple[float, FrameLike]] = (),
    stuffing: bool = True,
) -> float:
    """Fraction of the bus a cyclic schedule occupies.

    Parameters
    ----------
    rate_hz : float
        Loop rate [Hz]; ``frames`` go out once per cycle.
    frames : sequence of int or FrameSpec
        The frames of one cycle (an int is the DLC of a standard data frame).
    bitrate : float
        Nominal bit rate [bit/s].
    background : iterable of (rate_hz, frame)
        Frames at their own rates, independent of the loop (heartbeats, cyclic
        encoder messages).
    stuffing : bool
        Worst-case stuffing (default) or none.

    Returns
    -------
    float
        ``(rate_hz · Σ bits(frames) + Σ rate_i · bits_i) / bitrate``; 1.0 is a full bus.
    """
    r = float(rate_hz)
    if not (math.isfinite(r) and r >= 0.0):
        raise ValueError(f"rate_hz must be finite and >= 0, got {rate_hz!r}")
    b = _check_bitrate(bitrate)
    per_s = r * _bits_per_cycle(frames, stuffing) + _background_bits_per_s(background, stuffing)
    return per_s / b


def max_rate_for_load(
    frames: Sequence[FrameLike],
    bitrate: float,
    max_load: float = 0.8,
    *,
    background: Iterable[tuple[float, FrameLike]] = (),
    stuffing: bool = True,
) -> float:
    """Highest loop rate [Hz] whose :func:`bus_load` stays at or below ``max_load``.

    Returns 0.0 when the background alone exceeds ``max_load``, and ``math.inf`` when
    ``frames`` is empty and the background fits.
    """
    m = float(max_load)
    if not (math.isfinite(m) and 0.0 < m <= 1.0):
        raise ValueError(f"max_load must be in (0, 1], got {max_load!r}")
    b = _check_bitrate(bitrate)
    spare = m * b - _background_bits_per_s(background, stuffing)
    if spare < 0.0:
        return 0.0
    per_cycle = _bits_per_cycle(frames, stuffing)
    if per_cycle == 0:
        return math.inf
    return spare / per_cycle
